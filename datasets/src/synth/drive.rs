//! Camera trajectories with their IMU: the real KITTI drives, seeded procedural car drives
//! (curves, stops, speed changes, slopes) at 10 Hz, and seeded 6-DoF drone flights at 20 Hz.
//!
//! Synthetic worlds have world `y` pointing down (gravity `+GRAVITY` along y), like the KITTI
//! camera frame. The IMU body frame is x forward, y left, z up; the camera is mounted with
//! body x = camera z, body y = -camera x, body z = -camera y ([`R_BODY_CAM`]).

use super::imu::{self, ImuNoise};
use crate::error::{DataError, Result};
use std::path::Path;
use tensor::dropout::SplitMix64;
use vio_data::extrinsics::R_BODY_CAM;
use vio_data::pose::{mat_mul, mat_vec, rot_x, rot_y, rot_z, transpose, Mat3, Pose};

/// IMU sub-samples per frame interval (spec section 2).
pub const IMU_PER_FRAME: usize = 10;

/// A camera trajectory with times and inertial data.
#[derive(Clone, Debug, PartialEq)]
pub struct Drive {
    /// Frame times in seconds.
    pub times: Vec<f64>,
    /// Camera-to-world poses, one per frame, in the world the scene is built in.
    pub poses: Vec<Pose>,
    /// `10 (N - 1) + 1` IMU rows `[ax, ay, az, wx, wy, wz]`, sample `10 i` at frame `i`.
    pub imu: Vec<[f64; 6]>,
    /// The camera pose in IMU coordinates (maps camera to IMU coordinates): the IMU's world
    /// pose is `poses[i] * camera_in_imu.inverse()`.
    pub camera_in_imu: Pose,
}

impl Drive {
    /// The first `n` frames (and their IMU rows).
    pub fn truncated(mut self, n: usize) -> Drive {
        let n = n.clamp(1, self.poses.len().max(1));
        self.times.truncate(n);
        self.poses.truncate(n);
        self.imu.truncate(IMU_PER_FRAME * (n - 1) + 1);
        self
    }

    /// Checks that the lengths fit together.
    pub fn validate(&self) -> Result<()> {
        let n = self.poses.len();
        if n < 2 || self.times.len() != n || self.imu.len() != IMU_PER_FRAME * (n - 1) + 1 {
            return Err(DataError::Invalid(format!(
                "a drive needs >= 2 frames with as many times and 10 (N - 1) + 1 IMU rows: \
                 {n} poses, {} times, {} IMU rows",
                self.times.len(),
                self.imu.len()
            )));
        }
        Ok(())
    }
}

/// A real KITTI drive: `poses/NN.txt`, `sequences/NN/times.txt` and `imus/NN.mat`
/// (`imu_data_interp`) under `root`.
pub fn kitti_drive(root: &Path, seq: &str) -> Result<Drive> {
    let poses = crate::kitti::read_poses(&root.join(format!("poses/{seq}.txt")))?;
    let times = crate::kitti::read_times(&root.join(format!("sequences/{seq}/times.txt")))?;
    let mat_path = root.join(format!("imus/{seq}.mat"));
    let arrays = crate::mat::read_mat(&mat_path)?;
    let a = arrays
        .iter()
        .find(|a| a.name == "imu_data_interp")
        .ok_or_else(|| DataError::parse(&mat_path, None, "no variable `imu_data_interp`"))?;
    let rows = a.dims.first().copied().unwrap_or(0);
    if a.dims.len() != 2 || a.dims[1] != 6 || a.data.len() != rows * 6 {
        return Err(DataError::parse(
            &mat_path,
            None,
            format!("imu_data_interp is {:?}, want N x 6", a.dims),
        ));
    }
    let imu = (0..rows)
        .map(|r| std::array::from_fn(|c| a.data[c * rows + r]))
        .collect();
    let d = Drive {
        times,
        poses,
        imu,
        camera_in_imu: Pose {
            r: R_BODY_CAM,
            t: [0.0; 3],
        },
    };
    d.validate()
        .map_err(|e| DataError::Invalid(format!("KITTI {seq} under {}: {e}", root.display())))?;
    Ok(d)
}

/// A scalar that moves between knot values with a quintic smoothstep (continuous value, rate
/// and acceleration): `(time, value)` knots in increasing time, constant outside.
#[derive(Clone, Debug, Default)]
struct Profile(Vec<(f64, f64)>);

impl Profile {
    fn push(&mut self, t: f64, v: f64) {
        self.0.push((t, v));
    }
    fn last(&self) -> (f64, f64) {
        *self.0.last().unwrap_or(&(0.0, 0.0))
    }
    /// Value and time derivative at `t`.
    fn eval(&self, t: f64) -> (f64, f64) {
        let k = &self.0;
        if k.is_empty() {
            return (0.0, 0.0);
        }
        if t <= k[0].0 {
            return (k[0].1, 0.0);
        }
        let i = k.partition_point(|p| p.0 <= t);
        if i >= k.len() {
            return (k[k.len() - 1].1, 0.0);
        }
        let ((t0, v0), (t1, v1)) = (k[i - 1], k[i]);
        let dt = t1 - t0;
        if dt <= 0.0 {
            return (v1, 0.0);
        }
        let x = (t - t0) / dt;
        let s = x * x * x * (x * (x * 6.0 - 15.0) + 10.0);
        let ds = 30.0 * x * x * (x - 1.0) * (x - 1.0);
        (v0 + (v1 - v0) * s, (v1 - v0) * ds / dt)
    }
}

/// A sum of sinusoids `a sin(w t + p)`, with its derivative.
#[derive(Clone, Debug, Default)]
struct Wiggle(Vec<[f64; 3]>);

impl Wiggle {
    fn random(rng: &mut SplitMix64, n: usize, amp: f64, wmin: f64, wmax: f64) -> Wiggle {
        Wiggle(
            (0..n)
                .map(|_| {
                    let u = |r: &mut SplitMix64| r.uniform() as f64;
                    [
                        amp * (0.5 + 0.5 * u(rng)) / n as f64,
                        wmin + (wmax - wmin) * u(rng),
                        std::f64::consts::TAU * u(rng),
                    ]
                })
                .collect(),
        )
    }
    fn eval(&self, t: f64) -> (f64, f64, f64) {
        self.0
            .iter()
            .fold((0.0, 0.0, 0.0), |(v, d, dd), [a, w, p]| {
                let (s, c) = (w * t + p).sin_cos();
                (v + a * s, d + a * w * c, dd - a * w * w * s)
            })
    }
}

/// The control inputs of a car: speed, curvature, road slope, body pitch and roll wobble.
struct CarControls {
    speed: Profile,
    curvature: Profile,
    slope: Profile,
    pitch: Wiggle,
    roll: Wiggle,
    /// Speed is scaled by `1 / (1 + c k^2)` so tight curves are taken slowly.
    curve_slowdown: f64,
}

impl CarControls {
    /// `(v, dv/dt, kappa, theta_path, dtheta_path/dt)` at `t`.
    fn at(&self, t: f64) -> (f64, f64, f64, f64, f64) {
        let (vp, dvp) = self.speed.eval(t);
        let (k, dk) = self.curvature.eval(t);
        let m = 1.0 / (1.0 + self.curve_slowdown * k * k);
        let dm = -2.0 * self.curve_slowdown * k * dk * m * m;
        let (th, dth) = self.slope.eval(t);
        (vp * m, dvp * m + vp * dm, k, th, dth)
    }
}

fn forward(psi: f64, th: f64) -> [f64; 3] {
    let (sp, cp) = psi.sin_cos();
    let (st, ct) = th.sin_cos();
    [sp * ct, -st, cp * ct]
}

/// Integrates the car (RK4, 1 ms steps) and samples frames every 0.1 s and the IMU every
/// 0.01 s, with the analytic acceleration and angular rate of the model.
fn integrate_car(c: &CarControls, frames: usize, noise: &ImuNoise, seed: u64) -> Drive {
    const H: f64 = 1e-3;
    const STEPS_PER_IMU: usize = 10;
    let deriv = |t: f64, s: &[f64; 4]| -> [f64; 4] {
        let (v, _, k, th, _) = c.at(t);
        let f = forward(s[0], th);
        [v * k, v * f[0], v * f[1], v * f[2]]
    };
    let n_imu = IMU_PER_FRAME * (frames.max(1) - 1) + 1;
    let mut state = [0.0f64; 4];
    let mut times = Vec::with_capacity(frames);
    let mut poses = Vec::with_capacity(frames);
    let mut truth = Vec::with_capacity(n_imu);
    let mut speed = Vec::with_capacity(n_imu);
    for k in 0..n_imu {
        let t = (k * STEPS_PER_IMU) as f64 * H;
        let (v, dv, kap, th, dth) = c.at(t);
        speed.push(v);
        let psi = state[0];
        let (thb, dthb, _) = c.pitch.eval(t);
        let (phi, dphi, _) = c.roll.eval(t);
        let a_ = rot_y(psi);
        let b_ = rot_x(th + thb);
        let r = mat_mul(&a_, &mat_mul(&b_, &rot_z(phi)));
        // Acceleration: d/dt (v fwd) with fwd depending on heading and path slope.
        let f = forward(psi, th);
        let (sp, cp) = psi.sin_cos();
        let (st, ct) = th.sin_cos();
        let dpsi = v * kap;
        let dfwd = [
            cp * ct * dpsi - sp * st * dth,
            -ct * dth,
            -sp * ct * dpsi - cp * st * dth,
        ];
        let acc = std::array::from_fn(|i| dv * f[i] + v * dfwd[i]);
        // World angular velocity of Ry(psi) Rx(theta) Rz(phi), then in camera coordinates.
        let ex = mat_vec(&a_, &[1.0, 0.0, 0.0]);
        let ez = mat_vec(&mat_mul(&a_, &b_), &[0.0, 0.0, 1.0]);
        let dth_b = dth + dthb;
        let w_w: [f64; 3] =
            std::array::from_fn(|i| dpsi * [0.0, 1.0, 0.0][i] + dth_b * ex[i] + dphi * ez[i]);
        let w_c = mat_vec(&transpose(&r), &w_w);
        let r_wb = mat_mul(&r, &transpose(&R_BODY_CAM));
        truth.push(imu::sample(&r_wb, &acc, &mat_vec(&R_BODY_CAM, &w_c)));
        if k % IMU_PER_FRAME == 0 {
            times.push(t);
            poses.push(Pose {
                r,
                t: [state[1], state[2], state[3]],
            });
        }
        if k + 1 == n_imu {
            break;
        }
        for j in 0..STEPS_PER_IMU {
            let t0 = t + j as f64 * H;
            let k1 = deriv(t0, &state);
            let s2 = std::array::from_fn(|i| state[i] + 0.5 * H * k1[i]);
            let k2 = deriv(t0 + 0.5 * H, &s2);
            let s3 = std::array::from_fn(|i| state[i] + 0.5 * H * k2[i]);
            let k3 = deriv(t0 + 0.5 * H, &s3);
            let s4 = std::array::from_fn(|i| state[i] + H * k3[i]);
            let k4 = deriv(t0 + H, &s4);
            for i in 0..4 {
                state[i] += H / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    Drive {
        times,
        poses,
        imu: imu::add_noise(&truth, &speed, noise, seed),
        camera_in_imu: Pose {
            r: R_BODY_CAM,
            t: [0.0; 3],
        },
    }
}

/// A seeded procedural car drive of `frames` frames at 10 Hz: cruising at 4-14 m/s, speed
/// changes, full stops, left and right curves of 15-150 m radius (taken slower when tight),
/// slopes up to 4 degrees, and a little body pitch and roll. Starts at the world origin
/// looking along +z, level.
pub fn street_drive(seed: u64, frames: usize, noise: &ImuNoise) -> Drive {
    let mut rng = SplitMix64(seed.wrapping_mul(0x9e37_79b9).wrapping_add(11));
    let mut u = move |a: f64, b: f64| a + (b - a) * rng.uniform() as f64;
    let total = frames as f64 * 0.1 + 10.0;
    let mut speed = Profile::default();
    speed.push(0.0, u(5.0, 12.0));
    while speed.last().0 < total {
        let (t, v) = speed.last();
        let hold = t + u(3.0, 14.0);
        speed.push(hold, v);
        if u(0.0, 1.0) < 0.25 {
            speed.push(hold + u(3.0, 6.0), 0.0);
            let rest = speed.last().0 + u(1.0, 5.0);
            speed.push(rest, 0.0);
            speed.push(rest + u(4.0, 8.0), u(5.0, 13.0));
        } else {
            speed.push(hold + u(3.0, 7.0), u(4.0, 14.0));
        }
    }
    let mut curvature = Profile::default();
    curvature.push(0.0, 0.0);
    while curvature.last().0 < total {
        let t = curvature.last().0 + u(3.0, 12.0);
        curvature.push(t, 0.0);
        let tight = u(0.0, 1.0) < 0.4;
        let radius = if tight { u(15.0, 30.0) } else { u(40.0, 150.0) };
        let k = if u(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 } / radius;
        let ramp = u(1.0, 3.0);
        let turn = if tight { u(1.2, 1.7) } else { u(0.2, 0.8) };
        let v_est = 9.0 / (1.0 + 420.0 * k * k);
        let hold = (turn / (v_est * k.abs()) - ramp).max(0.5);
        curvature.push(t + ramp, k);
        curvature.push(t + ramp + hold, k);
        curvature.push(t + 2.0 * ramp + hold, 0.0);
    }
    let mut slope = Profile::default();
    slope.push(0.0, 0.0);
    while slope.last().0 < total {
        let t = slope.last().0 + u(5.0, 20.0);
        slope.push(t, slope.last().1);
        slope.push(t + u(4.0, 10.0), u(-4.0, 4.0).to_radians());
    }
    let mut rng2 = SplitMix64(seed ^ 0x5151);
    let controls = CarControls {
        speed,
        curvature,
        slope,
        pitch: Wiggle::random(&mut rng2, 3, 0.3f64.to_radians(), 0.8, 6.0),
        roll: Wiggle::random(&mut rng2, 3, 0.3f64.to_radians(), 0.5, 4.0),
        curve_slowdown: 420.0,
    };
    integrate_car(&controls, frames, noise, seed)
}

/// A seeded closed loop: `laps` laps around a square with rounded corners at constant speed,
/// each lap exactly 48 s (480 frames), so frames 480 apart share the same pose.
pub fn loop_drive(seed: u64, laps: usize, noise: &ImuNoise) -> Drive {
    let mut rng = SplitMix64(seed.wrapping_add(0x100f));
    let v = 7.0 + 3.0 * rng.uniform() as f64;
    let k = 1.0 / (18.0 + 10.0 * rng.uniform() as f64);
    let ramp = 2.0;
    let lap = 48.0;
    // Turning pi/2 takes v k (hold + ramp) = pi/2; the straights fill the rest of the lap.
    let turn = std::f64::consts::FRAC_PI_2 / (v * k);
    let straight = lap / 4.0 - turn - ramp;
    let mut curvature = Profile::default();
    curvature.push(0.0, 0.0);
    let mut t = 0.0;
    for _ in 0..4 * laps {
        t += straight;
        curvature.push(t, 0.0);
        curvature.push(t + ramp, k);
        curvature.push(t + turn, k);
        curvature.push(t + turn + ramp, 0.0);
        t += turn + ramp;
    }
    let mut speed = Profile::default();
    speed.push(0.0, v);
    let controls = CarControls {
        speed,
        curvature,
        slope: Profile::default(),
        pitch: Wiggle::default(),
        roll: Wiggle::default(),
        curve_slowdown: 0.0,
    };
    integrate_car(&controls, 480 * laps + 1, noise, seed)
}

/// The drone world's room interior (world y down): x and z within +-`ROOM_HALF[0|2]`, floor
/// at y = 0, ceiling at y = -`ROOM_HALF[1]` * 2.
pub const ROOM_HALF: [f64; 3] = [6.0, 2.0, 5.0];

/// Where the drone's camera sits in its IMU frame: 6 cm forward, 2 cm left, 1 cm below.
pub const DRONE_CAMERA_OFFSET: [f64; 3] = [0.06, 0.02, -0.01];

/// The drone's pose (IMU body to world) and world acceleration at `t`.
struct Flight {
    pos: [Wiggle; 3],
    centre: [f64; 3],
    yaw: Wiggle,
    yaw0: f64,
}

impl Flight {
    fn body(&self, t: f64) -> (Mat3, [f64; 3], [f64; 3]) {
        let mut p = [0.0; 3];
        let mut a = [0.0; 3];
        for i in 0..3 {
            let (v, _, dd) = self.pos[i].eval(t);
            p[i] = self.centre[i] + v;
            a[i] = dd;
        }
        // Thrust points along the specific force: body z = normalise(a - g), g = +y.
        let f = [a[0], a[1] - imu::GRAVITY, a[2]];
        let nf = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        let bz = [f[0] / nf, f[1] / nf, f[2] / nf];
        let psi = self.yaw0 + self.yaw.eval(t).0;
        let h = [psi.sin(), 0.0, psi.cos()];
        let d = h[0] * bz[0] + h[1] * bz[1] + h[2] * bz[2];
        let bx = [h[0] - d * bz[0], h[1] - d * bz[1], h[2] - d * bz[2]];
        let nx = (bx[0] * bx[0] + bx[1] * bx[1] + bx[2] * bx[2]).sqrt();
        let bx = [bx[0] / nx, bx[1] / nx, bx[2] / nx];
        let by = [
            bz[1] * bx[2] - bz[2] * bx[1],
            bz[2] * bx[0] - bz[0] * bx[2],
            bz[0] * bx[1] - bz[1] * bx[0],
        ];
        let r = [
            [bx[0], by[0], bz[0]],
            [bx[1], by[1], bz[1]],
            [bx[2], by[2], bz[2]],
        ];
        (r, p, a)
    }
}

/// A seeded 6-DoF drone flight of `frames` frames at 20 Hz inside the room: smooth
/// wandering at up to about 2 m/s, yaw sweeps, and the tilt a quadrotor needs for its
/// acceleration. The camera looks along body x, offset by [`DRONE_CAMERA_OFFSET`].
pub fn drone_flight(seed: u64, frames: usize, noise: &ImuNoise) -> Drive {
    let mut rng = SplitMix64(seed.wrapping_mul(31).wrapping_add(0xd0e));
    let pos = [
        Wiggle::random(&mut rng, 3, ROOM_HALF[0] - 2.2, 0.15, 0.7),
        Wiggle::random(&mut rng, 2, 0.5, 0.2, 0.8),
        Wiggle::random(&mut rng, 3, ROOM_HALF[2] - 2.2, 0.15, 0.7),
    ];
    let yaw = Wiggle::random(&mut rng, 3, 2.5, 0.05, 0.5);
    let flight = Flight {
        pos,
        centre: [0.0, -ROOM_HALF[1] - 0.2, 0.0],
        yaw,
        yaw0: std::f64::consts::TAU * rng.uniform() as f64,
    };
    let r_ic = R_BODY_CAM;
    let cam = Pose {
        r: r_ic,
        t: DRONE_CAMERA_OFFSET,
    };
    let dt = 0.05 / IMU_PER_FRAME as f64;
    let n_imu = IMU_PER_FRAME * (frames.max(1) - 1) + 1;
    let mut truth = Vec::with_capacity(n_imu);
    let (mut times, mut poses) = (Vec::new(), Vec::new());
    const H: f64 = 1e-4;
    for k in 0..n_imu {
        let t = k as f64 * dt;
        let (r, p, a) = flight.body(t);
        let w = imu::rate_between(&flight.body(t - H).0, &flight.body(t + H).0, 2.0 * H);
        truth.push(imu::sample(&r, &a, &w));
        if k % IMU_PER_FRAME == 0 {
            times.push(t);
            poses.push(Pose { r, t: p }.compose(&cam));
        }
    }
    Drive {
        times,
        poses,
        imu: imu::add_noise(&truth, &[], noise, seed),
        camera_in_imu: cam,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_is_smooth_and_hits_knots() {
        let mut p = Profile::default();
        p.push(0.0, 1.0);
        p.push(2.0, 3.0);
        assert_eq!(p.eval(-1.0), (1.0, 0.0));
        assert_eq!(p.eval(5.0), (3.0, 0.0));
        let (v, d) = p.eval(1.0);
        assert!((v - 2.0).abs() < 1e-12);
        // The derivative matches a finite difference.
        let fd = (p.eval(1.0 + 1e-6).0 - p.eval(1.0 - 1e-6).0) / 2e-6;
        assert!((d - fd).abs() < 1e-6);
    }

    #[test]
    fn drives_have_the_spec_lengths_and_start_level() {
        let d = street_drive(1, 50, &ImuNoise::NONE);
        d.validate().unwrap();
        assert_eq!(d.poses.len(), 50);
        assert!((d.times[10] - 1.0).abs() < 1e-12);
        assert!((d.poses[0].t[0]).abs() < 1e-12);
        // At the start the car is level: the accelerometer's z reads about g.
        assert!((d.imu[0][2] - imu::GRAVITY).abs() < 0.5, "{:?}", d.imu[0]);
        let f = drone_flight(1, 30, &ImuNoise::NONE);
        f.validate().unwrap();
        assert!((f.times[1] - 0.05).abs() < 1e-12);
    }

    #[test]
    fn loop_drive_closes() {
        let d = loop_drive(5, 2, &ImuNoise::NONE);
        let a = d.poses[100];
        let b = d.poses[580];
        let dist = (0..3)
            .map(|i| (a.t[i] - b.t[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(dist < 1e-3, "{dist}");
        // And the lap is not trivial: halfway round it is far away.
        let c = d.poses[340];
        assert!(
            (0..3)
                .map(|i| (a.t[i] - c.t[i]).powi(2))
                .sum::<f64>()
                .sqrt()
                > 20.0
        );
    }
}
