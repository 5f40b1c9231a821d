//! The demo: the adaptation end to end with nothing but the binary (`ulvio demo`; with the
//! knobs for studying the method, `ulvio experiment demo`). A procedural street drive
//! (synthesised IMU), the embedded weights; blur 3 from a third to two thirds of the drive and
//! rain 3 after it; a dictionary (K = 2) calibrated on another procedural drive. The source
//! model and the adapting one run on the same frames; a table, plots and CSVs go to `--out`.

use crate::calib::{calibrate, Spread};
use crate::continual::{band_label, corruption_bands};
use crate::methods::{run_with, Method, Outcome};
use crate::score::{
    csv, opt, per_pair_t_err, scores, subset_t_rmse, subset_teacher_t_rmse, t_errs, Scores,
};
use crate::stream::{Rendered, Stream};
use crate::Weights;
use crate::{write, TtaArgs};
use datasets::corrupt::{Corruption, Kind};
use datasets::schedule::Schedule;
use datasets::synth::{DriveSpec, World};
use std::path::{Path, PathBuf};

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The options of `ulvio demo`: the drive, the weights and where the results go; the
/// adaptation runs with the library's defaults.
#[derive(clap::Args, Clone, Debug)]
pub struct DemoArgs {
    /// Where the table, plots and CSVs go.
    #[arg(long, default_value = "ulvio-demo")]
    pub out: PathBuf,
    /// Frames of the drive (at least 12).
    #[arg(long, default_value_t = 600)]
    pub frames: usize,
    /// Seed of the procedural test drive (the dictionary is calibrated on drive SEED + 1).
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// The weights (.safetensors or .pth); default: the embedded ones.
    #[arg(long)]
    pub weights: Option<PathBuf>,
}

/// The options of `ulvio experiment demo`: the demo's, the calibration drive and the
/// adaptation's settings.
#[derive(clap::Args, Clone, Debug)]
pub struct DemoStudyArgs {
    /// The demo's own options.
    #[command(flatten)]
    pub demo: DemoArgs,
    /// Seed of the procedural drive whose frames calibrate the proxies (default: the test
    /// drive's seed + 1).
    #[arg(long)]
    pub calib_seed: Option<u64>,
    /// The adaptation's settings.
    #[command(flatten)]
    pub tta: TtaArgs,
}

/// Runs the demo with the library's adaptation defaults (`ulvio demo`).
pub fn run(a: &DemoArgs) -> Result<(), Error> {
    demo(a, None, &TtaArgs::default(), true)
}

/// Runs the demo with the settings of `ulvio experiment demo`.
pub fn run_study(a: &DemoStudyArgs) -> Result<(), Error> {
    demo(&a.demo, a.calib_seed, &a.tta, false)
}

/// Blur 3 from a third to two thirds of `n` frames (domain 1), rain 3 after (domain 2).
fn schedule(
    n: usize,
    blur: Corruption,
    rain: Corruption,
) -> impl Fn(usize, f64) -> Option<(usize, Corruption)> + Sync {
    move |i, _| {
        if 3 * i < n {
            None
        } else if 3 * i < 2 * n {
            Some((1, blur))
        } else {
            Some((2, rain))
        }
    }
}

/// One row of the table.
struct Row {
    name: &'static str,
    sc: Scores,
    blur: f64,
    rain: f64,
}

/// The demo on `a`'s drive, calibrated on drive `calib_seed` (default: the test drive's seed
/// + 1), adapting as `tta` says (`defaults`: the library's, and the summary says so).
fn demo(a: &DemoArgs, calib_seed: Option<u64>, tta: &TtaArgs, defaults: bool) -> Result<(), Error> {
    let calib_seed = calib_seed.unwrap_or(a.seed.wrapping_add(1));
    if a.frames < 12 {
        return Err(format!("--frames {}: at least 12", a.frames).into());
    }
    if a.seed == calib_seed {
        return Err("the calibration drive must differ from the test drive".into());
    }
    let start = std::time::Instant::now();
    let blur = Corruption::new(Kind::GaussianBlur, 3, 0, false)?;
    let rain = Corruption::new(Kind::Rain, 3, 0, false)?;
    let none = Path::new("");
    let weights = Weights::from_arg(a.weights.clone());
    let (b0, r0) = (a.frames.div_ceil(3), (2 * a.frames).div_ceil(3));
    outln!(
        "ulvio demo: the source model and the adapting one (test-time adaptation) on the same \
         frames of one drive.\n\
         - drive: procedural street drive {}, {} frames rendered by this binary, with synthesised \
         IMU and its ground truth\n\
         - weights: {}\n\
         - corruptions: clean frames 0-{}, blur 3 frames {b0}-{}, rain 3 frames {r0}-{}\n\
         - adaptation: {}; its dictionary (K = 2: blur, rain) calibrated on procedural drive {}",
        a.seed,
        a.frames,
        weights.name(),
        b0 - 1,
        r0 - 1,
        a.frames - 1,
        if defaults {
            format!("the library's defaults ({})", tta.describe())
        } else {
            tta.describe()
        },
        calib_seed,
    )?;
    let calib = calibrate(
        World::Street,
        DriveSpec::Procedural(calib_seed),
        none,
        &[blur, rain],
        Spread::default(),
        &tta.teacher,
        &weights,
    )?;
    let r = Rendered::render(DriveSpec::Procedural(a.seed), none, Some(a.frames))?;
    let clean = r.stream(&Schedule::Clean)?;
    let corrupted = r.stream_by(schedule(a.frames, blur, rain))?;
    drop(r);
    let cfg = tta.config();
    let runs: [(&'static str, Method, &Stream); 3] = [
        ("clean-source", Method::Source, &clean),
        ("corrupted-source", Method::Source, &corrupted),
        ("corrupted-tta", Method::Tta, &corrupted),
    ];
    let bar = crate::out::progress_bar(
        (3 * corrupted.pairs()) as u64,
        "{msg:18} [{bar:30}] {pos}/{len} pairs ({eta})",
    );
    let phase = |k: usize| -> Vec<usize> {
        (0..corrupted.pairs())
            .filter(|&i| corrupted.domain[i] == k)
            .collect()
    };
    let (bi, ri) = (phase(1), phase(2));
    let mut rows = Vec::new();
    let mut outs: Vec<Outcome> = Vec::new();
    for (name, m, s) in runs {
        bar.set_message(name);
        let o = run_with(m, s, &weights, &calib, &cfg, &mut || bar.inc(1))?;
        let mut sc = scores(&o, s, 0..s.pairs());
        if m == Method::Tta {
            // ddf accuracy against the corrupted stream's truth (clean third included).
            sc.ddf = scores(&o, &corrupted, 0..s.pairs()).ddf;
        }
        rows.push(Row {
            name,
            sc,
            blur: subset_t_rmse(&o, s, &bi),
            rain: subset_t_rmse(&o, s, &ri),
        });
        outs.push(o);
    }
    bar.finish_and_clear();
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let header = [
        "run",
        "t_rmse (m)",
        "r_rmse (deg)",
        "t_rel (%)",
        "r_rel (deg/100 m)",
        "blur t_rmse (m)",
        "rain t_rmse (m)",
        "ddf acc (%)",
        "ms/frame",
    ];
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.name.to_string(),
                format!("{:.4}", r.sc.t_rmse),
                format!("{:.4}", r.sc.r_rmse),
                opt(r.sc.t_rel, 2),
                opt(r.sc.r_rel, 2),
                format!("{:.4}", r.blur),
                format!("{:.4}", r.rain),
                opt(r.sc.ddf.map(|v| 100.0 * v), 2),
                format!("{:.1}", r.sc.ms),
            ]
        })
        .collect();
    outln!(
        "{:<18} {:>10} {:>12} {:>9} {:>17} {:>10} {:>10} {:>11} {:>8}",
        "",
        "t_rmse (m)",
        "r_rmse (deg)",
        "t_rel (%)",
        "r_rel (deg/100m)",
        "blur t_rmse",
        "rain t_rmse",
        "ddf acc (%)",
        "ms/frame"
    )?;
    for r in &table {
        outln!(
            "{:<18} {:>10} {:>12} {:>9} {:>17} {:>10} {:>10} {:>11} {:>8}",
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            r[5],
            r[6],
            r[7],
            r[8]
        )?;
    }
    let (src_row, tta_row) = (&rows[1], &rows[2]);
    outln!(
        "TTA against the source on the corrupted frames: t_rmse {:+.1} % (blur {:+.1} %, rain {:+.1} %)",
        100.0 * (tta_row.sc.t_rmse / src_row.sc.t_rmse - 1.0),
        100.0 * (tta_row.blur / src_row.blur - 1.0),
        100.0 * (tta_row.rain / src_row.rain - 1.0),
    )?;
    // What the adaptation was taught: a row learns no better than its labels.
    let teacher = |idx: &[usize]| opt(subset_teacher_t_rmse(&outs[2], &corrupted, idx), 4);
    outln!(
        "The adaptation's pseudo-labels (its teacher): t_rmse blur {}, rain {} (m)",
        teacher(&bi),
        teacher(&ri),
    )?;
    outln!(
        "Errors against the drive's ground truth, per pair (t_rmse, r_rmse) and over 100 m \
         segments (t_rel, r_rel). One drive: the change varies from drive to drive; \
         results/demo-seeds/ has it for twenty (mean -26.2 %, better on 19, worst -0.04 %)."
    )?;
    write(&a.out, "demo.csv", &csv(&header, &table))?;
    // Per pair: time, true domain, matched row, each run's translation error, the label's.
    let errs: Vec<Vec<f64>> = outs
        .iter()
        .zip([&clean, &corrupted, &corrupted])
        .map(|(o, s)| per_pair_t_err(o, s))
        .collect();
    let matched = outs[2].matched.as_deref().unwrap_or(&[]);
    let labels = outs[2].labels.as_deref().unwrap_or(&[]);
    let label_err = t_errs(labels, &corrupted);
    let per_pair: Vec<Vec<String>> = (0..corrupted.pairs())
        .map(|i| {
            let mut v = vec![
                i.to_string(),
                format!("{:.3}", corrupted.times[i + 1] - corrupted.times[0]),
                corrupted.domain[i].to_string(),
                matched.get(i).map_or("-".into(), |k| k.to_string()),
            ];
            v.extend(errs.iter().map(|e| format!("{:.5}", e[i])));
            v.push(label_err.get(i).map_or("-".into(), |e| format!("{e:.5}")));
            // Distances: the truth's, the corrupted runs' and the label's.
            let dist =
                |p: &[f64; 6]| format!("{:.4}", p[3..].iter().map(|x| x * x).sum::<f64>().sqrt());
            v.push(dist(&corrupted.targets[i]));
            v.extend(outs[1..].iter().map(|o| dist(&o.fused[i])));
            v.push(labels.get(i).map_or("-".into(), dist));
            v
        })
        .collect();
    write(
        &a.out,
        "per-pair.csv",
        &csv(
            &[
                "pair",
                "time (s)",
                "true domain",
                "matched",
                "clean source err (m)",
                "corrupted source err (m)",
                "corrupted tta err (m)",
                "tta label err (m)",
                "true distance (m)",
                "corrupted source distance (m)",
                "corrupted tta distance (m)",
                "tta label distance (m)",
            ],
            &per_pair,
        ),
    )?;
    // Plots: the clean source beside the corrupted runs, on the corrupted stream's clock.
    plot_demo(&a.out, &corrupted, &outs, &[blur, rain])?;
    outln!(
        "wrote {} (demo.csv, per-pair.csv, error.svg, trajectory.svg) in {:.1} s",
        a.out.display(),
        start.elapsed().as_secs_f64()
    )?;
    Ok(())
}

/// The error-over-time and trajectory plots, the three runs named as in the table, the
/// segments of `kinds` (domain k is `kinds[k - 1]`) shaded.
fn plot_demo(dir: &Path, s: &Stream, outs: &[Outcome], kinds: &[Corruption]) -> Result<(), Error> {
    let names = ["clean source", "corrupted source", "corrupted TTA"];
    let t0 = s.times[0];
    let curves: Vec<Vec<(f64, f64)>> = outs
        .iter()
        .map(|o| {
            let e = crate::score::windowed_mean(&per_pair_t_err(o, s), 30);
            e.iter()
                .enumerate()
                .map(|(i, v)| (s.times[i + 1] - t0, *v))
                .collect()
        })
        .collect();
    let series: Vec<(&str, &[(f64, f64)])> = names
        .iter()
        .copied()
        .zip(curves.iter().map(|c| &c[..]))
        .collect();
    crate::plot::over_time(
        &dir.join("error.svg"),
        "ulvio demo: per-pair translation error (30-pair moving mean)",
        ("time (s)", "||t - t_gt|| (m)"),
        &series,
        &corruption_bands(s, |k| band_label(&kinds[k - 1])),
    )?;
    let trajs: Vec<Vec<vio_data::pose::Pose>> = outs
        .iter()
        .map(|o| vio_data::pose::chain(&o.fused))
        .collect();
    let mut series = vec![("ground truth", &s.gt[..])];
    series.extend(names.iter().copied().zip(trajs.iter().map(|t| &t[..])));
    crate::plot::top_view(
        &dir.join("trajectory.svg"),
        "ulvio demo: trajectories from above",
        &series,
    )?;
    Ok(())
}
