//! ddf proxies and domain matching (spec section 4), with open-set domains.
//!
//! Each dictionary row `k` has a proxy `d^k`: the mean ddf of a few calibration frame pairs of
//! its domain (default [`CALIBRATION_FRAMES`]), recorded before deployment, clean frames for the
//! source row 0. A frame's domain is `k = argmin_k ||ddf - d^k||_2`; calibrated proxies never
//! move.
//!
//! **Whitened matching** ([`Metric::Whitened`], this project's default): the distance is
//! instead the Mahalanobis one under the calibration frames' pooled within-domain covariance
//! (plus a ridge of [`RIDGE`] times its mean variance), so that a ddf statistic that varies
//! much within a domain counts less than one that tells domains apart
//! (`docs/adaptation.md`). Radii are measured in the same metric.
//!
//! **Open set** (beyond the paper; [`OpenSet`]): a proxy also has a *radius* `r_k`, the
//! largest distance of its calibration frames' ddfs to their mean (at least 1 % of the proxy's
//! norm, so that a proxy of identical frames still has a neighbourhood). A frame farther than
//! `factor x r_k` from *every* proxy `k` is of a domain the dictionary does not know: a new row
//! (a copy of the source row) and a proxy at its ddf are created, up to `max_created` of them.
//! A created proxy's radius is the mean radius of the calibrated ones, and its ddf follows the
//! frames matched to it (their running mean). With the cap reached, a novel frame takes its
//! nearest proxy.

use crate::ddf::{distance, Ddf, DDF_LEN};
use crate::TtaError;

/// How ddfs are compared.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Metric {
    /// `||a - b||_2`, the spec's.
    Euclidean,
    /// The Mahalanobis distance under the calibration frames' pooled
    /// within-domain covariance (see the module documentation); the default.
    #[default]
    Whitened,
}

/// The ridge added to the pooled covariance, as a share of its mean variance (chosen on a
/// training drive: `docs/adaptation.md`).
pub const RIDGE: f64 = 1e-2;

/// `W` with `W^T W = C^-1` for a covariance `C = L L^T`: `W = L^-1`, row-major, computed in
/// f64 and kept in f32 (as it is saved, so that a restored dictionary matches to the bit).
pub(crate) type Whitening = Box<[f32; DDF_LEN * DDF_LEN]>;

/// The default number of calibration frame pairs per domain.
pub const CALIBRATION_FRAMES: usize = 16;

/// Where a proxy came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    /// Recorded from calibration frames before deployment; never moves.
    Calibrated,
    /// Created at run time for a frame far from every proxy; follows its frames.
    Created,
}

/// One row's ddf proxy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Proxy {
    /// `d^k`: the mean ddf of its frames.
    pub ddf: Ddf,
    /// `r_k`: the spread of its frames (see the module documentation).
    pub radius: f32,
    /// Calibrated or created.
    pub origin: Origin,
    /// Frames it is the mean of: its calibration frames, or for a created proxy every frame
    /// matched to it so far.
    pub frames: u64,
}

impl Proxy {
    /// The calibrated proxy of `ddfs` (one per calibration frame pair): their mean, and as
    /// radius the largest distance of one to the mean (floored at 1 % of the mean's norm).
    pub fn calibrate(ddfs: &[Ddf]) -> Result<Proxy, TtaError> {
        if ddfs.is_empty() {
            return Err(TtaError::Arg(
                "a proxy needs at least one calibration frame pair".into(),
            ));
        }
        let mut mean = [0.0; DDF_LEN];
        for (i, m) in mean.iter_mut().enumerate() {
            *m = (ddfs.iter().map(|d| d[i] as f64).sum::<f64>() / ddfs.len() as f64) as f32;
        }
        Ok(Proxy {
            ddf: mean,
            radius: radius(None, ddfs, &mean),
            origin: Origin::Calibrated,
            frames: ddfs.len() as u64,
        })
    }
}

/// The largest distance of `ddfs` to their `mean` under `w`, floored at 1 % of the mean's
/// norm under it.
fn radius(w: Option<&Whitening>, ddfs: &[Ddf], mean: &Ddf) -> f32 {
    let spread = ddfs
        .iter()
        .map(|d| metric_distance(w, d, mean))
        .fold(0.0f32, f32::max);
    spread.max(0.01 * metric_distance(w, mean, &[0.0; DDF_LEN]))
}

/// `||W (a - b)||`, or the Euclidean distance without `W`.
fn metric_distance(w: Option<&Whitening>, a: &Ddf, b: &Ddf) -> f32 {
    let Some(w) = w else {
        return distance(a, b);
    };
    let x: [f64; DDF_LEN] = std::array::from_fn(|i| a[i] as f64 - b[i] as f64);
    let mut sum = 0.0;
    for (i, row) in w.chunks_exact(DDF_LEN).enumerate() {
        // W is lower triangular.
        let y: f64 = row[..=i].iter().zip(&x).map(|(&w, x)| w as f64 * x).sum();
        sum += y * y;
    }
    sum.sqrt() as f32
}

/// The whitening of the pooled within-set covariance of `sets` (each set's ddfs about its own
/// mean), with the [`RIDGE`]. `None` when there are no deviations to pool.
fn whitening(sets: &[&[Ddf]]) -> Option<Whitening> {
    let n = DDF_LEN;
    let mut c = vec![0.0f64; n * n];
    let mut dof = 0usize;
    for set in sets.iter().filter(|s| s.len() > 1) {
        let mean: [f64; DDF_LEN] = std::array::from_fn(|i| {
            set.iter().map(|d| d[i] as f64).sum::<f64>() / set.len() as f64
        });
        for d in set.iter() {
            let x: [f64; DDF_LEN] = std::array::from_fn(|i| d[i] as f64 - mean[i]);
            for i in 0..n {
                for j in 0..=i {
                    c[i * n + j] += x[i] * x[j];
                }
            }
        }
        dof += set.len() - 1;
    }
    if dof == 0 {
        return None;
    }
    let trace: f64 = (0..n).map(|i| c[i * n + i]).sum::<f64>() / dof as f64;
    let ridge = RIDGE * trace / n as f64;
    if !(ridge.is_finite() && ridge > 0.0) {
        return None;
    }
    for i in 0..n {
        for j in 0..=i {
            c[i * n + j] /= dof as f64;
        }
        c[i * n + i] += ridge;
    }
    // Cholesky C = L L^T (lower triangle of c), then W = L^-1 by forward substitution.
    let mut l = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            if i == j {
                let v = c[i * n + i] - s;
                // Not positive (or NaN): no covariance to whiten with.
                if v.is_nan() || v <= 0.0 {
                    return None;
                }
                l[i * n + i] = v.sqrt();
            } else {
                l[i * n + j] = (c[i * n + j] - s) / l[j * n + j];
            }
        }
    }
    let mut w = vec![0.0f64; n * n];
    for col in 0..n {
        for i in col..n {
            let s: f64 = (col..i).map(|k| l[i * n + k] * w[k * n + col]).sum();
            let e = if i == col { 1.0 } else { 0.0 };
            w[i * n + col] = (e - s) / l[i * n + i];
        }
    }
    let mut out = Box::new([0.0f32; DDF_LEN * DDF_LEN]);
    for (o, v) in out.iter_mut().zip(&w) {
        *o = *v as f32;
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Open-set domain creation: off unless given.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct OpenSet {
    /// A frame is novel when its distance to every proxy `k` exceeds `factor x r_k`.
    pub factor: f32,
    /// At most this many rows are created.
    pub max_created: usize,
}

impl OpenSet {
    /// Novel beyond `factor x r_k`, at most `max_created` rows.
    pub fn new(factor: f32, max_created: usize) -> Self {
        OpenSet {
            factor,
            max_created,
        }
    }
}

impl Default for OpenSet {
    /// `factor` 3, `max_created` 4.
    fn default() -> Self {
        OpenSet {
            factor: 3.0,
            max_created: 4,
        }
    }
}

/// The outcome of matching one frame's ddf.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    /// The matched row (0: the source, in-distribution).
    pub k: usize,
    /// `||ddf - d^k||_2` to the proxy as it was before this frame.
    pub distance: f32,
    /// Whether row `k` was created for this frame (its dictionary row must be added).
    pub created: bool,
}

/// The proxies, one per dictionary row, in row order, and how ddfs are compared. Two are
/// equal when their proxies and metric are (the calibration frames kept for re-pooling are
/// not compared: a restored dictionary has none).
#[derive(Clone, Debug, Default)]
pub struct Domains {
    proxies: Vec<Proxy>,
    metric: Metric,
    /// Each calibrated proxy's calibration ddfs (by index; empty for created or restored ones).
    calibration: Vec<Vec<Ddf>>,
    /// With [`Metric::Whitened`], once calibration frames give a covariance.
    whiten: Option<Whitening>,
}

impl PartialEq for Domains {
    fn eq(&self, o: &Self) -> bool {
        self.proxies == o.proxies && self.metric == o.metric && self.whiten == o.whiten
    }
}

impl Domains {
    /// No proxies, [`Metric::Whitened`].
    pub fn new() -> Self {
        Self::default()
    }

    /// No proxies, ddfs compared by `metric`.
    pub fn with_metric(metric: Metric) -> Self {
        Domains {
            metric,
            ..Self::default()
        }
    }

    /// How ddfs are compared.
    pub fn metric(&self) -> Metric {
        self.metric
    }

    /// The distance between two ddfs in this matching's metric.
    pub fn distance(&self, a: &Ddf, b: &Ddf) -> f32 {
        metric_distance(self.whiten.as_ref(), a, b)
    }

    /// Sets (or appends, when `k == len`) the calibrated proxy `k` of `ddfs`, one per
    /// calibration frame pair: their mean, and as radius their largest distance to it in
    /// this matching's metric (floored at 1 % of the mean's norm in it). With
    /// [`Metric::Whitened`] the covariance is pooled anew over every calibrated proxy's
    /// frames, and every calibrated radius re-measured in it (a restored dictionary keeps no
    /// calibration frames: a calibration after restoring pools only the frames given since).
    pub fn calibrate(&mut self, k: usize, ddfs: &[Ddf]) -> Result<Proxy, TtaError> {
        if k > self.proxies.len() {
            return Err(TtaError::Arg(format!(
                "proxy {k} of {}: proxies are set in row order",
                self.proxies.len()
            )));
        }
        let p = Proxy::calibrate(ddfs)?;
        self.set(k, p);
        self.calibration.resize(self.proxies.len(), Vec::new());
        self.calibration[k] = ddfs.to_vec();
        if self.metric == Metric::Whitened {
            let sets: Vec<&[Ddf]> = self.calibration.iter().map(Vec::as_slice).collect();
            self.whiten = whitening(&sets);
        }
        let w = self.whiten.as_ref();
        for (p, cal) in self.proxies.iter_mut().zip(&self.calibration) {
            if !cal.is_empty() {
                p.radius = radius(w, cal, &p.ddf);
            }
        }
        Ok(self.proxies[k])
    }

    /// The whitening matrix (row-major, lower triangular), when matching whitened.
    pub(crate) fn whitening(&self) -> Option<&Whitening> {
        self.whiten.as_ref()
    }

    /// Restores a saved whitening (and with it [`Metric::Whitened`]; `None`: Euclidean).
    pub(crate) fn set_whitening(&mut self, w: Option<Whitening>) {
        self.metric = match w {
            Some(_) => Metric::Whitened,
            None => Metric::Euclidean,
        };
        self.whiten = w;
    }

    /// The proxies, row order.
    pub fn proxies(&self) -> &[Proxy] {
        &self.proxies
    }

    /// Proxies created at run time so far.
    pub fn created(&self) -> usize {
        self.proxies
            .iter()
            .filter(|p| p.origin == Origin::Created)
            .count()
    }

    /// Appends `p` and returns its index. (An [`crate::Odometry`] keeps one proxy per
    /// dictionary row itself; this is for using the matching on its own.)
    pub fn push(&mut self, p: Proxy) -> usize {
        self.proxies.push(p);
        self.proxies.len() - 1
    }

    /// Sets proxy `k`, or appends it when `k == len`.
    pub(crate) fn set(&mut self, k: usize, p: Proxy) {
        if k == self.proxies.len() {
            self.proxies.push(p);
        } else {
            self.proxies[k] = p;
        }
    }

    /// The nearest proxy to `d` and its distance (`None` without proxies); ties go to the
    /// lower index.
    pub fn nearest(&self, d: &Ddf) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f32)> = None;
        for (k, p) in self.proxies.iter().enumerate() {
            let dist = self.distance(d, &p.ddf);
            if best.is_none_or(|(_, b)| dist < b) {
                best = Some((k, dist));
            }
        }
        best
    }

    /// Whether `d` is farther than `factor x r_k` from every proxy `k`.
    pub fn is_novel(&self, d: &Ddf, factor: f32) -> bool {
        self.proxies
            .iter()
            .all(|p| self.distance(d, &p.ddf) > factor * p.radius)
    }

    /// Matches `d`: the nearest proxy, or with `open_set` a new proxy when `d` is novel and the
    /// cap allows (the caller adds its row). A created proxy matched by `d` moves to the running
    /// mean of its frames; calibrated ones never move. Errors without proxies.
    pub fn observe(&mut self, d: &Ddf, open_set: Option<OpenSet>) -> Result<Match, TtaError> {
        let (k, dist) = self.nearest(d).ok_or(TtaError::NotCalibrated)?;
        if let Some(o) = open_set {
            if self.created() < o.max_created && self.is_novel(d, o.factor) {
                let (sum, n) = self
                    .proxies
                    .iter()
                    .filter(|p| p.origin == Origin::Calibrated)
                    .fold((0.0f32, 0usize), |(s, n), p| (s + p.radius, n + 1));
                let radius = sum / n.max(1) as f32;
                self.proxies.push(Proxy {
                    ddf: *d,
                    radius,
                    origin: Origin::Created,
                    frames: 1,
                });
                return Ok(Match {
                    k: self.proxies.len() - 1,
                    distance: dist,
                    created: true,
                });
            }
        }
        let p = &mut self.proxies[k];
        if p.origin == Origin::Created {
            p.frames += 1;
            let n = p.frames as f64;
            for (m, &x) in p.ddf.iter_mut().zip(d) {
                *m = (*m as f64 + (x as f64 - *m as f64) / n) as f32;
            }
        }
        Ok(Match {
            k,
            distance: dist,
            created: false,
        })
    }
}
