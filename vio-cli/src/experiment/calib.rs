//! The dictionary's calibration frames: 16 pairs per domain, spread over the first frames of a
//! training drive (never a test drive), clean for the source proxy and corrupted for each known
//! kind.

use super::methods::Calibration;
use super::stream::Rendered;
use datasets::corrupt::Corruption;
use datasets::schedule::Schedule;
use datasets::synth::{DriveSpec, World};
use std::path::Path;
use vio_tta::CALIBRATION_FRAMES;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Frames between two calibration pairs (1.6 s of a KITTI drive in all).
pub const STRIDE: usize = 10;

/// Seed of the calibration frames' random corruptions (the test streams use 0).
const SEED: u64 = 7_919;

/// Calibration pairs from `drive` for the source and each of `kinds` (in order: row k is
/// `kinds[k - 1]`).
pub fn calibration(
    drive: DriveSpec,
    root: &Path,
    kinds: &[Corruption],
) -> Result<Calibration, Error> {
    calibration_in(World::Street, drive, root, kinds, STRIDE)
}

/// [`calibration`] from a drive of `world`, its pairs `stride` frames apart.
pub fn calibration_in(
    world: World,
    drive: DriveSpec,
    root: &Path,
    kinds: &[Corruption],
    stride: usize,
) -> Result<Calibration, Error> {
    let n = CALIBRATION_FRAMES;
    let stride = stride.max(1);
    let r = Rendered::render_in(world, drive, root, Some(stride * (n - 1) + 2))?;
    let pairs = |s: &Schedule| -> Result<Vec<Vec<f32>>, Error> {
        let st = r.stream(s)?;
        (0..n).map(|j| st.pair(stride * j)).collect()
    };
    let mut domains = Vec::new();
    for c in kinds {
        let c = Corruption::new(c.kind, c.severity, SEED, false)?;
        domains.push(pairs(&Schedule::Stationary(c))?);
    }
    Ok(Calibration {
        clean: pairs(&Schedule::Clean)?,
        domains,
    })
}
