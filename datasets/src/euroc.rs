//! EuRoC MAV in the ASL layout (spec section 2): a sequence's `mav0/` folder read into frames,
//! IMU windows and camera-frame relative-pose targets, and a [`DataSource`] over them.
//!
//! Files read, all under `mav0/`:
//! - `cam0/data.csv`: `#timestamp [ns],filename`, frames in `cam0/data/` (grey 752 x 480 PNGs at
//!   20 Hz, given to the network as 3 equal channels);
//! - `cam0/sensor.yaml`: only its `T_BS` (4 x 4, row-major `data: [...]`), the camera-to-body
//!   transform. When the file is absent the standard EuRoC cam0 extrinsic
//!   [`EUROC_CAM0_T_BS`] is used (every EuRoC sequence ships the same one);
//! - `imu0/data.csv`: `timestamp, w_x, w_y, w_z, a_x, a_y, a_z` at 200 Hz (gyro first);
//! - `state_groundtruth_estimate0/data.csv`: `timestamp, p_xyz, q_wxyz, ...` (body to world,
//!   quaternion w first; the velocity and bias columns are not used).
//!
//! Timestamps are int64 nanoseconds and are parsed as integers; times are only turned into
//! `f64` as offsets from the first kept frame, which are exact below 2^53 ns (104 days).
//!
//! Association to the camera frames:
//! - Frames whose stamp lies outside the IMU's or the ground truth's time span are dropped
//!   (at the start and end of a sequence: the ground truth starts late and ends early).
//!   [`EurocSequence::dropped`] says how many.
//! - IMU: 10 sub-samples per frame interval at times evenly spaced between consecutive frame
//!   stamps, sample `10 i` at frame i, each interpolated linearly between the IMU samples around
//!   it. Columns `[ax, ay, az, wx, wy, wz]` in the IMU (= body) frame, unrotated: EuRoC's IMU
//!   has x roughly up, so at rest `ax`, not `az`, reads most of the +9.8 m/s^2.
//! - Ground truth `T_W_B` at each frame time: position interpolated linearly, orientation by
//!   slerp. Camera poses are `T_W_C = T_W_B T_B_C` with `T_B_C` the cam0 `T_BS`, and the target
//!   of pair i is `inv(T_W_C(i)) T_W_C(i + 1)` as a 6-vector.

use crate::error::{DataError, Result};
use crate::image::{read_png, Image};
use crate::kitti::{
    FrameProvider, KittiSequence, KittiSource, PngFrames, SequenceFiles, SequenceParts,
    IMU_PER_FRAME,
};
use std::path::{Path, PathBuf};
use vio_data::pose::{mat_mul, quat_to_rot, relative_targets, slerp, transpose, unit_quat, Pose};
use vio_data::ImuSample;
use vio_data::{DataSource, SourceError};

/// The test sequence of the EuRoC split.
pub const EUROC_TEST: &str = "MH_04_difficult";
/// The training sequences of the EuRoC split: the other ten.
pub const EUROC_TRAIN: [&str; 10] = [
    "MH_01_easy",
    "MH_02_easy",
    "MH_03_medium",
    "MH_05_difficult",
    "V1_01_easy",
    "V1_02_medium",
    "V1_03_difficult",
    "V2_01_easy",
    "V2_02_medium",
    "V2_03_difficult",
];

/// The cam0 `T_BS` (camera to body, 4 x 4 row-major) of every EuRoC sequence's
/// `cam0/sensor.yaml`, used when that file is absent.
pub const EUROC_CAM0_T_BS: [f64; 16] = [
    0.0148655429818,
    -0.999880929698,
    0.00414029679422,
    -0.0216401454975,
    0.999557249008,
    0.0149672133247,
    0.025715529948,
    -0.064676986768,
    -0.0257744366974,
    0.00375618835797,
    0.999660727178,
    0.00981073058949,
    0.0,
    0.0,
    0.0,
    1.0,
];

/// The files of a `mav0/` folder.
const CAM_CSV: &str = "cam0/data.csv";
const CAM_DATA: &str = "cam0/data";
const CAM_YAML: &str = "cam0/sensor.yaml";
const IMU_CSV: &str = "imu0/data.csv";
const GT_CSV: &str = "state_groundtruth_estimate0/data.csv";

/// `root/name/mav0`, where a sequence unpacked from EuRoC's zip lives.
pub fn sequence_dir(root: &Path, name: &str) -> PathBuf {
    root.join(name).join("mav0")
}

/// The pose part of one row of `state_groundtruth_estimate0/data.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GtSample {
    /// Nanoseconds.
    pub stamp: i64,
    /// Body position in the world frame (m).
    pub p: [f64; 3],
    /// Body-to-world rotation as a unit quaternion `[w, x, y, z]` (normalised on reading).
    pub q: [f64; 4],
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))
}

/// Parses an int64 nanosecond stamp exactly (no detour through `f64`).
pub fn parse_stamp(s: &str) -> Option<i64> {
    s.trim().parse::<i64>().ok()
}

/// A finite float from field `s` of `path` at `line`.
fn number(path: &Path, line: usize, s: &str) -> Result<f64> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(DataError::parse(
            path,
            Some(line),
            format!("`{s}` is not a finite number"),
        )),
    }
}

/// `N` finite floats from `fields`.
fn numbers<const N: usize>(path: &Path, line: usize, fields: &[&str]) -> Result<[f64; N]> {
    let mut out = [0.0; N];
    for (o, f) in out.iter_mut().zip(fields) {
        *o = number(path, line, f)?;
    }
    Ok(out)
}

/// Parses the data rows of an ASL csv: blank lines and `#` comments are skipped; every row has
/// `min..=max` comma-separated fields, the first an integer stamp that increases strictly from
/// row to row. `row(line, stamp, other_fields)` turns a row into a value.
fn csv_rows<T>(
    text: &str,
    path: &Path,
    (min, max): (usize, usize),
    mut row: impl FnMut(usize, i64, &[&str]) -> Result<T>,
) -> Result<Vec<T>> {
    let mut out = Vec::new();
    let mut last: Option<i64> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if fields.len() < min || fields.len() > max {
            let want = if min == max {
                min.to_string()
            } else {
                format!("{min} to {max}")
            };
            return Err(DataError::parse(
                path,
                Some(line),
                format!("{} fields, want {want}", fields.len()),
            ));
        }
        let stamp = parse_stamp(fields[0]).ok_or_else(|| {
            DataError::parse(
                path,
                Some(line),
                format!("`{}` is not an integer nanosecond timestamp", fields[0]),
            )
        })?;
        if let Some(prev) = last.filter(|&p| stamp <= p) {
            return Err(DataError::parse(
                path,
                Some(line),
                format!("timestamp {stamp} does not follow {prev}"),
            ));
        }
        last = Some(stamp);
        out.push(row(line, stamp, &fields[1..])?);
    }
    Ok(out)
}

/// `cam0/data.csv`: `(stamp, file name)` per frame.
pub fn read_cam_csv(path: &Path) -> Result<Vec<(i64, String)>> {
    parse_cam_csv(&read_text(path)?, path)
}

/// [`read_cam_csv`] on a file's text; `path` names it in errors.
pub fn parse_cam_csv(text: &str, path: &Path) -> Result<Vec<(i64, String)>> {
    csv_rows(text, path, (2, 2), |line, stamp, f| {
        if f[0].is_empty() {
            return Err(DataError::parse(path, Some(line), "empty file name"));
        }
        Ok((stamp, f[0].to_string()))
    })
}

/// `imu0/data.csv`: `timestamp, w_x, w_y, w_z, a_x, a_y, a_z`, each row as its stamp (ns)
/// and the sample in the IMU's own frame (time the stamp in seconds).
pub fn read_imu_csv(path: &Path) -> Result<Vec<(i64, ImuSample)>> {
    parse_imu_csv(&read_text(path)?, path)
}

/// [`read_imu_csv`] on a file's text; `path` names it in errors.
pub fn parse_imu_csv(text: &str, path: &Path) -> Result<Vec<(i64, ImuSample)>> {
    csv_rows(text, path, (7, 7), |line, stamp, f| {
        let v: [f64; 6] = numbers(path, line, f)?;
        let v = v.map(|x| x as f32);
        let sample =
            ImuSample::from_parts(stamp as f64 * 1e-9, [v[3], v[4], v[5]], [v[0], v[1], v[2]]);
        Ok((stamp, sample))
    })
}

/// `state_groundtruth_estimate0/data.csv`: stamp, position and quaternion (w first) of each
/// row; the 9 velocity and bias columns may be there or not and are not read.
pub fn read_groundtruth_csv(path: &Path) -> Result<Vec<GtSample>> {
    parse_groundtruth_csv(&read_text(path)?, path)
}

/// [`read_groundtruth_csv`] on a file's text; `path` names it in errors.
pub fn parse_groundtruth_csv(text: &str, path: &Path) -> Result<Vec<GtSample>> {
    csv_rows(text, path, (8, 17), |line, stamp, f| {
        let v: [f64; 7] = numbers(path, line, f)?;
        let q = unit_quat([v[3], v[4], v[5], v[6]])
            .ok_or_else(|| DataError::parse(path, Some(line), "zero quaternion"))?;
        Ok(GtSample {
            stamp,
            p: [v[0], v[1], v[2]],
            q,
        })
    })
}

/// A pose from a 4 x 4 row-major matrix (the last row is not read).
pub fn pose_from_4x4(m: &[f64; 16]) -> Pose {
    Pose {
        r: [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]],
        t: [m[3], m[7], m[11]],
    }
}

/// Whether `m` is a rigid transform: last row `0 0 0 1`, rotation orthonormal with det +1.
fn is_rigid(m: &[f64; 16]) -> bool {
    let p = pose_from_4x4(m);
    let rtr = mat_mul(&transpose(&p.r), &p.r);
    let id = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
    let ortho = (0..3).all(|i| (0..3).all(|j| (rtr[i][j] - id(i, j)).abs() < 1e-4));
    let r = &p.r;
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    let last = [m[12], m[13], m[14], m[15] - 1.0];
    ortho && det > 0.0 && last.iter().all(|v| v.abs() < 1e-6)
}

/// The `T_BS` of a `sensor.yaml`'s text: the `data: [...]` list (one line or several) after the
/// `T_BS:` key, 16 numbers forming a rigid transform.
pub fn parse_t_bs(path: &Path, text: &str) -> Result<Pose> {
    let lines: Vec<&str> = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or(""))
        .collect();
    let key = lines
        .iter()
        .position(|l| l.trim_start().starts_with("T_BS:"))
        .ok_or_else(|| DataError::parse(path, None, "no `T_BS:` key"))?;
    let data = (key + 1..lines.len())
        .find(|&i| lines[i].trim_start().starts_with("data:"))
        .ok_or_else(|| DataError::parse(path, Some(key + 1), "`T_BS` has no `data:`"))?;
    let bad = |msg: String| DataError::parse(path, Some(data + 1), msg);
    // The flow list may run over several lines: join them up to the closing bracket.
    let mut list = String::new();
    for l in &lines[data..] {
        list.push_str(l);
        list.push(' ');
        if l.contains(']') {
            break;
        }
    }
    let body = list
        .split_once('[')
        .and_then(|(_, rest)| rest.split_once(']'))
        .map(|(inside, _)| inside)
        .ok_or_else(|| bad("`data:` is not a `[...]` list".into()))?;
    let vals: Vec<f64> = body
        .split(',')
        .map(|s| number(path, data + 1, s.trim()))
        .collect::<Result<_>>()?;
    let m: [f64; 16] = vals
        .try_into()
        .map_err(|v: Vec<f64>| bad(format!("`T_BS` has {} values, want 16", v.len())))?;
    if !is_rigid(&m) {
        return Err(bad("`T_BS` is not a rigid transform".into()));
    }
    Ok(pose_from_4x4(&m))
}

/// The cam0 extrinsic `T_B_C` from `sensor.yaml`, or [`EUROC_CAM0_T_BS`] when the file does not
/// exist; the flag says whether it came from the file.
pub fn read_t_bs_or_default(path: &Path) -> Result<(Pose, bool)> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((parse_t_bs(path, &text)?, true)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            Ok((pose_from_4x4(&EUROC_CAM0_T_BS), false))
        }
        Err(e) => Err(DataError::io(path, e)),
    }
}

/// Where `t` falls in the increasing `times`: `(k0, k1, w)` such that the value at `t` is
/// `(1 - w) v[k0] + w v[k1]`. Times outside the span clamp to its ends.
fn bracket(times: &[f64], t: f64) -> (usize, usize, f64) {
    let k = times.partition_point(|&x| x <= t);
    if k == 0 {
        return (0, 0, 0.0);
    }
    // Past the end, or stamps so far apart (2^53 ns) that neighbours share an f64.
    let (a, b) = match (times[k - 1], times.get(k)) {
        (a, Some(&b)) if b > a => (a, b),
        _ => return (k - 1, k - 1, 0.0),
    };
    (k - 1, k, (t - a) / (b - a))
}

fn lerp3(a: &[f64; 3], b: &[f64; 3], w: f64) -> [f64; 3] {
    std::array::from_fn(|k| a[k] + w * (b[k] - a[k]))
}

/// `t - origin` in nanoseconds as `f64`, without overflow.
fn offset_ns(t: i64, origin: i64) -> f64 {
    (t as i128 - origin as i128) as f64
}

/// The sub-sample times (ns from the first frame) of frames at `f`: 10 per interval, evenly
/// spaced, ending with the last frame.
fn subsample_times(f: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = f
        .windows(2)
        .flat_map(|w| {
            (0..IMU_PER_FRAME).map(move |j| w[0] + (w[1] - w[0]) * j as f64 / IMU_PER_FRAME as f64)
        })
        .collect();
    out.extend(f.last());
    out
}

/// The IMU at `times` (ns from `origin`), interpolated linearly, as `[ax, ay, az, wx, wy, wz]`.
fn imu_at(imu: &[(i64, ImuSample)], origin: i64, times: &[f64]) -> Vec<[f64; 6]> {
    let st: Vec<f64> = imu.iter().map(|(s, _)| offset_ns(*s, origin)).collect();
    times
        .iter()
        .map(|&t| {
            let (a, b, w) = bracket(&st, t);
            let (va, vb) = (imu[a].1.values, imu[b].1.values);
            std::array::from_fn(|k| {
                let (x, y) = (f64::from(va[k]), f64::from(vb[k]));
                x + w * (y - x)
            })
        })
        .collect()
}

/// The ground-truth `T_W_B` at `times` (ns from `origin`): position linear, rotation slerp.
fn body_poses_at(gt: &[GtSample], origin: i64, times: &[f64]) -> Vec<Pose> {
    let st: Vec<f64> = gt.iter().map(|s| offset_ns(s.stamp, origin)).collect();
    times
        .iter()
        .map(|&t| {
            let (a, b, w) = bracket(&st, t);
            Pose {
                r: quat_to_rot(slerp(gt[a].q, gt[b].q, w)),
                t: lerp3(&gt[a].p, &gt[b].p, w),
            }
        })
        .collect()
}

/// One EuRoC sequence associated to its camera frames (see the module docs).
#[derive(Clone, Debug)]
pub struct EurocSequence {
    dir: PathBuf,
    stamps: Vec<i64>,
    frames: Vec<PathBuf>,
    imu: Vec<[f64; 6]>,
    body: Vec<Pose>,
    camera: Vec<Pose>,
    t_b_c: Pose,
    extrinsic_from_file: bool,
    dropped: (usize, usize),
}

impl EurocSequence {
    /// Reads the `mav0/` folder `dir` and associates IMU and ground truth to the frames.
    /// Errors name the file (and line) at fault; fewer than two frames inside the IMU and
    /// ground-truth span is an error too. Frame images are only read by [`Self::read_frame`].
    pub fn open(dir: &Path) -> Result<Self> {
        let (cam_csv, imu_csv, gt_csv) = (dir.join(CAM_CSV), dir.join(IMU_CSV), dir.join(GT_CSV));
        let cam = read_cam_csv(&cam_csv)?;
        let imu = read_imu_csv(&imu_csv)?;
        let gt = read_groundtruth_csv(&gt_csv)?;
        let (t_b_c, extrinsic_from_file) = read_t_bs_or_default(&dir.join(CAM_YAML))?;
        let (Some(i0), Some(i1), Some(g0), Some(g1)) =
            (imu.first(), imu.last(), gt.first(), gt.last())
        else {
            let empty = if imu.is_empty() { &imu_csv } else { &gt_csv };
            return Err(DataError::parse(empty, None, "no samples"));
        };
        // Frames are kept where both IMU and ground truth can be interpolated; camera stamps
        // increase, so the kept frames are one contiguous run.
        let (lo, hi) = (i0.0.max(g0.stamp), i1.0.min(g1.stamp));
        let first = cam.partition_point(|(s, _)| *s < lo);
        let end = cam.partition_point(|(s, _)| *s <= hi).max(first);
        if end - first < 2 {
            return Err(DataError::Invalid(format!(
                "{}: {} of {} frames lie inside the IMU and ground-truth span ({lo}..={hi} ns), \
                 at least 2 are needed",
                dir.display(),
                end - first,
                cam.len()
            )));
        }
        let kept = &cam[first..end];
        let origin = kept[0].0;
        let f: Vec<f64> = kept.iter().map(|(s, _)| offset_ns(*s, origin)).collect();
        let imu_rows = imu_at(&imu, origin, &subsample_times(&f));
        let body = body_poses_at(&gt, origin, &f);
        let camera = body.iter().map(|p| p.compose(&t_b_c)).collect();
        let data = dir.join(CAM_DATA);
        Ok(EurocSequence {
            dir: dir.to_path_buf(),
            stamps: kept.iter().map(|(s, _)| *s).collect(),
            frames: kept.iter().map(|(_, n)| data.join(n)).collect(),
            imu: imu_rows,
            body,
            camera,
            t_b_c,
            extrinsic_from_file,
            dropped: (first, cam.len() - end),
        })
    }

    /// The `mav0/` folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    /// Number of kept frames.
    pub fn len(&self) -> usize {
        self.stamps.len()
    }
    /// Whether no frame was kept (never, for an opened sequence).
    pub fn is_empty(&self) -> bool {
        self.stamps.is_empty()
    }
    /// Number of frame pairs (samples): `len() - 1`.
    pub fn pairs(&self) -> usize {
        self.len().saturating_sub(1)
    }
    /// Frames dropped for lying outside the IMU or ground-truth span: `(at the start, at the
    /// end)`.
    pub fn dropped(&self) -> (usize, usize) {
        self.dropped
    }
    /// Nanosecond stamps of the kept frames.
    pub fn stamps(&self) -> &[i64] {
        &self.stamps
    }
    /// The image file of kept frame `i`.
    pub fn frame_path(&self, i: usize) -> Option<&Path> {
        self.frames.get(i).map(PathBuf::as_path)
    }
    /// Kept frame `i` as read from its PNG (grey for EuRoC).
    pub fn read_frame_raw(&self, i: usize) -> Result<Image> {
        let p = self.frame_path(i).ok_or_else(|| {
            DataError::Invalid(format!(
                "frame {i} of {} in {}",
                self.len(),
                self.dir.display()
            ))
        })?;
        read_png(p)
    }
    /// Kept frame `i` with 3 channels.
    pub fn read_frame(&self, i: usize) -> Result<Image> {
        Ok(self.read_frame_raw(i)?.to_rgb())
    }
    /// All IMU sub-samples, `10 (len - 1) + 1` rows of `[ax, ay, az, wx, wy, wz]`.
    pub fn imu(&self) -> &[[f64; 6]] {
        &self.imu
    }
    /// The 11 IMU rows of pair `i`: samples `10 i ..= 10 i + 10`.
    pub fn imu_window(&self, i: usize) -> Option<&[[f64; 6]]> {
        self.imu.get(IMU_PER_FRAME * i..=IMU_PER_FRAME * (i + 1))
    }
    /// Ground-truth body poses `T_W_B` at the kept frames.
    pub fn body_poses(&self) -> &[Pose] {
        &self.body
    }
    /// Camera poses `T_W_C = T_W_B T_B_C` at the kept frames.
    pub fn camera_poses(&self) -> &[Pose] {
        &self.camera
    }
    /// The camera-to-body extrinsic `T_B_C`.
    pub fn t_b_c(&self) -> &Pose {
        &self.t_b_c
    }
    /// Whether `T_B_C` came from `cam0/sensor.yaml` (else it is [`EUROC_CAM0_T_BS`]).
    pub fn extrinsic_from_file(&self) -> bool {
        self.extrinsic_from_file
    }
    /// The relative-pose targets `inv(T_W_C(i)) T_W_C(i + 1)` as `[rx, ry, rz, tx, ty, tz]`.
    pub fn targets(&self) -> Vec<[f64; 6]> {
        relative_targets(&self.camera)
    }

    /// The sequence's name: the folder holding `mav0/` ("MH_04_difficult"), else the folder.
    pub fn name(&self) -> String {
        let d = match self.dir.file_name() {
            Some(n) if n == "mav0" => self.dir.parent().unwrap_or(&self.dir),
            _ => &self.dir,
        };
        d.file_name().map_or_else(
            || d.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    }

    /// The sequence in the generic form the KITTI machinery reads: camera poses, frame times
    /// in seconds from the first kept frame, IMU and frame files, with its csv files named in
    /// errors.
    pub fn to_kitti(&self) -> Result<KittiSequence> {
        let t0 = self.stamps.first().copied().unwrap_or(0);
        KittiSequence::from_parts(SequenceParts {
            name: self.name(),
            poses: self.camera.clone(),
            times: Some(
                self.stamps
                    .iter()
                    .map(|&s| offset_ns(s, t0) * 1e-9)
                    .collect(),
            ),
            calib: None,
            imu: Some(self.imu.clone()),
            images: self.frames.clone(),
            files: SequenceFiles {
                poses: self.dir.join(GT_CSV),
                times: self.dir.join(CAM_CSV),
                images: self.dir.join(CAM_DATA),
                imu: self.dir.join(IMU_CSV),
            },
        })
    }
}

/// A [`DataSource`] over EuRoC sequences, one after the other: the KITTI source's machinery
/// ([`KittiSource`]: frames from a [`FrameProvider`] resized to `h x w`, bilinear and
/// antialiased, the last two frames cached) over each sequence's [`EurocSequence::to_kitti`].
/// Grey frames are resized as read and expanded to 3 channels by the network-input step,
/// which gives the values of resizing the 3-channel image.
pub struct EurocSource(KittiSource);

impl EurocSource {
    /// A source over `seqs`, each with where its frames come from (its PNGs, or a renderer).
    pub fn new(
        seqs: Vec<(EurocSequence, Box<dyn FrameProvider + Send>)>,
        h: usize,
        w: usize,
    ) -> Result<Self> {
        let seqs = seqs
            .into_iter()
            .map(|(s, f)| Ok((s.to_kitti()?, f)))
            .collect::<Result<Vec<_>>>()?;
        Ok(EurocSource(KittiSource::new(seqs, h, w)?))
    }

    /// Sequences `names` (such as [`EUROC_TRAIN`]) under `root` (`root/NAME/mav0`), frames
    /// from their PNG files.
    pub fn open(root: &Path, names: &[&str], h: usize, w: usize) -> Result<Self> {
        let seqs = names
            .iter()
            .map(|n| {
                let s = EurocSequence::open(&sequence_dir(root, n))?;
                let frames: Box<dyn FrameProvider + Send> =
                    Box::new(PngFrames::new(s.frames.clone()));
                Ok((s, frames))
            })
            .collect::<Result<Vec<_>>>()?;
        Self::new(seqs, h, w)
    }

    /// The sequences in sample order, in the generic form the source holds.
    pub fn sequences(&self) -> impl Iterator<Item = &KittiSequence> {
        self.0.sequences()
    }

    /// Which sequence (its position) and pair sample `i` is.
    pub fn sample(&self, i: usize) -> Option<(usize, usize)> {
        self.0.sample(i)
    }
}

impl DataSource for EurocSource {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn frame_size(&self) -> (usize, usize) {
        self.0.frame_size()
    }
    fn fill(
        &mut self,
        i: usize,
        pair: &mut [f32],
        imu: &mut [f32],
        target: &mut [f32],
    ) -> std::result::Result<(), SourceError> {
        self.0.fill(i, pair, imu, target)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vio_data::pose::{mat_vec, rot_x, rot_z};

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn quaternions_match_elementary_rotations_and_slerp_halves_the_angle() {
        // q = (cos a/2, 0, 0, sin a/2) is Rz(a).
        let a = 0.8f64;
        let qz = [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()];
        let (r, want) = (quat_to_rot(qz), rot_z(a));
        assert!(close(r.as_flattened(), want.as_flattened(), 1e-12));
        let qx = [(a / 2.0).cos(), (a / 2.0).sin(), 0.0, 0.0];
        assert!(close(
            quat_to_rot(qx).as_flattened(),
            rot_x(a).as_flattened(),
            1e-12
        ));
        // Halfway from identity to Rz(0.8) is Rz(0.4); and -qz is the same rotation, so
        // slerp still takes the short way.
        let id = [1.0, 0.0, 0.0, 0.0];
        for end in [qz, qz.map(|v| -v)] {
            let h = quat_to_rot(slerp(id, end, 0.5));
            assert!(close(h.as_flattened(), rot_z(0.4).as_flattened(), 1e-12));
        }
        // At the ends slerp returns the ends.
        assert!(close(&slerp(id, qz, 1.0), &qz, 1e-12));
    }

    #[test]
    fn stamps_parse_exactly_and_brackets_weigh_linearly() {
        // 2^53 + 1 has no f64: an f64 detour would give 2^53.
        assert_eq!(parse_stamp("9007199254740993"), Some(9_007_199_254_740_993));
        assert_eq!(
            parse_stamp(" 1403636579763555583 "),
            Some(1_403_636_579_763_555_583)
        );
        assert_eq!(parse_stamp("1.4e18"), None);
        assert_eq!(bracket(&[0.0, 10.0, 20.0], 12.5), (1, 2, 0.25));
        assert_eq!(bracket(&[0.0, 10.0, 20.0], 10.0), (1, 2, 0.0));
        assert_eq!(bracket(&[0.0, 10.0, 20.0], 20.0), (2, 2, 0.0));
        // Frames 0, 100, 300 ns: sub-samples every 10 ns, then every 20 ns.
        let t = subsample_times(&[0.0, 100.0, 300.0]);
        assert_eq!(t.len(), 21);
        assert_eq!((t[1], t[10], t[11], t[20]), (10.0, 100.0, 120.0, 300.0));
    }

    #[test]
    fn t_bs_from_yaml_and_the_default() {
        let p = Path::new("cam0/sensor.yaml");
        // EuRoC's own layout: the list spread over four lines, comments around it.
        let yaml = "# General sensor definitions.\nsensor_type: camera\n\
            # Sensor extrinsics wrt. the body-frame.\nT_BS:\n  cols: 4\n  rows: 4\n  \
            data: [0.0, -1.0, 0.0, 0.5,\n         1.0, 0.0, 0.0, -0.25,\n         \
            0.0, 0.0, 1.0, 2.0,\n         0.0, 0.0, 0.0, 1.0]\nrate_hz: 20\n";
        let t = parse_t_bs(p, yaml).unwrap();
        assert_eq!(t.t, [0.5, -0.25, 2.0]);
        assert_eq!(mat_vec(&t.r, &[1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]);
        let short = yaml.replace("0.0, 0.0, 0.0, 1.0]", "0.0, 0.0, 0.0]");
        let e = parse_t_bs(p, &short).unwrap_err().to_string();
        assert!(
            e.contains("sensor.yaml:7") && e.contains("15 values"),
            "{e}"
        );
        let skew = yaml.replace("data: [0.0, -1.0", "data: [0.3, -1.0");
        assert!(parse_t_bs(p, &skew)
            .unwrap_err()
            .to_string()
            .contains("rigid"));
        // The standard cam0 extrinsic is a rotation (to its 12 printed digits).
        assert!(is_rigid(&EUROC_CAM0_T_BS));
        let (d, from_file) = read_t_bs_or_default(Path::new("/nonexistent/sensor.yaml")).unwrap();
        assert!(!from_file && d.t == [-0.0216401454975, -0.064676986768, 0.00981073058949]);
    }
}
