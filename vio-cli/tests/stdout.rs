//! `ulvio` writing into a pipe whose reader has gone, or onto a full disk: a closed pipe is a
//! quiet exit with code 0 (the reader took what it wanted), any other write error the one-line
//! message and code 1; never a panic (Rust ignores SIGPIPE, so a bare `println!` would panic
//! with exit code 101).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn shared_pth() -> Option<PathBuf> {
    test_support::shared("weights/model_ulvio_v1.pth")
}

/// The commands tried: each prints several lines on standard output.
fn commands() -> Vec<Vec<String>> {
    let mut c = vec![
        vec!["info".to_string()],
        vec!["env".to_string()],
        vec!["--help".to_string()],
    ];
    if let Some(p) = shared_pth() {
        c.push(vec!["info".to_string(), p.display().to_string()]);
    }
    c
}

fn spawn(args: &[String]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_ulvio"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("runs")
}

fn finish(child: std::process::Child, args: &[String]) {
    let out = child.wait_with_output().expect("waits");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    assert!(
        err.is_empty(),
        "{args:?}: a closed pipe is not an error: {err}"
    );
}

#[test]
fn a_pipe_closed_before_the_first_line_is_a_clean_exit() {
    for args in commands() {
        let mut child = spawn(&args);
        // The reader goes away before the program (still starting up) writes anything, so its
        // first write fails with EPIPE.
        drop(child.stdout.take());
        finish(child, &args);
    }
}

#[test]
fn a_pipe_closed_after_one_line_is_a_clean_exit() {
    for args in commands() {
        let mut child = spawn(&args);
        let mut first = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut first)
            .unwrap();
        assert!(!first.is_empty(), "{args:?}");
        finish(child, &args);
    }
}

#[test]
fn a_full_disk_is_a_one_line_error() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        println!("skipping: no /dev/full");
        return;
    };
    let out = Command::new(env!("CARGO_BIN_EXE_ulvio"))
        .arg("info")
        .stdout(full)
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("ulvio: cannot write to standard output: "),
        "{err}"
    );
}
