//! `ulvio run` on a robot's recording (a ROS 2 or ROS 1 bag, an EuRoC ASL folder): each frame
//! rectified into the
//! network's virtual camera, each IMU sample rotated into the network's body frame and moved
//! onto the camera's clock by the calibration, frames thinned to the network's 10 Hz, and the
//! network run on each pair of kept frames with the IMU resampled over their interval.
//!
//! Without `--calib` the frames are taken as they come (resized to the network, no
//! undistortion) and the IMU as already in the body frame (x forward, y left, z up) on the
//! camera's clock: right only for recordings made in the training camera's geometry. An
//! EuRoC folder carries its own calibration (cam0's and imu0's `sensor.yaml`), which
//! `--calib` overrides.

use datasets::bag::{Event, Events, ReadSummary, Recording, Selection};
use datasets::euroc_recording::{find_mav0, EurocRecording};
use datasets::foxglove::FoxgloveWriter;
use datasets::kalibr::{CamChain, KalibrCamera};
use datasets::metrics::{odometry_errors, Align};
use datasets::resize::as_frame;
use datasets::trajectory::{read_trajectory, PoseFormat};
use datasets::tum::{associate, write_tum};
use experiments::outln;
use std::collections::VecDeque;
use std::path::Path;
use tensor::Shape;
use vio_data::camera::{CameraModel, Rectifier};
use vio_data::extrinsics::Extrinsics;
use vio_data::pose::{chain, Pose};
use vio_data::rate::FrameDecimator;
use vio_data::{ImuSample, Resizer, IMU_VALUES};
use vio_model::infer::Session;
use vio_model::InertialDecoderPolicy;
use vio_tta::{imu::resample, ImuWindow};

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The longest IMU gap a frame interval may span: two of the network's frame intervals.
const MAX_IMU_GAP: f64 = 0.2;

/// Largest gap between ground-truth and frame stamps that pairs them (s), as evo's default.
const MAX_GT_DIFF: f64 = 0.01;

/// What `ulvio run` needs to replay a recording.
pub struct ReplayArgs<'a> {
    /// The recording: a `.mcap`, a rosbag2 directory or a ROS 1 `.bag`.
    pub path: &'a Path,
    /// Kalibr's `camchain-imucam.yaml`.
    pub calib: Option<&'a Path>,
    /// The image, IMU and ground-truth topics, when a recording has several of a kind.
    pub image_topic: Option<&'a str>,
    /// See `image_topic`.
    pub imu_topic: Option<&'a str>,
    /// See `image_topic`.
    pub gt_topic: Option<&'a str>,
    /// A ground-truth pose file (TUM or KITTI) instead of a topic.
    pub gt: Option<&'a Path>,
    /// The weights.
    pub weights: experiments::Weights,
    /// The network's input, height and width.
    pub size: (usize, usize),
    /// The trajectory file and its format.
    pub out: &'a Path,
    /// See `out`.
    pub format: PoseFormat,
    /// An MCAP file of the result for Foxglove.
    pub mcap: Option<&'a Path>,
    /// A plot of the trajectories from above.
    pub plot: Option<&'a Path>,
    /// Print the errors as JSON.
    pub json: bool,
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

impl Source {
    fn open(a: &ReplayArgs) -> Result<Source, Error> {
        if find_mav0(a.path).is_some() {
            return Ok(Source::Euroc(EurocRecording::open(a.path)?));
        }
        let rec = Recording::open(a.path)?;
        if let Some(t) = rec.truncation() {
            experiments::errln!("warning: {t}");
        }
        let sel = rec.select(a.image_topic, a.imu_topic, a.gt_topic)?;
        Ok(Source::Bag(rec, sel))
    }

    /// The image and IMU topics (EuRoC: its folders).
    fn topics(&self) -> (String, String) {
        match self {
            Source::Bag(_, sel) => (
                sel.image.clone().unwrap_or_default(),
                sel.imu.clone().unwrap_or_default(),
            ),
            Source::Euroc(_) => ("cam0".into(), "imu0".into()),
        }
    }
}

/// The events of a [`Source`], with how far they have come.
enum Stream<'s> {
    Bag(Events),
    Euroc {
        events: Box<dyn Iterator<Item = datasets::Result<Event>> + 's>,
        summary: ReadSummary,
        total: u64,
    },
}

impl Stream<'_> {
    fn next(&mut self) -> Option<Result<Event, Error>> {
        match self {
            Stream::Bag(e) => e.next().map(|r| r.map_err(Error::from)),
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
                Some(ev.map_err(Error::from))
            }
        }
    }

    /// `(done, total)` in the units of the progress bar.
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
    fn window(&mut self, t0: f64, t1: f64, topic: &str) -> Result<ImuWindow, Error> {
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

/// Counts for the summary.
#[derive(Default)]
struct Counts {
    decimated: u64,
    gaps: u64,
    before_imu: u64,
    after_imu: u64,
}

/// Runs the recording and reports, on the current thread pool.
pub fn run(a: &ReplayArgs) -> Result<(), Error> {
    let model = a.weights.load(InertialDecoderPolicy::Absent)?;
    let source = Source::open(a)?;
    let (image_topic, imu_topic) = source.topics();
    let (h, w) = a.size;
    let network = CameraModel::network(w, h)?;
    let calib = match (a.calib, &source) {
        (Some(p), _) => {
            let chain = CamChain::read(p)?;
            let cam = camera_for(&chain, &image_topic)
                .ok_or_else(|| format!("{}: no camera", p.display()))?;
            let ext = cam.extrinsics.unwrap_or_else(|| {
                experiments::errln!(
                    "warning: {} has no T_cam_imu: the IMU is taken as mounted like the \
                     training camera's",
                    p.display()
                );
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
            let rect = Rectifier::new(&model, &network)?;
            if rect.coverage() < 0.999 {
                experiments::errln!(
                    "warning: the camera of {from} sees {:.1} % of the network's view; the \
                     rest is grey",
                    100.0 * rect.coverage()
                );
            }
            (Input::Rectify(rect), ext)
        }
        None => (Input::Resize(Resizer::new()), Extrinsics::aligned()),
    };
    let mut events = match &source {
        Source::Bag(rec, sel) => Stream::Bag(rec.events(sel)?),
        Source::Euroc(e) => Stream::Euroc {
            events: Box::new(e.events()),
            summary: ReadSummary::default(),
            total: e.counts().0 as u64,
        },
    };
    let bar = experiments::out::progress_bar(
        events.progress().1.max(1),
        "reading [{bar:30}] {percent}% ({eta})",
    );
    let n3 = 3 * h * w;
    let mut pair = vec![0.0f32; 2 * n3];
    let mut frame_buf = vec![0.0f32; n3];
    let mut session = Session::new();
    let mut imu = ImuBuffer::default();
    let mut pending: VecDeque<(f64, Vec<f32>)> = VecDeque::new();
    let mut decimator = FrameDecimator::network();
    let mut counts = Counts::default();
    let (mut times, mut fused, mut inertial) = (Vec::new(), Vec::new(), Vec::new());
    let mut gt_events: Vec<(f64, Pose)> = Vec::new();
    let mut prev: Option<f64> = None;
    let mut flat = vec![0.0f32; IMU_VALUES];
    let mut step = |t1: f64,
                    frame: &[f32],
                    imu: &mut ImuBuffer,
                    prev: &mut Option<f64>,
                    counts: &mut Counts|
     -> Result<(), Error> {
        let Some(t0) = *prev else {
            pair[n3..].copy_from_slice(frame);
            *prev = Some(t1);
            times.push(t1);
            return Ok(());
        };
        pair.copy_within(n3.., 0);
        pair[n3..].copy_from_slice(frame);
        let window = imu.window(t0, t1, &imu_topic)?;
        flat.copy_from_slice(window.as_flattened());
        if t1 - t0 > 1.5 * vio_data::rate::NETWORK_FRAME_INTERVAL {
            counts.gaps += 1;
        }
        let y = session.run(&model, &pair, Shape::from([1, 6, h, w]), &flat)?;
        fused.push(std::array::from_fn::<f64, 6, _>(|k| f64::from(y.fused[k])));
        if let Some(yi) = y.inertial {
            inertial.push(std::array::from_fn::<f64, 6, _>(|k| f64::from(yi[k])));
        }
        *prev = Some(t1);
        times.push(t1);
        Ok(())
    };
    while let Some(ev) = events.next() {
        match ev? {
            Event::Imu(s) => imu.samples.push(extrinsics.to_body(&s)),
            Event::Pose { time, pose } => gt_events.push((time, pose)),
            Event::Frame { time, frame } => {
                if !decimator.push(time)? {
                    counts.decimated += 1;
                    continue;
                }
                if imu.samples.first().is_none_or(|s| s.time > time) && prev.is_none() {
                    // The stream starts at the first frame the IMU reaches back to.
                    counts.before_imu += 1;
                    continue;
                }
                let f = as_frame(&frame)?;
                match &mut input {
                    Input::Rectify(r) => r.rectify_to_network(&f, &mut frame_buf)?,
                    Input::Resize(r) => r.to_network(&f, (h, w), &mut frame_buf)?,
                }
                pending.push_back((time, frame_buf.clone()));
            }
        }
        // A frame waits until the IMU (moved onto the camera's clock) has reached it.
        while let Some((t, _)) = pending.front() {
            if imu.last_time().is_none_or(|l| l < *t) {
                break;
            }
            let (t, f) = pending.pop_front().expect("a front");
            step(t, &f, &mut imu, &mut prev, &mut counts)?;
        }
        bar.set_position(events.progress().0);
    }
    bar.finish_and_clear();
    counts.after_imu = pending.len() as u64;
    let summary = events.summary();
    if fused.is_empty() {
        return Err(format!(
            "{}: no frame pair to run ({} frames on {image_topic}, {} IMU samples on {imu_topic})",
            a.path.display(),
            summary.frames,
            summary.imu
        )
        .into());
    }
    let est = chain(&fused);
    match a.format {
        PoseFormat::Kitti => datasets::kitti::write_poses(a.out, &est)?,
        PoseFormat::Tum => write_tum(a.out, &times, &est)?,
    }
    if let Some(p) = a.mcap {
        let mut fx = FoxgloveWriter::create(p)?;
        for (t, pose) in times.iter().zip(&est) {
            fx.frame(*t, pose, None)?;
        }
        fx.finish()?;
    }
    let gt = match a.gt {
        Some(p) => {
            let t = read_trajectory(p, None)?;
            let stamps = t.times.clone().ok_or_else(|| {
                format!(
                    "{}: ground truth without times cannot be paired",
                    p.display()
                )
            })?;
            Some((stamps, t.poses))
        }
        None => (!gt_events.is_empty()).then(|| gt_events.into_iter().unzip()),
    };
    report(a, &summary, &counts, &times, &est, &fused, &inertial, gt)?;
    if !a.json {
        outln!("wrote {} ({})", a.out.display(), a.format)?;
        if let Some(p) = a.mcap {
            outln!("wrote {}", p.display())?;
        }
    }
    Ok(())
}

/// The errors against the ground truth, paired by stamp, each trajectory re-based on its
/// first paired pose.
fn errors(
    times: &[f64],
    est: &[Pose],
    gt: &(Vec<f64>, Vec<Pose>),
) -> Option<(
    usize,
    datasets::metrics::OdometryErrors,
    Vec<Pose>,
    Vec<Pose>,
)> {
    let pairs = associate(times, &gt.0, MAX_GT_DIFF);
    if pairs.len() < 2 {
        return None;
    }
    let (e0, g0) = (est[pairs[0].0], gt.1[pairs[0].1]);
    let e: Vec<Pose> = pairs
        .iter()
        .map(|&(i, _)| e0.relative_to(&est[i]))
        .collect();
    let g: Vec<Pose> = pairs
        .iter()
        .map(|&(_, j)| g0.relative_to(&gt.1[j]))
        .collect();
    Some((pairs.len(), odometry_errors(&e, &g, Align::Se3), e, g))
}

#[allow(clippy::too_many_arguments)]
fn report(
    a: &ReplayArgs,
    summary: &ReadSummary,
    counts: &Counts,
    times: &[f64],
    est: &[Pose],
    fused: &[[f64; 6]],
    inertial: &[[f64; 6]],
    gt: Option<(Vec<f64>, Vec<Pose>)>,
) -> Result<(), Error> {
    let inertial_est = (!inertial.is_empty()).then(|| chain(inertial));
    let fused_err = gt.as_ref().and_then(|g| errors(times, est, g));
    let inertial_err = gt
        .as_ref()
        .zip(inertial_est.as_ref())
        .and_then(|(g, p)| errors(times, p, g));
    if a.json {
        let row = |e: &Option<(
            usize,
            datasets::metrics::OdometryErrors,
            Vec<Pose>,
            Vec<Pose>,
        )>| {
            e.as_ref()
                .map_or("null".into(), |(_, e, _, _)| crate::eval::to_json(e))
        };
        outln!(
            "{{\"recording\": \"{}\", \"pairs\": {}, \"paired_with_gt\": {}, \"fused\": {}, \"inertial\": {}, \"skipped\": {{\"decimated\": {}, \"before_imu\": {}, \"after_imu\": {}, \"nan_imu\": {}, \"repeated\": {}, \"late\": {}}}, \"gaps\": {}, \"truncated\": {}}}",
            a.path.display().to_string().replace('\\', "\\\\").replace('"', "\\\""),
            fused.len(),
            fused_err.as_ref().map_or(0, |e| e.0),
            row(&fused_err),
            row(&inertial_err),
            counts.decimated,
            counts.before_imu,
            counts.after_imu,
            summary.nan_imu,
            summary.repeated,
            summary.late,
            counts.gaps,
            summary.truncation.is_some()
        )?;
    } else {
        outln!(
            "{}: {} pairs of {} frames ({} IMU samples), weights {}, {}",
            a.path.display(),
            fused.len(),
            summary.frames,
            summary.imu,
            a.weights.name(),
            a.calib.map_or("no calibration".into(), |p| format!(
                "calibration {}",
                p.display()
            ))
        )?;
        let skips = [
            ("thinned to 10 Hz", counts.decimated),
            ("before the IMU starts", counts.before_imu),
            ("after the IMU ends", counts.after_imu),
        ];
        for (what, n) in skips.iter().filter(|(_, n)| *n > 0) {
            outln!("frames skipped {what}: {n}")?;
        }
        let sk = [
            ("IMU samples skipped for NaN", summary.nan_imu),
            ("messages skipped for a repeated stamp", summary.repeated),
            ("messages skipped for arriving late", summary.late),
            ("pairs spanning a dropped frame", counts.gaps),
        ];
        for (what, n) in sk.iter().filter(|(_, n)| *n > 0) {
            outln!("{what}: {n}")?;
        }
        if let Some(t) = &summary.truncation {
            outln!("{t}")?;
        }
        match &fused_err {
            Some((n, e, _, _)) => {
                outln!("against the ground truth ({n} frames paired by stamp):")?;
                crate::eval::print_table(
                    Align::Se3,
                    &[
                        ("fused", Ok(*e)),
                        (
                            "inertial-only",
                            inertial_err
                                .as_ref()
                                .map(|(_, e, _, _)| *e)
                                .ok_or("absent: the weights have no inertial decoder"),
                        ),
                    ],
                )?;
            }
            None if gt.is_some() => outln!("the ground truth pairs with fewer than 2 frames")?,
            None => {}
        }
    }
    if let Some(path) = a.plot {
        let mut series: Vec<(&str, Vec<Pose>)> = Vec::new();
        if let Some((_, _, e, g)) = &fused_err {
            series.push(("ground truth", g.clone()));
            series.push(("fused", e.clone()));
        } else {
            series.push(("fused", est.to_vec()));
        }
        let view: Vec<(&str, &[Pose])> = series.iter().map(|(n, p)| (*n, &p[..])).collect();
        let title = format!("{}, from above", a.path.display());
        experiments::plot::top_view(path, &title, &view)?;
        if !a.json {
            outln!("wrote {}", path.display())?;
        }
    }
    Ok(())
}

/// Whether `path` is a recording this module reads (by extension or a rosbag2 directory).
pub fn is_recording(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    matches!(ext, "mcap" | "bag")
        || path.join("metadata.yaml").is_file()
        || find_mav0(path).is_some()
}
