//! The module functions: `open`, `run`, `eval`, `corrupt`, `synth`.

use crate::arrays::{image_to_array, poses_from_array, poses_to_array, ImageArg};
use crate::errors::{Fail, Res};
use crate::model::PyModel;
use crate::odometry::{pool, PyOdometry};
use crate::sources::{open_path, parse_world, OpenOptions, PySource};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;
use ulvio::data::pose::chain;
use ulvio::data::{DataSource, IMU_VALUES, POSE_VALUES};
use ulvio::datasets::corrupt::{Corruption, Kind};
use ulvio::datasets::kitti::{KittiSource, SequenceWithFrames};
use ulvio::datasets::metrics::{odometry_errors, Align};
use ulvio::datasets::resize::as_frame;
use ulvio::datasets::schedule::{Schedule, ScheduledFrames};
use ulvio::datasets::synth::{synth_to_folder, DriveSpec, SynthOptions};
use ulvio::datasets::trajectory::{pair, read_trajectory, PoseFormat, Trajectory};
use ulvio::{Pose, Session};

/// Opens a recorded sequence for reading its frames and IMU in time order.
///
/// ``path`` is a KITTI root (``poses/NN.txt``, ``sequences/NN/times.txt`` and ``image_2/``,
/// ``imus/NN.mat``; ``seq`` picks the sequence when it holds several) or one of its
/// ``sequences/NN`` folders, a folder-format sequence (``frames/``, ``poses.txt``,
/// ``imu.csv``) or an EuRoC sequence (``mav0/``): the layouts ``ulvio run`` reads.
/// ``calib`` replaces the layout's calibration file (KITTI ``calib.txt``, EuRoC
/// ``sensor.yaml``). ``world="street"`` renders a synthetic street along the sequence's real
/// poses instead of reading images (``path`` then is the KITTI root of its poses, times and
/// IMU). Raises :class:`FileError` for a missing or malformed file.
///
/// An EuRoC sequence is read with the data set's loader (frames as they are, the IMU
/// interpolated onto 10 sub-samples per frame interval, the camera's poses from the ground
/// truth and cam0's ``T_BS``), as training reads it; :func:`run` replays an EuRoC folder,
/// like a ROS bag, as a robot's recording, as ``ulvio run`` does (``open`` does not read bags
/// yet: it raises :class:`Error`).
#[pyfunction]
#[pyo3(signature = (path, calib = None, *, seq = None, world = None))]
pub fn open(
    py: Python<'_>,
    path: PathBuf,
    calib: Option<PathBuf>,
    seq: Option<String>,
    world: Option<&str>,
) -> PyResult<PySource> {
    let o = OpenOptions {
        calib,
        seq,
        world: world.map(parse_world).transpose()?,
        ..Default::default()
    };
    let opened = py.detach(|| open_path(&path, &o))?;
    Ok(PySource::new(opened))
}

/// `frames=`: a `(start, end)` tuple (end `None`: to the last) or a slice.
fn frame_range(obj: Option<&Bound<'_, PyAny>>) -> Res<(usize, Option<usize>)> {
    let Some(obj) = obj else {
        return Ok((0, None));
    };
    if let Ok(s) = obj.cast::<PySlice>() {
        let get = |name: &str| -> Res<Option<usize>> {
            let v = s.getattr(name)?;
            if v.is_none() {
                return Ok(None);
            }
            v.extract::<usize>().map(Some).map_err(|_| {
                Fail::input(format!("frames: slice {name} must be a non-negative int"))
            })
        };
        if get("step")?.is_some_and(|st| st != 1) {
            return Err(Fail::input("frames: a slice with step 1"));
        }
        return Ok((get("start")?.unwrap_or(0), get("stop")?));
    }
    obj.extract::<(usize, Option<usize>)>()
        .map_err(|_| Fail::input("frames: (start, end) with end None for the last, or a slice"))
}

fn to_f64(v: &[f32]) -> [f64; 6] {
    std::array::from_fn(|k| f64::from(v[k]))
}

/// Runs a sequence through the network and returns the estimated trajectory, ``(N, 4, 4)``
/// float64: the camera poses relative to the first frame run (identity first), one per frame
/// of the range.
///
/// Without ``odometry`` this is exactly what ``ulvio run`` computes (same sources, same
/// arguments: ``frames``, ``schedule``, ``seed``, ``world``, network size ``height x width``;
/// ``seq``/``calib`` as :func:`open` takes them): each frame pair with its IMU window
/// through the network, nothing adapting, the relative poses chained from the identity.
/// A recording (a ROS 2 bag, ``.mcap`` or rosbag2 folder; a ROS 1 ``.bag``; an EuRoC folder
/// without ``seq``) is replayed as ``ulvio run`` replays it: each frame rectified through
/// ``calib`` (Kalibr's ``camchain-imucam.yaml``; an EuRoC folder's own ``sensor.yaml`` files
/// without it), the IMU rotated into the body frame onto the camera's clock, frames thinned to
/// 10 Hz (``image_topic`` / ``imu_topic`` pick the topics when there are several); the
/// trajectory has one pose per kept frame, and what ``ulvio run`` would warn of (a camera that
/// sees less than the network's view, a calibration without ``T_cam_imu``, a recording cut
/// short) is issued as a :class:`UserWarning`. With an :class:`Odometry` (calibrated beforehand),
/// the frames and IMU samples of a sequence are streamed
/// through it instead, adapting as it goes (it is reset first; its own size applies).
///
/// ``frames`` is ``(start, end)`` (end not included, ``None`` for the last) or a slice;
/// ``schedule`` corrupts the frames (``"stationary:blur:3"``, ``"shift:blur:3:22:88"``,
/// ``"continual:blur,rain:3:200"``) drawing from ``seed``. The GIL is released while it runs;
/// Ctrl-C stops it between frames (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (path, *, seq = None, calib = None, world = None, model = None, height = 256,
    width = 512, frames = None, schedule = "clean", seed = 0, threads = None, odometry = None,
    image_topic = None, imu_topic = None))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    path: PathBuf,
    seq: Option<String>,
    calib: Option<PathBuf>,
    world: Option<&str>,
    model: Option<PyRef<'_, PyModel>>,
    height: usize,
    width: usize,
    frames: Option<&Bound<'_, PyAny>>,
    schedule: &str,
    seed: u64,
    threads: Option<usize>,
    odometry: Option<Bound<'py, PyOdometry>>,
    image_topic: Option<String>,
    imu_topic: Option<String>,
) -> PyResult<Bound<'py, PyAny>> {
    if seq.is_none() && world.is_none() && crate::replay::is_recording(&path) {
        if odometry.is_some() || frames.is_some() || schedule != "clean" {
            return Err(Fail::input(
                "a recording (a bag, an EuRoC folder) runs whole, as `ulvio run` runs it: \
                 frames=, schedule= and odometry= take KITTI-layout and folder sequences",
            )
            .into());
        }
        let topics = crate::replay::Topics {
            image: image_topic,
            imu: imu_topic,
        };
        let m = model.as_deref();
        let (net, threads) =
            py.detach(|| -> Res<_> { Ok((PyModel::build_or_embedded(m)?, pool(threads)?)) })?;
        let (poses, _times, warnings) = interruptible(py, &threads, |stop| {
            crate::replay::replay(
                &path,
                calib.as_deref(),
                &topics,
                &net,
                (height, width),
                stop,
            )
        })?;
        // What `ulvio run` prints once as a warning, Python's warnings machinery hears.
        for w in warnings {
            let msg = std::ffi::CString::new(w.replace('\0', " "))
                .map_err(|e| Fail::input(e.to_string()))?;
            PyErr::warn(
                py,
                &py.get_type::<pyo3::exceptions::PyUserWarning>(),
                &msg,
                1,
            )?;
        }
        return Ok(poses_to_array(py, &poses)?.into_any());
    }
    let (start, end) = frame_range(frames)?;
    if let Some(e) = end.filter(|&e| start.saturating_add(2) > e) {
        return Err(
            Fail::input(format!("frames {start}..{e}: a run needs 2 frames or more")).into(),
        );
    }
    let schedule = Schedule::parse(schedule, seed, false).map_err(Fail::from)?;
    let (h, w) = match &odometry {
        Some(o) => {
            let o = o.borrow();
            (o.odo.config().height, o.odo.config().width)
        }
        None => (height, width),
    };
    let o = OpenOptions {
        calib,
        seq,
        world: world.map(parse_world).transpose()?,
        size: Some((h, w)),
        frames: end,
    };
    let opened = py.detach(|| open_path(&path, &o))?;
    let name = opened.seq.name().to_string();
    let seq_frames = ScheduledFrames::apply(opened.into_parts(), schedule);
    let n = seq_frames.0.len();
    let end = end.unwrap_or(n);
    if end > n || start.saturating_add(2) > end {
        return Err(Fail::input(format!(
            "frames {start}..{end}: sequence {name} has {n} frames"
        ))
        .into());
    }
    let poses = match odometry {
        Some(o) => stream(py, &mut o.borrow_mut(), seq_frames, start, end)?,
        None => infer(
            py,
            model.as_deref(),
            threads,
            seq_frames,
            (h, w),
            start,
            end,
        )?,
    };
    Ok(poses_to_array(py, &poses)?.into_any())
}

/// Runs `work` on a thread of its own inside `pool` (one `install` for the whole loop, as the
/// command line does), while this thread waits without the GIL, taking it for a moment every
/// 50 ms to check for signals: Ctrl-C sets the flag `work` checks between frames, and its
/// KeyboardInterrupt is raised once the work has stopped.
fn interruptible<R: Send>(
    py: Python<'_>,
    pool: &tensor::Threads,
    work: impl FnOnce(&AtomicBool) -> Res<R> + Send,
) -> PyResult<R> {
    let stop = AtomicBool::new(false);
    let done = (Mutex::new(false), Condvar::new());
    std::thread::scope(|s| {
        let h = s.spawn(|| {
            // Set `done` even when the work panics, so that the wait below ends.
            struct Done<'a>(&'a (Mutex<bool>, Condvar));
            impl Drop for Done<'_> {
                fn drop(&mut self) {
                    if let Ok(mut d) = self.0 .0.lock() {
                        *d = true;
                    }
                    self.0 .1.notify_all();
                }
            }
            let _done = Done(&done);
            pool.install(|| work(&stop))
        });
        let mut interrupt = None;
        loop {
            let finished = py.detach(|| {
                let (lock, cv) = &done;
                let d = lock.lock().unwrap_or_else(|e| e.into_inner());
                let (d, _) = cv
                    .wait_timeout_while(d, Duration::from_millis(50), |d| !*d)
                    .unwrap_or_else(|e| e.into_inner());
                *d
            });
            if finished {
                break;
            }
            if let Err(e) = py.check_signals() {
                stop.store(true, Ordering::Relaxed);
                interrupt = Some(e);
            }
        }
        let r = py
            .detach(|| h.join())
            .map_err(|_| Fail::other("the native run panicked"))?;
        match interrupt {
            Some(e) => Err(e),
            None => Ok(r?),
        }
    })
}

fn interrupted() -> Fail {
    Fail::other("interrupted")
}

/// `ulvio run`'s loop: pairs through the network with a [`Session`], chained.
fn infer(
    py: Python<'_>,
    model: Option<&PyModel>,
    threads: Option<usize>,
    seq_frames: SequenceWithFrames,
    (h, w): (usize, usize),
    start: usize,
    end: usize,
) -> PyResult<Vec<Pose>> {
    let (net, threads) =
        py.detach(|| -> Res<_> { Ok((PyModel::build_or_embedded(model)?, pool(threads)?)) })?;
    let imu_file = seq_frames.0.files().imu.clone();
    let mut src = KittiSource::new(vec![seq_frames], h, w).map_err(Fail::from)?;
    let fused = interruptible(py, &threads, |stop| {
        let (mut pair, mut imu, mut target) = (
            vec![0.0; 6 * h * w],
            vec![0.0; IMU_VALUES],
            vec![0.0; POSE_VALUES],
        );
        let mut session = Session::new();
        let mut fused = Vec::with_capacity(end - start - 1);
        for i in start..end - 1 {
            if stop.load(Ordering::Relaxed) {
                return Err(interrupted());
            }
            src.fill(i, &mut pair, &mut imu, &mut target)?;
            if let Some(k) = imu.iter().position(|v| !v.is_finite()) {
                return Err(Fail::input(format!(
                    "{}: IMU row {} (pair {i}, frames {i} to {}) holds a non-finite value: the \
                     network cannot take it",
                    imu_file.display(),
                    10 * i + k / 6,
                    i + 1
                )));
            }
            let y = session.run(&net, &pair, tensor::Shape::from([1, 6, h, w]), &imu)?;
            fused.push(to_f64(y.fused));
        }
        Ok(fused)
    })?;
    Ok(chain(&fused))
}

/// The frames and IMU samples streamed through an odometry (reset first).
fn stream(
    py: Python<'_>,
    o: &mut PyOdometry,
    (seq, mut frames): SequenceWithFrames,
    start: usize,
    end: usize,
) -> PyResult<Vec<Pose>> {
    let imu = seq
        .imu_samples()
        .ok_or_else(|| Fail::input(format!("sequence {} has no IMU", seq.name())))?;
    o.odo.reset();
    let (odo, pool) = (&mut o.odo, &o.pool);
    interruptible(py, pool, |stop| {
        let t0 = seq.time(start);
        let mut next = imu.partition_point(|s| s.time <= t0).saturating_sub(1);
        let mut poses = vec![Pose::IDENTITY];
        for i in start..end {
            if stop.load(Ordering::Relaxed) {
                return Err(interrupted());
            }
            let t = seq.time(i);
            let upto = next + imu[next..].partition_point(|s| s.time <= t);
            odo.push_imu_many(&imu[next..upto])?;
            next = upto;
            let img = frames.frame(i)?;
            if let Some(e) = odo.push_frame(&as_frame(&img)?, t)? {
                poses.push(e.pose);
            }
        }
        Ok(poses)
    })
}

/// A pose-file path or a pose array as a trajectory.
fn trajectory(obj: &Bound<'_, PyAny>, what: &str, format: Option<PoseFormat>) -> Res<Trajectory> {
    if let Ok(p) = obj.extract::<PathBuf>() {
        return Ok(read_trajectory(&p, format)?);
    }
    Ok(Trajectory {
        path: PathBuf::from(format!("<{what} array>")),
        format: PoseFormat::Kitti,
        times: None,
        poses: poses_from_array(obj, what)?,
    })
}

/// The errors of an estimated trajectory against the ground truth, as ``ulvio eval --json``
/// prints them: ``{"t_rel": %, "r_rel": deg/100 m, "t_rmse": m, "r_rmse": deg, "ate": m}``,
/// ``None`` for a value that is not finite or absent (``t_rel`` and ``r_rel`` need a segment
/// of 100 m or more).
///
/// ``gt`` and ``est`` are pose files (KITTI or TUM, told apart by their columns, or as
/// ``format`` says; TUM against TUM pair by timestamp as evo does) or arrays of poses
/// ``(N, 4, 4)``, ``(N, 3, 4)`` or ``(N, 12)`` (paired line by line). ``align`` is ``"none"``,
/// ``"se3"`` or ``"sim3"`` (the ATE's alignment, as evo's ``-a`` / ``-as``).
#[pyfunction]
#[pyo3(signature = (gt, est, align = "se3", format = None))]
pub fn eval<'py>(
    py: Python<'py>,
    gt: &Bound<'py, PyAny>,
    est: &Bound<'py, PyAny>,
    align: &str,
    format: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let align: Align = align.parse().map_err(Fail::Input)?;
    let format: Option<PoseFormat> = format.map(|f| f.parse().map_err(Fail::Input)).transpose()?;
    let g = trajectory(gt, "gt", format)?;
    let e = trajectory(est, "est", format)?;
    let errs = py.detach(|| -> Res<_> {
        let p = pair(&g, &e)?;
        Ok(odometry_errors(&p.est, &p.gt, align))
    })?;
    let d = PyDict::new(py);
    let num = |v: Option<f64>| v.filter(|x| x.is_finite());
    d.set_item("t_rel", num(errs.t_rel))?;
    d.set_item("r_rel", num(errs.r_rel))?;
    d.set_item("t_rmse", num(Some(errs.t_rmse)))?;
    d.set_item("r_rmse", num(Some(errs.r_rmse)))?;
    d.set_item("ate", num(Some(errs.ate)))?;
    Ok(d)
}

/// The corruption kinds' names.
pub fn kind_names() -> Vec<&'static str> {
    Kind::ALL.iter().map(|k| k.name()).collect()
}

/// An image corrupted as the environment simulator does: ``kind`` one of
/// :data:`CORRUPTIONS` (``"blur"``, ``"rain"``, ``"snow"``, ...), ``severity`` 1 (mild) to
/// 5. Deterministic: the random kinds draw from ``seed`` and ``frame`` (or ``seed`` alone
/// when ``fixed``, one random layer for every frame of a clip). Takes and returns uint8
/// ``(H, W, 3)`` or ``(H, W)`` (a new array).
#[pyfunction]
#[pyo3(signature = (image, kind, severity, seed = 0, *, frame = 0, fixed = false))]
pub fn corrupt<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    kind: &str,
    severity: u8,
    seed: u64,
    frame: u64,
    fixed: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let img = ImageArg::one(image, "image")?;
    let kind: Kind = kind.parse().map_err(Fail::from)?;
    let c = Corruption::new(kind, severity, seed, fixed).map_err(Fail::from)?;
    let src = img.to_image();
    drop(img);
    let out = py.detach(|| c.apply(&src, frame)).map_err(Fail::from)?;
    image_to_array(py, out)
}

/// Renders a synthetic drive into a KITTI-layout folder under ``out`` (as ``ulvio synth``):
/// ``sequences/SEQ/image_2/*.png``, ``times.txt``, ``calib.txt``, ``poses/SEQ.txt`` and
/// ``imus/SEQ.mat``; returns ``out``, ready for :func:`open` and :func:`run`.
///
/// ``drive`` is ``"procedural:SEED"``, ``"loop:SEED"`` or ``"kitti:NN"`` (a real KITTI
/// trajectory and IMU, read under ``kitti_root``); ``world`` ``"street"`` or ``"drone"``;
/// ``frames`` renders only the first ones; ``height``/``width`` default to 256 x 512 streets,
/// 480 x 752 drone; ``seed`` is the scene's; ``seq`` the sequence's name (default the KITTI
/// number, or ``"00"``).
#[pyfunction]
#[pyo3(signature = (out, *, drive = "procedural:0", world = "street", frames = None, height = None,
    width = None, seed = 0, kitti_root = None, seq = None))]
#[allow(clippy::too_many_arguments)]
pub fn synth(
    py: Python<'_>,
    out: PathBuf,
    drive: &str,
    world: &str,
    frames: Option<usize>,
    height: Option<usize>,
    width: Option<usize>,
    seed: u64,
    kitti_root: Option<PathBuf>,
    seq: Option<String>,
) -> PyResult<PathBuf> {
    let mut o = SynthOptions::new(
        parse_world(world)?,
        DriveSpec::parse(drive).map_err(Fail::from)?,
        &out,
    );
    o.kitti_root = kitti_root;
    o.frames = frames;
    o.seed = seed;
    o.height = height;
    o.width = width;
    o.seq = seq;
    py.detach(|| synth_to_folder(&o, |_, _| {}))
        .map_err(Fail::from)?;
    Ok(out)
}
