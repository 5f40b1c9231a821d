//! What the `ulvio` binary's tests share: running it, and a scratch folder per test process.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// `ulvio args` run in `dir` (the defaults that name `../shared` are relative to it): its exit
/// code, stdout and stderr.
pub fn ulvio_in(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ulvio"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `ulvio args` run in the test's working directory (the crate's folder).
pub fn ulvio(args: &[&str]) -> (i32, String, String) {
    ulvio_in(Path::new("."), args)
}

/// `name` in this test process's scratch folder.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}
