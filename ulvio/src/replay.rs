//! Replaying a robot's recording (a ROS 2 or ROS 1 bag, an EuRoC ASL folder) through the
//! network: each frame rectified into the network's virtual camera, each IMU sample rotated
//! into the network's body frame and moved onto the camera's clock by the calibration, frames
//! thinned to the network's 10 Hz, and the network run on each pair of kept frames with the
//! IMU resampled over their interval. `ulvio run` and the Python package's `run` call it.
//!
//! Without a calibration the frames are taken as they come (resized to the network, no
//! undistortion) and the IMU as already in the body frame (x forward, y left, z up) on the
//! camera's clock: right only for recordings made in the training camera's geometry. An
//! EuRoC folder carries its own calibration (cam0's `sensor.yaml`), which a Kalibr file
//! overrides. `docs/recordings.md` has the frames of reference and what is assumed.

use datasets::bag::{Event, Events, ReadSummary, Recording, Selection};
use datasets::euroc_recording::{find_mav0, EurocRecording};
use datasets::kalibr::{CamChain, KalibrCamera};
use datasets::resize::as_frame;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use tensor::Shape;
use vio_data::camera::{CameraModel, Rectifier};
use vio_data::extrinsics::Extrinsics;
use vio_data::pose::Pose;
use vio_data::rate::{FrameDecimator, NETWORK_FRAME_INTERVAL};
use vio_data::{ImuSample, Resizer, IMU_VALUES};
use vio_model::infer::Session;
use vio_model::UlVio;
use vio_tta::{imu::resample, ImuWindow};

/// What a replay could not do, naming the file, topic or time.
pub type ReplayError = Box<dyn std::error::Error + Send + Sync>;

/// The longest IMU gap a frame interval may span: two of the network's frame intervals.
pub const MAX_IMU_GAP: f64 = 0.2;

/// What to replay and how.
#[derive(Clone, Debug, Default)]
#[non_exhaustive]
pub struct ReplayOptions {
    /// Kalibr's `camchain-imucam.yaml`.
    pub calib: Option<PathBuf>,
    /// The image topic, when a bag has more than one.
    pub image_topic: Option<String>,
    /// The IMU topic, when a bag has more than one.
    pub imu_topic: Option<String>,
    /// The ground-truth topic (`PoseStamped` or `Odometry`), when a bag has more than one.
    pub gt_topic: Option<String>,
    /// The network's input as `(height, width)`; `(256, 512)` when zero.
    pub size: (usize, usize),
}

impl ReplayOptions {
    /// These options with the calibration file `path`.
    pub fn with_calib(mut self, path: Option<PathBuf>) -> Self {
        self.calib = path;
        self
    }

    /// These options with the topics named (each `None`: found by type).
    pub fn with_topics(
        mut self,
        image: Option<String>,
        imu: Option<String>,
        gt: Option<String>,
    ) -> Self {
        (self.image_topic, self.imu_topic, self.gt_topic) = (image, imu, gt);
        self
    }

    /// These options with the network's input `(height, width)`.
    pub fn with_size(mut self, size: (usize, usize)) -> Self {
        self.size = size;
        self
    }
}

/// Frames left out, and pairs to be read with care.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct Skipped {
    /// Frames left out to thin the camera to 10 Hz.
    pub decimated: u64,
    /// Frames before the IMU (on the camera's clock) reaches back to them.
    pub before_imu: u64,
    /// Frames after the IMU ends.
    pub after_imu: u64,
    /// Pairs spanning a dropped frame (more than 1.5 frame intervals), run as they are.
    pub gaps: u64,
}

/// What a replay gave.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct Replay {
    /// The kept frames' stamps (s), one more than the pairs.
    pub times: Vec<f64>,
    /// Each pair's fused relative pose `[rx, ry, rz, tx, ty, tz]`.
    pub fused: Vec<[f64; 6]>,
    /// Each pair's inertial-only relative pose, when the weights have an inertial decoder.
    pub inertial: Vec<[f64; 6]>,
    /// The ground truth the recording carries, stamped (the camera's, for EuRoC).
    pub ground_truth: Vec<(f64, Pose)>,
    /// What the reader skipped and found.
    pub summary: ReadSummary,
    /// What the replay left out.
    pub skipped: Skipped,
    /// The image and IMU topics read (EuRoC: `cam0`, `imu0`).
    pub topics: (String, String),
    /// Whether the frames were rectified through a calibration.
    pub calibrated: bool,
    /// Warnings to show once: a camera that sees less than the network's view, a calibration
    /// without `T_cam_imu`, a recording cut short.
    pub warnings: Vec<String>,
}

/// Whether `path` is a recording [`replay`] reads: a `.mcap` or `.bag` file, a rosbag2
/// directory or an EuRoC `mav0/` folder (or its parent).
pub fn is_recording(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    matches!(ext, "mcap" | "bag")
        || path.join("metadata.yaml").is_file()
        || find_mav0(path).is_some()
}

/// The camera in the calibration that records `topic` (its `rostopic`, or that with
/// `/compressed` taken off), else the first.
fn camera_for<'c>(chain: &'c CamChain, topic: &str) -> Option<&'c KalibrCamera> {
    let base = topic.strip_suffix("/compressed").unwrap_or(topic);
    chain
        .cameras
        .iter()
        .find(|c| {
            c.rostopic
                .as_deref()
                .is_some_and(|r| r == topic || r == base)
        })
        .or(chain.cameras.first())
}

/// Where the events come from.
enum Source {
    Bag(Recording, Selection),
    Euroc(EurocRecording),
}

/// The events of a [`Source`], with how far they have come.
enum Stream<'s> {
    Bag(Box<Events>),
    Euroc {
        events: Box<dyn Iterator<Item = datasets::Result<Event>> + 's>,
        summary: ReadSummary,
        total: u64,
    },
}

impl Stream<'_> {
    fn next_event(&mut self) -> Option<Result<Event, ReplayError>> {
        match self {
            Stream::Bag(e) => e.next().map(|r| r.map_err(ReplayError::from)),
            Stream::Euroc {
                events, summary, ..
            } => {
                let ev = events.next()?;
                if let Ok(ev) = &ev {
                    match ev {
                        Event::Frame { .. } => summary.frames += 1,
                        Event::Imu(_) => summary.imu += 1,
                        Event::Pose { .. } => summary.poses += 1,
                    }
                }
                Some(ev.map_err(ReplayError::from))
            }
        }
    }

    /// `(done, total)`: bytes of a bag, frames of a folder.
    fn progress(&self) -> (u64, u64) {
        match self {
            Stream::Bag(e) => (e.progress().read, e.progress().total),
            Stream::Euroc { summary, total, .. } => (summary.frames, *total),
        }
    }

    fn summary(&self) -> ReadSummary {
        match self {
            Stream::Bag(e) => e.summary(),
            Stream::Euroc { summary, .. } => summary.clone(),
        }
    }
}

/// The network's input from the recording's frames: rectified through the calibration, or
/// resized.
enum Input {
    Rectify(Rectifier),
    Resize(Resizer),
}

/// The IMU samples in body frame and camera time, from the last one at or before the latest
/// kept frame on.
#[derive(Default)]
struct ImuBuffer {
    samples: Vec<ImuSample>,
}

impl ImuBuffer {
    fn last_time(&self) -> Option<f64> {
        self.samples.last().map(|s| s.time)
    }

    /// The window over `[t0, t1]`, checked for gaps; drops what the next interval does not need.
    fn window(&mut self, t0: f64, t1: f64, topic: &str) -> Result<ImuWindow, ReplayError> {
        let start = self.samples.iter().rposition(|s| s.time <= t0).unwrap_or(0);
        let end = self
            .samples
            .iter()
            .position(|s| s.time >= t1)
            .map_or(self.samples.len(), |e| e + 1);
        let used = &self.samples[start..end];
        if let Some(w) = used
            .windows(2)
            .find(|w| w[1].time - w[0].time > MAX_IMU_GAP)
        {
            return Err(format!(
                "{topic}: no IMU sample from {:.6} to {:.6} s ({:.3} s, more than two frame \
                 intervals), across the frames at {t0:.6} and {t1:.6} s",
                w[0].time,
                w[1].time,
                w[1].time - w[0].time
            )
            .into());
        }
        let mut out: ImuWindow = [[0.0; 6]; 11];
        resample(used, t0, t1, &mut out)
            .map_err(|e| format!("{topic}: the frames at {t0:.6} and {t1:.6} s: {e}"))?;
        let keep = self.samples.iter().rposition(|s| s.time <= t1).unwrap_or(0);
        self.samples.drain(..keep);
        Ok(out)
    }
}

/// Replays the recording at `path` through `model` on the current thread pool. `progress`
/// hears `(done, total)` after each event (bytes of a bag, frames of a folder) and stops the
/// replay, with an error, by returning `false` (a Ctrl-C).
pub fn replay(
    model: &UlVio,
    path: &Path,
    opts: &ReplayOptions,
    progress: &mut dyn FnMut(u64, u64) -> bool,
) -> Result<Replay, ReplayError> {
    let mut warnings = Vec::new();
    let source = if find_mav0(path).is_some() {
        Source::Euroc(EurocRecording::open(path)?)
    } else {
        let rec = Recording::open(path)?;
        if let Some(t) = rec.truncation() {
            warnings.push(t.to_string());
        }
        let sel = rec.select(
            opts.image_topic.as_deref(),
            opts.imu_topic.as_deref(),
            opts.gt_topic.as_deref(),
        )?;
        Source::Bag(rec, sel)
    };
    let (image_topic, imu_topic) = match &source {
        Source::Bag(_, sel) => (
            sel.image.clone().unwrap_or_default(),
            sel.imu.clone().unwrap_or_default(),
        ),
        Source::Euroc(_) => ("cam0".into(), "imu0".into()),
    };
    let (h, w) = match opts.size {
        (0, _) | (_, 0) => (256, 512),
        s => s,
    };
    let calib = match (&opts.calib, &source) {
        (Some(p), _) => {
            let chain = CamChain::read(p)?;
            let cam = camera_for(&chain, &image_topic)
                .ok_or_else(|| format!("{}: no camera", p.display()))?;
            let ext = cam.extrinsics.unwrap_or_else(|| {
                warnings.push(format!(
                    "{} has no T_cam_imu: the IMU is taken as mounted like the training \
                     camera's",
                    p.display()
                ));
                Extrinsics::aligned()
            });
            Some((cam.model, ext, p.display().to_string()))
        }
        (None, Source::Euroc(e)) => e
            .calibration()
            .map(|(m, x)| (m, x, format!("{}/cam0/sensor.yaml", e.dir().display()))),
        (None, Source::Bag(..)) => None,
    };
    let (mut input, extrinsics) = match calib {
        Some((model, ext, from)) => {
            let rect = Rectifier::new(&model, &CameraModel::network(w, h)?)?;
            if rect.coverage() < 0.999 {
                warnings.push(format!(
                    "the camera of {from} sees {:.1} % of the network's view; the rest is grey",
                    100.0 * rect.coverage()
                ));
            }
            (Input::Rectify(rect), ext)
        }
        None => (Input::Resize(Resizer::new()), Extrinsics::aligned()),
    };
    let mut events = match &source {
        Source::Bag(rec, sel) => Stream::Bag(Box::new(rec.events(sel)?)),
        Source::Euroc(e) => Stream::Euroc {
            events: Box::new(e.events()),
            summary: ReadSummary::default(),
            total: e.counts().0 as u64,
        },
    };
    let n3 = 3 * h * w;
    let mut pair = vec![0.0f32; 2 * n3];
    // Frames waiting for the IMU, and the buffers of those already run, reused.
    let mut spare: Vec<Vec<f32>> = Vec::new();
    let mut flat = vec![0.0f32; IMU_VALUES];
    let mut session = Session::new();
    let mut imu = ImuBuffer::default();
    let mut pending: VecDeque<(f64, Vec<f32>)> = VecDeque::new();
    let mut decimator = FrameDecimator::network();
    let mut skipped = Skipped::default();
    let (mut times, mut fused, mut inertial) = (Vec::new(), Vec::new(), Vec::new());
    let mut ground_truth = Vec::new();
    let mut prev: Option<f64> = None;
    while let Some(ev) = events.next_event() {
        match ev? {
            Event::Imu(s) => imu.samples.push(extrinsics.to_body(&s)),
            Event::Pose { time, pose } => ground_truth.push((time, pose)),
            Event::Frame { time, frame } => {
                if !decimator.push(time)? {
                    skipped.decimated += 1;
                    continue;
                }
                if prev.is_none() && imu.samples.first().is_none_or(|s| s.time > time) {
                    // The stream starts at the first frame the IMU reaches back to.
                    skipped.before_imu += 1;
                    continue;
                }
                let f = as_frame(&frame)?;
                let mut buf = spare.pop().unwrap_or_else(|| vec![0.0f32; n3]);
                match &mut input {
                    Input::Rectify(r) => r.rectify_to_network(&f, &mut buf)?,
                    Input::Resize(r) => r.to_network(&f, (h, w), &mut buf)?,
                }
                pending.push_back((time, buf));
            }
        }
        // A frame waits until the IMU (moved onto the camera's clock) has reached it.
        while let Some(&(t1, _)) = pending.front() {
            if imu.last_time().is_none_or(|l| l < t1) {
                break;
            }
            let (_, frame) = pending.pop_front().expect("a front");
            pair.copy_within(n3.., 0);
            pair[n3..].copy_from_slice(&frame);
            spare.push(frame);
            if let Some(t0) = prev {
                let window = imu.window(t0, t1, &imu_topic)?;
                flat.copy_from_slice(window.as_flattened());
                if t1 - t0 > 1.5 * NETWORK_FRAME_INTERVAL {
                    skipped.gaps += 1;
                }
                let y = session.run(model, &pair, Shape::from([1, 6, h, w]), &flat)?;
                fused.push(std::array::from_fn(|k| f64::from(y.fused[k])));
                if let Some(yi) = y.inertial {
                    inertial.push(std::array::from_fn(|k| f64::from(yi[k])));
                }
            }
            prev = Some(t1);
            times.push(t1);
        }
        let (done, total) = events.progress();
        if !progress(done, total) {
            return Err(format!("{}: interrupted", path.display()).into());
        }
    }
    skipped.after_imu = pending.len() as u64;
    let summary = events.summary();
    if fused.is_empty() {
        return Err(format!(
            "{}: no frame pair to run ({} frames on {image_topic}, {} IMU samples on {imu_topic})",
            path.display(),
            summary.frames,
            summary.imu
        )
        .into());
    }
    if let Some(t) = &summary.truncation {
        if !warnings.iter().any(|w| w == &t.to_string()) {
            warnings.push(t.to_string());
        }
    }
    Ok(Replay {
        times,
        fused,
        inertial,
        ground_truth,
        summary,
        skipped,
        topics: (image_topic, imu_topic),
        calibrated: matches!(input, Input::Rectify(_)),
        warnings,
    })
}
