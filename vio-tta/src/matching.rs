//! ddf proxies and domain matching (spec section 4), with open-set domains.
//!
//! Each dictionary row `k` has a proxy `d^k`: the mean ddf of a few calibration frame pairs of
//! its domain (default [`CALIBRATION_FRAMES`]), recorded before deployment, clean frames for the
//! source row 0. A frame's domain is `k = argmin_k ||ddf - d^k||_2`; calibrated proxies never
//! move.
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
        let spread = ddfs
            .iter()
            .map(|d| distance(d, &mean))
            .fold(0.0f32, f32::max);
        Ok(Proxy {
            ddf: mean,
            radius: floored_radius(spread, &mean),
            origin: Origin::Calibrated,
            frames: ddfs.len() as u64,
        })
    }
}

fn floored_radius(r: f32, d: &Ddf) -> f32 {
    r.max(0.01 * distance(d, &[0.0; DDF_LEN]))
}

/// Open-set domain creation: off unless given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpenSet {
    /// A frame is novel when its distance to every proxy `k` exceeds `factor x r_k`.
    pub factor: f32,
    /// At most this many rows are created.
    pub max_created: usize,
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

/// The proxies, one per dictionary row, in row order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Domains {
    proxies: Vec<Proxy>,
}

impl Domains {
    /// No proxies.
    pub fn new() -> Self {
        Self::default()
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
            let dist = distance(d, &p.ddf);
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
            .all(|p| distance(d, &p.ddf) > factor * p.radius)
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
