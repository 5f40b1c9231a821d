//! The dictionary's calibration frames: a few dozen pairs per domain, evenly spaced from the
//! start of a training drive (never a test drive), clean for the source proxy and corrupted for
//! each known kind. Only the pairs' frames are rendered and corrupted.

use super::methods::Calibration;
use super::stream::{drive_renderer, window_f32, H, W};
use super::TeacherArgs;
use crate::Weights;
use datasets::corrupt::Corruption;
use datasets::image::Image;
use datasets::resize::to_network_input;
use datasets::synth::{DriveSpec, World};
use rayon::prelude::*;
use std::path::Path;
use vio_tta::experimental::DistanceMaps;
use vio_tta::CALIBRATION_FRAMES;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Frames between two calibration pairs (1 s of a KITTI drive).
pub const STRIDE: usize = 10;

/// Calibration pairs per domain in the KITTI experiments (`--calib-pairs`): 48, 10 frames apart
/// (47 s of training drive 06). More pairs than the library's [`CALIBRATION_FRAMES`] match
/// more pairs to their true domain on the training drives (docs/experiments.md); `tune` and
/// `demo` keep [`CALIBRATION_FRAMES`] ([`Spread::default`]).
pub const PAIRS: usize = 48;

/// How many calibration pairs per domain, and the frames between two of them (from the drive's
/// start).
#[derive(Clone, Copy, Debug)]
pub struct Spread {
    /// Calibration pairs per domain.
    pub pairs: usize,
    /// Frames from the first frame of one pair to that of the next.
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

/// Two rendered frames `(index, image)` as a network pair (`6 x H x W`), each corrupted by `c`
/// with the random layer drawn for its index, as a stream's frames are.
fn network_pair(c: Option<&Corruption>, two: &[(usize, Image)]) -> Result<Vec<f32>, Error> {
    let mut pair = vec![0.0; 6 * H * W];
    for ((i, img), out) in two.iter().zip(pair.chunks_mut(3 * H * W)) {
        match c {
            Some(c) => to_network_input(&c.apply(img, *i as u64)?, out)?,
            None => to_network_input(img, out)?,
        }
    }
    Ok(pair)
}

/// The dictionary's calibration as an experiment runs it: pairs from `drive` of `world` for
/// the source and each of `kinds` (in order: row k is `kinds[k - 1]`), spread as `spread` says
/// and, when `teacher` says `--map-distances`, each kind's distance map fitted with the source
/// row of `weights` on `--map-pairs` pairs spread over the drive ([`MAP_PAIRS`] by default).
pub fn calibrate(
    world: World,
    drive: DriveSpec,
    root: &Path,
    kinds: &[Corruption],
    spread: Spread,
    teacher: &TeacherArgs,
    weights: &Weights,
) -> Result<Calibration, Error> {
    let mut c = calibration_in(world, drive.clone(), root, kinds, spread)?;
    fit_distances(&mut c, world, drive, root, kinds, teacher, weights)?;
    Ok(c)
}

/// The proxies' pairs of [`calibrate`] (no distance maps).
fn calibration_in(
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
            .map(|two| network_pair(c, two))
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
        maps: None,
    })
}

/// Pairs per domain the speed teacher's distance maps are fitted on (`--map-distances`,
/// `--map-pairs`), spread evenly over the whole calibration drive so that they span its
/// speeds: how a corruption distorts the distances depends on the speed.
pub const MAP_PAIRS: usize = 200;

/// When `teacher` is the speed teacher with `--map-distances`, fits each of `kinds`' distance
/// map ([`vio_tta::Odometry::calibrate_distances`]) with the source row of `weights` on
/// `--map-pairs` pairs spread evenly over `drive` of `world` (each clean and corrupted as the
/// calibration's; no ground truth), into `calib.maps`; else leaves them `None`. The frames
/// are rendered once; the pairs are made as they are measured.
fn fit_distances(
    calib: &mut Calibration,
    world: World,
    drive: DriveSpec,
    root: &Path,
    kinds: &[Corruption],
    teacher: &TeacherArgs,
    weights: &Weights,
) -> Result<(), Error> {
    if teacher.name() != "speed" || !teacher.map_distances {
        calib.maps = None;
        return Ok(());
    }
    let model = super::methods::load(weights)?;
    let pairs = teacher.map_pairs;
    let (d, r) = drive_renderer(world, drive, root, None)?;
    let last = r
        .len()
        .checked_sub(2)
        .ok_or("a calibration drive of one frame")?;
    let n = pairs.clamp(1, last + 1);
    // Pair j: frames i, i + 1 for i evenly spread over 0..=last.
    let firsts: Vec<usize> = (0..n).map(|j| j * last / (n - 1).max(1)).collect();
    let frames: Vec<(usize, Image)> = firsts
        .par_iter()
        .flat_map(|&i| [i, i + 1])
        .map(|i| Ok((i, r.render_frame(i)?.0)))
        .collect::<Result<_, Error>>()?;
    // Samples 10 i ..= 10 (i + 1): the window of the pair starting at frame i.
    let imu: Vec<[f32; 66]> = firsts
        .iter()
        .map(|&i| window_f32(&d.imu[10 * i..=10 * i + 10]))
        .collect();
    let mut odo = super::methods::calibrated_odometry(model, calib, &vio_tta::Config::new(W, H))?;
    let mut maps = Vec::new();
    for (k, c) in kinds.iter().enumerate() {
        let c = Corruption::new(c.kind, c.severity, SEED, false)?;
        let mut failed = None;
        let triples = frames.chunks(2).zip(&imu).map_while(|(two, w)| {
            match network_pair(Some(&c), two).and_then(|p| Ok((p, network_pair(None, two)?, w))) {
                Ok(t) => Some(t),
                Err(e) => {
                    failed = Some(e);
                    None
                }
            }
        });
        let m = odo.calibrate_distances(k + 1, triples);
        if let Some(e) = failed {
            return Err(e);
        }
        maps.push(m?);
    }
    calib.maps = Some(maps);
    Ok(())
}
