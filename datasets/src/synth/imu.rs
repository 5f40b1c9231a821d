//! Inertial measurements from a known motion: specific force (with gravity) and angular rate
//! in the IMU body frame, plus a seeded sensor-error model.

use tensor::dropout::SplitMix64;
use vio_data::pose::{mat_vec, transpose, Mat3};

/// Gravity's magnitude in m/s^2. Both synthetic worlds have "down" along world +y.
pub const GRAVITY: f64 = 9.81;

/// The sensor-error model added to true inertial values. Rates are per IMU sample (100 Hz for
/// the street, 200 Hz for the drone: 10 samples per frame interval either way).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuNoise {
    /// White noise of each accelerometer sample, m/s^2 (standard deviation).
    pub accel_sigma: f64,
    /// White noise of each gyroscope sample, rad/s.
    pub gyro_sigma: f64,
    /// Standard deviation of the constant-at-start accelerometer bias, m/s^2.
    pub accel_bias: f64,
    /// Standard deviation of the starting gyroscope bias, rad/s.
    pub gyro_bias: f64,
    /// Random-walk step of the accelerometer bias per sample, m/s^2.
    pub accel_walk: f64,
    /// Random-walk step of the gyroscope bias per sample, rad/s.
    pub gyro_walk: f64,
    /// A ground vehicle's vibration on the move (engine, road), m/s^2 per accelerometer
    /// sample: white noise of `vibration * (1 - exp(-speed / VIBRATION_SPEED))` added to
    /// `accel_sigma`, so that it fades as the vehicle stops. 0: none.
    pub vibration: f64,
    /// The vibration's share on the gyroscope, rad/s per sample at speed.
    pub gyro_vibration: f64,
}

/// The speed (m/s) by which a vehicle's vibration reaches 63 % of its full level.
pub const VIBRATION_SPEED: f64 = 1.5;

impl ImuNoise {
    /// A perfect sensor.
    pub const NONE: ImuNoise = ImuNoise {
        accel_sigma: 0.0,
        gyro_sigma: 0.0,
        accel_bias: 0.0,
        gyro_bias: 0.0,
        accel_walk: 0.0,
        gyro_walk: 0.0,
        vibration: 0.0,
        gyro_vibration: 0.0,
    };

    /// A MEMS-grade unit like KITTI's OXTS or EuRoC's ADIS16448: 0.02 m/s^2 and 0.001 rad/s
    /// white noise, biases starting at N(0, 0.03 m/s^2) and N(0, 2e-4 rad/s) (about 40 deg/h)
    /// and drifting by 1e-4 m/s^2 and 2e-6 rad/s per sample.
    pub const DEFAULT: ImuNoise = ImuNoise {
        accel_sigma: 0.02,
        gyro_sigma: 0.001,
        accel_bias: 0.03,
        gyro_bias: 2e-4,
        accel_walk: 1e-4,
        gyro_walk: 2e-6,
        vibration: 0.0,
        gyro_vibration: 0.0,
    };

    /// A car's unit, as KITTI's OXTS reads in its recordings (100 Hz, 3D spread of each 0.1 s
    /// window about its mean, `docs/adaptation.md`): standing, 0.013 m/s^2 and 8e-4 rad/s
    /// (0.008 m/s^2 a sample and axis); on the move 0.1-0.2 m/s^2 and 0.008 rad/s, the
    /// vibration of 0.09 m/s^2 and 0.0045 rad/s a sample and axis. Biases as [`Self::DEFAULT`].
    pub const CAR: ImuNoise = ImuNoise {
        accel_sigma: 0.008,
        vibration: 0.09,
        gyro_vibration: 0.0045,
        ..ImuNoise::DEFAULT
    };
}

impl Default for ImuNoise {
    fn default() -> Self {
        ImuNoise::DEFAULT
    }
}

/// One true IMU sample `[ax, ay, az, wx, wy, wz]` of a body with orientation `r_wb` (body to
/// world), world acceleration `acc` and body-frame angular rate `w_b`; world gravity is
/// `GRAVITY` along +y.
pub fn sample(r_wb: &Mat3, acc: &[f64; 3], w_b: &[f64; 3]) -> [f64; 6] {
    let f = mat_vec(&transpose(r_wb), &[acc[0], acc[1] - GRAVITY, acc[2]]);
    [f[0], f[1], f[2], w_b[0], w_b[1], w_b[2]]
}

/// Adds the error model to true samples, reproducibly from `seed`; `speed` (m/s, one per
/// sample, or empty for none) sets the vibration's level.
pub fn add_noise(truth: &[[f64; 6]], speed: &[f64], noise: &ImuNoise, seed: u64) -> Vec<[f64; 6]> {
    let mut rng = SplitMix64(seed ^ 0x1a2b_3c4d_5e6f_7788);
    let mut n = move || rng.normal() as f64;
    // The vibration draws from a stream of its own: without it the other draws are as before.
    let mut shake = SplitMix64(seed ^ 0x5a5a_1234_9876_abcd);
    let mut bias = [0.0; 6];
    for (k, b) in bias.iter_mut().enumerate() {
        *b = n()
            * if k < 3 {
                noise.accel_bias
            } else {
                noise.gyro_bias
            };
    }
    truth
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let level = speed
                .get(i)
                .map_or(0.0, |v| 1.0 - (-v.abs() / VIBRATION_SPEED).exp());
            let mut out = [0.0; 6];
            for k in 0..6 {
                let (sig, walk, vib) = if k < 3 {
                    (noise.accel_sigma, noise.accel_walk, noise.vibration)
                } else {
                    (noise.gyro_sigma, noise.gyro_walk, noise.gyro_vibration)
                };
                out[k] = s[k] + bias[k] + sig * n();
                if vib > 0.0 {
                    out[k] += vib * level * shake.normal() as f64;
                }
                bias[k] += walk * n();
            }
            out
        })
        .collect()
}

/// The body-frame angular rate `w` with `R(t + h) = R(t - h) exp([w] 2h)`, from two
/// orientations `2h` apart (the log map of the relative rotation).
pub fn rate_between(r0: &Mat3, r1: &Mat3, two_h: f64) -> [f64; 3] {
    let d = vio_data::pose::mat_mul(&transpose(r0), r1);
    let v = [d[2][1] - d[1][2], d[0][2] - d[2][0], d[1][0] - d[0][1]];
    let s = 0.5 * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let c = 0.5 * (d[0][0] + d[1][1] + d[2][2] - 1.0);
    let th = s.atan2(c);
    let k = if s < 1e-12 { 0.5 } else { 0.5 * th / s };
    [v[0] * k / two_h, v[1] * k / two_h, v[2] * k / two_h]
}

#[cfg(test)]
mod tests {
    use super::*;
    use vio_data::pose::{rot_from_axis_angle, rot_z};

    #[test]
    fn at_rest_level_the_accelerometer_reads_plus_g_up() {
        // Body x forward = world z, y left = world -x, z up = world -y: these are the
        // columns of the body-to-world matrix.
        let r_wb = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]];
        let s = sample(&r_wb, &[0.0; 3], &[0.0; 3]);
        assert!(s[0].abs() < 1e-12 && s[1].abs() < 1e-12 && (s[2] - GRAVITY).abs() < 1e-12);
    }

    #[test]
    fn rate_between_inverts_the_exponential() {
        let w = [0.3, -0.2, 0.5];
        let r0 = rot_z(0.4);
        let r1 = vio_data::pose::mat_mul(
            &r0,
            &rot_from_axis_angle([w[0] * 0.1, w[1] * 0.1, w[2] * 0.1]),
        );
        let got = rate_between(&r0, &r1, 0.1);
        for k in 0..3 {
            assert!((got[k] - w[k]).abs() < 1e-9, "{got:?}");
        }
    }

    #[test]
    fn a_car_shakes_on_the_move_and_not_standing() {
        // The 3D spread of 0.1 s windows (11 samples at 100 Hz) about their mean, as KITTI's
        // OXTS reads: 0.013 m/s^2 standing (drives 05 and 07), 0.1-0.2 m/s^2 at speed.
        let truth = vec![[0.0; 6]; 20001];
        let speed: Vec<f64> = (0..truth.len())
            .map(|i| if i < 10000 { 0.0 } else { 10.0 })
            .collect();
        let out = add_noise(&truth, &speed, &ImuNoise::CAR, 5);
        let spread = |w: &[[f64; 6]], axes: std::ops::Range<usize>| {
            let n = w.len() as f64;
            let mut sq = 0.0;
            for c in axes {
                let m = w.iter().map(|s| s[c]).sum::<f64>() / n;
                sq += w.iter().map(|s| (s[c] - m).powi(2)).sum::<f64>() / n;
            }
            sq.sqrt()
        };
        let median = |from: usize, axes: std::ops::Range<usize>| {
            let mut v: Vec<f64> = (0..900)
                .map(|k| spread(&out[from + 10 * k..][..11], axes.clone()))
                .collect();
            v.sort_by(f64::total_cmp);
            v[450]
        };
        let (still, moving) = (median(0, 0..3), median(10000, 0..3));
        assert!((0.008..0.02).contains(&still), "{still}");
        assert!((0.1..0.2).contains(&moving), "{moving}");
        let (still, moving) = (median(0, 3..6), median(10000, 3..6));
        assert!(
            still < 0.002 && (0.005..0.01).contains(&moving),
            "{still} {moving}"
        );
        // Without the speeds, no vibration: the other draws are as without it.
        let calm = add_noise(&truth, &[], &ImuNoise::CAR, 5);
        let quiet = ImuNoise {
            vibration: 0.0,
            gyro_vibration: 0.0,
            ..ImuNoise::CAR
        };
        assert_eq!(calm, add_noise(&truth, &speed, &quiet, 5));
        assert_eq!(&calm[..10000], &out[..10000]);
    }

    #[test]
    fn noise_statistics_match_the_model() {
        let truth = vec![[0.0; 6]; 20000];
        let noise = ImuNoise {
            accel_bias: 0.0,
            gyro_bias: 0.0,
            accel_walk: 0.0,
            gyro_walk: 0.0,
            ..ImuNoise::DEFAULT
        };
        let out = add_noise(&truth, &[], &noise, 3);
        let sd =
            |k: usize| (out.iter().map(|s| s[k] * s[k]).sum::<f64>() / out.len() as f64).sqrt();
        assert!((sd(0) - 0.02).abs() < 0.001 && (sd(4) - 0.001).abs() < 5e-5);
        assert_eq!(add_noise(&truth, &[], &ImuNoise::NONE, 3), truth);
        assert_eq!(out, add_noise(&truth, &[], &noise, 3));
        assert_ne!(out, add_noise(&truth, &[], &noise, 4));
    }
}
