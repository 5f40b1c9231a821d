//! IMU samples at any rate, resampled onto the network's window: 11 samples spanning a frame
//! interval, endpoints included (sample 0 at the previous frame's time, sample 10 at this
//! frame's), by linear interpolation between the two samples around each time.

use crate::TtaError;
pub use vio_data::ImuSample;
use vio_model::net::{IMU_CH, IMU_LEN};

/// The network's IMU window: `11 x 6`, sample-major, `[ax, ay, az, wx, wy, wz]` each.
pub type ImuWindow = [[f32; IMU_CH]; IMU_LEN];

/// Samples kept from earlier calls followed by a call's new ones, read as one sequence.
#[derive(Clone, Copy)]
pub(crate) struct Seq<'a>(pub &'a [ImuSample], pub &'a [ImuSample]);

impl Seq<'_> {
    fn len(&self) -> usize {
        self.0.len() + self.1.len()
    }

    fn get(&self, i: usize) -> &ImuSample {
        if i < self.0.len() {
            &self.0[i]
        } else {
            &self.1[i - self.0.len()]
        }
    }

    fn first(&self) -> Option<f64> {
        (self.len() > 0).then(|| self.get(0).time)
    }

    fn last(&self) -> Option<f64> {
        (self.len() > 0).then(|| self.get(self.len() - 1).time)
    }

    /// Errors unless the samples span `[t0, t1]`.
    pub(crate) fn check_covers(&self, t0: f64, t1: f64) -> Result<(), TtaError> {
        match (self.first(), self.last()) {
            (Some(a), Some(b)) if a <= t0 && b >= t1 => Ok(()),
            (first, last) => Err(TtaError::ImuCoverage {
                from: t0,
                to: t1,
                first,
                last,
            }),
        }
    }

    /// Errors unless a sample is at or before `t` (the first frame's check: the next interval
    /// starts at `t`).
    pub(crate) fn check_reaches_back(&self, t: f64) -> Result<(), TtaError> {
        match self.first() {
            Some(a) if a <= t => Ok(()),
            first => Err(TtaError::ImuCoverage {
                from: t,
                to: t,
                first,
                last: self.last(),
            }),
        }
    }

    /// The window over `[t0, t1]` (checked to be covered, times increasing).
    pub(crate) fn resample(&self, t0: f64, t1: f64, out: &mut ImuWindow) {
        let mut i = 0;
        for (j, row) in out.iter_mut().enumerate() {
            // The last time is t1 itself, not t0 + 10 (t1 - t0) / 10, which may round past it.
            let t = if j + 1 == IMU_LEN {
                t1
            } else {
                t0 + (t1 - t0) * j as f64 / (IMU_LEN - 1) as f64
            };
            // Advance to the last sample at or before t (times increase, so i only moves on).
            while i + 1 < self.len() && self.get(i + 1).time <= t {
                i += 1;
            }
            let a = self.get(i);
            if a.time == t || i + 1 == self.len() {
                *row = a.values;
                continue;
            }
            let b = self.get(i + 1);
            let w = (t - a.time) / (b.time - a.time);
            for ((o, &x), &y) in row.iter_mut().zip(&a.values).zip(&b.values) {
                *o = (x as f64 + w * (y as f64 - x as f64)) as f32;
            }
        }
    }

    /// Index of the last sample at or before `t` (`None` when every sample is later).
    pub(crate) fn last_at_or_before(&self, t: f64) -> Option<usize> {
        (0..self.len()).rev().find(|&i| self.get(i).time <= t)
    }
}

/// Checks `new` against the time of the sample before it (`after`, if any): every time and
/// value finite, times strictly increasing.
pub(crate) fn check_samples(new: &[ImuSample], after: Option<f64>) -> Result<(), TtaError> {
    let mut prev = after;
    for (index, s) in new.iter().enumerate() {
        if !s.time.is_finite() || s.values.iter().any(|v| !v.is_finite()) {
            return Err(TtaError::NonFiniteImu { index });
        }
        if let Some(p) = prev {
            if s.time <= p {
                return Err(TtaError::ImuOrder {
                    index,
                    previous: p,
                    time: s.time,
                });
            }
        }
        prev = Some(s.time);
    }
    Ok(())
}

/// Resamples `samples` (times strictly increasing, finite) onto the network's window over the
/// frame interval `[t0, t1]`: window sample `j` is at `t0 + j (t1 - t0) / 10`, the linear
/// interpolation of the two samples around that time (a sample exactly there gives its own
/// values). Errors unless `t0 < t1` and the samples reach from `t0` or earlier to `t1` or later.
pub fn resample(
    samples: &[ImuSample],
    t0: f64,
    t1: f64,
    out: &mut ImuWindow,
) -> Result<(), TtaError> {
    if !(t0.is_finite() && t1.is_finite() && t0 < t1) {
        return Err(TtaError::Timestamp {
            previous: Some(t0),
            time: t1,
        });
    }
    check_samples(samples, None)?;
    let s = Seq(samples, &[]);
    s.check_covers(t0, t1)?;
    s.resample(t0, t1, out);
    Ok(())
}

/// The samples a stream keeps: from the last one at or before the latest frame's time on, so
/// that the next interval can be interpolated from its start.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct ImuHistory {
    pub kept: Vec<ImuSample>,
}

impl ImuHistory {
    /// Appends `new` (checked to follow the kept samples), dropping the oldest beyond `cap`.
    pub(crate) fn extend(&mut self, new: &[ImuSample], cap: usize) {
        self.kept.extend_from_slice(new);
        if self.kept.len() > cap {
            let excess = self.kept.len() - cap;
            self.kept.drain(..excess);
        }
    }

    /// Drops the samples before the last one at or before `t`, which the next interval, from
    /// `t` on, does not need.
    pub(crate) fn advance(&mut self, t: f64) {
        let start = Seq(&self.kept, &[]).last_at_or_before(t).unwrap_or(0);
        self.kept.drain(..start);
    }

    /// The time of the latest sample kept.
    pub(crate) fn last_time(&self) -> Option<f64> {
        self.kept.last().map(|s| s.time)
    }
}

/// The window as the network's flat `11 x 6` input.
pub(crate) fn flat(w: &ImuWindow) -> &[f32] {
    w.as_flattened()
}
