//! An EuRoC ASL folder (`mav0/`) as a recording: its frames, IMU samples and ground truth as
//! [`Event`]s in stamp order, the way a bag is read, and its calibration from the sensors'
//! `sensor.yaml` files.
//!
//! - Frames: `cam0/data.csv` and `cam0/data/*.png`, read one at a time as the events reach
//!   them.
//! - IMU: `imu0/data.csv`, in the IMU's own frame, which is EuRoC's body frame `B`.
//! - Ground truth: `state_groundtruth_estimate0/data.csv` (`T_W_B`), turned into the camera's
//!   poses `T_W_C = T_W_B T_B_C` with cam0's `T_BS` (`T_B_C`), since the odometry's output is
//!   the camera's.
//! - Calibration: cam0's `intrinsics`, `distortion_coefficients` (radial-tangential or
//!   equidistant) and `resolution`, and `T_cam_imu = inv(T_B_C)`; no time shift (EuRoC's
//!   sensors share one clock).

use crate::bag::Event;
use crate::error::{DataError, Result};
use crate::euroc::{
    read_cam_csv, read_groundtruth_csv, read_imu_csv, read_t_bs_or_default, GtSample,
};
use crate::image::read_png;
use std::path::{Path, PathBuf};
use vio_data::camera::{CameraModel, Distortion, Pinhole};
use vio_data::extrinsics::Extrinsics;
use vio_data::pose::{quat_to_rot, Pose};
use vio_data::ImuSample;

/// A `mav0/` folder opened as a recording.
#[derive(Clone, Debug)]
pub struct EurocRecording {
    dir: PathBuf,
    frames: Vec<(i64, String)>,
    imu: Vec<(i64, ImuSample)>,
    gt: Vec<GtSample>,
    t_b_c: Pose,
    camera: Option<CameraModel>,
}

/// Whether `dir` is (or holds) an EuRoC ASL folder: the `mav0/` folder itself or its parent.
pub fn find_mav0(dir: &Path) -> Option<PathBuf> {
    [dir.to_path_buf(), dir.join("mav0")]
        .into_iter()
        .find(|d| d.join("cam0/data.csv").is_file() && d.join("imu0/data.csv").is_file())
}

/// The `[...]` flow list of numbers after `key:` in a `sensor.yaml`, `None` without the key.
fn flow_list(path: &Path, text: &str, key: &str) -> Result<Option<Vec<f64>>> {
    let Some(line) = text
        .lines()
        .position(|l| l.trim_start().starts_with(&format!("{key}:")))
    else {
        return Ok(None);
    };
    let rest: String = text
        .lines()
        .skip(line)
        .map(|l| l.split('#').next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join(" ");
    let bad = |m: &str| DataError::parse(path, Some(line + 1), format!("`{key}`: {m}"));
    let inside = rest
        .split_once('[')
        .and_then(|(_, r)| r.split_once(']'))
        .map(|(i, _)| i)
        .ok_or_else(|| bad("not a `[...]` list"))?;
    inside
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| bad("not a list of numbers"))
        })
        .collect::<Result<Vec<_>>>()
        .map(Some)
}

/// The value after `key:` on its line, `None` without the key.
fn scalar<'t>(text: &'t str, key: &str) -> Option<&'t str> {
    text.lines().find_map(|l| {
        l.trim_start()
            .strip_prefix(&format!("{key}:"))
            .map(|v| v.split('#').next().unwrap_or("").trim())
    })
}

/// cam0's camera model from its `sensor.yaml`, `None` when the file gives no intrinsics.
fn camera_model(path: &Path) -> Result<Option<CameraModel>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(DataError::io(path, e)),
    };
    let (Some(k), Some(res)) = (
        flow_list(path, &text, "intrinsics")?,
        flow_list(path, &text, "resolution")?,
    ) else {
        return Ok(None);
    };
    let bad = |m: String| DataError::parse(path, None, m);
    let ([fx, fy, cx, cy], [w, h]) = (
        <[f64; 4]>::try_from(k).map_err(|v| bad(format!("{} intrinsics, want 4", v.len())))?,
        <[f64; 2]>::try_from(res)
            .map_err(|v| bad(format!("{} resolution values, want 2", v.len())))?,
    );
    let size = |v: f64| {
        (v.fract() == 0.0 && (1.0..=65536.0).contains(&v))
            .then_some(v as usize)
            .ok_or_else(|| bad(format!("resolution {v} is not a pixel count")))
    };
    let pinhole = Pinhole {
        fx,
        fy,
        cx,
        cy,
        width: size(w)?,
        height: size(h)?,
    };
    let d = flow_list(path, &text, "distortion_coefficients")?.unwrap_or_default();
    let model = scalar(&text, "distortion_model").unwrap_or("radial-tangential");
    let distortion = match (model, d.as_slice()) {
        (_, []) => Distortion::None,
        ("radial-tangential" | "radtan" | "plumb_bob", &[k1, k2, p1, p2]) => {
            Distortion::Radtan { k1, k2, p1, p2 }
        }
        ("equidistant" | "fisheye", &[k1, k2, k3, k4]) => {
            Distortion::Equidistant { k1, k2, k3, k4 }
        }
        (m, d) => {
            return Err(bad(format!(
                "distortion model `{m}` with {} coefficients is not read",
                d.len()
            )))
        }
    };
    CameraModel::new(pinhole, distortion)
        .map(Some)
        .map_err(|e| bad(e.to_string()))
}

impl EurocRecording {
    /// Opens `dir` (the `mav0/` folder or its parent). Errors name the file at fault.
    pub fn open(dir: &Path) -> Result<Self> {
        let dir = find_mav0(dir).ok_or_else(|| {
            DataError::Invalid(format!(
                "{}: no EuRoC folder (cam0/data.csv and imu0/data.csv, in it or in mav0/)",
                dir.display()
            ))
        })?;
        let gt_csv = dir.join("state_groundtruth_estimate0/data.csv");
        let gt = if gt_csv.is_file() {
            read_groundtruth_csv(&gt_csv)?
        } else {
            Vec::new()
        };
        Ok(EurocRecording {
            frames: read_cam_csv(&dir.join("cam0/data.csv"))?,
            imu: read_imu_csv(&dir.join("imu0/data.csv"))?,
            gt,
            t_b_c: read_t_bs_or_default(&dir.join("cam0/sensor.yaml"))?.0,
            camera: camera_model(&dir.join("cam0/sensor.yaml"))?,
            dir,
        })
    }

    /// The `mav0/` folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// cam0's model and the camera-IMU extrinsics, when `cam0/sensor.yaml` gives intrinsics.
    pub fn calibration(&self) -> Option<(CameraModel, Extrinsics)> {
        let ext = Extrinsics {
            t_cam_imu: self.t_b_c.inverse(),
            timeshift_cam_imu: 0.0,
        };
        self.camera.map(|c| (c, ext))
    }

    /// Frames, IMU samples and ground-truth poses in stamp order (at equal stamps: IMU, pose,
    /// frame), each frame read from its PNG as it comes.
    pub fn events(&self) -> impl Iterator<Item = Result<Event>> + '_ {
        let (mut i, mut g, mut f) = (0, 0, 0);
        std::iter::from_fn(move || {
            let ti = self.imu.get(i).map(|s| s.0);
            let tg = self.gt.get(g).map(|s| s.stamp);
            let tf = self.frames.get(f).map(|s| s.0);
            let next = [ti, tg, tf].into_iter().flatten().min()?;
            if ti == Some(next) {
                i += 1;
                return Some(Ok(Event::Imu(self.imu[i - 1].1)));
            }
            if tg == Some(next) {
                g += 1;
                let s = &self.gt[g - 1];
                let body = Pose {
                    r: quat_to_rot(s.q),
                    t: s.p,
                };
                return Some(Ok(Event::Pose {
                    time: s.stamp as f64 * 1e-9,
                    pose: body.compose(&self.t_b_c),
                }));
            }
            f += 1;
            let (stamp, name) = &self.frames[f - 1];
            Some(
                read_png(&self.dir.join("cam0/data").join(name)).map(|frame| Event::Frame {
                    time: *stamp as f64 * 1e-9,
                    frame,
                }),
            )
        })
    }

    /// Frames, IMU samples and ground-truth poses in the folder.
    pub fn counts(&self) -> (usize, usize, usize) {
        (self.frames.len(), self.imu.len(), self.gt.len())
    }
}
