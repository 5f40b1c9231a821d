//! One drive's frames for the experiments: rendered once (in the street world, or in the drone
//! world's room for `drone`), kept as 8-bit images, then corrupted deterministically as a
//! [`Schedule`] says, so that every method sees the same pixels.

use datasets::corrupt::Corruption;
use datasets::image::Image;
use datasets::kitti::{KittiSequence, SequenceParts};
use datasets::resize::to_network_input;
use datasets::schedule::Schedule;
use datasets::synth::{load_drive, scene_seed, Drive, DriveSpec, Renderer, SynthOptions, World};
use rayon::prelude::*;
use std::path::Path;
use vio_data::pose::Pose;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Network frame size of the experiments (the street world's default).
pub const H: usize = 256;
/// See [`H`].
pub const W: usize = 512;

/// A drive rendered in the street world, clean.
pub struct Rendered {
    /// The drive as a sequence: poses, frame times, IMU.
    pub seq: KittiSequence,
    /// Its frames, clean.
    pub frames: Vec<Image>,
}

/// A drive's frames as one schedule corrupts them, with everything the metrics need.
pub struct Stream {
    /// The frames as the camera delivers them (corrupted where the schedule says).
    pub frames: Vec<Image>,
    /// Frame times (s).
    pub times: Vec<f64>,
    /// Per pair `i` (frames `i`, `i + 1`): the 11 x 6 IMU window, row-major.
    pub imu: Vec<[f32; 66]>,
    /// Per pair: the ground-truth relative pose `[rx, ry, rz, tx, ty, tz]`.
    pub targets: Vec<[f64; 6]>,
    /// Ground-truth poses re-based on the first frame.
    pub gt: Vec<Pose>,
    /// Per pair: the true domain (0 clean, k the schedule's k-th kind) of its second frame.
    pub domain: Vec<usize>,
}

/// `drive` (its first `frames` frames when given) and the renderer of `world` along it at
/// `H x W`, scene seed as `ulvio run` and training use.
pub fn drive_renderer(
    world: World,
    drive: DriveSpec,
    kitti_root: &Path,
    frames: Option<usize>,
) -> Result<(Drive, Renderer), Error> {
    let mut o = SynthOptions::new(world, drive, "unused");
    o.kitti_root = Some(kitti_root.to_path_buf());
    (o.height, o.width) = (Some(H), Some(W));
    o.frames = frames;
    let d = load_drive(&o)?;
    let r = match world {
        World::Street => Renderer::street(d.poses.clone(), scene_seed(&o), W, H)?,
        World::Drone => Renderer::drone(d.poses.clone(), scene_seed(&o), W, H)?,
    };
    Ok((d, r))
}

impl Rendered {
    /// Renders `drive` (its first `frames` frames when given) in the street world at `H x W`,
    /// scene seed as `ulvio run --world street` and training use.
    pub fn render(
        drive: DriveSpec,
        kitti_root: &Path,
        frames: Option<usize>,
    ) -> Result<Self, Error> {
        Self::render_in(World::Street, drive, kitti_root, frames)
    }

    /// [`Rendered::render`] in `world` (a drone flight is `frames` long, 1200 without).
    pub fn render_in(
        world: World,
        drive: DriveSpec,
        kitti_root: &Path,
        frames: Option<usize>,
    ) -> Result<Self, Error> {
        let (d, r) = drive_renderer(world, drive, kitti_root, frames)?;
        let frames = (0..r.len())
            .into_par_iter()
            .map(|i| r.render_frame(i).map(|(img, _)| img))
            .collect::<Result<Vec<_>, _>>()?;
        let seq = KittiSequence::from_parts(SequenceParts {
            name: "00".into(),
            poses: d.poses,
            times: Some(d.times),
            imu: Some(d.imu),
            ..Default::default()
        })?;
        Ok(Rendered { seq, frames })
    }

    /// The frames corrupted as `schedule` says (frame `i` with its random layer drawn for
    /// index `i`), with the drive's IMU, ground truth and true domains.
    pub fn stream(&self, schedule: &Schedule) -> Result<Stream, Error> {
        self.stream_by(|i, t| schedule.at(i, t).map(|c| (schedule.domain(i, t), *c)))
    }

    /// The frames corrupted as `at(frame, time)` says: `None` clean, or the true domain
    /// (1-based) and its corruption (drawn for the frame's index).
    pub fn stream_by<F>(&self, at: F) -> Result<Stream, Error>
    where
        F: Fn(usize, f64) -> Option<(usize, Corruption)> + Sync,
    {
        let times = self
            .seq
            .times()
            .ok_or("a rendered drive has frame times")?
            .to_vec();
        let frames = self
            .frames
            .par_iter()
            .enumerate()
            .map(|(i, img)| match at(i, times[i]) {
                Some((_, c)) => c.apply(img, i as u64),
                None => Ok(img.clone()),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let pairs = self.seq.pairs();
        let mut imu = Vec::with_capacity(pairs);
        for p in 0..pairs {
            imu.push(window_f32(&self.seq.imu_window(p)?));
        }
        let p0 = self.seq.poses()[0];
        Ok(Stream {
            frames,
            imu,
            targets: self.seq.targets().to_vec(),
            gt: self.seq.poses().iter().map(|p| p0.relative_to(p)).collect(),
            domain: (0..pairs)
                .map(|p| at(p + 1, times[p + 1]).map_or(0, |(d, _)| d))
                .collect(),
            times,
        })
    }
}

/// An IMU window's 11 rows `[ax, ay, az, wx, wy, wz]` as the network takes them (11 x 6 f32,
/// row-major).
pub fn window_f32(rows: &[[f64; 6]]) -> [f32; 66] {
    let mut v = [0.0f32; 66];
    for (o, x) in v.iter_mut().zip(rows.iter().flatten()) {
        *o = *x as f32;
    }
    v
}

impl Stream {
    /// Frame pairs in the stream.
    pub fn pairs(&self) -> usize {
        self.frames.len().saturating_sub(1)
    }

    /// Frame `i` as the network takes it (`3 x H x W`, `v / 255 - 0.5`) into `out`.
    pub fn frame_into(&self, i: usize, out: &mut [f32]) -> Result<(), Error> {
        Ok(to_network_input(&self.frames[i], out)?)
    }

    /// Pair `i` (frames `i`, `i + 1`) as the network takes it (`6 x H x W`).
    pub fn pair_into(&self, i: usize, out: &mut [f32]) -> Result<(), Error> {
        let (a, b) = out.split_at_mut(3 * H * W);
        self.frame_into(i, a)?;
        self.frame_into(i + 1, b)
    }

    /// The true domains as dictionary rows: the schedule's kind `d` (1-based) is row
    /// `rows[d - 1]` (a stationary schedule's one kind may be any row of the dictionary).
    pub fn with_rows(mut self, rows: &[usize]) -> Self {
        for d in &mut self.domain {
            if *d > 0 {
                *d = rows[*d - 1];
            }
        }
        self
    }
}
