//! `ulvio.run` on a robot's recording (a ROS 2 or ROS 1 bag, an EuRoC ASL folder): the
//! replay `ulvio run` does (vio-cli's `replay.rs`, the same library calls in the same order),
//! returning the chained trajectory and the kept frames' stamps. Each frame is rectified into
//! the network's camera through the calibration (or resized without one), each IMU sample
//! rotated into the body frame and moved onto the camera's clock, frames thinned to 10 Hz, and
//! the network run on each pair of kept frames with the IMU resampled over their interval.

use crate::errors::{Fail, Res};
use std::collections::VecDeque;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use ulvio::data::camera::{CameraModel, Rectifier};
use ulvio::data::extrinsics::Extrinsics;
use ulvio::data::pose::{chain, Pose};
use ulvio::data::rate::FrameDecimator;
use ulvio::data::{ImuSample, Resizer, IMU_VALUES};
use ulvio::datasets::bag::{Event, Recording};
use ulvio::datasets::euroc_recording::{find_mav0, EurocRecording};
use ulvio::datasets::kalibr::{CamChain, KalibrCamera};
use ulvio::datasets::resize::as_frame;
use ulvio::tta::{imu::resample, ImuWindow};
use ulvio::{Session, UlVio};

/// The longest IMU gap a frame interval may span: two of the network's frame intervals.
const MAX_IMU_GAP: f64 = 0.2;

/// Whether `path` is a recording `ulvio run` replays (by extension, a rosbag2 directory or an
/// EuRoC `mav0/` folder).
pub fn is_recording(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    matches!(ext, "mcap" | "bag")
        || path.join("metadata.yaml").is_file()
        || find_mav0(path).is_some()
}

fn err(e: impl std::error::Error + 'static) -> Fail {
    Fail::from_source(&e)
}

/// The recording's topics, when it has several of a kind.
#[derive(Clone, Debug, Default)]
pub struct Topics {
    pub image: Option<String>,
    pub imu: Option<String>,
}

/// The camera in the calibration that records `topic`, else the first.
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

enum Source {
    Bag(Recording, ulvio::datasets::bag::Selection),
    Euroc(EurocRecording),
}

enum Input {
    Rectify(Rectifier),
    Resize(Resizer),
}

#[derive(Default)]
struct ImuBuffer {
    samples: Vec<ImuSample>,
}

impl ImuBuffer {
    fn last_time(&self) -> Option<f64> {
        self.samples.last().map(|s| s.time)
    }

    fn window(&mut self, t0: f64, t1: f64, topic: &str) -> Res<ImuWindow> {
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
            return Err(Fail::input(format!(
                "{topic}: no IMU sample from {:.6} to {:.6} s ({:.3} s, more than two frame \
                 intervals), across the frames at {t0:.6} and {t1:.6} s",
                w[0].time,
                w[1].time,
                w[1].time - w[0].time
            )));
        }
        let mut out: ImuWindow = [[0.0; 6]; 11];
        resample(used, t0, t1, &mut out).map_err(|e| {
            Fail::input(format!("{topic}: the frames at {t0:.6} and {t1:.6} s: {e}"))
        })?;
        let keep = self.samples.iter().rposition(|s| s.time <= t1).unwrap_or(0);
        self.samples.drain(..keep);
        Ok(out)
    }
}

/// Replays the recording at `path` through `model` at `(h, w)`: the trajectory (identity
/// first) and the kept frames' stamps. `stop` is checked between events.
pub fn replay(
    path: &Path,
    calib: Option<&Path>,
    topics: &Topics,
    model: &UlVio,
    (h, w): (usize, usize),
    stop: &AtomicBool,
) -> Res<(Vec<Pose>, Vec<f64>)> {
    if let Err(e) = std::fs::metadata(path) {
        return Err(Fail::io(path, &e));
    }
    let source = if find_mav0(path).is_some() {
        Source::Euroc(EurocRecording::open(path)?)
    } else {
        let rec = Recording::open(path).map_err(err)?;
        let sel = rec
            .select(topics.image.as_deref(), topics.imu.as_deref(), None)
            .map_err(err)?;
        Source::Bag(rec, sel)
    };
    let (image_topic, imu_topic) = match &source {
        Source::Bag(_, sel) => (
            sel.image.clone().unwrap_or_default(),
            sel.imu.clone().unwrap_or_default(),
        ),
        Source::Euroc(_) => ("cam0".to_string(), "imu0".to_string()),
    };
    let network = CameraModel::network(w, h).map_err(err)?;
    let calibration = match (calib, &source) {
        (Some(p), _) => {
            let chain = CamChain::read(p)?;
            let cam = camera_for(&chain, &image_topic)
                .ok_or_else(|| Fail::file(format!("{}: no camera", p.display())))?;
            Some((
                cam.model,
                cam.extrinsics.unwrap_or_else(Extrinsics::aligned),
            ))
        }
        (None, Source::Euroc(e)) => e.calibration(),
        (None, Source::Bag(..)) => None,
    };
    let (mut input, extrinsics) = match calibration {
        Some((m, ext)) => (
            Input::Rectify(Rectifier::new(&m, &network).map_err(err)?),
            ext,
        ),
        None => (Input::Resize(Resizer::new()), Extrinsics::aligned()),
    };
    let events: Box<dyn Iterator<Item = Res<Event>> + '_> = match &source {
        Source::Bag(rec, sel) => Box::new(rec.events(sel).map_err(err)?.map(|r| r.map_err(err))),
        Source::Euroc(e) => Box::new(e.events().map(|r| r.map_err(Fail::from))),
    };
    let n3 = 3 * h * w;
    let mut pair = vec![0.0f32; 2 * n3];
    let mut frame_buf = vec![0.0f32; n3];
    let mut session = Session::new();
    let mut imu = ImuBuffer::default();
    let mut pending: VecDeque<(f64, Vec<f32>)> = VecDeque::new();
    let mut decimator = FrameDecimator::network();
    let (mut times, mut fused) = (Vec::new(), Vec::new());
    let mut prev: Option<f64> = None;
    let mut flat = vec![0.0f32; IMU_VALUES];
    let mut step =
        |t1: f64, frame: &[f32], imu: &mut ImuBuffer, prev: &mut Option<f64>| -> Res<()> {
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
            let y = session.run(model, &pair, tensor::Shape::from([1, 6, h, w]), &flat)?;
            fused.push(std::array::from_fn::<f64, 6, _>(|k| f64::from(y.fused[k])));
            *prev = Some(t1);
            times.push(t1);
            Ok(())
        };
    for ev in events {
        if stop.load(Ordering::Relaxed) {
            return Err(Fail::other("interrupted"));
        }
        match ev? {
            Event::Imu(s) => imu.samples.push(extrinsics.to_body(&s)),
            Event::Pose { .. } => {}
            Event::Frame { time, frame } => {
                if !decimator.push(time).map_err(err)? {
                    continue;
                }
                if imu.samples.first().is_none_or(|s| s.time > time) && prev.is_none() {
                    // The stream starts at the first frame the IMU reaches back to.
                    continue;
                }
                let f = as_frame(&frame)?;
                match &mut input {
                    Input::Rectify(r) => r.rectify_to_network(&f, &mut frame_buf).map_err(err)?,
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
            let Some((t, f)) = pending.pop_front() else {
                break;
            };
            step(t, &f, &mut imu, &mut prev)?;
        }
    }
    if fused.is_empty() {
        return Err(Fail::input(format!(
            "{}: no frame pair to run (on {image_topic} and {imu_topic})",
            path.display()
        )));
    }
    Ok((chain(&fused), times))
}
