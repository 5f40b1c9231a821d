//! `ulvio experiment stationary`: the paper's Table 2. Each of the seven kinds of spec section 5
//! (severity 3) throughout each test drive; `source` against `tta` with that one domain in the
//! dictionary (K = 1, calibrated on a training drive). One pass over each drive, the adaptation
//! starting from the source row on each (the paper runs five passes; not done here).

use super::calib::calibration;
use super::methods::{run as run_method, Calibration, Method};
use super::score::{markdown, opt, scores};
use super::stream::Rendered;
use super::{command_line, publish, Common};
use datasets::corrupt::{Corruption, Kind};
use datasets::schedule::Schedule;
use datasets::synth::DriveSpec;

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
    #[command(flatten)]
    pub common: Common,
}

/// Runs the experiment (methods `source` and `tta` unless `--methods` says otherwise).
pub fn run(a: &StationaryArgs) -> Result<(), Error> {
    let c = &a.common;
    let out = c.out("stationary");
    let kinds: Vec<Corruption> = KINDS
        .iter()
        .map(|&(k, _, _)| Corruption::new(k, 3, 0, false))
        .collect::<Result<_, _>>()?;
    let all = calibration(DriveSpec::Kitti(c.calib.clone()), &c.data, &kinds)?;
    let methods: Vec<Method> = c.methods()?;
    let weights = c.weights();
    let cfg = c.tta.config();
    // Per kind and method: the per-drive t_rmse.
    let mut t = vec![vec![Vec::new(); methods.len()]; kinds.len()];
    let mut rows = Vec::new();
    for seq in &c.seqs {
        let r = Rendered::render(DriveSpec::Kitti(seq.clone()), &c.data, c.frames)?;
        for (j, k) in kinds.iter().enumerate() {
            let s = r.stream(&Schedule::Stationary(*k))?;
            let calib = Calibration {
                clean: all.clean.clone(),
                domains: vec![all.domains[j].clone()],
            };
            for (mi, &m) in methods.iter().enumerate() {
                let o = run_method(m, &s, &weights, &calib, &cfg)?;
                let sc = scores(&o, &s, 0..s.pairs());
                outln!(
                    "{seq} {} {}: t_rmse {:.4} r_rmse {:.4} ddf {}",
                    k.kind,
                    m.name(),
                    sc.t_rmse,
                    sc.r_rmse,
                    opt(sc.ddf, 4)
                )?;
                let mut row = vec![seq.clone(), k.kind.to_string(), m.name().to_string()];
                row.extend(sc.cells());
                rows.push(row);
                t[j][mi].push(sc.t_rmse);
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut sum_header = vec!["kind".to_string()];
    sum_header.extend(
        methods
            .iter()
            .map(|m| format!("{} avg t_rmse (m)", m.name())),
    );
    sum_header.extend(["tta vs source (%)".into(), "paper source -> TTA".into()]);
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
            let d = match (si, ti) {
                (Some(s), Some(a)) => {
                    let d = 100.0 * (mean(&t[j][a]) / mean(&t[j][s]) - 1.0);
                    wins += usize::from(d < 0.0);
                    format!("{d:+.1}")
                }
                _ => "-".into(),
            };
            r.push(d);
            r.push(format!("{:.3} -> {:.3}", KINDS[j].1, KINDS[j].2));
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
         Each kind at severity 3 throughout each drive; K = 1 (that kind) calibrated on 16 pairs \
         per domain of training drive {}; adaptation {}; **one pass** over each drive (the paper: \
         five), the row starting from the source on each drive. Average over the drives of the \
         pose-wise t_rmse. TTA better than the source on {wins} of {} kinds. Command: `{}`\n\n{}\n\
         ## Per drive\n\n{}",
        c.seqs.join(", "),
        c.calib,
        c.tta.describe(),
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
