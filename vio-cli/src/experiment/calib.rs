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

/// Frames between two calibration pairs (1 s of a KITTI drive).
pub const STRIDE: usize = 10;

/// Calibration pairs per domain in the KITTI experiments (`--calib-pairs`; since session 11):
/// 48, 10 frames apart (47 s of training drive 06). Chosen on the training drives 00, 02, 08
/// (proxies from 06): ddf accuracy 94.5 % with [`CALIBRATION_FRAMES`] (16) pairs, 97.1 % with
/// 48 (`results/tuning/calib-pairs-48-*`). `tune` and `demo` keep 16 ([`Spread::default`]).
pub const PAIRS: usize = 48;

/// How many calibration pairs per domain, and the frames between two of them (from the drive's
/// start).
#[derive(Clone, Copy, Debug)]
pub struct Spread {
    pub pairs: usize,
    pub stride: usize,
}

impl Default for Spread {
    /// [`CALIBRATION_FRAMES`] pairs, [`STRIDE`] frames apart.
    fn default() -> Self {
        Spread {
            pairs: CALIBRATION_FRAMES,
            stride: STRIDE,
        }
    }
}

/// Seed of the calibration frames' random corruptions (the test streams use 0).
const SEED: u64 = 7_919;

/// Calibration pairs from `drive` for the source and each of `kinds` (in order: row k is
/// `kinds[k - 1]`).
pub fn calibration(
    drive: DriveSpec,
    root: &Path,
    kinds: &[Corruption],
) -> Result<Calibration, Error> {
    calibration_in(World::Street, drive, root, kinds, Spread::default())
}

/// [`calibration`] from a drive of `world`, its pairs spread as `spread` says.
pub fn calibration_in(
    world: World,
    drive: DriveSpec,
    root: &Path,
    kinds: &[Corruption],
    spread: Spread,
) -> Result<Calibration, Error> {
    let (n, stride) = (spread.pairs.max(1), spread.stride.max(1));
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
