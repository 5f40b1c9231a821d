//! Any sensor rig in the synthetic world: a camera of any resolution, focal length and lens
//! (pinhole, Kalibr's `radtan` or `equidistant`), an IMU at any rate and mounted at any angle,
//! a clock offset between the two, and any frame rate; and what such a rig records along a
//! drive, as a ROS 2 bag, a ROS 1 bag or a folder, with its Kalibr calibration.
//!
//! # What is simulated, and how
//!
//! - **Frame times.** The drive's own frame times ([`SensorRig::frame_rate`] `None`), or a
//!   grid at that rate from the drive's first frame to its last. The camera's pose at a time
//!   between two of the drive's poses is interpolated ([`pose_at`]): the rotation by slerp,
//!   the position linearly.
//! - **The IMU.** The drive's IMU (the real 100 Hz KITTI IMU for `kitti:NN` drives, the
//!   synthesised one for the others: both 10 samples per frame interval, in the body frame x
//!   forward, y left, z up) is a function of time by linear interpolation between its samples
//!   ([`ImuTrack`]); the rig samples it at [`SensorRig::imu_rate`] on a grid through the
//!   first frame's time, from [`IMU_MARGIN`] before the first frame to as long after the
//!   last (holding the drive's first and last values there). Each sample is then rotated into the IMU's mount: `v_I = B_R_I^T v_B`
//!   with `B_R_I` = [`SensorRig::imu_rotation`] (the IMU's axes in body coordinates), and
//!   stamped by the IMU's clock, [`SensorRig::time_offset`] late: `t_imu = t_cam + offset`
//!   (Kalibr's `timeshift_cam_imu`). No lever arm: the IMU sits at the camera.
//! - **The lens.** A pinhole camera is rendered directly. A distorted one is rendered as a
//!   pinhole image whose field of view covers the distorted camera's ([`LensView`]), then
//!   resampled through the lens: each output pixel is unprojected through the distorted
//!   model at `supersample x supersample` points inside it, each point projected into the
//!   render and sampled bilinearly, and the points averaged.
//! - **Stamps.** The first frame is stamped [`SensorRig::start_time`] (1.7e9 s by default,
//!   a date in 2023, as a robot's clock would give), the rest keep the drive's spacing.
//! - **Ground truth.** The camera's poses at the frame stamps, re-based so the first is the
//!   identity (camera frame x right, y down, z forward), as a TUM file and, in bags, a
//!   `geometry_msgs/PoseStamped` topic.

use super::{load_drive, scene_seed, Drive, Renderer, SynthOptions, World, IMU_PER_FRAME};
use crate::bag::{BagWrite, ImageCodec, McapCompression, McapWriter, Ros1Compression, Ros1Writer};
use crate::error::{DataError, Result};
use crate::image::Image;
use crate::kalibr::{CamChain, KalibrImu};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use vio_data::camera::{CameraModel, Distortion, Pinhole, Rectifier};
use vio_data::extrinsics::Extrinsics;
use vio_data::pose::{mat_vec, rot_from_euler, slerp, transpose, Mat3, Pose};
use vio_data::ImuSample;

/// The stamp of the first frame unless set: 1.7e9 s (November 2023), like a robot's clock.
pub const DEFAULT_START_TIME: f64 = 1.7e9;

/// How long the IMU of a rig with its own rate runs before the first frame and after the
/// last, seconds (holding the drive's first and last sample there), as a recording's IMU
/// starts before its camera: so the first and last frame have IMU around them whatever the
/// clock offset and the rounding of stamps.
pub const IMU_MARGIN: f64 = 0.05;

/// The largest side of the pinhole image rendered for a distorted camera.
pub const MAX_RENDER_SIDE: usize = 4096;

/// The widest view a pinhole render can cover: rays up to this tangent from the axis (about
/// 84 degrees).
const MAX_TAN: f64 = 10.0;

/// A camera, an IMU and how they are mounted and clocked (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorRig {
    /// The camera the frames are rendered through: its pinhole part and lens.
    pub camera: CameraModel,
    /// IMU samples a second; `None` keeps the drive's own (10 per frame interval).
    pub imu_rate: Option<f64>,
    /// `B_R_I`: the IMU's axes in body coordinates (its columns are the IMU's x, y, z as
    /// body vectors). The identity is an IMU aligned with the body frame, as KITTI's.
    pub imu_rotation: Mat3,
    /// Seconds the IMU's stamps run late: `t_imu = t_cam + time_offset` (Kalibr's
    /// `timeshift_cam_imu`).
    pub time_offset: f64,
    /// Frames a second; `None` keeps the drive's own frame times.
    pub frame_rate: Option<f64>,
    /// The stamp of the first frame, seconds.
    pub start_time: f64,
    /// Points per axis at which each output pixel of a distorted camera samples the render.
    pub supersample: usize,
}

impl SensorRig {
    /// The training camera (KITTI's P2 at `width` x `height`, no lens distortion), the IMU
    /// in the body frame on the camera's clock, the drive's rates, stamps from
    /// [`DEFAULT_START_TIME`].
    pub fn training(width: usize, height: usize) -> Result<SensorRig> {
        Ok(SensorRig {
            camera: CameraModel::network(width, height).map_err(camera_err)?,
            imu_rate: None,
            imu_rotation: IDENTITY,
            time_offset: 0.0,
            frame_rate: None,
            start_time: DEFAULT_START_TIME,
            supersample: 2,
        })
    }

    /// Errors unless the rates are positive and at most 10 kHz (frames) or 100 kHz (IMU),
    /// the rotation is a rotation, the offset is within a second, the start time is a stamp
    /// bags can hold (0 to 4e9 s) and `supersample` is 1 to 8.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(DataError::Invalid(format!("sensor rig: {m}")));
        if let Some(r) = self.imu_rate {
            if !(r.is_finite() && r > 0.0 && r <= crate::kalibr::MAX_IMU_RATE) {
                return bad(format!("IMU rate {r} Hz is outside (0, 100000]"));
            }
        }
        if let Some(r) = self.frame_rate {
            if !(r.is_finite() && r > 0.0 && r <= 10_000.0) {
                return bad(format!("frame rate {r} Hz is outside (0, 10000]"));
            }
        }
        if !(self.time_offset.is_finite() && self.time_offset.abs() <= 1.0) {
            return bad(format!(
                "time offset {} s is outside -1..=1 s",
                self.time_offset
            ));
        }
        if !(self.start_time.is_finite() && (0.0..3.9e9).contains(&self.start_time)) {
            return bad(format!(
                "start time {} s is outside 0..3.9e9 s",
                self.start_time
            ));
        }
        if !(1..=8).contains(&self.supersample) {
            return bad(format!("supersample {} is outside 1..=8", self.supersample));
        }
        self.extrinsics().map(|_| ())
    }

    /// The IMU's mounting and clock offset as Kalibr states them: `T_cam_imu` (rotation
    /// `R_BODY_CAM^T B_R_I`, no translation) and `timeshift_cam_imu`.
    pub fn extrinsics(&self) -> Result<Extrinsics> {
        Extrinsics::from_body_imu(self.imu_rotation, self.time_offset)
            .map_err(|e| DataError::Invalid(format!("sensor rig: {e}")))
    }

    /// The Kalibr camera chain of the rig (`camchain-imucam.yaml`): its camera as `cam0` on
    /// `image_topic`, with [`SensorRig::extrinsics`].
    pub fn camchain(&self, image_topic: &str) -> Result<CamChain> {
        Ok(CamChain::single(
            self.camera,
            Some(self.extrinsics()?),
            Some(image_topic),
        ))
    }

    /// The fraction of the network's view (its camera at `width` x `height`) that the rig's
    /// camera sees, 0 to 1: below 1, `ulvio run --calib` fills the rest grey and says so.
    pub fn network_coverage(&self, width: usize, height: usize) -> Result<f64> {
        let net = CameraModel::network(width, height).map_err(camera_err)?;
        Ok(Rectifier::new(&self.camera, &net)
            .map_err(camera_err)?
            .coverage())
    }
}

const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn camera_err(e: vio_data::CameraError) -> DataError {
    DataError::Invalid(format!("camera: {e}"))
}

fn numbers<const N: usize>(s: &str, what: &str, want: &str) -> Result<[f64; N]> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || DataError::Invalid(format!("{what} `{s}`: want {want}"));
    if v.len() != N {
        return Err(bad());
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(&v) {
        *o = x.parse::<f64>().map_err(|_| bad())?;
        if !o.is_finite() {
            return Err(bad());
        }
    }
    Ok(out)
}

/// Parses `pinhole:W,H,FX,FY,CX,CY` (pixels; `cx` 0 is the centre of the leftmost pixel, as
/// Kalibr and OpenCV have it).
pub fn parse_camera(s: &str) -> Result<Pinhole> {
    let want = "pinhole:W,H,FX,FY,CX,CY";
    let arg = s
        .strip_prefix("pinhole:")
        .ok_or_else(|| DataError::Invalid(format!("camera `{s}`: want {want}")))?;
    let [w, h, fx, fy, cx, cy] = numbers::<6>(arg, "camera", want)?;
    if w.fract() != 0.0 || h.fract() != 0.0 || w < 2.0 || h < 2.0 || w > 8192.0 || h > 8192.0 {
        return Err(DataError::Invalid(format!(
            "camera `{s}`: the size must be whole pixels, 2 to 8192 a side"
        )));
    }
    let k = Pinhole {
        fx,
        fy,
        cx,
        cy,
        width: w as usize,
        height: h as usize,
    };
    k.validate().map_err(camera_err)?;
    Ok(k)
}

/// Parses `none`, `radtan:K1,K2,P1,P2` or `equidistant:K1,K2,K3,K4` (Kalibr's models).
pub fn parse_distortion(s: &str) -> Result<Distortion> {
    let want = "none, radtan:K1,K2,P1,P2 or equidistant:K1,K2,K3,K4";
    match s.split_once(':') {
        None if s == "none" => Ok(Distortion::None),
        Some(("radtan", a)) => {
            let [k1, k2, p1, p2] = numbers::<4>(a, "distortion", want)?;
            Ok(Distortion::Radtan { k1, k2, p1, p2 })
        }
        Some(("equidistant", a)) => {
            let [k1, k2, k3, k4] = numbers::<4>(a, "distortion", want)?;
            Ok(Distortion::Equidistant { k1, k2, k3, k4 })
        }
        _ => Err(DataError::Invalid(format!("distortion `{s}`: want {want}"))),
    }
}

/// `B_R_I` from angles in degrees: `Rz(rz) Ry(ry) Rx(rx)` (about the body's x, then y,
/// then z axis, each fixed).
pub fn rotation_from_degrees(d: [f64; 3]) -> Mat3 {
    rot_from_euler(d.map(f64::to_radians))
}

/// Parses `RX,RY,RZ` in degrees into `B_R_I` ([`rotation_from_degrees`]).
pub fn parse_rotation(s: &str) -> Result<Mat3> {
    Ok(rotation_from_degrees(numbers::<3>(
        s,
        "IMU rotation",
        "RX,RY,RZ in degrees",
    )?))
}

/// The camera pose at time `t` from poses at increasing `times`: slerp of the rotations and
/// linear interpolation of the positions between the two around `t`; a pose itself at its
/// own time; `None` outside `times[0]..=times[last]` or when the lengths differ.
pub fn pose_at(times: &[f64], poses: &[Pose], t: f64) -> Option<Pose> {
    if times.len() != poses.len() || times.is_empty() {
        return None;
    }
    let last = times.len() - 1;
    if !(t >= times[0] && t <= times[last]) {
        return None;
    }
    let i = times.partition_point(|&x| x <= t).saturating_sub(1);
    if times[i] == t || i == last {
        return Some(poses[i]);
    }
    let s = (t - times[i]) / (times[i + 1] - times[i]);
    let (a, b) = (&poses[i], &poses[i + 1]);
    let q = slerp(a.quaternion(), b.quaternion(), s);
    let p = std::array::from_fn(|k| a.t[k] + s * (b.t[k] - a.t[k]));
    Some(Pose::from_quaternion(q, p))
}

/// A drive's body-frame IMU as a function of time: its samples at their times (sample
/// `10 i + j` at `t_i + j (t_(i+1) - t_i) / 10`), linearly interpolated between.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuTrack {
    times: Vec<f64>,
    rows: Vec<[f64; 6]>,
}

impl ImuTrack {
    /// The track of `drive` (checked with [`Drive::validate`]).
    pub fn of_drive(drive: &Drive) -> Result<ImuTrack> {
        drive.validate()?;
        let times = (0..drive.imu.len())
            .map(|k| {
                let (i, j) = (k / IMU_PER_FRAME, k % IMU_PER_FRAME);
                if j == 0 {
                    drive.times[i]
                } else {
                    let (a, b) = (drive.times[i], drive.times[i + 1]);
                    a + (b - a) * j as f64 / IMU_PER_FRAME as f64
                }
            })
            .collect();
        Ok(ImuTrack {
            times,
            rows: drive.imu.clone(),
        })
    }

    /// The sample times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The samples `[ax, ay, az, wx, wy, wz]`.
    pub fn rows(&self) -> &[[f64; 6]] {
        &self.rows
    }

    /// The interpolated sample at `t`; `None` outside the track.
    pub fn at(&self, t: f64) -> Option<[f64; 6]> {
        let last = self.times.len().checked_sub(1)?;
        if !(t >= self.times[0] && t <= self.times[last]) {
            return None;
        }
        let i = self.times.partition_point(|&x| x <= t).saturating_sub(1);
        if i == last || self.times[i] == t {
            return Some(self.rows[i]);
        }
        let s = (t - self.times[i]) / (self.times[i + 1] - self.times[i]);
        let (a, b) = (&self.rows[i], &self.rows[i + 1]);
        Some(std::array::from_fn(|k| a[k] + s * (b[k] - a[k])))
    }
}

/// `t0 + k / rate` for `k` from `-margin` while the time is at most `t1` (a point within
/// 1 ns of it included), then `margin` more.
fn grid(t0: f64, t1: f64, rate: f64, margin: usize) -> Result<Vec<f64>> {
    let n = ((t1 - t0 + 1e-9) * rate).floor() + 2.0 * margin as f64;
    if !(0.0..=5e7).contains(&n) {
        return Err(DataError::Invalid(format!(
            "{rate} Hz over {:.3} s: {n} samples, more than 5e7",
            t1 - t0
        )));
    }
    let m = margin as i64;
    Ok((-m..=n as i64 - m).map(|k| t0 + k as f64 / rate).collect())
}

/// What a rig records along a drive: the frames' stamps and poses, and the IMU as its mount
/// measures and its clock stamps it.
#[derive(Clone, Debug, PartialEq)]
pub struct RigRecording {
    /// The frames' stamps on the camera's clock, seconds.
    pub frame_times: Vec<f64>,
    /// The camera's poses (camera to world, in the world the scene is built in) at the frames.
    pub poses: Vec<Pose>,
    /// The IMU samples: in the IMU's axes, stamped by its clock (`t_cam + time_offset`).
    pub imu: Vec<ImuSample>,
    /// The drive's times of the frames (the time the renderer and [`ImuTrack`] use).
    pub drive_times: Vec<f64>,
}

impl RigRecording {
    /// What `rig` records along `drive` (see the module docs).
    pub fn plan(drive: &Drive, rig: &SensorRig) -> Result<RigRecording> {
        rig.validate()?;
        let track = ImuTrack::of_drive(drive)?;
        let (t0, t1) = (drive.times[0], drive.times[drive.times.len() - 1]);
        let drive_times = match rig.frame_rate {
            None => drive.times.clone(),
            Some(r) => grid(t0, t1, r, 0)?,
        };
        if drive_times.len() < 2 {
            return Err(DataError::Invalid(format!(
                "{} Hz over the drive's {:.3} s gives fewer than 2 frames",
                rig.frame_rate.unwrap_or(0.0),
                t1 - t0
            )));
        }
        let poses = match rig.frame_rate {
            None => drive.poses.clone(),
            Some(_) => drive_times
                .iter()
                .map(|&t| pose_at(&drive.times, &drive.poses, t).expect("inside the drive"))
                .collect(),
        };
        let imu_times = match rig.imu_rate {
            None => track.times.clone(),
            Some(r) => grid(t0, t1, r, (IMU_MARGIN * r).ceil() as usize)?,
        };
        let r_ib = transpose(&rig.imu_rotation);
        let stamp = |t: f64| rig.start_time + (t - t0);
        let imu = imu_times
            .iter()
            .map(|&t| {
                let v = track.at(t.clamp(t0, t1)).expect("inside the track");
                let a = mat_vec(&r_ib, &[v[0], v[1], v[2]]);
                let w = mat_vec(&r_ib, &[v[3], v[4], v[5]]);
                ImuSample::from_parts(
                    stamp(t) + rig.time_offset,
                    a.map(|x| x as f32),
                    w.map(|x| x as f32),
                )
            })
            .collect();
        Ok(RigRecording {
            frame_times: drive_times.iter().map(|&t| stamp(t)).collect(),
            poses,
            imu,
            drive_times,
        })
    }

    /// The ground truth: the camera's poses re-based so the first frame's is the identity.
    pub fn ground_truth(&self) -> Vec<Pose> {
        let inv0 = self.poses[0].inverse();
        self.poses.iter().map(|p| inv0.compose(p)).collect()
    }
}

/// How frames of a camera model are drawn: a pinhole render, resampled through the lens when
/// the model has one (see the module docs).
#[derive(Clone, Debug)]
pub struct LensView {
    model: CameraModel,
    render: Pinhole,
    /// For a distorted model, `k * k` positions in the render per output pixel (row-major),
    /// `NaN` where the lens sees nothing.
    taps: Option<Vec<[f32; 2]>>,
    k: usize,
    coverage: f64,
}

impl LensView {
    /// The view of `model` with `supersample` points a side per output pixel (1 to 8).
    /// Errors when the lens sees further than about 84 degrees from its axis, which a
    /// pinhole render cannot cover.
    pub fn new(model: &CameraModel, supersample: usize) -> Result<LensView> {
        let k = supersample.clamp(1, 8);
        if matches!(model.distortion(), Distortion::None) {
            return Ok(LensView {
                model: *model,
                render: *model.intrinsics(),
                taps: None,
                k,
                coverage: 1.0,
            });
        }
        let (w, h) = (model.width(), model.height());
        let offsets: Vec<f64> = (0..k).map(|a| (a as f64 + 0.5) / k as f64 - 0.5).collect();
        // The rays of every sample point (normalised image coordinates), NaN where unseen.
        let rays: Vec<[f64; 2]> = (0..h)
            .into_par_iter()
            .flat_map_iter(|j| {
                let offsets = &offsets;
                (0..w).flat_map(move |i| {
                    offsets.iter().flat_map(move |dy| {
                        offsets.iter().map(move |dx| {
                            match model.unproject([i as f64 + dx, j as f64 + dy]) {
                                Some([x, y, _]) if x.abs() <= MAX_TAN && y.abs() <= MAX_TAN => {
                                    [x, y]
                                }
                                Some(_) => [f64::INFINITY; 2],
                                None => [f64::NAN; 2],
                            }
                        })
                    })
                })
            })
            .collect();
        if rays.iter().any(|r| r[0].is_infinite()) {
            return Err(DataError::Invalid(format!(
                "camera {:?}: the lens sees further than {:.0} degrees from its axis, \
                 which a pinhole render cannot cover",
                model.distortion(),
                MAX_TAN.atan().to_degrees()
            )));
        }
        let seen: Vec<&[f64; 2]> = rays.iter().filter(|r| r[0].is_finite()).collect();
        if seen.is_empty() {
            return Err(DataError::Invalid(format!(
                "camera {:?}: no pixel unprojects through the lens",
                model.distortion()
            )));
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for r in &seen {
            (x0, x1) = (x0.min(r[0]), x1.max(r[0]));
            (y0, y1) = (y0.min(r[1]), y1.max(r[1]));
        }
        let kp = model.intrinsics();
        // The render's focal lengths are the camera's (its pixels at the image centre), less
        // when the render would be larger than MAX_RENDER_SIDE; a margin of 2 pixels a side.
        let max = (MAX_RENDER_SIDE - 4) as f64;
        let s = 1f64
            .min(max / ((x1 - x0) * kp.fx))
            .min(max / ((y1 - y0) * kp.fy));
        let (fx, fy) = (kp.fx * s, kp.fy * s);
        let render = Pinhole {
            fx,
            fy,
            cx: 2.0 - x0 * fx,
            cy: 2.0 - y0 * fy,
            width: ((x1 - x0) * fx).ceil() as usize + 5,
            height: ((y1 - y0) * fy).ceil() as usize + 5,
        };
        let taps: Vec<[f32; 2]> = rays
            .iter()
            .map(|r| {
                if r[0].is_finite() {
                    let [u, v] = render.to_pixel(*r);
                    [u as f32, v as f32]
                } else {
                    [f32::NAN; 2]
                }
            })
            .collect();
        let per = k * k;
        let seen_pixels = taps
            .chunks_exact(per)
            .filter(|c| c.iter().any(|t| !t[0].is_nan()))
            .count();
        Ok(LensView {
            model: *model,
            render,
            taps: Some(taps),
            k,
            coverage: seen_pixels as f64 / (w * h) as f64,
        })
    }

    /// The camera model the frames are in.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// The pinhole camera rendered (the model's own for a camera without distortion).
    pub fn render_pinhole(&self) -> &Pinhole {
        &self.render
    }

    /// The fraction of output pixels the lens model sees (pixels beyond where it folds over
    /// stay black).
    pub fn coverage(&self) -> f64 {
        self.coverage
    }

    /// The frame `r` sees from `pose` (camera to world) through this camera.
    pub fn render(&self, r: &Renderer, pose: &Pose) -> Result<Image> {
        let (img, _) = r.render_pose_through(pose, &self.render)?;
        Ok(match &self.taps {
            None => img,
            Some(_) => self.resample(&img),
        })
    }

    /// A pinhole render (of [`LensView::render_pinhole`]'s size) seen through the lens.
    /// Returns it unchanged for a camera without distortion.
    pub fn resample(&self, src: &Image) -> Image {
        let Some(taps) = &self.taps else {
            return src.clone();
        };
        let (w, h, ch) = (self.model.width(), self.model.height(), src.channels);
        let per = self.k * self.k;
        let mut out = Image::new(w, h, ch);
        let (sw, sh) = (src.width, src.height);
        let px = |x: usize, y: usize, c: usize| f32::from(src.data[(y * sw + x) * ch + c]);
        out.data
            .par_chunks_mut(w * ch)
            .zip(taps.par_chunks(w * per))
            .for_each(|(row, taps)| {
                for (o, t) in row.chunks_exact_mut(ch).zip(taps.chunks_exact(per)) {
                    let mut acc = [0f32; 3];
                    let mut n = 0u32;
                    for &[u, v] in t {
                        if u.is_nan() {
                            continue;
                        }
                        let (u, v) = (u.clamp(0.0, (sw - 1) as f32), v.clamp(0.0, (sh - 1) as f32));
                        let (x0, y0) = (u.floor() as usize, v.floor() as usize);
                        let (x1, y1) = ((x0 + 1).min(sw - 1), (y0 + 1).min(sh - 1));
                        let (fx, fy) = (u - x0 as f32, v - y0 as f32);
                        for (c, a) in acc.iter_mut().enumerate().take(ch) {
                            let top = px(x0, y0, c) * (1.0 - fx) + px(x1, y0, c) * fx;
                            let bot = px(x0, y1, c) * (1.0 - fx) + px(x1, y1, c) * fx;
                            *a += top * (1.0 - fy) + bot * fy;
                        }
                        n += 1;
                    }
                    if n > 0 {
                        for (c, v) in o.iter_mut().enumerate() {
                            *v = (acc[c] / n as f32).round().clamp(0.0, 255.0) as u8;
                        }
                    }
                }
            });
        out
    }
}

/// Where [`synth_rig`] writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RigFormat {
    /// The KITTI layout (`sequences/SEQ/image_2/*.png`, `times.txt`, `calib.txt`,
    /// `poses/SEQ.txt`, `imus/SEQ.mat` in the body frame at 10 samples per frame interval),
    /// plus the rig's own stream: `frames.csv` (stamp in ns, image file), `imu0.csv` (the
    /// mounted IMU as EuRoC writes it: stamp in ns, gyroscope, accelerometer).
    Kitti,
    /// A ROS 2 bag: the rosbag2 directory `ros2/` (`metadata.yaml`, `ros2_0.mcap`).
    Mcap,
    /// A ROS 1 bag, `ros1.bag` (format 2.0).
    Rosbag,
}

impl RigFormat {
    /// `kitti`, `mcap` or `rosbag`.
    pub fn parse(s: &str) -> Result<RigFormat> {
        match s {
            "kitti" => Ok(RigFormat::Kitti),
            "mcap" => Ok(RigFormat::Mcap),
            "rosbag" => Ok(RigFormat::Rosbag),
            _ => Err(DataError::Invalid(format!(
                "format `{s}`: kitti, mcap or rosbag"
            ))),
        }
    }
}

/// Parses how bags store frames: `raw` (`sensor_msgs/Image`, bgr8 as OpenCV drivers
/// publish), `rgb8`, `jpeg` or `jpeg:QUALITY` (`sensor_msgs/CompressedImage`, quality 95
/// unless given), `png`.
pub fn parse_image_codec(s: &str) -> Result<ImageCodec> {
    match s {
        "raw" | "bgr8" => Ok(ImageCodec::Bgr8),
        "rgb8" => Ok(ImageCodec::Rgb8),
        "jpeg" => Ok(ImageCodec::Jpeg(95)),
        "png" => Ok(ImageCodec::Png),
        _ => match s.strip_prefix("jpeg:").map(str::parse::<u8>) {
            Some(Ok(q)) if (1..=100).contains(&q) => Ok(ImageCodec::Jpeg(q)),
            _ => Err(DataError::Invalid(format!(
                "image codec `{s}`: raw, rgb8, jpeg, jpeg:QUALITY (1-100) or png"
            ))),
        },
    }
}

/// The topics and file names a rig's recording uses.
pub mod names {
    /// The raw image topic (and the camera's `rostopic` in the calibration).
    pub const IMAGE_TOPIC: &str = "/cam0/image_raw";
    /// The compressed image topic.
    pub const COMPRESSED_TOPIC: &str = "/cam0/image_raw/compressed";
    /// The IMU topic.
    pub const IMU_TOPIC: &str = "/imu0";
    /// The ground-truth topic: `geometry_msgs/PoseStamped`, the camera's pose.
    pub const GT_TOPIC: &str = "/cam0/pose";
    /// Kalibr's camera chain with the IMU extrinsics.
    pub const CAMCHAIN: &str = "camchain-imucam.yaml";
    /// Kalibr's IMU file.
    pub const IMU_YAML: &str = "imu.yaml";
    /// The ground truth as TUM.
    pub const GT_TUM: &str = "gt.tum";
    /// The ROS 2 bag directory.
    pub const ROS2_DIR: &str = "ros2";
    /// The ROS 1 bag.
    pub const ROS1_BAG: &str = "ros1.bag";
}

/// What [`synth_rig`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct RigSummary {
    /// The recording proper: the KITTI root, the rosbag2 directory or the ROS 1 bag.
    pub recording: PathBuf,
    /// The Kalibr camera chain.
    pub camchain: PathBuf,
    /// The ground truth (TUM).
    pub gt: PathBuf,
    /// Frames written.
    pub frames: usize,
    /// IMU samples written.
    pub imu: usize,
    /// The fraction of the network's view at 512 x 256 that the camera sees.
    pub network_coverage: f64,
    /// The fraction of the camera's own pixels its lens model sees.
    pub lens_coverage: f64,
    /// The pinhole render behind the frames.
    pub render: Pinhole,
}

/// Renders the drive `opts` describes (its world, drive, frames, seed, IMU noise; not its
/// size, which is the rig camera's) through `rig` and writes it under `opts.out` in
/// `format`, with `camchain-imucam.yaml`, `imu.yaml` and `gt.tum` beside the recording.
/// Bags store frames in `codec`; `progress` gets (frames written, total).
pub fn synth_rig(
    opts: &SynthOptions,
    rig: &SensorRig,
    format: RigFormat,
    codec: ImageCodec,
    mut progress: impl FnMut(usize, usize),
) -> Result<RigSummary> {
    rig.validate()?;
    let drive = load_drive(opts)?;
    let rec = RigRecording::plan(&drive, rig)?;
    let view = LensView::new(&rig.camera, rig.supersample)?;
    let (w, h) = (rig.camera.width(), rig.camera.height());
    let r = match opts.world {
        World::Street => Renderer::street(drive.poses.clone(), scene_seed(opts), w, h)?,
        World::Drone => Renderer::drone(drive.poses.clone(), scene_seed(opts), w, h)?,
    };
    let out = &opts.out;
    std::fs::create_dir_all(out).map_err(|e| DataError::io(out, e))?;
    let image_topic = match codec {
        ImageCodec::Jpeg(_) | ImageCodec::Png if format != RigFormat::Kitti => {
            names::COMPRESSED_TOPIC
        }
        _ => names::IMAGE_TOPIC,
    };
    let camchain = out.join(names::CAMCHAIN);
    rig.camchain(names::IMAGE_TOPIC)?.write(&camchain)?;
    kalibr_imu(opts, rig, &drive).write(&out.join(names::IMU_YAML))?;
    let gt_path = out.join(names::GT_TUM);
    let gt = rec.ground_truth();
    crate::tum::write_tum(&gt_path, &rec.frame_times, &gt)?;
    let n = rec.frame_times.len();
    let render = |i: usize| view.render(&r, &rec.poses[i]);
    let recording = match format {
        RigFormat::Kitti => write_folder(opts, &rec, &drive, &r, &view, &mut progress)?,
        RigFormat::Mcap | RigFormat::Rosbag => {
            let (path, mut bag): (PathBuf, Box<dyn BagWrite>) = if format == RigFormat::Mcap {
                let p = out.join(names::ROS2_DIR);
                let w = McapWriter::create_dir(&p, McapCompression::None)?;
                (p, Box::new(w))
            } else {
                let p = out.join(names::ROS1_BAG);
                let w = Ros1Writer::create(&p, Ros1Compression::None)?;
                (p, Box::new(w))
            };
            let mut next_imu = 0;
            const CHUNK: usize = 8;
            for start in (0..n).step_by(CHUNK) {
                let end = (start + CHUNK).min(n);
                let frames: Vec<Image> = (start..end)
                    .into_par_iter()
                    .map(render)
                    .collect::<Result<_>>()?;
                for (i, f) in (start..end).zip(&frames) {
                    let t = rec.frame_times[i];
                    while next_imu < rec.imu.len() && rec.imu[next_imu].time <= t {
                        bag.write_imu(names::IMU_TOPIC, &rec.imu[next_imu], "imu0")?;
                        next_imu += 1;
                    }
                    bag.write_image(image_topic, t, f, codec, "cam0")?;
                    bag.write_pose(names::GT_TOPIC, t, &gt[i], "world")?;
                }
                progress(end, n);
            }
            for s in &rec.imu[next_imu..] {
                bag.write_imu(names::IMU_TOPIC, s, "imu0")?;
            }
            bag.finish()?;
            path
        }
    };
    Ok(RigSummary {
        recording,
        camchain,
        gt: gt_path,
        frames: n,
        imu: rec.imu.len(),
        network_coverage: rig.network_coverage(512, 256)?,
        lens_coverage: view.coverage(),
        render: *view.render_pinhole(),
    })
}

/// Kalibr's `imu.yaml` of the rig: its rate, and as noise the densities of `opts.imu_noise`
/// (the model of the synthesised IMU, MEMS-grade like KITTI's OXTS) from its per-sample
/// values at the drive's 10 samples per frame interval: the sensor's white noise, as Kalibr
/// calibrates it at rest (a car's vibration on the move, `ImuNoise::vibration`, is not in it).
fn kalibr_imu(opts: &SynthOptions, rig: &SensorRig, drive: &Drive) -> KalibrImu {
    let n = drive.times.len();
    let drive_rate =
        (IMU_PER_FRAME * (n - 1)) as f64 / (drive.times[n - 1] - drive.times[0]).max(1e-9);
    let mut k = KalibrImu::new(rig.imu_rate.unwrap_or(drive_rate), Some(names::IMU_TOPIC));
    let s = drive_rate.sqrt();
    let z = &opts.imu_noise;
    k.accelerometer_noise_density = Some(z.accel_sigma / s);
    k.gyroscope_noise_density = Some(z.gyro_sigma / s);
    k.accelerometer_random_walk = Some(z.accel_walk * s);
    k.gyroscope_random_walk = Some(z.gyro_walk * s);
    k
}

/// The sequence name `opts` asks for (`--seq`, the KITTI drive's, else `00`), checked to be
/// a safe folder name.
pub(crate) fn seq_name(opts: &SynthOptions) -> Result<String> {
    let seq = match (&opts.seq, &opts.drive) {
        (Some(s), _) => s.clone(),
        (None, super::DriveSpec::Kitti(s)) => s.clone(),
        _ => "00".to_string(),
    };
    if seq.is_empty()
        || !seq
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(DataError::Invalid(format!(
            "sequence name `{seq}`: letters, digits, - and _ only"
        )));
    }
    Ok(seq)
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| DataError::io(path, e))
}

/// The nanoseconds of a stamp as the bag writers store it.
fn nanos(t: f64) -> u64 {
    crate::bag::Stamp::from_secs(t).to_nanos()
}

/// The KITTI layout of the rig's frames, plus its own stream (`frames.csv`, `imu0.csv`).
fn write_folder(
    opts: &SynthOptions,
    rec: &RigRecording,
    drive: &Drive,
    r: &Renderer,
    view: &LensView,
    progress: &mut impl FnMut(usize, usize),
) -> Result<PathBuf> {
    let out = &opts.out;
    let seq = seq_name(opts)?;
    let seq_dir = out.join("sequences").join(&seq);
    let img_dir = seq_dir.join("image_2");
    for d in [&img_dir, &out.join("poses"), &out.join("imus")] {
        std::fs::create_dir_all(d).map_err(|e| DataError::io(d, e))?;
    }
    let t0 = rec.frame_times[0];
    let times: String = rec
        .frame_times
        .iter()
        .map(|t| format!("{:e}\n", t - t0))
        .collect();
    write_text(&seq_dir.join("times.txt"), &times)?;
    let k = view.model().intrinsics();
    let pm = format!(
        "{:e} 0 {:e} 0 0 {:e} {:e} 0 0 0 1 0",
        k.fx, k.cx, k.fy, k.cy
    );
    let calib = format!("P0: {pm}\nP1: {pm}\nP2: {pm}\nP3: {pm}\nTr: 1 0 0 0 0 1 0 0 0 0 1 0\n");
    write_text(&seq_dir.join("calib.txt"), &calib)?;
    crate::kitti::write_poses(
        &out.join("poses").join(format!("{seq}.txt")),
        &rec.ground_truth(),
    )?;
    // The body-frame IMU at 10 samples per interval of the rendered frames, as the KITTI
    // loader reads it.
    let track = ImuTrack::of_drive(drive)?;
    let dt = &rec.drive_times;
    let mut body = Vec::with_capacity(IMU_PER_FRAME * (dt.len() - 1) + 1);
    for w in dt.windows(2) {
        for j in 0..IMU_PER_FRAME {
            let t = w[0] + (w[1] - w[0]) * j as f64 / IMU_PER_FRAME as f64;
            body.push(track.at(t).expect("inside the track"));
        }
    }
    body.push(track.at(dt[dt.len() - 1]).expect("inside the track"));
    let rows = body.len();
    crate::mat::write_mat(
        &out.join("imus").join(format!("{seq}.mat")),
        &[crate::mat::MatArray {
            name: "imu_data_interp".into(),
            dims: vec![rows, 6],
            data: (0..6)
                .flat_map(|c| body.iter().map(move |s| s[c]))
                .collect(),
        }],
    )?;
    let mut frames = String::from("#timestamp [ns],filename\n");
    for (i, t) in rec.frame_times.iter().enumerate() {
        let _ = writeln!(frames, "{},sequences/{seq}/image_2/{i:06}.png", nanos(*t));
    }
    write_text(&out.join("frames.csv"), &frames)?;
    let mut imu = String::from(
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],\
         a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n",
    );
    for s in &rec.imu {
        let [ax, ay, az, wx, wy, wz] = s.values;
        let _ = writeln!(imu, "{},{wx},{wy},{wz},{ax},{ay},{az}", nanos(s.time));
    }
    write_text(&out.join("imu0.csv"), &imu)?;
    let n = rec.frame_times.len();
    const CHUNK: usize = 8;
    for start in (0..n).step_by(CHUNK) {
        let end = (start + CHUNK).min(n);
        (start..end).into_par_iter().try_for_each(|i| {
            let img = view.render(r, &rec.poses[i])?;
            crate::image::write_png(&img_dir.join(format!("{i:06}.png")), &img)
        })?;
        progress(end, n);
    }
    Ok(out.clone())
}
