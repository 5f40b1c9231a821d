//! Knobs for studying the adaptation, outside the stable API: each lost on held-out drives
//! where it gained on the training ones (`docs/adaptation.md`), so the defaults leave them
//! off, and they may change or go.
//!
//! - [`DistanceMaps`]: a line per known domain mapping the source row's distances under that
//!   corruption back to clean ones, fitted on calibration pairs corrupted against clean.
//! - [`TurnSpeed`]: the speed a turn shows (`v = a_y / w_z`) as a second measurement of the
//!   speed filter.

use crate::{Odometry, SpeedTeacher, TtaError};

pub use crate::speed::{DistanceMap, TURN_MIN_RATE};

/// Per-domain distance maps for the speed teacher.
pub trait DistanceMaps {
    /// Fits how known domain `k` distorts the source row's distances, for the speed teacher:
    /// over `pairs` of `(shifted, clean, imu)` (a pair of domain `k`, `6 x H x W`; the same
    /// pair before the corruption; its IMU window, `11 x 6` values row-major), the
    /// least-squares line of the fused translation's length on the shifted pair against that
    /// on the clean one (a ratio when the clean distances spread less than
    /// [`crate::MIN_SPREAD`]). No ground truth is needed. On error the map stays as it was.
    /// Needs pairs of one scene in both domains, as a recorded drive corrupted on purpose
    /// gives.
    fn calibrate_distances<I, P, Q, R>(
        &mut self,
        k: usize,
        pairs: I,
    ) -> Result<DistanceMap, TtaError>
    where
        I: IntoIterator<Item = (P, Q, R)>,
        P: AsRef<[f32]>,
        Q: AsRef<[f32]>,
        R: AsRef<[f32]>;

    /// Sets known domain `k`'s distance map to one fitted elsewhere ([`DistanceMap::is_valid`],
    /// `k` a known shifted domain).
    fn set_distance_map(&mut self, k: usize, map: DistanceMap) -> Result<(), TtaError>;

    /// Known domain `k`'s distance map (the identity for the source and a domain never fitted).
    fn distance_map(&self, k: usize) -> DistanceMap;
}

impl DistanceMaps for Odometry {
    fn calibrate_distances<I, P, Q, R>(
        &mut self,
        k: usize,
        pairs: I,
    ) -> Result<DistanceMap, TtaError>
    where
        I: IntoIterator<Item = (P, Q, R)>,
        P: AsRef<[f32]>,
        Q: AsRef<[f32]>,
        R: AsRef<[f32]>,
    {
        self.fit_distance_map(k, pairs)
    }

    fn set_distance_map(&mut self, k: usize, map: DistanceMap) -> Result<(), TtaError> {
        self.put_distance_map(k, map)
    }

    fn distance_map(&self, k: usize) -> DistanceMap {
        self.get_distance_map(k)
    }
}

/// The speed a turn shows, for the speed filter.
pub trait TurnSpeed {
    /// Also take the speed a turn shows, `v = a_y / w_z` (the centripetal specific force over
    /// the yaw rate, both means over the pair), with this error of the lateral force (m/s^2),
    /// on pairs turning faster than [`TURN_MIN_RATE`]; the lateral force the speed does not
    /// explain on the other pairs (a road's camber) is learnt and taken off first. `None`:
    /// distances only (the default).
    fn with_turn_sigma(self, sigma: Option<f64>) -> Self;

    /// The setting of [`TurnSpeed::with_turn_sigma`].
    fn turn_sigma(&self) -> Option<f64>;
}

impl TurnSpeed for SpeedTeacher {
    fn with_turn_sigma(mut self, sigma: Option<f64>) -> Self {
        self.turn_sigma = sigma;
        self
    }

    fn turn_sigma(&self) -> Option<f64> {
        self.turn_sigma
    }
}
