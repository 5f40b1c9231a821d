//! Odometry metrics (spec section 6): pose-wise RMSE over relative-pose 6-vectors, the KITTI
//! devkit's `t_rel` / `r_rel`, evo's APE (translation RMSE after optional Umeyama alignment) and
//! the domain-discriminator (ddf) accuracy.
//!
//! Inputs that do not fit together (different lengths, nothing to average) give `NaN` from the
//! functions returning `f64` and `None` from [`kitti_rel_errors`]: never a panic.

use vio_data::pose::{mat_vec, quat_to_rot, relative_targets, rot_angle, Mat3, Pose};

/// Root mean square over `n` of a sum of squares, `NaN` for `n == 0`.
fn rms(sum_sq: f64, n: usize) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        (sum_sq / n as f64).sqrt()
    }
}

/// `sqrt(mean_i ||a_i[r] - b_i[r]||^2)` over components `r` of paired 6-vectors.
fn rmse_6vec(a: &[[f64; 6]], b: &[[f64; 6]], r: std::ops::Range<usize>) -> f64 {
    if a.len() != b.len() {
        return f64::NAN;
    }
    let ss: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| r.clone().map(|c| (x[c] - y[c]).powi(2)).sum::<f64>())
        .sum();
    rms(ss, a.len())
}

/// Pose-wise translation RMSE (m) of relative poses `[rx, ry, rz, tx, ty, tz]`:
/// `sqrt(mean_i ||t_i - t_hat_i||^2)`. `NaN` when the lengths differ or there are no pairs.
pub fn t_rmse(est: &[[f64; 6]], gt: &[[f64; 6]]) -> f64 {
    rmse_6vec(est, gt, 3..6)
}

/// Pose-wise rotation RMSE in degrees over the Euler vectors, as [`t_rmse`] does for `t`.
pub fn r_rmse(est: &[[f64; 6]], gt: &[[f64; 6]]) -> f64 {
    rmse_6vec(est, gt, 0..3).to_degrees()
}

/// The KITTI devkit's segment lengths (m).
pub const KITTI_LENGTHS: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];
/// The devkit starts a segment at every 10th frame.
pub const KITTI_STEP: usize = 10;

/// The KITTI devkit's averages over all segments of all lengths.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelErrors {
    /// Mean translation error per metre, in %.
    pub t_rel: f64,
    /// Mean rotation error per metre, in degrees per 100 m.
    pub r_rel: f64,
    /// Number of segments averaged.
    pub segments: usize,
}

/// Path length travelled along `poses` up to each frame (0 at the first).
fn path_lengths(poses: &[Pose]) -> Vec<f64> {
    let mut d = Vec::with_capacity(poses.len());
    let mut acc = 0.0;
    d.push(acc);
    for w in poses.windows(2) {
        let s: f64 = (0..3).map(|k| (w[1].t[k] - w[0].t[k]).powi(2)).sum();
        acc += s.sqrt();
        d.push(acc);
    }
    d
}

/// The KITTI devkit's relative errors of the absolute poses `est` against `gt` (same frames).
///
/// Path length accumulates along `gt`; from every 10th frame `a` and for every length `L` of
/// [`KITTI_LENGTHS`], the end frame `b` is the first whose path length exceeds `a`'s by more
/// than `L`; the segment error is `E = inv(inv(P_a) P_b) inv(G_a) G_b`, its rotation error
/// `angle(R_E) / L` and its translation error `||t_E|| / L`. Segments running past the end are
/// skipped. The inverses are exact, as the devkit's (Gauss-Jordan) are, not transposes: the
/// ground truth's rotations are orthonormal only to their printed digits, and with transposes
/// KITTI 07's ground truth scores 0.006 deg / 100 m against itself. `None` when the lengths
/// differ, a ground-truth position is not finite, a rotation is singular or no segment fits.
pub fn kitti_rel_errors(est: &[Pose], gt: &[Pose]) -> Option<RelErrors> {
    if est.len() != gt.len() {
        return None;
    }
    let dist = path_lengths(gt);
    // A NaN position would make every later path length NaN and the search below meaningless.
    if dist.last().is_some_and(|d| !d.is_finite()) {
        return None;
    }
    let (mut st, mut sr, mut n) = (0.0, 0.0, 0usize);
    for a in (0..gt.len()).step_by(KITTI_STEP) {
        for &len in &KITTI_LENGTHS {
            // Path length never decreases, so the first frame beyond `L` is a partition point.
            let b = a + dist[a..].partition_point(|&d| d <= dist[a] + len);
            if b >= gt.len() {
                continue;
            }
            let de = est[a].affine_inverse()?.compose(&est[b]);
            let dg = gt[a].affine_inverse()?.compose(&gt[b]);
            let e = de.affine_inverse()?.compose(&dg);
            let t_norm = e.t.iter().map(|v| v * v).sum::<f64>().sqrt();
            st += t_norm / len;
            sr += rot_angle(&e.r) / len;
            n += 1;
        }
    }
    (n > 0).then(|| RelErrors {
        t_rel: st / n as f64 * 100.0,
        r_rel: (sr / n as f64).to_degrees() * 100.0,
        segments: n,
    })
}

/// KITTI `t_rel` in % (see [`kitti_rel_errors`]).
pub fn t_rel(est: &[Pose], gt: &[Pose]) -> Option<f64> {
    kitti_rel_errors(est, gt).map(|e| e.t_rel)
}

/// KITTI `r_rel` in degrees per 100 m (see [`kitti_rel_errors`]).
pub fn r_rel(est: &[Pose], gt: &[Pose]) -> Option<f64> {
    kitti_rel_errors(est, gt).map(|e| e.r_rel)
}

/// How the estimate is aligned to the ground truth before APE, as evo's `--align` and
/// `--correct_scale` choose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    /// Compare as they are.
    None,
    /// The rigid motion (Umeyama without scale) that best fits the estimate to the ground truth.
    Se3,
    /// The similarity (Umeyama with scale).
    Sim3,
}

impl std::str::FromStr for Align {
    type Err = String;

    /// `none`, `se3` or `sim3`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(Align::None),
            "se3" => Ok(Align::Se3),
            "sim3" => Ok(Align::Sim3),
            _ => Err(format!("unknown alignment `{s}` (none, se3, sim3)")),
        }
    }
}

impl std::fmt::Display for Align {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Align::None => "none",
            Align::Se3 => "se3",
            Align::Sim3 => "sim3",
        })
    }
}

/// A similarity `x -> s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Scale factor (1 for a rigid alignment).
    pub s: f64,
    /// Rotation, orthonormal with determinant 1.
    pub r: Mat3,
    /// Translation, added after scaling and rotating.
    pub t: [f64; 3],
}

impl Similarity {
    /// Applies it to a point.
    pub fn apply(&self, p: &[f64; 3]) -> [f64; 3] {
        let q = mat_vec(&self.r, p);
        std::array::from_fn(|k| self.s * q[k] + self.t[k])
    }
}

fn centroid(p: &[[f64; 3]]) -> [f64; 3] {
    let n = p.len() as f64;
    std::array::from_fn(|k| p.iter().map(|v| v[k]).sum::<f64>() / n)
}

/// The eigenvector of the largest eigenvalue of a symmetric 4 x 4 matrix (cyclic Jacobi).
fn top_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0; 4]; 4];
    (0..4).for_each(|i| v[i][i] = 1.0);
    let scale: f64 = a
        .iter()
        .flatten()
        .map(|x| x * x)
        .sum::<f64>()
        .max(f64::MIN_POSITIVE);
    for _sweep in 0..64 {
        let off: f64 = (0..4)
            .flat_map(|p| (p + 1..4).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum();
        if off <= 1e-30 * scale {
            break;
        }
        for p in 0..4 {
            for q in p + 1..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                // The rotation in the (p, q) plane that zeroes a[p][q]; t = tan of its angle,
                // the smaller root for stability.
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                let rot = |x: f64, y: f64| (c * x - s * y, s * x + c * y);
                // A <- J^T A J and V <- V J: columns p, q of A and V, then rows p, q of A.
                for row in a.iter_mut().chain(v.iter_mut()) {
                    (row[p], row[q]) = rot(row[p], row[q]);
                }
                let (mut rp, mut rq) = (a[p], a[q]);
                for (x, y) in rp.iter_mut().zip(rq.iter_mut()) {
                    (*x, *y) = rot(*x, *y);
                }
                (a[p], a[q]) = (rp, rq);
            }
        }
    }
    let best = (0..4).fold(0, |b, i| if a[i][i] > a[b][b] { i } else { b });
    std::array::from_fn(|k| v[k][best])
}

/// The least-squares alignment of `src` onto `dst` (Umeyama 1991): the rotation, translation
/// and, when `with_scale`, scale minimising `sum_i ||dst_i - (s R src_i + t)||^2` (`s = 1`
/// otherwise). The rotation comes from Horn's quaternion form, which gives the same proper
/// rotation as Umeyama's SVD with its reflection guard. `None` for different lengths or no
/// points.
pub fn umeyama(src: &[[f64; 3]], dst: &[[f64; 3]], with_scale: bool) -> Option<Similarity> {
    if src.len() != dst.len() || src.is_empty() {
        return None;
    }
    let (mx, my) = (centroid(src), centroid(dst));
    // m[a][b] = sum_i x'_a y'_b over the centred points.
    let mut m = [[0.0; 3]; 3];
    let mut var_x = 0.0;
    for (x, y) in src.iter().zip(dst) {
        let xc: [f64; 3] = std::array::from_fn(|k| x[k] - mx[k]);
        let yc: [f64; 3] = std::array::from_fn(|k| y[k] - my[k]);
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += xc[a] * yc[b];
            }
        }
        var_x += xc.iter().map(|v| v * v).sum::<f64>();
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = m;
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = top_eigenvector(n);
    let qn = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let r = quat_to_rot(q.map(|v| v / qn));
    // For a fixed R the best scale is sum_i y'_i . R x'_i / sum_i |x'_i|^2, which is
    // Umeyama's tr(DS) / sigma_x^2.
    let s = if with_scale && var_x > 0.0 {
        // sum_i y'_i . R x'_i = sum_ab R[a][b] m[b][a] = tr(R m).
        (0..3)
            .map(|a| (0..3).map(|b| r[a][b] * m[b][a]).sum::<f64>())
            .sum::<f64>()
            / var_x
    } else {
        1.0
    };
    let rmx = mat_vec(&r, &mx);
    Some(Similarity {
        s,
        r,
        t: std::array::from_fn(|k| my[k] - s * rmx[k]),
    })
}

/// Absolute pose error of the translations as evo reports it: the RMSE of
/// `||align(est_i) - gt_i||` after the chosen alignment of the estimate's positions to the
/// ground truth's. `NaN` for different lengths or empty trajectories.
pub fn ape_translation(est: &[Pose], gt: &[Pose], align: Align) -> f64 {
    if est.len() != gt.len() || est.is_empty() {
        return f64::NAN;
    }
    let p: Vec<[f64; 3]> = est.iter().map(|x| x.t).collect();
    let g: Vec<[f64; 3]> = gt.iter().map(|x| x.t).collect();
    let sim = match align {
        Align::None => None,
        Align::Se3 => umeyama(&p, &g, false),
        Align::Sim3 => umeyama(&p, &g, true),
    };
    let ss: f64 = p
        .iter()
        .zip(&g)
        .map(|(x, y)| {
            let a = sim.map_or(*x, |s| s.apply(x));
            (0..3).map(|k| (a[k] - y[k]).powi(2)).sum::<f64>()
        })
        .sum();
    rms(ss, p.len())
}

/// The errors of spec section 6 for one estimated trajectory, as `ulvio eval` reports them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryErrors {
    /// KITTI `t_rel` in %, `None` when no segment of 100 m or more fits.
    pub t_rel: Option<f64>,
    /// KITTI `r_rel` in degrees per 100 m, `None` as for `t_rel`.
    pub r_rel: Option<f64>,
    /// Pose-wise translation RMSE of the relative poses (m).
    pub t_rmse: f64,
    /// Pose-wise rotation RMSE of the relative poses' Euler vectors (degrees).
    pub r_rmse: f64,
    /// APE of the translations after `align` (m).
    pub ate: f64,
}

/// All the errors of the absolute poses `est` against `gt` (same frames): [`kitti_rel_errors`],
/// [`t_rmse`] and [`r_rmse`] over consecutive relative poses, [`ape_translation`] after
/// `align`.
pub fn odometry_errors(est: &[Pose], gt: &[Pose], align: Align) -> OdometryErrors {
    let rel = kitti_rel_errors(est, gt);
    let (e, g) = (relative_targets(est), relative_targets(gt));
    OdometryErrors {
        t_rel: rel.map(|r| r.t_rel),
        r_rel: rel.map(|r| r.r_rel),
        t_rmse: t_rmse(&e, &g),
        r_rmse: r_rmse(&e, &g),
        ate: ape_translation(est, gt, align),
    }
}

/// The share of frames whose matched domain `pred[i]` equals the true one. `NaN` for
/// different lengths or no frames.
pub fn ddf_accuracy(pred: &[usize], truth: &[usize]) -> f64 {
    if pred.len() != truth.len() || pred.is_empty() {
        return f64::NAN;
    }
    let hits = pred.iter().zip(truth).filter(|(a, b)| a == b).count();
    hits as f64 / pred.len() as f64
}
