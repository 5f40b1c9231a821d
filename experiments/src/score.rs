//! The numbers of spec section 6 for one method on one stream, over all pairs or a range.

use super::methods::Outcome;
use super::stream::Stream;
use datasets::metrics::{ddf_accuracy, kitti_rel_errors, r_rmse, t_rmse};
use std::ops::Range;
use vio_data::pose::chain;

/// One method's errors on one stream (or part of it).
#[derive(Clone, Copy, Debug)]
pub struct Scores {
    /// Pose-wise translation RMSE (m).
    pub t_rmse: f64,
    /// Pose-wise rotation RMSE (deg).
    pub r_rmse: f64,
    /// KITTI t_rel (%), over the whole drive; `None` if no 100 m segment fits.
    pub t_rel: Option<f64>,
    /// KITTI r_rel (deg / 100 m), likewise.
    pub r_rel: Option<f64>,
    /// Share of pairs whose matched row is the true domain (methods with a dictionary).
    pub ddf: Option<f64>,
    /// Mean ms per pair.
    pub ms: f64,
    /// Pose-wise translation RMSE (m) of the adaptation's pseudo-labels (methods with them).
    pub teacher_t_rmse: Option<f64>,
}

impl Scores {
    /// The table cells of the per-drive tables: t_rmse, r_rmse, t_rel, r_rel, ddf accuracy (%)
    /// and ms per pair.
    pub fn cells(&self) -> [String; 6] {
        [
            format!("{:.4}", self.t_rmse),
            format!("{:.4}", self.r_rmse),
            opt(self.t_rel, 2),
            opt(self.r_rel, 2),
            opt(self.ddf.map(|v| 100.0 * v), 2),
            format!("{:.1}", self.ms),
        ]
    }
}

/// The scores of `o` over the pairs `range` of `s`; t_rel and r_rel over the whole drive.
pub fn scores(o: &Outcome, s: &Stream, range: Range<usize>) -> Scores {
    let est = chain(&o.fused);
    let rel = kitti_rel_errors(&est, &s.gt);
    Scores {
        t_rmse: t_rmse(&o.fused[range.clone()], &s.targets[range.clone()]),
        r_rmse: r_rmse(&o.fused[range.clone()], &s.targets[range.clone()]),
        t_rel: rel.map(|r| r.t_rel),
        r_rel: rel.map(|r| r.r_rel),
        ddf: o
            .matched
            .as_ref()
            .map(|k| ddf_accuracy(&k[range.clone()], &s.domain[range.clone()])),
        ms: o.ms_per_frame,
        teacher_t_rmse: o
            .labels
            .as_ref()
            .map(|l| t_rmse(&l[range.clone()], &s.targets[range])),
    }
}

/// The scores over the pairs `idx` (any subset, e.g. every segment of one kind).
pub fn subset_t_rmse(o: &Outcome, s: &Stream, idx: &[usize]) -> f64 {
    let e: Vec<_> = idx.iter().map(|&i| o.fused[i]).collect();
    let g: Vec<_> = idx.iter().map(|&i| s.targets[i]).collect();
    t_rmse(&e, &g)
}

/// The t_rmse of the pseudo-labels over the pairs `idx` (methods with labels).
pub fn subset_teacher_t_rmse(o: &Outcome, s: &Stream, idx: &[usize]) -> Option<f64> {
    let l = o.labels.as_ref()?;
    let e: Vec<_> = idx.iter().map(|&i| l[i]).collect();
    let g: Vec<_> = idx.iter().map(|&i| s.targets[i]).collect();
    Some(t_rmse(&e, &g))
}

/// Per-pair translation error `||t - t_hat||` (m) of a method's fused poses.
pub fn per_pair_t_err(o: &Outcome, s: &Stream) -> Vec<f64> {
    t_errs(&o.fused, s)
}

/// Per-pair translation error `||t - t_hat||` (m) of relative poses `poses` (fused poses,
/// pseudo-labels).
pub fn t_errs(poses: &[[f64; 6]], s: &Stream) -> Vec<f64> {
    poses
        .iter()
        .zip(&s.targets)
        .map(|(p, t)| (3..6).map(|c| (p[c] - t[c]).powi(2)).sum::<f64>().sqrt())
        .collect()
}

/// The centred moving mean of `v` over `win` values (shorter at the ends).
pub fn windowed_mean(v: &[f64], win: usize) -> Vec<f64> {
    let half = win / 2;
    (0..v.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(v.len()));
            v[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

/// `Some(x)` as `x` to `digits` decimals, `None` as `-`.
pub fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// A markdown table: header row, then rows.
pub fn markdown(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n|", header.join(" | "));
    s += &"---|".repeat(header.len());
    s.push('\n');
    for r in rows {
        s += &format!("| {} |\n", r.join(" | "));
    }
    s
}

/// CSV: header line, then rows (fields have no commas).
pub fn csv(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = header.join(",") + "\n";
    for r in rows {
        s += &(r.join(",") + "\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windowed_mean_by_hand() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        // win 3: [1,2] [1,2,3] [2,3,4] [3,4,5] [4,5]
        assert_eq!(windowed_mean(&v, 3), vec![1.5, 2.0, 3.0, 4.0, 4.5]);
        assert_eq!(windowed_mean(&v, 1), v.to_vec());
    }

    #[test]
    fn tables() {
        let rows = vec![vec!["a".to_string(), "1".to_string()]];
        assert_eq!(
            markdown(&["x", "y"], &rows),
            "| x | y |\n|---|---|\n| a | 1 |\n"
        );
        assert_eq!(csv(&["x", "y"], &rows), "x,y\na,1\n");
    }
}
