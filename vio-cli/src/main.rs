//! `ulvio`: the UL-VIO command-line tool, the user's commands. The research harness behind
//! `ulvio demo` and `ulvio experiment` is the `ulvio-experiments` crate.

mod bench;
mod eval;
mod replay;
mod run;
mod synth;
mod train;

use clap::{Parser, Subcommand, ValueEnum};
use experiments::{out, outln};

/// Counts allocations, so `ulvio bench` can report what a warm frame allocates.
#[global_allocator]
static ALLOC: tensor::alloc::CountingAlloc = tensor::alloc::CountingAlloc;
use std::path::PathBuf;
use std::process::ExitCode;
use vio_model::net::MODULES;
use vio_model::weights::{read_checkpoint, write_safetensors, StoreAs, Value};
use vio_model::{InertialDecoderPolicy, UlVio};

/// UL-VIO: an ultra-lightweight visual-inertial odometry network that adapts on the device.
#[derive(Parser)]
#[command(name = "ulvio", version, about, long_about = None, arg_required_else_help = true)]
struct Cli {
    /// Worker threads for the tensor ops (0: one per core).
    #[arg(long, global = true, default_value_t = 0)]
    threads: usize,
    /// Cap the kernels' instruction set: baseline, neon, avx2 or avx512 (default: the best
    /// this CPU has, or the `ULVIO_SIMD` environment variable's).
    #[arg(long, global = true, value_name = "LEVEL")]
    simd: Option<tensor::simd::Level>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum Dtype {
    F32,
    F16,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print each module's parameter count and bytes of a weights file (.safetensors or .pth).
    Info {
        /// The weights file (default: the embedded weights, with their metadata record).
        weights: Option<PathBuf>,
    },
    /// Convert a PyTorch .pth checkpoint (or a safetensors file) to safetensors, no Python needed.
    Convert {
        /// The input checkpoint.
        input: PathBuf,
        /// The safetensors file to write (atomically).
        output: PathBuf,
        /// How to store the floats.
        #[arg(long, value_enum, default_value = "f32")]
        dtype: Dtype,
        /// A metadata record to add, as KEY=VALUE (repeatable).
        #[arg(long = "meta", value_parser = parse_meta)]
        meta: Vec<(String, String)>,
    },
    /// Average the weights of checkpoints of one run (e.g. its last epochs): every float
    /// tensor the mean of theirs, integer ones (BatchNorm counters) from the last.
    Average {
        /// The checkpoints (.safetensors or .pth), all with the same tensors.
        #[arg(required = true, num_args = 2..)]
        inputs: Vec<PathBuf>,
        /// The safetensors file to write (f32, atomically).
        #[arg(long)]
        out: PathBuf,
    },
    /// Train on synthetic street sequences rendered along drives (stage 1: the visual and
    /// inertial encoders and the fused decoder; stage 2: the inertial decoder alone).
    Train(train::TrainArgs),
    /// Render a synthetic sequence: a KITTI-layout folder in the training camera, or through
    /// any camera, lens, IMU rate and mounting, time offset and frame rate as a ROS 2 bag,
    /// a ROS 1 bag or a folder, with its Kalibr calibration and ground truth.
    Synth(synth::SynthArgs),
    /// Corrupt an image as the environment simulator does (severity 1..5, deterministic by seed).
    Corrupt {
        /// multiplicative, blur, rain, snow, shadow, brightness, contrast, defocus or motion.
        #[arg(long)]
        kind: datasets::corrupt::Kind,
        /// 1 (mild) to 5 (severe).
        #[arg(long, value_parser = clap::value_parser!(u8).range(1..=5))]
        severity: u8,
        /// Seed of the random kinds (rain drops, snow flakes, shadows, noise).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The PNG to read.
        input: PathBuf,
        /// The PNG to write.
        output: PathBuf,
    },
    /// Time inference, one adaptation step and a training step, and report peak memory.
    Bench {
        /// Frame size as HxW.
        #[arg(long, default_value = "256x512", value_parser = parse_size)]
        size: (usize, usize),
        /// Frame pairs streamed through inference before reading peak memory.
        #[arg(long, default_value_t = 200)]
        frames: usize,
        /// Training steps (batch 16) to time; 0 skips training.
        #[arg(long, default_value_t = 5)]
        train_steps: usize,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// The weights to time (default: the embedded ones); `fresh` times a fresh
        /// initialisation.
        #[arg(long)]
        weights: Option<PathBuf>,
    },
    /// Print the thread count and the SIMD level the kernels use.
    Env,
    /// Run a KITTI sequence (its images, or a synthetic world rendered along it) through the
    /// network: write the fused trajectory, print its errors and the inertial-only ones.
    Run(run::RunArgs),
    /// Errors of an estimated trajectory against the ground truth (KITTI or TUM pose files):
    /// t_rel, r_rel, t_rmse, r_rmse and the ATE.
    Eval(eval::EvalArgs),
    /// The adaptation end to end, nothing needed but this binary: a procedural street drive
    /// with blur then rain, the source and the adapting model side by side; table, plots, CSV
    /// (`ulvio experiment demo` takes the adaptation's settings).
    Demo(experiments::demo::DemoArgs),
    /// The adaptation experiments, in the street world along KITTI drives or in the drone
    /// world, and the knobs for studying the method. Results into results/NAME/.
    Experiment(experiments::ExperimentArgs),
}

/// "key=value" -> (key, value).
fn parse_meta(s: &str) -> Result<(String, String), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected KEY=VALUE"))?;
    Ok((k.trim().to_string(), v.to_string()))
}

/// "256x512" -> (256, 512).
fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (h, w) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}`: expected HxW, e.g. 256x512"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("`{v}` is not a size"))
    };
    Ok((p(h)?, p(w)?))
}

fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    match cli.simd {
        Some(level) => tensor::simd::set_max_level(Some(level)),
        None => {
            tensor::simd::env_cap().map_err(|e| format!("{}: {e}", tensor::simd::ENV_VAR))?;
        }
    }
    let pool = tensor::Threads::new(cli.threads)?;
    match cli.cmd {
        Cmd::Info { weights } => {
            use vio_model::embedded::{EMBEDDED_NAME, EMBEDDED_WEIGHTS};
            let (ck, name) = match &weights {
                Some(p) => (read_checkpoint(p)?, p.display().to_string()),
                None => (
                    vio_model::weights::parse_safetensors(
                        EMBEDDED_WEIGHTS,
                        std::path::Path::new(EMBEDDED_NAME),
                    )?,
                    EMBEDDED_NAME.to_string(),
                ),
            };
            let (m, report) = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent)?;
            outln!("{name}")?;
            outln!("{:<18} {:>12} {:>14}", "module", "parameters", "bytes")?;
            let (mut total, mut total_bytes) = (0, 0);
            for module in MODULES {
                let count = m.module_count(module);
                let pre = format!("{module}.");
                let bytes: usize = ck
                    .tensors
                    .iter()
                    .filter(|(n, _)| n.starts_with(&pre))
                    .map(|(n, _)| ck.stored_bytes.get(n).copied().unwrap_or(0))
                    .sum();
                if count == 0 {
                    outln!("{module:<18} {:>12} {:>14}", "absent", "-")?;
                    continue;
                }
                outln!(
                    "{module:<18} {:>12} {:>14}",
                    thousands(count),
                    thousands(bytes)
                )?;
                total += count;
                total_bytes += bytes;
            }
            outln!(
                "{:<18} {:>12} {:>14}",
                "total",
                thousands(total),
                thousands(total_bytes)
            )?;
            outln!("(bytes include BatchNorm running statistics and counters; parameters do not)")?;
            outln!(
                "subnormal floats flushed to zero on loading: {}",
                thousands(report.subnormals_flushed)
            )?;
            let mut meta: Vec<_> = ck.metadata.iter().collect();
            meta.sort();
            for (k, v) in meta {
                outln!("{k}: {v}")?;
            }
            if report.inertial_decoder_missing {
                outln!("note: no inertial decoder in this file (the release has none); train one with stage 2")?;
            }
        }
        Cmd::Average { inputs, out } => {
            let cks = inputs
                .iter()
                .map(|p| read_checkpoint(p))
                .collect::<Result<Vec<_>, _>>()?;
            let avg = vio_model::weights::average(&cks)?;
            write_safetensors(&avg, StoreAs::F32, &out)?;
            outln!(
                "wrote {} (the mean of {} checkpoints)",
                out.display(),
                cks.len()
            )?;
        }
        Cmd::Convert {
            input,
            output,
            dtype,
            meta,
        } => {
            let mut ck = read_checkpoint(&input)?;
            let floats = ck
                .tensors
                .iter()
                .filter(|(_, v)| matches!(v, Value::F32(_)))
                .count();
            ck.metadata.insert(
                "source".into(),
                input
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            );
            ck.metadata.extend(meta);
            let store = match dtype {
                Dtype::F32 => StoreAs::F32,
                Dtype::F16 => StoreAs::F16,
            };
            write_safetensors(&ck, store, &output)?;
            outln!(
                "wrote {} ({} tensors, {floats} of them floats)",
                output.display(),
                ck.tensors.len()
            )?;
        }
        Cmd::Train(args) => train::run(args)?,
        Cmd::Synth(args) => synth::run(&args)?,
        Cmd::Corrupt {
            kind,
            severity,
            seed,
            input,
            output,
        } => {
            let c = datasets::corrupt::Corruption::new(kind, severity, seed, false)?;
            datasets::corrupt::corrupt_png(&input, &output, &c)?;
            outln!("wrote {} ({c})", output.display())?;
        }
        Cmd::Bench {
            size,
            frames,
            train_steps,
            json,
            weights,
        } => {
            let weights = experiments::Weights::from_arg(weights);
            let o = bench::BenchOpts {
                h: size.0,
                w: size.1,
                frames,
                train_steps,
                json,
                weights,
            };
            pool.install(|| bench::run(&o, pool.count()))
                .map_err(|e| e as Box<dyn std::error::Error>)?;
        }
        Cmd::Run(args) => pool
            .install(|| run::run(&args))
            .map_err(|e| e as Box<dyn std::error::Error>)?,
        Cmd::Eval(args) => eval::run(&args)?,
        Cmd::Demo(args) => pool
            .install(|| experiments::demo::run(&args))
            .map_err(|e| e as Box<dyn std::error::Error>)?,
        Cmd::Experiment(args) => pool
            .install(|| experiments::run(&args))
            .map_err(|e| e as Box<dyn std::error::Error>)?,
        Cmd::Env => {
            outln!("threads: {}", pool.count())?;
            outln!("cpu: {}", tensor::simd::cpu_name())?;
            outln!(
                "kernels: {} (this CPU has {}; chosen at run time, the build targets {})",
                tensor::simd::level(),
                tensor::simd::detected_level(),
                std::env::consts::ARCH
            )?;
        }
    }
    Ok(())
}

/// 893976 -> "893,976".
fn thousands(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, ch) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(ch);
    }
    out
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => out::exit_code(&*e),
    }
}
