//! `ulvio.Odometry` and `ulvio.Estimate`: the streaming odometry that adapts online.

use crate::arrays::{f64_array, pose_to_array, FrameSet, ImageArg};
use crate::errors::{Fail, Res};
use crate::model::{need_decoder, PyModel};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use std::path::PathBuf;
use ulvio::{Config, Estimate, ImuSample, Odometry, Optimizer, Threads, Update};

/// A worker pool of `threads` (`None`: one per core).
pub fn pool(threads: Option<usize>) -> Res<Threads> {
    if threads == Some(0) {
        return Err(Fail::input(
            "threads must be at least 1 (None: one per core)",
        ));
    }
    Ok(Threads::new(threads.unwrap_or(0))?)
}

/// Visual-inertial odometry that adapts online, frame by frame.
///
/// ``Odometry(model=None, height=256, width=512, threads=None, *, lr=None)`` runs ``model``
/// (default: the embedded weights) on frames resized to ``height x width`` (the network's
/// input; camera images of any size are resized inside, as the reference pipeline does). It
/// owns a pool of ``threads`` worker threads (default one per core) and releases the GIL while
/// it computes, so odometries on different Python threads run in parallel.
///
/// Before driving, record what clean frames look like (:meth:`calibrate_source`) and, for each
/// known degradation, what its frames look like (:meth:`add_domain`); or
/// :meth:`load_dictionary`. Then push IMU samples as they arrive and each camera frame once
/// the samples up to its time are in (:meth:`push_imu`, :meth:`push_frame`). Pairs whose
/// frames match a degraded domain adapt that domain's BatchNorm row, with the inertial-only
/// pose as the teacher. A rejected call leaves the odometry exactly as it was. One odometry
/// serves one thread at a time: a call while another thread's is running raises RuntimeError.
///
/// IMU: body frame (x forward, y left, z up), specific force with gravity in m/s^2 (``az``
/// about +9.8 at rest) and angular rate in rad/s. Poses: camera frame (x right, y down,
/// z forward), metres. One clock, in seconds, for frames and IMU.
#[pyclass(module = "ulvio", name = "Odometry")]
pub struct PyOdometry {
    pub(crate) odo: Odometry,
    pub(crate) pool: Threads,
    model_name: String,
}

impl PyOdometry {
    /// Runs `f` on the odometry and its pool, without the GIL.
    pub(crate) fn with<R: Send>(
        &mut self,
        py: Python<'_>,
        f: impl FnOnce(&mut Odometry) -> Res<R> + Send,
    ) -> Res<R> {
        let (odo, pool) = (&mut self.odo, &self.pool);
        py.detach(|| pool.install(|| f(odo)))
    }
}

#[pymethods]
impl PyOdometry {
    #[new]
    #[pyo3(signature = (model = None, height = 256, width = 512, threads = None, *, lr = None))]
    fn new(
        py: Python<'_>,
        model: Option<PyRef<'_, PyModel>>,
        height: usize,
        width: usize,
        threads: Option<usize>,
        lr: Option<f32>,
    ) -> PyResult<Self> {
        let m = model.as_deref();
        let name = m.map_or("embedded".to_string(), |m| m.name_str().to_string());
        let r = py.detach(|| -> Res<Self> {
            let net = PyModel::build_or_embedded(m)?;
            need_decoder(&net)?;
            let mut cfg = Config::new(width, height);
            if let Some(lr) = lr {
                cfg = cfg.with_optimizer(Optimizer::sgd(lr));
            }
            Ok(PyOdometry {
                odo: Odometry::new(net, cfg)?,
                pool: pool(threads)?,
                model_name: name,
            })
        });
        Ok(r?)
    }

    /// Records the source (clean) domain from consecutive clean frames: a list of uint8
    /// images ``(H, W, 3)`` or ``(H, W)``, or one ``(N, H, W, 3)`` / ``(N, H, W)`` array;
    /// ``N`` frames give ``N - 1`` pairs (17 frames, 16 pairs, is the usual). Needed once
    /// before the first frame; calling it again re-records it.
    fn calibrate_source(&mut self, py: Python<'_>, frames: &Bound<'_, PyAny>) -> PyResult<()> {
        let set = FrameSet::new(frames, "frames")?;
        let frames = set.frames()?;
        self.with(py, |o| {
            Ok(o.calibrate_source_frames(&frames).map(|_| ())?)
        })?;
        Ok(())
    }

    /// Adds a known degraded domain (blur, rain, night, ...) from consecutive frames of it
    /// (as :meth:`calibrate_source` takes them): a new dictionary row, a copy of the source
    /// row, that adapts when frames like these come. Returns its index ``k`` (1, 2, ...).
    fn add_domain(&mut self, py: Python<'_>, frames: &Bound<'_, PyAny>) -> PyResult<usize> {
        let set = FrameSet::new(frames, "frames")?;
        let frames = set.frames()?;
        Ok(self.with(py, |o| Ok(o.add_domain_frames(&frames)?))?)
    }

    /// Buffers one IMU sample taken at ``t`` (s): ``accel`` (m/s^2, with gravity) and ``gyro``
    /// (rad/s), 3 values each, body frame. Samples come in time order, each once, at any
    /// rate. Raises :class:`InputError` for a non-finite value or a time not after the
    /// previous sample's.
    fn push_imu(
        &mut self,
        t: f64,
        accel: &Bound<'_, PyAny>,
        gyro: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let a = three(accel, "accel")?;
        let g = three(gyro, "gyro")?;
        self.odo
            .push_imu(ImuSample::from_parts(t, a, g))
            .map_err(Fail::from)?;
        Ok(())
    }

    /// Buffers many IMU samples at once: an ``(N, 7)`` array of rows ``t, ax, ay, az, wx, wy,
    /// wz`` (any float dtype). All are checked before any is buffered.
    fn push_imu_many(&mut self, samples: &Bound<'_, PyAny>) -> PyResult<()> {
        let s = imu_rows(samples, "samples")?;
        self.odo.push_imu_many(&s).map_err(Fail::from)?;
        Ok(())
    }

    /// Feeds one camera frame taken at ``t`` (s): a uint8 ``(H, W, 3)`` RGB or ``(H, W)`` grey
    /// array of any size. A C-contiguous array is read in place, without a copy (do not write
    /// to it from another thread meanwhile); any other (a crop, a flipped view) is copied
    /// once. Returns ``None`` for the first frame, which starts the stream, else the pair's
    /// :class:`Estimate`.
    ///
    /// The IMU samples pushed so far must reach from the previous frame's time to ``t``
    /// (:class:`ImuCoverageError` otherwise: push them, then the frame again).
    fn push_frame(
        &mut self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
        t: f64,
    ) -> PyResult<Option<PyEstimate>> {
        let img = ImageArg::one(image, "image")?;
        let frame = img.frame(0)?;
        let e = self.with(py, |o| Ok(o.push_frame(&frame, t)?))?;
        Ok(e.map(PyEstimate::from))
    }

    /// Forgets the stream (previous frame, buffered IMU, pose, speed), keeping the dictionary
    /// and the proxies: the next frame starts a new trajectory at the identity.
    fn reset(&mut self) {
        self.odo.reset();
    }

    /// Saves the dictionary rows, the proxies and the distance maps to ``path`` (safetensors,
    /// written atomically). Needs the source domain recorded.
    fn save_dictionary(&mut self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        Ok(self.with(py, |o| Ok(o.save_dictionary(&path)?))?)
    }

    /// Replaces the dictionary, proxies and distance maps by those saved in ``path``; raises
    /// :class:`FileError` (leaving the odometry as it was) for a file that is not one, or one
    /// of another model.
    fn load_dictionary(&mut self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        Ok(self.with(py, |o| Ok(o.load_dictionary(&path)?))?)
    }

    /// The latest frame's pose relative to the first frame's, ``(4, 4)`` float64.
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        pose_to_array(py, self.odo.pose())
    }

    /// Frames accepted since the start (or the last :meth:`reset`).
    #[getter]
    fn frames(&self) -> u64 {
        self.odo.frames()
    }

    /// Dictionary rows: 1 (the source) plus one per known or created domain.
    #[getter]
    fn domains(&self) -> usize {
        self.odo.dictionary().rows()
    }

    /// The worker threads of this odometry's pool.
    #[getter]
    fn threads(&self) -> usize {
        self.pool.count()
    }

    /// The network's input height.
    #[getter]
    fn height(&self) -> usize {
        self.odo.config().height
    }

    /// The network's input width.
    #[getter]
    fn width(&self) -> usize {
        self.odo.config().width
    }

    fn __repr__(&self) -> String {
        let c = self.odo.config();
        format!(
            "Odometry(model={:?}, height={}, width={}, threads={}, domains={}, frames={})",
            self.model_name,
            c.height,
            c.width,
            self.pool.count(),
            self.odo.dictionary().rows(),
            self.odo.frames()
        )
    }
}

/// Three finite-or-not numbers (the odometry checks finiteness).
fn three(obj: &Bound<'_, PyAny>, what: &str) -> Res<[f32; 3]> {
    let (shape, v) = f64_array(obj, what)?;
    if v.len() != 3 || shape.len() > 1 {
        return Err(Fail::input(format!(
            "{what}: shape {shape:?}, expected 3 values"
        )));
    }
    Ok([v[0] as f32, v[1] as f32, v[2] as f32])
}

/// IMU samples from an `(N, 7)` array.
pub fn imu_rows(obj: &Bound<'_, PyAny>, what: &str) -> Res<Vec<ImuSample>> {
    let (shape, v) = f64_array(obj, what)?;
    if shape.len() != 2 || shape[1] != 7 {
        return Err(Fail::input(format!(
            "{what}: shape {shape:?}, expected (N, 7): t, ax, ay, az, wx, wy, wz"
        )));
    }
    Ok(v.chunks_exact(7)
        .map(|r| ImuSample::new(r[0], std::array::from_fn(|k| r[k + 1] as f32)))
        .collect())
}

/// What one frame pair gave (returned by :meth:`Odometry.push_frame`).
#[pyclass(module = "ulvio", name = "Estimate", frozen)]
pub struct PyEstimate {
    e: Estimate,
}

impl From<Estimate> for PyEstimate {
    fn from(e: Estimate) -> Self {
        PyEstimate { e }
    }
}

fn widen(v: [f32; 6]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

#[pymethods]
impl PyEstimate {
    /// This frame's time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.e.time
    }

    /// The fused motion from the previous frame to this one, ``(6,)`` float64
    /// ``[rx, ry, rz, tx, ty, tz]``: Euler angles in radians (``R = Rz Ry Rx``) and metres,
    /// camera frame. Output before this pair's update.
    #[getter]
    fn relative<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, widen(self.e.fused.to_array()))
    }

    /// The inertial-only motion (the inertial decoder's), same layout as :attr:`relative`.
    #[getter]
    fn inertial<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, widen(self.e.inertial.to_array()))
    }

    /// The pseudo-label of this pair's step: :attr:`inertial` with its translation rescaled
    /// by the speed filter.
    #[getter]
    fn label<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, widen(self.e.label.to_array()))
    }

    /// This frame's pose relative to the first frame's, ``(4, 4)`` float64.
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        pose_to_array(py, &self.e.pose)
    }

    /// The matched dictionary row: 0 the source (clean), ``k`` the k-th domain.
    #[getter]
    fn domain(&self) -> usize {
        self.e.domain.k
    }

    /// The distance of this pair's domain feature to the matched row's proxy.
    #[getter]
    fn domain_distance(&self) -> f32 {
        self.e.domain.distance
    }

    /// Whether the matched row was created for this pair (open-set matching).
    #[getter]
    fn new_domain(&self) -> bool {
        self.e.domain.created
    }

    /// What the adaptation did: ``"frozen"`` (the source row, no step), ``"applied"`` (one
    /// step on the row) or ``"skipped"`` (a step asked for but not taken: a non-finite or
    /// outlying loss).
    #[getter]
    fn update(&self) -> &'static str {
        update_name(self.e.update)
    }

    /// The adaptation loss of this pair, before the update.
    #[getter]
    fn loss(&self) -> f32 {
        self.e.loss
    }

    /// Wall time of the native call, milliseconds.
    #[getter]
    fn elapsed_ms(&self) -> f64 {
        self.e.elapsed.as_secs_f64() * 1e3
    }

    /// The pair's 32-value domain feature, ``(32,)`` float32.
    #[getter]
    fn ddf<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.e.ddf.to_vec())
    }

    fn __repr__(&self) -> String {
        let f = self.e.fused;
        format!(
            "Estimate(time={}, relative=[{:.4}, {:.4}, {:.4}, {:.4}, {:.4}, {:.4}], domain={}, update={:?}, loss={:.4}, elapsed_ms={:.2})",
            self.e.time,
            f.rx,
            f.ry,
            f.rz,
            f.tx,
            f.ty,
            f.tz,
            self.e.domain.k,
            update_name(self.e.update),
            self.e.loss,
            self.e.elapsed.as_secs_f64() * 1e3
        )
    }
}

fn update_name(u: Update) -> &'static str {
    match u {
        Update::Frozen => "frozen",
        Update::Applied => "applied",
        Update::Skipped => "skipped",
    }
}
