//! `ulvio experiment stationary`: the paper's Table 2. Each of the seven kinds of spec section 5
//! (severity 3) throughout each test drive; `source` against `tta` with that one domain in the
//! dictionary (K = 1, calibrated on a training drive), its row adapted over the test drives for
//! `--passes` passes (the paper: five) and scored on the last; with `--ft`, the paper's FT
//! baseline (a model fine-tuned on each kind) beside them.

use super::methods::{run as run_method, tta_passes, Calibration, Method, Outcome};
use super::score::{markdown, opt, scores};
use super::stream::{Rendered, Stream};
use super::{command_line, publish, Common};
use crate::Weights;
use datasets::corrupt::{Corruption, Kind};
use datasets::schedule::Schedule;
use datasets::synth::DriveSpec;
use std::path::PathBuf;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The seven kinds of spec section 5, with the paper's source -> TTA t_rmse (m).
pub const KINDS: [(Kind, f64, f64); 7] = [
    (Kind::Multiplicative, 0.154, 0.156),
    (Kind::GaussianBlur, 0.261, 0.230),
    (Kind::Rain, 0.176, 0.143),
    (Kind::Snow, 0.191, 0.172),
    (Kind::Shadow, 0.203, 0.155),
    (Kind::Brightness, 0.226, 0.193),
    (Kind::Contrast, 0.250, 0.212),
];

/// The options of `ulvio experiment stationary`.
#[derive(clap::Args, Clone, Debug)]
pub struct StationaryArgs {
    /// What every test experiment takes.
    #[command(flatten)]
    pub common: Common,
    /// The paper's FT baseline: a folder of models fine-tuned on each kind, `KIND.safetensors`
    /// (e.g. `blur.safetensors`; `training/finetune.sh` makes them), run as the source is.
    #[arg(long)]
    pub ft: Option<PathBuf>,
    /// Passes of `tta` over the test drives, its rows carried from pass to pass and drive to
    /// drive (the paper: 5); the table scores the last pass.
    #[arg(long, default_value_t = 5)]
    pub passes: usize,
    /// Only these kinds (comma-separated; default all seven).
    #[arg(long, value_delimiter = ',')]
    pub kinds: Vec<Kind>,
}

/// Runs the experiment (methods `source` and `tta` unless `--methods` says otherwise).
pub fn run(a: &StationaryArgs) -> Result<(), Error> {
    let c = &a.common;
    let out = c.out("stationary");
    // The kinds run, with their rows of KINDS (the paper's numbers).
    let chosen: Vec<usize> = (0..KINDS.len())
        .filter(|&j| a.kinds.is_empty() || a.kinds.contains(&KINDS[j].0))
        .collect();
    let kinds: Vec<Corruption> = chosen
        .iter()
        .map(|&j| Corruption::new(KINDS[j].0, 3, 0, false))
        .collect::<Result<_, _>>()?;
    let all = c.calibration(&kinds)?;
    let methods: Vec<Method> = c.methods()?;
    let weights = c.weights();
    let cfg = c.tta.config();
    let rendered = c
        .seqs
        .iter()
        .map(|seq| Rendered::render(DriveSpec::Kitti(seq.clone()), &c.data, c.frames))
        .collect::<Result<Vec<_>, _>>()?;
    // The columns: the methods, then FT.
    let mut names: Vec<&str> = methods.iter().map(|m| m.name()).collect();
    // With several passes, tta's first pass too (what one drive through gives).
    let first_pass = a.passes > 1 && methods.contains(&Method::Tta);
    if first_pass {
        names.push("tta-pass-1");
    }
    if a.ft.is_some() {
        names.push("ft");
    }
    // Per kind and column: the per-drive t_rmse.
    let mut t = vec![vec![Vec::new(); names.len()]; kinds.len()];
    // Per kind: the per-drive t_rmse of tta's pseudo-labels.
    let mut teacher = vec![Vec::new(); kinds.len()];
    let mut rows = Vec::new();
    for (j, k) in kinds.iter().enumerate() {
        let streams = rendered
            .iter()
            .map(|r| r.stream(&Schedule::Stationary(*k)))
            .collect::<Result<Vec<_>, _>>()?;
        let calib = Calibration {
            clean: all.clean.clone(),
            domains: vec![all.domains[j].clone()],
            maps: all.maps.as_ref().map(|m| vec![m[j]]),
        };
        let each = |m: Method, w: &Weights| -> Result<Vec<Outcome>, Error> {
            streams
                .iter()
                .map(|s| run_method(m, s, w, &calib, &cfg))
                .collect()
        };
        let mut first = Vec::new();
        for (mi, name) in names.iter().enumerate() {
            let outcomes = match (methods.get(mi), *name) {
                (Some(Method::Tta), _) => {
                    let refs: Vec<&Stream> = streams.iter().collect();
                    let mut passes =
                        tta_passes(&refs, &weights, &calib, &cfg, a.passes, &mut || {})?;
                    let last = passes.pop().unwrap_or_default();
                    first = passes.into_iter().next().unwrap_or_default();
                    last
                }
                (Some(&m), _) => each(m, &weights)?,
                (None, "tta-pass-1") => std::mem::take(&mut first),
                (None, _) => {
                    let dir = a.ft.as_ref().expect("the last column is ft");
                    let file = dir.join(format!("{}.safetensors", k.kind));
                    each(Method::Source, &Weights::File(file))?
                }
            };
            for ((seq, s), o) in c.seqs.iter().zip(&streams).zip(&outcomes) {
                let sc = scores(o, s, 0..s.pairs());
                outln!(
                    "{seq} {} {name}: t_rmse {:.4} r_rmse {:.4} ddf {}",
                    k.kind,
                    sc.t_rmse,
                    sc.r_rmse,
                    opt(sc.ddf, 4)
                )?;
                let mut row = vec![seq.clone(), k.kind.to_string(), name.to_string()];
                row.extend(sc.cells());
                rows.push(row);
                t[j][mi].push(sc.t_rmse);
                if methods.get(mi) == Some(&Method::Tta) {
                    teacher[j].extend(sc.teacher_t_rmse);
                }
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut sum_header = vec!["kind".to_string()];
    sum_header.extend(names.iter().map(|m| format!("{m} avg t_rmse (m)")));
    sum_header.extend([
        "tta teacher avg t_rmse (m)".into(),
        "tta vs source (%)".into(),
        "paper source -> TTA".into(),
    ]);
    let (si, ti) = (
        methods.iter().position(|&m| m == Method::Source),
        methods.iter().position(|&m| m == Method::Tta),
    );
    let mut wins = 0;
    let sum_rows: Vec<Vec<String>> = kinds
        .iter()
        .enumerate()
        .map(|(j, k)| {
            let mut r = vec![k.kind.to_string()];
            r.extend(t[j].iter().map(|v| format!("{:.4}", mean(v))));
            r.push(match teacher[j].is_empty() {
                true => "-".into(),
                false => format!("{:.4}", mean(&teacher[j])),
            });
            let d = match (si, ti) {
                (Some(s), Some(a)) => {
                    let d = 100.0 * (mean(&t[j][a]) / mean(&t[j][s]) - 1.0);
                    wins += usize::from(d < 0.0);
                    format!("{d:+.1}")
                }
                _ => "-".into(),
            };
            r.push(d);
            let paper = KINDS[chosen[j]];
            r.push(format!("{:.3} -> {:.3}", paper.1, paper.2));
            r
        })
        .collect();
    let sh: Vec<&str> = sum_header.iter().map(String::as_str).collect();
    let header = [
        "seq",
        "kind",
        "method",
        "t_rmse (m)",
        "r_rmse (deg)",
        "t_rel (%)",
        "r_rel (deg/100 m)",
        "ddf acc (%)",
        "ms/frame",
    ];
    let md = format!(
        "# Stationary TTA (paper Table 2), street world along KITTI {}\n\n\
         Each kind at severity 3 throughout each drive; K = 1 (that kind) calibrated on {} pairs \
         per domain of training drive {}; adaptation {}{}; the row adapted over the drives in turn \
         for {} pass(es) (the paper: five), carried from drive to drive, and scored on the \
         last (`tta-pass-1`: the first pass's score); FT: {}. Average over the drives of the pose-wise t_rmse. TTA better than the \
         source on {wins} of {} kinds. Command: `{}`\n\n{}\n\
         ## Per drive\n\n{}",
        c.seqs.join(", "),
        c.calib_pairs,
        c.calib,
        c.tta.describe(),
        all.describe_maps(&kinds),
        a.passes,
        a.ft.as_ref().map_or("not run".into(), |d| format!(
            "the source model fine-tuned on each kind (`training/finetune.sh`, into {})",
            d.display()
        )),
        kinds.len(),
        command_line(),
        markdown(&sh, &sum_rows),
        markdown(&header, &rows)
    );
    publish(
        &out,
        &md,
        &[
            ("stationary.csv", &header, &rows),
            ("summary.csv", &sh, &sum_rows),
        ],
    )
}
