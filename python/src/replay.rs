//! `ulvio.run` on a robot's recording (a ROS 2 or ROS 1 bag, an EuRoC ASL folder): the
//! replay of [`ulvio::replay`], the one `ulvio run` calls, returning the chained trajectory
//! and the kept frames' stamps.

use crate::errors::{Fail, Res};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use ulvio::data::pose::{chain, Pose};
use ulvio::replay::ReplayOptions;
use ulvio::UlVio;

pub use ulvio::replay::is_recording;

/// The recording's topics, when it has several of a kind.
#[derive(Clone, Debug, Default)]
pub struct Topics {
    pub image: Option<String>,
    pub imu: Option<String>,
}

/// Replays the recording at `path` through `model` at `(h, w)`: the trajectory (identity
/// first), the kept frames' stamps and the replay's warnings (a camera that sees less than the
/// network's view, a calibration without `T_cam_imu`, a recording cut short). `stop` is checked
/// between events.
pub fn replay(
    path: &Path,
    calib: Option<&Path>,
    topics: &Topics,
    model: &UlVio,
    size: (usize, usize),
    stop: &AtomicBool,
) -> Res<(Vec<Pose>, Vec<f64>, Vec<String>)> {
    if let Err(e) = std::fs::metadata(path) {
        return Err(Fail::io(path, &e));
    }
    let opts = ReplayOptions::default()
        .with_calib(calib.map(Path::to_path_buf))
        .with_topics(topics.image.clone(), topics.imu.clone(), None)
        .with_size(size);
    let r = ulvio::replay::replay(model, path, &opts, &mut |_, _| {
        !stop.load(Ordering::Relaxed)
    })
    .map_err(|e| Fail::from_source(&*e))?;
    Ok((chain(&r.fused), r.times, r.warnings))
}
