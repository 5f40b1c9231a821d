//! `ulvio experiment single-shift`: the paper's Fig. 6. KITTI 07 (the first test drive given),
//! clean, then blur 3 from [`T0`] s to [`T1`] s, then clean again; the dictionary knows blur
//! (K = 1). Per method: t_rmse before, during and after the episode (after: the gating check,
//! clean frames after an adaptation episode), the per-pair error curve and its windowed mean.
//! With `single-row` also `single-row-frozen`: the one row as the episode left it, not stepped
//! on the clean frames after (what it forgot, apart from what later steps win back).

use super::continual::{band_label, corruption_bands, plot_drive};
use super::methods::{run as run_method, Method};
use super::score::{
    markdown, opt, per_pair_t_err, scores, subset_t_rmse, subset_teacher_t_rmse, windowed_mean,
};
use super::stream::Rendered;
use super::{command_line, publish, Common};
use datasets::corrupt::{Corruption, Kind};
use datasets::schedule::Schedule;
use datasets::synth::DriveSpec;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Start of the blur (s), as the paper.
pub const T0: f64 = 22.0;
/// End of the blur (s).
pub const T1: f64 = 88.0;
/// Window of the moving mean in the CSV (pairs).
const WINDOW: usize = 50;

/// Runs the experiment on `c.seqs[0]` (default 07).
pub fn run(c: &Common) -> Result<(), Error> {
    let out = c.out("single-shift");
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let seq = c.seqs.first().ok_or("no test drive given")?;
    let blur = Corruption::new(Kind::GaussianBlur, 3, 0, false)?;
    let calib = c.calibration(&[blur])?;
    let r = Rendered::render(DriveSpec::Kitti(seq.clone()), &c.data, c.frames)?;
    let s = r.stream(&Schedule::SingleShift {
        corruption: blur,
        t0: T0,
        t1: T1,
    })?;
    drop(r);
    let t0 = s.times[0];
    let phase = |i: usize| {
        let t = s.times[i + 1] - t0;
        if t < T0 {
            0
        } else if t < T1 {
            1
        } else {
            2
        }
    };
    let idx: Vec<Vec<usize>> = (0..3)
        .map(|p| (0..s.pairs()).filter(|&i| phase(i) == p).collect())
        .collect();
    let weights = c.weights();
    let cfg = c.tta.config();
    let (mut rows, mut outs) = (Vec::new(), Vec::new());
    let mut methods = c.methods()?;
    if methods.contains(&Method::SingleRow) {
        // Forgetting apart from relearning: the one row as the episode left it.
        methods.push(Method::SingleRowFrozen(
            idx[2].first().copied().unwrap_or(s.pairs()),
        ));
    }
    for m in methods {
        let o = run_method(m, &s, &weights, &calib, &cfg)?;
        let sc = scores(&o, &s, 0..s.pairs());
        let ph: Vec<f64> = idx.iter().map(|ix| subset_t_rmse(&o, &s, ix)).collect();
        let teacher = subset_teacher_t_rmse(&o, &s, &idx[1]);
        outln!(
            "{seq} {}: t_rmse {:.4} before {:.4} blur {:.4} after {:.4} ddf {} teacher (blur) {}",
            m.name(),
            sc.t_rmse,
            ph[0],
            ph[1],
            ph[2],
            opt(sc.ddf, 4),
            opt(teacher, 4)
        )?;
        rows.push((m, sc, ph, teacher));
        outs.push(o);
    }
    let src = rows
        .iter()
        .find(|r| r.0 == Method::Source)
        .map(|r| r.2.clone());
    let rel = |v: f64, k: usize| {
        src.as_ref()
            .map_or("-".into(), |s| format!("{:+.1}", 100.0 * (v / s[k] - 1.0)))
    };
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|(m, sc, ph, teacher)| {
            vec![
                m.name().to_string(),
                format!("{:.4}", sc.t_rmse),
                format!("{:.4}", ph[0]),
                format!("{:.4}", ph[1]),
                rel(ph[1], 1),
                opt(*teacher, 4),
                format!("{:.4}", ph[2]),
                rel(ph[2], 2),
                opt(sc.t_rel, 2),
                opt(sc.r_rel, 2),
                format!("{:.4}", sc.r_rmse),
                opt(sc.ddf.map(|v| 100.0 * v), 2),
                format!("{:.1}", sc.ms),
            ]
        })
        .collect();
    let header = [
        "method",
        "t_rmse all (m)",
        "before (clean)",
        "blur 22-88 s",
        "blur vs source (%)",
        "teacher, blur part (m)",
        "after (clean)",
        "after vs source (%)",
        "t_rel (%)",
        "r_rel (deg/100 m)",
        "r_rmse (deg)",
        "ddf acc (%)",
        "ms/frame",
    ];
    // Per-pair curves.
    let errs: Vec<Vec<f64>> = outs.iter().map(|o| per_pair_t_err(o, &s)).collect();
    let mut ch = vec!["pair".to_string(), "time (s)".into(), "true domain".into()];
    for o in &outs {
        ch.push(format!("{} err (m)", o.method.name()));
        ch.push(format!("{} {WINDOW}-pair mean (m)", o.method.name()));
    }
    let means: Vec<Vec<f64>> = errs.iter().map(|e| windowed_mean(e, WINDOW)).collect();
    let curve_rows: Vec<Vec<String>> = (0..s.pairs())
        .map(|i| {
            let mut r = vec![
                i.to_string(),
                format!("{:.3}", s.times[i + 1] - t0),
                s.domain[i].to_string(),
            ];
            for (e, m) in errs.iter().zip(&means) {
                r.push(format!("{:.5}", e[i]));
                r.push(format!("{:.5}", m[i]));
            }
            r
        })
        .collect();
    let chs: Vec<&str> = ch.iter().map(String::as_str).collect();
    plot_drive(
        &out,
        seq,
        &format!("KITTI {seq} street world, blur 3 from {T0} s to {T1} s"),
        &s,
        &outs,
        &corruption_bands(&s, |_| band_label(&blur)),
    )?;
    let md = format!(
        "# Single shift (paper Fig. 6), street world along KITTI {seq}\n\n\
         Clean, blur severity 3 from {T0} s to {T1} s, clean again; K = 1 (blur) calibrated on {} \
         pairs per domain of training drive {}; adaptation {}{}. \"after\" is the gating check: \
         clean frames after the adaptation episode (`single-row-frozen`: the single row as the \
         episode left it, no steps after: what it forgot). The paper: t_rmse .133 -> .093 with TTA \
         (-29.7 %). Command: `{}`\n\n{}",
        c.calib_pairs,
        c.calib,
        c.tta.describe(),
        calib.describe_maps(&[blur]),
        command_line(),
        markdown(&header, &table)
    );
    publish(
        &out,
        &md,
        &[
            ("single-shift.csv", &header, &table),
            ("per-pair.csv", &chs, &curve_rows),
        ],
    )
}
