//! `ulvio`: the UL-VIO command-line tool. Each part of the project adds its subcommands here.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// UL-VIO: an ultra-lightweight visual-inertial odometry network that adapts on the device.
#[derive(Parser)]
#[command(name = "ulvio", version, about, arg_required_else_help = true)]
struct Cli {
    /// Worker threads for the tensor ops (0: one per core).
    #[arg(long, global = true, default_value_t = 0)]
    threads: usize,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print the thread count and the build's SIMD features.
    Env,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let pool = match tensor::Threads::new(cli.threads) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("ulvio: {e}");
            return ExitCode::from(1);
        }
    };
    match cli.cmd {
        Cmd::Env => {
            println!("threads: {}", pool.count());
            println!(
                "avx2: {}, fma: {}",
                cfg!(target_feature = "avx2"),
                cfg!(target_feature = "fma")
            );
        }
    }
    ExitCode::SUCCESS
}
