//! What the workspace's tests share: the data folder `../shared` beside the repository (the
//! KITTI poses and IMU, the released weights, the golden files, the recordings).
//!
//! A test that needs a file from it asks [`shared`]. Without the folder, a local run skips
//! that test (saying so); under CI (the environment variable `CI` set), where the folder is
//! part of the setup, the test fails instead of passing in silence.

use std::path::{Path, PathBuf};

/// The folder `../shared` beside the repository (it may not exist).
pub fn shared_root() -> PathBuf {
    // This crate sits at the workspace's root, so its parent's parent holds `shared`.
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared")
}

/// Whether this is a CI run: `CI` set to anything but empty, `0` or `false`.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !matches!(v.trim(), "" | "0" | "false"))
}

/// `../shared/<rel>` (a file or a folder) when it exists. When it does not: `None` after
/// printing that the test skips, or, under CI, a panic naming the missing path.
pub fn shared(rel: &str) -> Option<PathBuf> {
    require(shared_root().join(rel))
}

/// The golden file of the released weights: `$ULVIO_GOLDEN` when set (a fixture made
/// elsewhere; panics when it names no file), else `../shared/golden/ulvio_v1_golden.safetensors`
/// as [`shared`] gives it.
pub fn golden() -> Option<PathBuf> {
    match std::env::var_os("ULVIO_GOLDEN").map(PathBuf::from) {
        Some(p) if p.is_file() => Some(p),
        Some(p) => panic!("ULVIO_GOLDEN names {}, which is not a file", p.display()),
        None => shared("golden/ulvio_v1_golden.safetensors"),
    }
}

fn require(p: PathBuf) -> Option<PathBuf> {
    check(p, in_ci())
}

fn check(p: PathBuf, ci: bool) -> Option<PathBuf> {
    if p.exists() {
        return Some(p);
    }
    if ci {
        panic!(
            "{} is absent, and CI is set: CI runs need the shared data folder ../shared beside \
             the repository (weights, golden files, KITTI poses and IMU, recordings)",
            p.display()
        );
    }
    println!("skipping: {} is absent", p.display());
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_present_path_is_returned_and_an_absent_one_skips_outside_ci() {
        let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        assert_eq!(check(here.clone(), true), Some(here.clone()));
        assert_eq!(check(here.join("no-such-file"), false), None);
    }

    #[test]
    #[should_panic(expected = "CI is set")]
    fn an_absent_path_fails_under_ci() {
        check(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("no-such-file"),
            true,
        );
    }
}
