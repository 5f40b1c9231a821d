//! The dictionary's calibration frames: a few dozen pairs per domain, evenly spaced from the
//! start of a training drive (never a test drive), clean for the source proxy and corrupted for
//! each known kind. Only the pairs' frames are rendered and corrupted.

use super::methods::Calibration;
use super::stream::{drive_renderer, H, W};
use datasets::corrupt::Corruption;
use datasets::image::Image;
use datasets::resize::to_network_input;
use datasets::synth::{DriveSpec, World};
use rayon::prelude::*;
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
    let (_, r) = drive_renderer(world, drive, root, Some(stride * (n - 1) + 2))?;
    // Pair j is frames stride j and stride j + 1, each corrupted with its random layer drawn
    // for its index, as a stream's frames are.
    let frames: Vec<(usize, Image)> = (0..2 * n)
        .into_par_iter()
        .map(|f| {
            let i = stride * (f / 2) + f % 2;
            Ok((i, r.render_frame(i)?.0))
        })
        .collect::<Result<_, Error>>()?;
    let pairs = |c: Option<&Corruption>| -> Result<Vec<Vec<f32>>, Error> {
        frames
            .par_chunks(2)
            .map(|two| {
                let mut pair = vec![0.0; 6 * H * W];
                for ((i, img), out) in two.iter().zip(pair.chunks_mut(3 * H * W)) {
                    let img = match c {
                        Some(c) => c.apply(img, *i as u64)?,
                        None => img.clone(),
                    };
                    to_network_input(&img, out)?;
                }
                Ok(pair)
            })
            .collect()
    };
    let mut domains = Vec::new();
    for c in kinds {
        let c = Corruption::new(c.kind, c.severity, SEED, false)?;
        domains.push(pairs(Some(&c))?);
    }
    Ok(Calibration {
        clean: pairs(None)?,
        domains,
    })
}
