//! `ulvio experiment open-set`: a kind the dictionary does not know appears mid-drive. The
//! dictionary is calibrated for blur, rain and snow (K = 3); on each test drive the four kinds
//! of the continual experiment cycle ([`super::continual::KINDS`]), so every fourth segment is
//! contrast, which no row was made for. The fixed dictionary (`tta`, the paper's closed set)
//! adapts whichever known row contrast frames fall nearest to; with open-set creation
//! (`tta-open`, [`vio_tta::OpenSet`]'s defaults) a far ddf creates a row of its own. Per method:
//! t_rmse on the unseen kind's pairs and on the known kinds' pairs, rows created, where the
//! unseen pairs went.

use super::continual::{band_label, corruption_bands, cycle, plot_ddf, plot_drive, KINDS, SEGMENT};
use super::methods::{run as run_method, Method};
use super::score::{markdown, scores, subset_t_rmse};
use super::stream::Rendered;
use super::{command_line, publish, Common};
use datasets::synth::DriveSpec;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Kinds the dictionary is calibrated for: the first three of the cycle; the fourth
/// (contrast) is the unseen one.
const KNOWN: usize = 3;

/// Runs the experiment.
pub fn run(c: &Common) -> Result<(), Error> {
    let out = c.out("open-set");
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let (kinds, schedule) = cycle()?;
    let weights = c.weights();
    let cfg = c.tta.config();
    let calib = c.calibration(&kinds[..KNOWN])?;
    let unseen = KNOWN + 1;
    // Its own three methods (`--methods` is not read).
    let methods = [Method::Source, Method::Tta, Method::TtaOpen];
    let mut rows = Vec::new();
    let mut ddf_points = Vec::new();
    // Per method: (unseen t_rmse, known t_rmse) per drive.
    let mut per_method: Vec<(Method, Vec<(f64, f64)>)> =
        methods.iter().map(|&m| (m, Vec::new())).collect();
    for seq in &c.seqs {
        let r = Rendered::render(DriveSpec::Kitti(seq.clone()), &c.data, c.frames)?;
        let s = r.stream(&schedule)?;
        drop(r);
        let idx_unseen: Vec<usize> = (0..s.pairs()).filter(|&i| s.domain[i] == unseen).collect();
        let idx_known: Vec<usize> = (0..s.pairs())
            .filter(|&i| (1..=KNOWN).contains(&s.domain[i]))
            .collect();
        let mut outs = Vec::new();
        for (m, drives) in per_method.iter_mut() {
            let o = run_method(*m, &s, &weights, &calib, &cfg)?;
            let sc = scores(&o, &s, 0..s.pairs());
            let (tu, tk) = (
                subset_t_rmse(&o, &s, &idx_unseen),
                subset_t_rmse(&o, &s, &idx_known),
            );
            // Where the matches went: rows created, unseen pairs on a created row, known
            // pairs on their own row.
            let (created, to_new, known_ok) = match &o.matched {
                Some(k) => {
                    let created = k.iter().copied().max().unwrap_or(0).saturating_sub(KNOWN);
                    let to_new = idx_unseen.iter().filter(|&&i| k[i] > KNOWN).count();
                    let ok = idx_known.iter().filter(|&&i| k[i] == s.domain[i]).count();
                    (
                        created.to_string(),
                        format!(
                            "{:.1}",
                            100.0 * to_new as f64 / idx_unseen.len().max(1) as f64
                        ),
                        format!("{:.1}", 100.0 * ok as f64 / idx_known.len().max(1) as f64),
                    )
                }
                None => ("-".into(), "-".into(), "-".into()),
            };
            outln!(
                "{seq} {}: t_rmse {:.4}, unseen {tu:.4}, known {tk:.4}, rows created {created}",
                m.name(),
                sc.t_rmse,
            )?;
            rows.push(vec![
                seq.clone(),
                m.name().to_string(),
                format!("{:.4}", sc.t_rmse),
                format!("{tu:.4}"),
                format!("{tk:.4}"),
                created,
                to_new,
                known_ok,
                format!("{:.1}", sc.ms),
            ]);
            drives.push((tu, tk));
            if let (Method::TtaOpen, Some(d)) = (m, &o.ddfs) {
                ddf_points.extend(d.iter().copied().zip(s.domain.iter().copied()));
            }
            outs.push(o);
        }
        let bands = corruption_bands(&s, |k| match band_label(&kinds[k - 1]) {
            l if k == unseen => format!("{l} (unseen)"),
            l => l,
        });
        plot_drive(
            &out,
            seq,
            &format!("KITTI {seq} street world, open set (contrast unseen)"),
            &s,
            &outs,
            &bands,
        )?;
    }
    let names: Vec<String> = std::iter::once("clean".to_string())
        .chain(KINDS.iter().enumerate().map(|(i, k)| {
            if i < KNOWN {
                k.to_string()
            } else {
                format!("{k} (unseen)")
            }
        }))
        .collect();
    plot_ddf(&out, &c.seqs, &ddf_points, &names)?;
    let header = [
        "seq",
        "method",
        "t_rmse (m)",
        "unseen (contrast) t_rmse (m)",
        "known t_rmse (m)",
        "rows created",
        "unseen pairs on a created row (%)",
        "known pairs on their row (%)",
        "ms/frame",
    ];
    let mean = |v: &[(f64, f64)], f: fn(&(f64, f64)) -> f64| {
        v.iter().map(f).sum::<f64>() / v.len().max(1) as f64
    };
    let sum_rows: Vec<Vec<String>> = per_method
        .iter()
        .map(|(m, d)| {
            vec![
                m.name().to_string(),
                format!("{:.4}", mean(d, |x| x.0)),
                format!("{:.4}", mean(d, |x| x.1)),
            ]
        })
        .collect();
    let sum_header = ["method", "avg unseen t_rmse (m)", "avg known t_rmse (m)"];
    let md = format!(
        "# Open-set TTA, street world along KITTI {}\n\n\
         Blur, rain, snow, contrast at severity 3 cycling in segments of {SEGMENT} frames within \
         each drive (as `continual`); the dictionary knows blur, rain and snow only (K = 3, \
         proxies from {} pairs per domain of training drive {}), so contrast is unseen. `tta`: \
         the fixed dictionary; `tta-open`: rows created for far ddfs (factor 3 of a proxy's \
         radius, at most 4 rows). Adaptation {}{}. Command: `{}`\n\n\
         ## Average over the drives\n\n{}\n## Per drive\n\n{}",
        c.seqs.join(", "),
        c.calib_pairs,
        c.calib,
        c.tta.describe(),
        calib.describe_maps(&kinds[..KNOWN]),
        command_line(),
        markdown(&sum_header, &sum_rows),
        markdown(&header, &rows),
    );
    publish(
        &out,
        &md,
        &[
            ("open-set.csv", &header, &rows),
            ("summary.csv", &sum_header, &sum_rows),
        ],
    )
}
