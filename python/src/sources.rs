//! `ulvio.open`: a recorded (or rendered) sequence as frames and IMU samples in time order.
//!
//! Every layout is read into the one form the command line runs on, a
//! [`KittiSequence`] (poses, times, IMU rows, frame files) with a [`FrameProvider`]. The
//! layouts are tried in the order of [`READERS`]; each says whether a path is its own, so a
//! new source (a ROS bag, another data set) slots in as one more reader.

use crate::arrays::{image_to_array, poses_to_array};
use crate::errors::{Fail, Res};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use ulvio::datasets::euroc::{parse_t_bs, EurocSequence};
use ulvio::datasets::folder::FolderSequence;
use ulvio::datasets::kitti::{
    read_calib, FrameProvider, KittiSequence, PngFrames, SequenceParts, SequenceWithFrames,
};
use ulvio::datasets::synth::{rendered_sequence, DriveSpec, SynthOptions, World};
use ulvio::ImuSample;

/// How to open a path.
#[derive(Clone, Debug, Default)]
pub struct OpenOptions {
    /// A calibration file for the layout (KITTI `calib.txt`, EuRoC `sensor.yaml`).
    pub calib: Option<PathBuf>,
    /// The sequence, for a root holding several (KITTI `07`).
    pub seq: Option<String>,
    /// Render this world along the sequence's poses instead of reading its images.
    pub world: Option<World>,
    /// The rendered frames' size (height, width), for `world`.
    pub size: Option<(usize, usize)>,
    /// Render only the first frames, for `world`.
    pub frames: Option<usize>,
}

/// A sequence opened: what kind it was, and its frames.
pub struct Opened {
    pub kind: &'static str,
    pub path: PathBuf,
    pub seq: KittiSequence,
    pub frames: Box<dyn FrameProvider + Send>,
}

impl Opened {
    pub fn into_parts(self) -> SequenceWithFrames {
        (self.seq, self.frames)
    }
}

/// A reader: `None` when `path` is not in its layout, else the sequence or why it cannot be
/// read.
type Reader = fn(&Path, &OpenOptions) -> Option<Res<Opened>>;

/// The layouts `ulvio.open` reads, tried in this order.
const READERS: &[(&str, Reader)] = &[
    ("euroc", open_euroc),
    ("folder", open_folder),
    ("kitti", open_kitti),
    ("bag", open_bag),
];

/// What the layouts look like, for the error about a path that is none of them.
const LAYOUTS: &str = "a KITTI root (poses/NN.txt, sequences/NN/{times.txt,image_2/}, \
    imus/NN.mat) or one of its sequences/NN folders; a folder-format sequence (frames/, \
    poses.txt, imu.csv); an EuRoC sequence (mav0/)";

/// Opens `path` as the first reader that knows its layout.
pub fn open_path(path: &Path, o: &OpenOptions) -> Res<Opened> {
    if let Some(world) = o.world {
        return open_rendered(path, o, world);
    }
    if let Err(e) = std::fs::metadata(path) {
        return Err(Fail::io(path, &e));
    }
    for (_, reader) in READERS {
        if let Some(r) = reader(path, o) {
            return r;
        }
    }
    Err(Fail::input(format!(
        "{}: not a layout ulvio reads ({LAYOUTS})",
        path.display()
    )))
}

/// A sequence rebuilt with its parts changed (a calibration, other poses).
fn rebuilt(seq: &KittiSequence, f: impl FnOnce(&mut SequenceParts)) -> Res<KittiSequence> {
    let mut parts = SequenceParts {
        name: seq.name().to_string(),
        poses: seq.poses().to_vec(),
        times: seq.times().map(<[f64]>::to_vec),
        calib: seq.calib().cloned(),
        imu: seq.imu().map(<[[f64; 6]]>::to_vec),
        images: seq.image_paths().to_vec(),
        files: seq.files().clone(),
    };
    f(&mut parts);
    Ok(KittiSequence::from_parts(parts)?)
}

/// The sequence with frames from its PNG files: an error naming `world` when it has none.
fn with_png_frames(kind: &'static str, path: &Path, seq: KittiSequence) -> Res<Opened> {
    if seq.image_paths().is_empty() {
        return Err(Fail::input(format!(
            "{}: sequence {} has no frames ({} is absent); open it with world=\"street\" \
             to render a synthetic street along its poses",
            path.display(),
            seq.name(),
            seq.files().images.display()
        )));
    }
    let frames = Box::new(PngFrames::new(seq.image_paths().to_vec()));
    Ok(Opened {
        kind,
        path: path.to_path_buf(),
        seq,
        frames,
    })
}

/// A KITTI `calib.txt` given as `calib`, replacing the sequence's own.
fn kitti_calib(seq: KittiSequence, o: &OpenOptions) -> Res<KittiSequence> {
    match &o.calib {
        None => Ok(seq),
        Some(c) => {
            let calib = read_calib(c)?;
            rebuilt(&seq, |p| p.calib = Some(calib))
        }
    }
}

/// The KITTI root and sequence `path` names: a root (with `seq`, or its one sequence), or a
/// `sequences/NN` folder.
fn kitti_root_and_seq(path: &Path, seq: Option<&str>) -> Option<Res<(PathBuf, String)>> {
    if path.join("poses").is_dir() && path.join("sequences").is_dir() {
        if let Some(s) = seq {
            return Some(Ok((path.to_path_buf(), s.to_string())));
        }
        let names = kitti_sequences(path);
        return Some(match &names[..] {
            [one] => Ok((path.to_path_buf(), one.clone())),
            [] => Err(Fail::input(format!(
                "{}: no sequence with both poses/NN.txt and sequences/NN/",
                path.display()
            ))),
            many => Err(Fail::input(format!(
                "{}: holds sequences {}; pick one with seq=",
                path.display(),
                many.join(", ")
            ))),
        });
    }
    let parent = path.parent()?;
    let root = parent.parent()?;
    let name = path.file_name()?.to_string_lossy().into_owned();
    let is_seq_dir = parent.file_name().is_some_and(|n| n == "sequences")
        && root.join("poses").join(format!("{name}.txt")).is_file();
    is_seq_dir.then(|| Ok((root.to_path_buf(), name)))
}

/// The sequences of a KITTI root that have both a pose file and a folder, sorted.
fn kitti_sequences(root: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(root.join("poses"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let p = e.path();
            if p.extension()? != "txt" {
                return None;
            }
            Some(p.file_stem()?.to_string_lossy().into_owned())
        })
        .filter(|n| root.join("sequences").join(n).is_dir())
        .collect();
    names.sort();
    names
}

fn open_kitti(path: &Path, o: &OpenOptions) -> Option<Res<Opened>> {
    let r = kitti_root_and_seq(path, o.seq.as_deref())?;
    Some(r.and_then(|(root, seq)| {
        let s = kitti_calib(KittiSequence::open(&root, &seq)?, o)?;
        with_png_frames("kitti", path, s)
    }))
}

fn open_folder(path: &Path, o: &OpenOptions) -> Option<Res<Opened>> {
    if !(path.join("frames").is_dir() && path.join("poses.txt").is_file()) {
        return None;
    }
    Some((|| {
        let s = kitti_calib(FolderSequence::open(path)?.into_sequence(), o)?;
        with_png_frames("folder", path, s)
    })())
}

fn open_euroc(path: &Path, o: &OpenOptions) -> Option<Res<Opened>> {
    let dir = if path.join("mav0").join("cam0").is_dir() {
        path.join("mav0")
    } else if path.join("cam0").join("data.csv").is_file() && path.join("imu0").is_dir() {
        path.to_path_buf()
    } else {
        return None;
    };
    Some((|| {
        let e = EurocSequence::open(&dir)?;
        let mut seq = e.to_kitti()?;
        if let Some(c) = &o.calib {
            // Another camera-to-body extrinsic: the camera poses follow from the body's.
            let text = std::fs::read_to_string(c).map_err(|err| Fail::io(c, &err))?;
            let t_b_c = parse_t_bs(c, &text)?;
            let poses = e.body_poses().iter().map(|p| p.compose(&t_b_c)).collect();
            seq = rebuilt(&seq, |p| p.poses = poses)?;
        }
        with_png_frames("euroc", path, seq)
    })())
}

fn open_bag(path: &Path, _: &OpenOptions) -> Option<Res<Opened>> {
    let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
    let is_bag = matches!(ext.as_str(), "bag" | "mcap" | "db3")
        || (path.is_dir() && path.join("metadata.yaml").is_file());
    is_bag.then(|| {
        Err(Fail::other(format!(
            "{}: ROS bags are not readable from Python yet: `ulvio run --data` replays them \
             from the command line, or convert the recording to the folder format (frames/, \
             poses.txt, imu.csv)",
            path.display()
        )))
    })
}

/// A synthetic world rendered along a KITTI sequence's poses (its IMU and times as they are).
fn open_rendered(path: &Path, o: &OpenOptions, world: World) -> Res<Opened> {
    let seq = match kitti_root_and_seq(path, o.seq.as_deref()) {
        Some(r) => r?.1,
        None => o.seq.clone().ok_or_else(|| {
            Fail::input("a rendered sequence needs seq= (the KITTI sequence whose drive it is)")
        })?,
    };
    let root = match kitti_root_and_seq(path, o.seq.as_deref()) {
        Some(Ok((root, _))) => root,
        _ => path.to_path_buf(),
    };
    let mut s = SynthOptions::new(world, DriveSpec::Kitti(seq), "unused");
    s.kitti_root = Some(root);
    if let Some((h, w)) = o.size {
        (s.height, s.width) = (Some(h), Some(w));
    }
    s.frames = o.frames;
    let (seq, frames) = rendered_sequence(&s)?;
    Ok(Opened {
        kind: "rendered",
        path: path.to_path_buf(),
        seq,
        frames,
    })
}

/// A world's name.
pub fn parse_world(s: &str) -> Res<World> {
    Ok(World::parse(s)?)
}

/// A sequence of camera frames and IMU samples, as :func:`open` returns it.
///
/// Iterating it yields :class:`ImuEvent` and :class:`FrameEvent` objects in time order, each
/// IMU sample before the frame it reaches (a sample at a frame's time comes first), ready to
/// go to :meth:`Odometry.push_imu` and :meth:`Odometry.push_frame`. ``len(source)`` is the
/// number of frames; :meth:`frame` reads one, :meth:`events` a range.
#[pyclass(module = "ulvio", name = "Source", frozen)]
pub struct PySource {
    kind: &'static str,
    path: PathBuf,
    seq: KittiSequence,
    imu: Vec<ImuSample>,
    frames: Mutex<Box<dyn FrameProvider + Send>>,
}

impl PySource {
    pub fn new(o: Opened) -> Self {
        PySource {
            kind: o.kind,
            path: o.path,
            imu: o.seq.imu_samples().unwrap_or_default(),
            seq: o.seq,
            frames: Mutex::new(o.frames),
        }
    }

    fn read_frame<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyAny>> {
        if i >= self.seq.len() {
            return Err(Fail::input(format!(
                "frame {i} of a sequence of {} frames",
                self.seq.len()
            ))
            .into());
        }
        let img = py.detach(|| -> Res<_> {
            let mut f = self
                .frames
                .lock()
                .map_err(|_| Fail::other("a frame reader failed on another thread"))?;
            Ok(f.frame(i)?)
        })?;
        image_to_array(py, img)
    }
}

#[pymethods]
impl PySource {
    /// The number of frames.
    fn __len__(&self) -> usize {
        self.seq.len()
    }

    /// The sequence's name (``"07"``, the folder's name, ``"MH_04_difficult"``).
    #[getter]
    fn name(&self) -> &str {
        self.seq.name()
    }

    /// The layout it was read as: ``"kitti"``, ``"folder"``, ``"euroc"`` or ``"rendered"``.
    #[getter]
    fn kind(&self) -> &str {
        self.kind
    }

    /// The path it was opened from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Frame times (s), ``(N,)`` float64 (KITTI's 10 Hz when the layout has none).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let t: Vec<f64> = (0..self.seq.len()).map(|i| self.seq.time(i)).collect();
        PyArray1::from_vec(py, t)
    }

    /// The ground-truth camera poses, ``(N, 4, 4)`` float64 (camera to world, camera frame
    /// x right, y down, z forward).
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(poses_to_array(py, self.seq.poses())?.into_any())
    }

    /// The IMU samples as an ``(M, 7)`` float64 array of rows ``t, ax, ay, az, wx, wy, wz``
    /// (what :meth:`Odometry.push_imu_many` takes), or ``None`` without an IMU.
    #[getter]
    fn imu<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        if self.seq.imu().is_none() {
            return Ok(None);
        }
        let flat: Vec<f64> = self
            .imu
            .iter()
            .flat_map(|s| std::iter::once(s.time).chain(s.values.iter().map(|&v| f64::from(v))))
            .collect();
        Ok(Some(
            PyArray1::from_vec(py, flat)
                .reshape([self.imu.len(), 7])?
                .into_any(),
        ))
    }

    /// The KITTI-style calibration when the sequence has one: ``{"P0": (3, 4), ..., "P3":
    /// (3, 4), "Tr": (4, 4)}`` float64 arrays; else ``None``.
    #[getter]
    fn calib<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(c) = self.seq.calib() else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        for (k, p) in c.p.iter().enumerate() {
            d.set_item(
                format!("P{k}"),
                PyArray1::from_vec(py, p.to_vec()).reshape([3, 4])?,
            )?;
        }
        d.set_item("Tr", crate::arrays::pose_to_array(py, &c.tr)?)?;
        Ok(Some(d))
    }

    /// Frame ``i`` as read (or rendered): uint8 ``(H, W, 3)`` RGB or ``(H, W)`` grey, at the
    /// size it has on disk.
    fn frame<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyAny>> {
        self.read_frame(py, i)
    }

    /// The events of frames ``start`` to ``end`` (not included; ``None``: to the last): the
    /// IMU samples from the last one at or before frame ``start``'s time on, each frame after
    /// the samples up to its time.
    #[pyo3(signature = (start = 0, end = None))]
    fn events(slf: Bound<'_, Self>, start: usize, end: Option<usize>) -> PyResult<EventIter> {
        let s = slf.get();
        let n = s.seq.len();
        let end = end.unwrap_or(n).min(n);
        if start >= end {
            return Err(Fail::input(format!("frames {start}..{end} of {n}: none")).into());
        }
        let t0 = s.seq.time(start);
        let imu = s.imu.partition_point(|x| x.time <= t0).saturating_sub(1);
        Ok(EventIter {
            source: slf.clone().unbind(),
            frame: start,
            end,
            imu,
        })
    }

    fn __iter__(slf: Bound<'_, Self>) -> PyResult<EventIter> {
        Self::events(slf, 0, None)
    }

    fn __repr__(&self) -> String {
        format!(
            "Source(kind={:?}, name={:?}, frames={}, imu_samples={}, path={:?})",
            self.kind,
            self.seq.name(),
            self.seq.len(),
            self.imu.len(),
            self.path.display().to_string()
        )
    }
}

/// The iterator of a :class:`Source`'s events.
#[pyclass(module = "ulvio", name = "EventIter")]
pub struct EventIter {
    source: Py<PySource>,
    frame: usize,
    end: usize,
    imu: usize,
}

#[pymethods]
impl EventIter {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        if self.frame >= self.end {
            return Ok(None);
        }
        let src = self.source.bind(py).get();
        let t = src.seq.time(self.frame);
        if let Some(s) = src.imu.get(self.imu).filter(|s| s.time <= t) {
            self.imu += 1;
            let ev = ImuEvent {
                t: s.time,
                accel: s.accel().map(f64::from),
                gyro: s.gyro().map(f64::from),
            };
            return Ok(Some(Py::new(py, ev)?.into_any()));
        }
        let image = src.read_frame(py, self.frame)?.unbind();
        let ev = FrameEvent {
            t,
            index: self.frame,
            image,
        };
        self.frame += 1;
        Ok(Some(Py::new(py, ev)?.into_any()))
    }
}

/// One IMU sample of a :class:`Source`: time ``t`` (s), ``accel`` (m/s^2) and ``gyro``
/// (rad/s), body frame.
#[pyclass(module = "ulvio", name = "ImuEvent", frozen)]
pub struct ImuEvent {
    /// The sample's time (s).
    #[pyo3(get)]
    t: f64,
    accel: [f64; 3],
    gyro: [f64; 3],
}

#[pymethods]
impl ImuEvent {
    /// ``"imu"``.
    #[getter]
    fn kind(&self) -> &'static str {
        "imu"
    }

    /// Specific force with gravity, ``(3,)`` float64, m/s^2.
    #[getter]
    fn accel<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.accel.to_vec())
    }

    /// Angular rate, ``(3,)`` float64, rad/s.
    #[getter]
    fn gyro<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.gyro.to_vec())
    }

    fn __repr__(&self) -> String {
        format!(
            "ImuEvent(t={}, accel={:?}, gyro={:?})",
            self.t, self.accel, self.gyro
        )
    }
}

/// One camera frame of a :class:`Source`: time ``t`` (s), its ``index`` in the sequence and
/// the ``image`` (uint8 ``(H, W, 3)`` or ``(H, W)``).
#[pyclass(module = "ulvio", name = "FrameEvent", frozen)]
pub struct FrameEvent {
    /// The frame's time (s).
    #[pyo3(get)]
    t: f64,
    /// The frame's index in the sequence.
    #[pyo3(get)]
    index: usize,
    /// The pixels, uint8 ``(H, W, 3)`` RGB or ``(H, W)`` grey.
    #[pyo3(get)]
    image: Py<PyAny>,
}

#[pymethods]
impl FrameEvent {
    /// ``"frame"``.
    #[getter]
    fn kind(&self) -> &'static str {
        "frame"
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let shape = self
            .image
            .bind(py)
            .getattr("shape")
            .and_then(|s| s.repr())
            .map(|s| s.to_string())
            .unwrap_or_default();
        format!(
            "FrameEvent(t={}, index={}, image=<uint8 {shape}>)",
            self.t, self.index
        )
    }
}
