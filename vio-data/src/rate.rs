//! Sensor rates: what the network assumes, and how other rates are brought to it.
//!
//! # Camera rate
//!
//! The network was trained on frame pairs 0.1 s apart (KITTI's 10 Hz,
//! [`NETWORK_FRAME_INTERVAL`]): its visual branch reads the motion between two frames as the
//! motion of about that interval. A faster camera (20, 30, 60 Hz) is therefore subsampled to
//! one frame every 0.1 s by a [`FrameDecimator`], which keeps the frames nearest to a grid of
//! 0.1 s steps from the first frame's stamp; the others are dropped before they reach the
//! network. At a rate that does not divide 10 Hz the kept pairs are within half a camera
//! period of 0.1 s apart (25 Hz: 0.08 and 0.12 s). A camera at 10 Hz or slower keeps every
//! frame; the network then sees longer intervals than it was trained on, and its estimates
//! degrade with them.
//!
//! # IMU rate
//!
//! No resampling step is needed for the IMU: the streaming odometry (`Odometry::push_imu` in
//! `ulvio-tta`) takes samples at any rate, in time order, and interpolates each frame
//! interval onto the network's 11 samples (10 steps, both ends included) linearly between
//! the two samples around each time. A 200 or 400 Hz IMU works as it comes; note that this
//! reads point values, not averages, so vibration above the network's 50 Hz (half its
//! 100 Hz window) is not filtered out. An IMU slower than 100 Hz is interpolated between
//! its samples, and the samples must reach from each interval's start to its end.

/// Seconds between the frames of a pair in training (KITTI's 10 Hz).
pub const NETWORK_FRAME_INTERVAL: f64 = 0.1;

/// A frame stamp a [`FrameDecimator`] cannot place.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StampError {
    /// A stamp that is not finite, or not after the previous one.
    #[error("frame stamp {time} s after {previous:?} s: stamps must be finite and increasing")]
    Order {
        /// The previous stamp, if any.
        previous: Option<f64>,
        /// The offending stamp.
        time: f64,
    },
    /// An interval that is not finite and positive.
    #[error("a frame interval of {0} s: it must be finite and positive")]
    Interval(f64),
}

/// Picks, from a stream of frame stamps, the frames nearest to a grid of fixed steps
/// (0.1 s for the network) starting at the first frame's stamp.
///
/// Each stamp is decided as it comes, without waiting for the next: a frame is kept when it
/// lies at or after the next grid time less half the camera's period, that is when the next
/// frame (expected one period later) would be farther from the grid time. The period is the
/// last frame interval, except that an interval more than 1.5 times the period before (a
/// dropped frame) raises it by 1.5 times only. With regular stamps this keeps exactly the
/// nearest frame to each grid time (the earlier of two equally near); jitter moves the
/// choice by at most one frame, and a grid time in a gap of dropped frames is skipped. The
/// grid is anchored at the first frame, so kept frames do not drift from it.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameDecimator {
    interval: f64,
    /// The first stamp (the grid's origin) and the previous one.
    first: Option<f64>,
    previous: Option<f64>,
    /// The camera's period as estimated so far.
    period: Option<f64>,
    /// Index of the next grid time to serve: `first + next * interval`.
    next: u64,
}

impl FrameDecimator {
    /// A decimator onto steps of `interval` seconds (finite and positive).
    pub fn new(interval: f64) -> Result<FrameDecimator, StampError> {
        if !(interval.is_finite() && interval > 0.0) {
            return Err(StampError::Interval(interval));
        }
        Ok(FrameDecimator {
            interval,
            first: None,
            previous: None,
            period: None,
            next: 0,
        })
    }

    /// A decimator onto the network's [`NETWORK_FRAME_INTERVAL`].
    pub fn network() -> FrameDecimator {
        FrameDecimator {
            interval: NETWORK_FRAME_INTERVAL,
            first: None,
            previous: None,
            period: None,
            next: 0,
        }
    }

    /// The grid step, seconds.
    pub fn interval(&self) -> f64 {
        self.interval
    }

    /// Forgets the stream: the next stamp starts a new grid.
    pub fn reset(&mut self) {
        self.first = None;
        self.previous = None;
        self.period = None;
        self.next = 0;
    }

    /// Whether the frame stamped `time` is kept. Errors, changing nothing, for a stamp that
    /// is not finite or not after the previous one.
    pub fn push(&mut self, time: f64) -> Result<bool, StampError> {
        if !time.is_finite() || self.previous.is_some_and(|p| time <= p) {
            return Err(StampError::Order {
                previous: self.previous,
                time,
            });
        }
        let (Some(first), Some(previous)) = (self.first, self.previous) else {
            self.first = Some(time);
            self.previous = Some(time);
            self.next = 1;
            return Ok(true);
        };
        let dt = time - previous;
        let period = match self.period {
            Some(p) if dt > 1.5 * p => 1.5 * p,
            _ => dt,
        };
        self.period = Some(period);
        self.previous = Some(time);
        let half = 0.5 * period;
        let grid = |k: u64| first + k as f64 * self.interval;
        if time < grid(self.next) - half {
            return Ok(false);
        }
        // Kept for the next grid time, and for every later one it is nearer to than the next
        // frame is.
        self.next += 1;
        while grid(self.next) < time + half {
            self.next += 1;
        }
        Ok(true)
    }
}

/// The indices of the frames a [`FrameDecimator`] of `interval` keeps from `stamps`.
pub fn decimate(stamps: &[f64], interval: f64) -> Result<Vec<usize>, StampError> {
    let mut d = FrameDecimator::new(interval)?;
    let mut kept = Vec::new();
    for (i, &t) in stamps.iter().enumerate() {
        if d.push(t)? {
            kept.push(i);
        }
    }
    Ok(kept)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamps(hz: f64, n: usize, t0: f64) -> Vec<f64> {
        (0..n).map(|i| t0 + i as f64 / hz).collect()
    }

    #[test]
    fn regular_cameras() {
        // 30 Hz: every third frame, exactly the frames on the grid.
        let k = decimate(&stamps(30.0, 31, 1.7e9), 0.1).unwrap();
        assert_eq!(k, (0..=30).step_by(3).collect::<Vec<_>>());
        // 20 Hz: every second.
        let k = decimate(&stamps(20.0, 21, 0.0), 0.1).unwrap();
        assert_eq!(k, (0..=20).step_by(2).collect::<Vec<_>>());
        // 10 Hz and 5 Hz: every frame.
        assert_eq!(
            decimate(&stamps(10.0, 8, 3.0), 0.1).unwrap(),
            (0..8).collect::<Vec<_>>()
        );
        assert_eq!(
            decimate(&stamps(5.0, 8, 3.0), 0.1).unwrap(),
            (0..8).collect::<Vec<_>>()
        );
        // 25 Hz: one frame for each of the grid times 0, 0.1, .., 0.4, within half a period
        // (0.08 and 0.12 are equally near 0.1).
        let t = stamps(25.0, 11, 0.0);
        let k = decimate(&t, 0.1).unwrap();
        assert_eq!(k.len(), 5, "{k:?}");
        for (n, i) in k.into_iter().enumerate() {
            assert!(
                (t[i] - n as f64 * 0.1).abs() <= 0.02 + 1e-9,
                "{k:?}",
                k = t[i]
            );
        }
    }

    #[test]
    fn each_kept_frame_is_the_nearest_to_its_grid_time() {
        // 30 Hz with +-3 ms of jitter: each grid time's nearest frame is kept.
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let t: Vec<f64> = (0..300)
            .map(|i| 100.0 + i as f64 / 30.0 + (rnd() - 0.5) * 0.006)
            .collect();
        let kept = decimate(&t, 0.1).unwrap();
        assert_eq!(kept.len(), 100);
        for (n, g) in (0..100).map(|k| t[0] + k as f64 * 0.1).enumerate() {
            let nearest = (0..t.len())
                .min_by(|&a, &b| (t[a] - g).abs().total_cmp(&(t[b] - g).abs()))
                .unwrap();
            assert_eq!(kept[n], nearest, "grid time {g}");
        }
    }

    #[test]
    fn dropped_frames_and_bad_stamps() {
        // 30 Hz with frames 4..=8 dropped: 0.2 falls in the gap and is skipped; frame 9 (at
        // 0.3) serves 0.3 and frame 12 0.4, as without the gap.
        let t: Vec<f64> = stamps(30.0, 13, 0.0)
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !(4..=8).contains(i))
            .map(|(_, t)| t)
            .collect();
        let kept: Vec<f64> = decimate(&t, 0.1).unwrap().iter().map(|&i| t[i]).collect();
        assert_eq!(kept.len(), 4);
        assert!((kept[1] - 0.1).abs() < 1e-12 && (kept[2] - 0.3).abs() < 1e-12);
        assert!((kept[3] - 0.4).abs() < 1e-12);
        let mut d = FrameDecimator::network();
        assert!(d.push(1.0).unwrap());
        assert!(matches!(d.push(1.0), Err(StampError::Order { .. })));
        assert!(matches!(d.push(f64::NAN), Err(StampError::Order { .. })));
        // The failed pushes changed nothing.
        assert!(!d.push(1.033).unwrap());
        d.reset();
        assert!(d.push(0.5).unwrap());
        assert!(matches!(
            FrameDecimator::new(0.0),
            Err(StampError::Interval(_))
        ));
    }
}
