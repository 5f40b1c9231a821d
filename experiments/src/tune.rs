//! `ulvio experiment tune`: beta, learning rate and optimizer of the adaptation, on a training
//! drive (never 05/07/10): each kind stationary over the drive's first frames, `tta` with a
//! dictionary of all the kinds calibrated on another training drive; t_rmse against the
//! source's on the same frames.

use super::calib::{calibrate, Spread};
use super::methods::{run as run_method, Method};
use super::score::{csv, markdown, opt, scores};
use super::stream::Rendered;
use super::{command_line, write, TeacherArgs, TtaArgs};
use crate::Weights;
use datasets::corrupt::Corruption;
use datasets::schedule::Schedule;
use datasets::synth::DriveSpec;
use datasets::synth::World;
use std::path::PathBuf;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The options of `ulvio experiment tune`.
#[derive(clap::Args, Clone, Debug)]
pub struct TuneArgs {
    /// KITTI root.
    #[arg(long, default_value = "../shared/data/kitti")]
    pub data: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "results/tuning")]
    pub out: PathBuf,
    /// The training drive the adaptation runs on.
    #[arg(long, default_value = "06")]
    pub seq: String,
    /// The training drive whose frames calibrate the proxies.
    #[arg(long, default_value = "09")]
    pub calib: String,
    /// Frames of the drive (from its start).
    #[arg(long, default_value_t = 500)]
    pub frames: usize,
    /// Seconds of clean frames before the kind sets in (0: the kind throughout); the scores
    /// are over the corrupted pairs.
    #[arg(long, default_value_t = 0.0)]
    pub clean_secs: f64,
    /// The kinds, severity 3, each stationary.
    #[arg(long, value_delimiter = ',', default_value = "blur,rain")]
    pub kinds: Vec<String>,
    /// Translation weights to try.
    #[arg(long, value_delimiter = ',', default_value = "1,0.1,0.01,0")]
    pub betas: Vec<f32>,
    /// SGD learning rates to try.
    #[arg(long, value_delimiter = ',', default_value = "1e-4,1e-3,1e-2")]
    pub sgd_lrs: Vec<f32>,
    /// Adam learning rates to try (none: `--adam-lrs` alone).
    #[arg(long, value_delimiter = ',', num_args = 0.., default_value = "1e-4,1e-3")]
    pub adam_lrs: Vec<f32>,
    /// The teacher and the matching, as the experiments take them.
    #[command(flatten)]
    pub teacher: TeacherArgs,
}

/// Runs the grid and writes `tuning.md` and `tuning.csv`.
pub fn run(a: &TuneArgs) -> Result<(), Error> {
    let kinds = a
        .kinds
        .iter()
        .map(|k| Corruption::new(k.parse()?, 3, 0, false))
        .collect::<Result<Vec<_>, _>>()?;
    let weights = Weights::Embedded;
    let calib = calibrate(
        World::Street,
        DriveSpec::Kitti(a.calib.clone()),
        &a.data,
        &kinds,
        Spread::default(),
        &a.teacher,
        &weights,
    )?;
    let r = Rendered::render(DriveSpec::Kitti(a.seq.clone()), &a.data, Some(a.frames))?;
    let mut grid = Vec::new();
    for &beta in &a.betas {
        for (adam, lrs) in [(false, &a.sgd_lrs), (true, &a.adam_lrs)] {
            for &lr in lrs {
                grid.push(TtaArgs {
                    lr: Some(lr),
                    adam,
                    beta,
                    teacher: a.teacher.clone(),
                });
            }
        }
    }
    let mut rows = Vec::new();
    let mut streams = Vec::new();
    let mut source = Vec::new();
    for (j, c) in kinds.iter().enumerate() {
        let schedule = match a.clean_secs {
            0.0 => Schedule::Stationary(*c),
            t0 => Schedule::SingleShift {
                corruption: *c,
                t0,
                t1: f64::INFINITY,
            },
        };
        let s = r.stream(&schedule)?.with_rows(&[j + 1]);
        let o = run_method(Method::Source, &s, &weights, &calib, &grid[0].config())?;
        let sc = scores(&o, &s, scored(&s));
        outln!(
            "source {}: t_rmse {:.4} r_rmse {:.4}",
            c.kind,
            sc.t_rmse,
            sc.r_rmse
        )?;
        source.push(sc);
        streams.push(s);
    }
    let mut src_row = vec!["source".to_string(), "-".into(), "-".into()];
    for sc in &source {
        src_row.extend([
            format!("{:.4}", sc.t_rmse),
            format!("{:.4}", sc.r_rmse),
            "-".into(),
            "-".into(),
            "-".into(),
        ]);
    }
    src_row.push("0.0".into());
    rows.push(src_row);
    for t in &grid {
        let mut row = vec![
            if t.adam { "Adam" } else { "SGD" }.to_string(),
            format!("{}", t.lr()),
            format!("{}", t.beta),
        ];
        let mut change = 0.0;
        for ((s, c), src) in streams.iter().zip(&kinds).zip(&source) {
            let o = run_method(Method::Tta, s, &weights, &calib, &t.config())?;
            let sc = scores(&o, s, scored(s));
            let d = 100.0 * (sc.t_rmse / src.t_rmse - 1.0);
            change += d / kinds.len() as f64;
            outln!(
                "{} {}: t_rmse {:.4} ({d:+.1} %) r_rmse {:.4} ddf {:.3} labels {:.4}",
                t.describe(),
                c.kind,
                sc.t_rmse,
                sc.r_rmse,
                sc.ddf.unwrap_or(f64::NAN),
                sc.teacher_t_rmse.unwrap_or(f64::NAN)
            )?;
            row.extend([
                format!("{:.4}", sc.t_rmse),
                format!("{:.4}", sc.r_rmse),
                format!("{d:+.1}"),
                format!("{:.3}", sc.ddf.unwrap_or(f64::NAN)),
                opt(sc.teacher_t_rmse, 4),
            ]);
        }
        row.push(format!("{change:+.1}"));
        rows.push(row);
    }
    let mut header = vec!["optimizer".to_string(), "lr".into(), "beta".into()];
    for c in &kinds {
        let k = c.kind.to_string();
        header.extend([
            format!("{k} t_rmse (m)"),
            format!("{k} r_rmse (deg)"),
            format!("{k} t_rmse vs source (%)"),
            format!("{k} ddf acc"),
            format!("{k} labels t_rmse (m)"),
        ]);
    }
    header.push("mean t_rmse vs source (%)".into());
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    let md = format!(
        "# Tuning the adaptation on training drive {} (frames 0..{}, severity 3, {})\n\n\
         Proxies calibrated on training drive {} (16 pairs per domain, K = {}). \
         Command: `{}`\n\n{}",
        a.seq,
        a.frames,
        match a.clean_secs {
            0.0 => "stationary".to_string(),
            t => format!("clean for {t} s, then the kind; scored from there"),
        },
        a.calib,
        kinds.len(),
        command_line(),
        markdown(&h, &rows)
    );
    write(&a.out, "tuning.md", &md)?;
    write(&a.out, "tuning.csv", &csv(&h, &rows))?;
    outln!("{md}")?;
    Ok(())
}

/// The pairs scored: from the first corrupted one on.
fn scored(s: &super::stream::Stream) -> std::ops::Range<usize> {
    s.domain.iter().position(|&d| d != 0).unwrap_or(0)..s.pairs()
}
