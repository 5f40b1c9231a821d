//! The one way `ulvio` (its commands and the experiments) writes to its standard output.
//!
//! Rust ignores SIGPIPE, so `println!` into a pipe whose reader has gone (`ulvio info | head -1`)
//! panics with exit code 101. Every line goes through [`outln!`](crate::outln) instead, which returns a
//! [`StdoutError`] for the caller to pass up with `?`; [`exit_code`] then turns a broken pipe
//! into a quiet exit with code 0 (the reader took all it wanted) and any other write error
//! (a full disk, say) into the usual one-line message and code 1. Diagnostics go to standard
//! error through [`errln!`](crate::errln), which drops what cannot be written: there is nowhere left to say it.

use std::error::Error;
use std::fmt;
use std::io::{self, Write};
use std::process::ExitCode;

/// A line could not be written to standard output.
#[derive(Debug)]
pub struct StdoutError(pub io::Error);

impl fmt::Display for StdoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot write to standard output: {}", self.0)
    }
}

impl Error for StdoutError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        Some(&self.0)
    }
}

/// Writes `args` and a newline to standard output, as one write of the locked stream.
pub fn line(args: fmt::Arguments<'_>) -> Result<(), StdoutError> {
    let mut o = io::stdout().lock();
    o.write_fmt(args)
        .and_then(|()| o.write_all(b"\n"))
        .and_then(|()| o.flush())
        .map_err(StdoutError)
}

/// Writes `args` and a newline to standard error, ignoring a failure.
pub fn err_line(args: fmt::Arguments<'_>) {
    let mut e = io::stderr().lock();
    let _ = e.write_fmt(args).and_then(|()| e.write_all(b"\n"));
}

/// `println!` that returns `Result<(), StdoutError>` instead of panicking.
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::out::line(format_args!($($t)*))
    };
}

/// `eprintln!` that never panics.
#[macro_export]
macro_rules! errln {
    ($($t:tt)*) => {
        $crate::out::err_line(format_args!($($t)*))
    };
}

/// The exit code for the error `e` ended the program with, after saying why (unless it is a
/// closed pipe on standard output, which is how a reader such as `head` says it is done).
pub fn exit_code(e: &(dyn Error + 'static)) -> ExitCode {
    let mut cur: Option<&(dyn Error + 'static)> = Some(e);
    while let Some(c) = cur {
        if let Some(s) = c.downcast_ref::<StdoutError>() {
            if s.0.kind() == io::ErrorKind::BrokenPipe {
                return ExitCode::SUCCESS;
            }
        }
        cur = c.source();
    }
    err_line(format_args!("ulvio: {e}"));
    ExitCode::from(1)
}

/// A progress bar on standard error of `len` steps drawn with indicatif's `template` (the
/// bar's characters `=> `); hidden when standard error is not a terminal.
pub fn progress_bar(len: u64, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template(template)
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    bar.set_style(style.progress_chars("=> "));
    bar
}
