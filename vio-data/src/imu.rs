//! One IMU reading, the type every source yields and the streaming odometry takes.

use crate::IMU_CH;

/// One IMU reading in the network's body frame.
///
/// `values` are `[ax, ay, az, wx, wy, wz]`: specific force with gravity in m/s^2 (`az` about
/// +9.81 at rest on level ground) and angular rate in rad/s, body frame x forward, y left,
/// z up (spec section 2). A sensor mounted otherwise is rotated into this frame first
/// (the extrinsics of its calibration).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Time in seconds, on the same clock as the frame times.
    pub time: f64,
    /// `[ax, ay, az, wx, wy, wz]`, m/s^2 and rad/s.
    pub values: [f32; IMU_CH],
}

impl ImuSample {
    /// A sample at `time` (s) of `[ax, ay, az, wx, wy, wz]`.
    pub fn new(time: f64, values: [f32; IMU_CH]) -> Self {
        ImuSample { time, values }
    }

    /// A sample at `time` (s) from its two sensors: `accel`, the accelerometer's specific
    /// force with gravity in m/s^2 (`[0, 0, 9.81]` at rest on level ground), and `gyro`, the
    /// angular rate in rad/s.
    pub fn from_parts(time: f64, accel: [f32; 3], gyro: [f32; 3]) -> Self {
        let [ax, ay, az] = accel;
        let [wx, wy, wz] = gyro;
        ImuSample::new(time, [ax, ay, az, wx, wy, wz])
    }

    /// The specific force `[ax, ay, az]`, m/s^2.
    pub fn accel(&self) -> [f32; 3] {
        [self.values[0], self.values[1], self.values[2]]
    }

    /// The angular rate `[wx, wy, wz]`, rad/s.
    pub fn gyro(&self) -> [f32; 3] {
        [self.values[3], self.values[4], self.values[5]]
    }

    /// Whether the time and every value are finite.
    pub fn is_finite(&self) -> bool {
        self.time.is_finite() && self.values.iter().all(|v| v.is_finite())
    }
}
