//! `ulvio experiment continual`: the paper's Table 3. On each test drive the kinds blur, rain,
//! snow and contrast (severity 3) cycle in segments of [`SEGMENT`] frames; the dictionary has
//! K = 4 rows beyond the source, calibrated on a training drive. Per method: pose-wise t_rmse
//! overall and per kind, t_rel, r_rel, ddf accuracy per segment, the confusion matrix, ms per
//! frame; plots of the error over time and the trajectories.

use super::calib::calibrate;
use super::methods::{run as run_method, Method, Outcome};
use super::score::{markdown, opt, per_pair_t_err, scores, subset_t_rmse, windowed_mean};
use super::stream::{Rendered, Stream};
use super::{command_line, publish, Common, TtaArgs};
use crate::plot::Band;
use crate::Weights;
use datasets::corrupt::{Corruption, Kind};
use datasets::schedule::Schedule;
use datasets::synth::{DriveSpec, World};
use std::path::Path;
use vio_data::pose::chain;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Frames per segment (20 s at KITTI's 10 Hz); the spec gives no length.
pub const SEGMENT: usize = 200;

/// The cycle, in order (the paper's).
pub const KINDS: [Kind; 4] = [Kind::GaussianBlur, Kind::Rain, Kind::Snow, Kind::Contrast];

/// Window of the smoothed error curves (pairs).
const SMOOTH: usize = 50;

/// Writes the error-over-time and trajectory plots of one drive into `dir`, each of `bands`
/// (the corruption segments, [`corruption_bands`]) shaded in the error plot.
pub fn plot_drive(
    dir: &Path,
    tag: &str,
    title: &str,
    s: &Stream,
    outs: &[Outcome],
    bands: &[Band],
) -> Result<(), Error> {
    let t0 = s.times[0];
    let curves: Vec<(String, Vec<(f64, f64)>)> = outs
        .iter()
        .map(|o| {
            let e = windowed_mean(&per_pair_t_err(o, s), SMOOTH);
            let pts = e
                .iter()
                .enumerate()
                .map(|(i, v)| (s.times[i + 1] - t0, *v))
                .collect();
            (o.method.name().to_string(), pts)
        })
        .collect();
    let series: Vec<(&str, &[(f64, f64)])> =
        curves.iter().map(|(n, p)| (n.as_str(), &p[..])).collect();
    crate::plot::over_time(
        &dir.join(format!("error-{tag}.svg")),
        &format!("{title}: per-pair translation error, {SMOOTH}-pair moving mean"),
        ("time (s)", "||t - t_gt|| (m)"),
        &series,
        bands,
    )?;
    let trajs: Vec<(String, Vec<vio_data::pose::Pose>)> = outs
        .iter()
        .map(|o| (o.method.name().to_string(), chain(&o.fused)))
        .collect();
    let mut series = vec![("ground truth", &s.gt[..])];
    series.extend(trajs.iter().map(|(n, p)| (n.as_str(), &p[..])));
    crate::plot::top_view(
        &dir.join(format!("trajectory-{tag}.svg")),
        &format!("{title}, from above"),
        &series,
    )?;
    Ok(())
}

/// Points drawn in the ddf plot at most.
const MAX_DRAWN: usize = 1500;

/// Writes `ddf-2d.svg` into `dir`: every pair's ddf (of drives `seqs`), projected on the two
/// leading principal axes of them all, coloured by the pair's true domain (`names[k]` for
/// domain `k`); at most 1,500 of them, evenly spaced in time.
pub fn plot_ddf(
    dir: &Path,
    seqs: &[String],
    points: &[(vio_tta::Ddf, usize)],
    names: &[String],
) -> Result<(), Error> {
    let xy = crate::plot::project_2d(&points.iter().map(|p| p.0).collect::<Vec<_>>());
    // The axes from every pair; every `step`-th pair drawn, to keep the file small.
    let step = points.len().div_ceil(MAX_DRAWN).max(1);
    let groups: Vec<(String, Vec<(f64, f64)>)> = names
        .iter()
        .enumerate()
        .map(|(k, n)| {
            let pts = points
                .iter()
                .zip(&xy)
                .step_by(step)
                .filter(|(p, _)| p.1 == k)
                .map(|(_, q)| *q)
                .collect();
            (n.clone(), pts)
        })
        .filter(|(_, p): &(String, Vec<(f64, f64)>)| !p.is_empty())
        .collect();
    let series: Vec<(&str, &[(f64, f64)])> =
        groups.iter().map(|(n, p)| (n.as_str(), &p[..])).collect();
    crate::plot::scatter(
        &dir.join("ddf-2d.svg"),
        &format!("ddf of every pair ({}), by true domain", seqs.join(", ")),
        ("first principal axis", "second principal axis"),
        &series,
    )
}

/// The segments of `s` whose true domain is not 0, each a [`Band`] in seconds from the start
/// (its first corrupted frame to its last), labelled `label(domain)`.
pub fn corruption_bands(s: &Stream, label: impl Fn(usize) -> String) -> Vec<Band> {
    let t0 = s.times[0];
    let mut bands = Vec::new();
    let mut start = 0;
    for i in 1..=s.domain.len() {
        let d = s.domain[start];
        if s.domain.get(i) != Some(&d) {
            if d != 0 {
                bands.push(Band {
                    from: s.times[start + 1] - t0,
                    to: s.times[i] - t0,
                    label: label(d),
                });
            }
            start = i;
        }
    }
    bands
}

/// The label of a corruption's band: `blur 3`.
pub fn band_label(c: &Corruption) -> String {
    format!("{} {}", c.kind, c.severity)
}

/// [`KINDS`] at severity 3, and the schedule that cycles them in segments of [`SEGMENT`].
pub fn cycle() -> Result<(Vec<Corruption>, Schedule), Error> {
    cycle_of(&KINDS, SEGMENT)
}

/// `kinds` at severity 3, and the schedule that cycles them in segments of `segment` frames.
pub fn cycle_of(kinds: &[Kind], segment: usize) -> Result<(Vec<Corruption>, Schedule), Error> {
    let kinds: Vec<Corruption> = kinds
        .iter()
        .map(|&k| Corruption::new(k, 3, 0, false))
        .collect::<Result<_, _>>()?;
    let schedule = Schedule::Continual {
        kinds: kinds.clone(),
        segment,
    };
    Ok((kinds, schedule))
}

/// A continual experiment: which world, drives and kinds, and how its report reads.
pub struct Setup {
    /// The world the drives are rendered in.
    pub world: World,
    /// The kinds cycling (severity 3), dictionary row k the k-th.
    pub kinds: Vec<Kind>,
    /// Frames per segment.
    pub segment: usize,
    /// The training drive of the calibration frames, and how they spread over it.
    pub calib: DriveSpec,
    /// How many calibration pairs per domain, and how far apart.
    pub spread: super::calib::Spread,
    /// The test drives, each with its name in the tables.
    pub drives: Vec<(String, DriveSpec)>,
    /// Frames of each test drive (all without).
    pub frames: Option<usize>,
    /// The report's title (a markdown heading's text).
    pub title: String,
    /// What ran, one sentence or two, before the adaptation's settings.
    pub what: String,
    /// The paper's numbers to print beside the average.
    pub paper: String,
    /// The plots' title of one drive, given its name.
    pub plot_title: fn(&str) -> String,
}

/// Runs the experiment.
pub fn run(c: &Common) -> Result<(), Error> {
    let setup = Setup {
        world: World::Street,
        kinds: KINDS.to_vec(),
        segment: SEGMENT,
        calib: DriveSpec::Kitti(c.calib.clone()),
        spread: c.spread(),
        drives: c
            .seqs
            .iter()
            .map(|s| (s.clone(), DriveSpec::Kitti(s.clone())))
            .collect(),
        frames: c.frames,
        title: format!(
            "Continual TTA (paper Table 3), street world along KITTI {}",
            c.seqs.join(", ")
        ),
        what: format!(
            "Blur, rain, snow, contrast at severity 3 cycling in segments of {SEGMENT} frames \
             (20 s) within each drive; K = 4; proxies from {} pairs per domain of training \
             drive {}.",
            c.calib_pairs, c.calib
        ),
        paper: "the paper: source .137 -> TTA .113, -18 %; ddf 99.6 %".into(),
        plot_title: |seq| format!("KITTI {seq} street world, continual"),
    };
    run_setup(
        &setup,
        &c.out("continual"),
        &c.methods()?,
        &c.weights(),
        &c.tta,
        &c.data,
    )
}

/// Runs `setup` with `methods` from `weights`, adapting as `tta` says, results into `out`
/// (`data`: the KITTI root, for KITTI drives).
pub fn run_setup(
    setup: &Setup,
    out: &Path,
    methods: &[Method],
    weights: &Weights,
    tta: &TtaArgs,
    data: &Path,
) -> Result<(), Error> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let (kinds, schedule) = cycle_of(&setup.kinds, setup.segment)?;
    let cfg = tta.config();
    let calib = calibrate(
        setup.world,
        setup.calib.clone(),
        data,
        &kinds,
        setup.spread,
        &tta.teacher,
        weights,
    )?;
    if calib.maps.is_some() {
        outln!("calibration{}", calib.describe_maps(&kinds))?;
    }
    let segment = setup.segment;
    let mut main_rows = Vec::new();
    let mut seg_rows = Vec::new();
    // Per method: the per-drive t_rmse and per-kind t_rmse.
    let mut per_method: Vec<(Method, Vec<f64>, Vec<Vec<f64>>)> = methods
        .iter()
        .map(|&m| (m, Vec::new(), Vec::new()))
        .collect();
    let nk = kinds.len() + 1;
    let mut confusion = vec![vec![0usize; nk]; nk];
    let mut ddf_points = Vec::new();
    for (seq, drive) in &setup.drives {
        let r = Rendered::render_in(setup.world, drive.clone(), data, setup.frames)?;
        let s = r.stream(&schedule)?;
        drop(r);
        let mut outs = Vec::new();
        for (m, drives, per_kind) in per_method.iter_mut() {
            let o = run_method(*m, &s, weights, &calib, &cfg)?;
            let sc = scores(&o, &s, 0..s.pairs());
            let kt: Vec<f64> = (1..nk)
                .map(|k| {
                    let idx: Vec<usize> = (0..s.pairs()).filter(|&i| s.domain[i] == k).collect();
                    subset_t_rmse(&o, &s, &idx)
                })
                .collect();
            outln!(
                "{seq} {}: t_rmse {:.4} r_rmse {:.4} t_rel {} ddf {} ms {:.1}",
                m.name(),
                sc.t_rmse,
                sc.r_rmse,
                opt(sc.t_rel, 2),
                opt(sc.ddf, 4),
                sc.ms
            )?;
            let mut row = vec![seq.clone(), m.name().to_string()];
            row.extend(sc.cells());
            row.extend(kt.iter().map(|v| format!("{v:.4}")));
            main_rows.push(row);
            drives.push(sc.t_rmse);
            per_kind.push(kt);
            if let Some(k) = &o.matched {
                for (seg, a) in (0..s.pairs()).step_by(segment).enumerate() {
                    let b = (a + segment).min(s.pairs());
                    let acc = scores(&o, &s, a..b).ddf.unwrap_or(f64::NAN);
                    seg_rows.push(vec![
                        seq.clone(),
                        seg.to_string(),
                        a.to_string(),
                        b.to_string(),
                        setup.kinds[s.domain[a].max(1) - 1].to_string(),
                        format!("{:.2}", 100.0 * acc),
                    ]);
                }
                for (&t, &p) in s.domain.iter().zip(k) {
                    confusion[t][p.min(nk - 1)] += 1;
                }
            }
            if let Some(d) = &o.ddfs {
                ddf_points.extend(d.iter().copied().zip(s.domain.iter().copied()));
            }
            outs.push(o);
        }
        let tag = seq.replace(' ', "-");
        let bands = corruption_bands(&s, |k| band_label(&kinds[k - 1]));
        plot_drive(out, &tag, &(setup.plot_title)(seq), &s, &outs, &bands)?;
    }
    let names: Vec<String> = std::iter::once("clean".to_string())
        .chain(setup.kinds.iter().map(|k| k.to_string()))
        .collect();
    let seqs: Vec<String> = setup.drives.iter().map(|d| d.0.clone()).collect();
    plot_ddf(out, &seqs, &ddf_points, &names)?;
    let mut header = vec![
        "seq",
        "method",
        "t_rmse (m)",
        "r_rmse (deg)",
        "t_rel (%)",
        "r_rel (deg/100 m)",
        "ddf acc (%)",
        "ms/frame",
    ];
    let kind_cols: Vec<String> = setup
        .kinds
        .iter()
        .map(|k| format!("{k} t_rmse (m)"))
        .collect();
    header.extend(kind_cols.iter().map(String::as_str));
    // The summary: mean over the drives.
    let src = per_method
        .iter()
        .find(|(m, _, _)| *m == Method::Source)
        .map(|(_, d, _)| d.iter().sum::<f64>() / d.len() as f64);
    let mut sum_rows = Vec::new();
    for (m, d, pk) in &per_method {
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let mut row = vec![
            m.name().to_string(),
            format!("{mean:.4}"),
            src.map_or("-".into(), |s| format!("{:+.1}", 100.0 * (mean / s - 1.0))),
        ];
        for k in 0..setup.kinds.len() {
            let v = pk.iter().map(|r| r[k]).sum::<f64>() / pk.len() as f64;
            row.push(format!("{v:.4}"));
        }
        sum_rows.push(row);
    }
    let mut sum_header = vec!["method", "avg t_rmse (m)", "vs source (%)"];
    let avg_cols: Vec<String> = setup
        .kinds
        .iter()
        .map(|k| format!("{k} avg t_rmse"))
        .collect();
    sum_header.extend(avg_cols.iter().map(String::as_str));
    let total: usize = confusion.iter().flatten().sum();
    let hits: usize = (0..nk).map(|k| confusion[k][k]).sum();
    let mut conf_header = vec!["true \\ matched".to_string(), "0 clean".to_string()];
    conf_header.extend(
        setup
            .kinds
            .iter()
            .enumerate()
            .map(|(i, k)| format!("{} {k}", i + 1)),
    );
    let conf_rows: Vec<Vec<String>> = confusion
        .iter()
        .enumerate()
        .filter(|(t, _)| *t > 0)
        .map(|(t, r)| {
            let mut v = vec![format!("{t} {}", setup.kinds[t - 1])];
            v.extend(r.iter().map(|n| n.to_string()));
            v
        })
        .collect();
    let ch: Vec<&str> = conf_header.iter().map(String::as_str).collect();
    let md = format!(
        "# {}\n\n{} Adaptation {}{}. Command: `{}`\n\n\
         ## Average over the drives ({})\n\n{}\n\
         ddf accuracy over all pairs: {:.2} % ({hits} of {total}).\n\n\
         ## Per drive\n\n{}\n## Confusion matrix (pairs; tta)\n\n{}",
        setup.title,
        setup.what,
        tta.describe(),
        calib.describe_maps(&kinds),
        command_line(),
        setup.paper,
        markdown(&sum_header, &sum_rows),
        100.0 * hits as f64 / total.max(1) as f64,
        markdown(&header, &main_rows),
        markdown(&ch, &conf_rows),
    );
    let seg_header = [
        "seq",
        "segment",
        "from pair",
        "to pair",
        "kind",
        "ddf acc (%)",
    ];
    publish(
        out,
        &md,
        &[
            ("continual.csv", &header, &main_rows),
            ("summary.csv", &sum_header, &sum_rows),
            ("ddf-segments.csv", &seg_header, &seg_rows),
            ("confusion.csv", &ch, &conf_rows),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_band_per_corrupted_segment_from_its_first_corrupted_frame_to_its_last() {
        // Pair i's domain is that of frame i + 1: frames 3-4 blur, 5-6 rain, 7 clean.
        let s = |domain: Vec<usize>| Stream {
            frames: Vec::new(),
            times: (0..=domain.len()).map(|i| 10.0 + 0.1 * i as f64).collect(),
            imu: Vec::new(),
            targets: Vec::new(),
            gt: Vec::new(),
            domain,
        };
        let names = ["blur 3", "rain 3"];
        let bands = corruption_bands(&s(vec![0, 0, 1, 1, 2, 2, 0]), |k| names[k - 1].into());
        let got: Vec<(f64, f64, &str)> = bands
            .iter()
            .map(|b| (b.from, b.to, b.label.as_str()))
            .collect();
        let near = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert_eq!(got.len(), 2, "{got:?}");
        for (g, w) in got.iter().zip([(0.3, 0.4, "blur 3"), (0.5, 0.6, "rain 3")]) {
            assert!(near(g.0, w.0) && near(g.1, w.1) && g.2 == w.2, "{got:?}");
        }
        // Corrupted to the end, and from the first pair.
        let bands = corruption_bands(&s(vec![1, 1, 1]), |k| names[k - 1].into());
        assert_eq!(bands.len(), 1);
        assert!(near(bands[0].from, 0.1) && near(bands[0].to, 0.3));
        assert!(corruption_bands(&s(vec![0, 0]), |_| unreachable!()).is_empty());
    }
}
