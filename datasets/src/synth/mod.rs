//! The synthetic camera world: a deterministic software renderer of photo-like scenes along
//! any trajectory, with the trajectory's IMU.
//!
//! Two worlds: [`StreetScene`] (roads, lane marks, kerbs, sidewalks, buildings with windows,
//! street lamps, trees, sky with clouds; for the real KITTI trajectories and procedural car
//! drives) and [`RoomScene`] (a textured room with crates and pillars for EuRoC-like drone
//! flights, grey camera). A scene is built once per sequence from the whole trajectory and a
//! seed, so revisits see the same scene. Frames are rasterised triangles shaded per pixel with
//! procedural textures in world coordinates; the depth map is metres along the camera z axis
//! (`f32::INFINITY` for sky). [`synth_to_folder`] writes a sequence in KITTI layout;
//! [`synth_rig`] renders it through any camera, IMU mounting and rates ([`SensorRig`]) as a
//! ROS 2 or ROS 1 bag with its Kalibr calibration.

pub mod drive;
pub mod imu;
pub mod light;
pub mod mesh;
pub mod noise;
pub mod raster;
pub mod render;
pub mod rig;
pub mod room;
pub mod street;

pub use drive::{drone_flight, kitti_drive, loop_drive, street_drive, Drive, IMU_PER_FRAME};
pub use imu::ImuNoise;
pub use rig::{synth_rig, LensView, RigFormat, RigRecording, RigSummary, SensorRig};
pub use room::RoomScene;
pub use street::StreetScene;

use crate::error::{DataError, Result};
use crate::image::Image;
use std::path::{Path, PathBuf};
use vio_data::camera::Pinhole;
use vio_data::pose::Pose;

/// Which world to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum World {
    /// Streets seen by KITTI's colour camera (default 512 x 256).
    Street,
    /// A room seen by a drone's grey EuRoC-like camera (default 752 x 480).
    Drone,
}

impl World {
    /// `street` or `drone`.
    pub fn parse(s: &str) -> Result<World> {
        match s {
            "street" => Ok(World::Street),
            "drone" => Ok(World::Drone),
            _ => Err(DataError::Invalid(format!(
                "unknown world `{s}` (street, drone)"
            ))),
        }
    }

    fn default_size(self) -> (usize, usize) {
        match self {
            World::Street => (512, 256),
            World::Drone => (752, 480),
        }
    }
}

/// Where the trajectory comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DriveSpec {
    /// A real KITTI sequence (`kitti:07`): its poses, times and IMU.
    Kitti(String),
    /// A seeded procedural drive (`procedural:SEED`): a car drive in the street world, a
    /// flight in the drone world.
    Procedural(u64),
    /// A seeded closed loop driven twice (`loop:SEED`, street world only).
    Loop(u64),
}

impl DriveSpec {
    /// Parses `kitti:NN`, `procedural:SEED` or `loop:SEED`.
    pub fn parse(s: &str) -> Result<DriveSpec> {
        let (kind, arg) = s.split_once(':').ok_or_else(|| {
            DataError::Invalid(format!(
                "drive `{s}`: want kitti:NN, procedural:SEED or loop:SEED"
            ))
        })?;
        let seed = || {
            arg.parse::<u64>()
                .map_err(|_| DataError::Invalid(format!("drive `{s}`: `{arg}` is not a seed")))
        };
        match kind {
            "kitti" if !arg.is_empty() && arg.chars().all(|c| c.is_ascii_digit()) => {
                Ok(DriveSpec::Kitti(arg.to_string()))
            }
            "procedural" => Ok(DriveSpec::Procedural(seed()?)),
            "loop" => Ok(DriveSpec::Loop(seed()?)),
            _ => Err(DataError::Invalid(format!(
                "drive `{s}`: want kitti:NN, procedural:SEED or loop:SEED"
            ))),
        }
    }
}

/// Everything [`synth_to_folder`] needs.
#[derive(Clone, Debug)]
pub struct SynthOptions {
    /// Which world to render.
    pub world: World,
    /// Where the camera's poses (and IMU) come from.
    pub drive: DriveSpec,
    /// Root of the real KITTI data (`poses/`, `sequences/`, `imus/`) for `DriveSpec::Kitti`.
    pub kitti_root: Option<PathBuf>,
    /// Output root; the sequence goes to `out/sequences/NN`, `out/poses/NN.txt`, `out/imus/NN.mat`.
    pub out: PathBuf,
    /// Output size; `None` takes the world's default.
    pub width: Option<usize>,
    /// Output height in pixels; `None` takes the world's default.
    pub height: Option<usize>,
    /// Render only the first frames; `None` renders all (procedural: 1000 car frames,
    /// 1200 drone frames, two laps of a loop).
    pub frames: Option<usize>,
    /// Seed of the scene (layout, styles, light), mixed with the drive: see [`scene_seed`].
    pub seed: u64,
    /// Sensor errors added to synthesised IMU (real KITTI IMU is written as it is).
    pub imu_noise: ImuNoise,
    /// Output sequence name; `None` uses the KITTI number, or `00`.
    pub seq: Option<String>,
}

impl SynthOptions {
    /// Options with defaults: 512 x 256 streets, seed 0, the world's IMU noise (a car's
    /// [`ImuNoise::CAR`] in the street world, [`ImuNoise::DEFAULT`] on the drone).
    pub fn new(world: World, drive: DriveSpec, out: impl Into<PathBuf>) -> SynthOptions {
        SynthOptions {
            world,
            drive,
            kitti_root: None,
            out: out.into(),
            width: None,
            height: None,
            frames: None,
            seed: 0,
            imu_noise: match world {
                World::Street => ImuNoise::CAR,
                World::Drone => ImuNoise::DEFAULT,
            },
            seq: None,
        }
    }
}

enum Scene {
    Street(Box<StreetScene>),
    Room(Box<RoomScene>),
}

/// A scene, the trajectory through it and the output size: renders any frame on demand.
pub struct Renderer {
    scene: Scene,
    poses: Vec<Pose>,
    intr: Pinhole,
}

fn check_size(w: usize, h: usize) -> Result<()> {
    if !(8..=8192).contains(&w) || !(8..=8192).contains(&h) {
        return Err(DataError::Invalid(format!(
            "image size {w} x {h} outside 8..=8192"
        )));
    }
    Ok(())
}

impl Renderer {
    /// A street scene for `poses` (camera to world, world y down) with KITTI's P2 camera.
    pub fn street(poses: Vec<Pose>, seed: u64, width: usize, height: usize) -> Result<Renderer> {
        check_size(width, height)?;
        let scene = StreetScene::build(&poses, seed)?;
        Ok(Renderer {
            scene: Scene::Street(Box::new(scene)),
            poses,
            intr: Pinhole::KITTI_P2.scaled(width, height),
        })
    }

    /// A room scene for drone `poses` with EuRoC's cam0, grey.
    pub fn drone(poses: Vec<Pose>, seed: u64, width: usize, height: usize) -> Result<Renderer> {
        check_size(width, height)?;
        if poses.is_empty() {
            return Err(DataError::Invalid(
                "a room scene needs at least one pose".into(),
            ));
        }
        let scene = RoomScene::build(&poses, seed);
        Ok(Renderer {
            scene: Scene::Room(Box::new(scene)),
            poses,
            intr: Pinhole::EUROC_CAM0.scaled(width, height),
        })
    }

    /// The camera.
    pub fn intrinsics(&self) -> &Pinhole {
        &self.intr
    }

    /// The trajectory.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no frames.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The street scene, if this is one.
    pub fn street_scene(&self) -> Option<&StreetScene> {
        match &self.scene {
            Scene::Street(s) => Some(s),
            Scene::Room(_) => None,
        }
    }

    /// The room scene, if this is one.
    pub fn room_scene(&self) -> Option<&RoomScene> {
        match &self.scene {
            Scene::Room(s) => Some(s),
            Scene::Street(_) => None,
        }
    }

    /// Frame `i` and its depth (metres along camera z, row-major, `INFINITY` for sky).
    pub fn render_frame(&self, i: usize) -> Result<(Image, Vec<f32>)> {
        let p = self.poses.get(i).ok_or_else(|| {
            DataError::Invalid(format!(
                "frame {i} out of range: the trajectory has {} frames",
                self.poses.len()
            ))
        })?;
        self.render_pose(p)
    }

    /// The view from any camera pose (camera to world); an error for a non-finite pose.
    pub fn render_pose(&self, pose: &Pose) -> Result<(Image, Vec<f32>)> {
        self.render_pose_through(pose, &self.intr)
    }

    /// The view from `pose` through the pinhole camera `k` rather than the renderer's own
    /// (8 to 8192 pixels a side); an error for a non-finite pose or camera.
    pub fn render_pose_through(&self, pose: &Pose, k: &Pinhole) -> Result<(Image, Vec<f32>)> {
        check_size(k.width, k.height)?;
        k.validate()
            .map_err(|e| DataError::Invalid(format!("render camera: {e}")))?;
        if pose
            .t
            .iter()
            .chain(pose.r.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err(DataError::Invalid(format!(
                "cannot render from a non-finite pose {pose:?}"
            )));
        }
        Ok(match &self.scene {
            Scene::Street(s) => render::render(s.as_ref(), pose, k, false),
            Scene::Room(s) => render::render(s.as_ref(), pose, k, true),
        })
    }
}

/// Frames straight from the renderer, for training without files on disk.
impl crate::kitti::FrameProvider for Renderer {
    fn frame(&mut self, i: usize) -> Result<Image> {
        Ok(self.render_frame(i)?.0)
    }
}

/// The drive `opts` asks for.
pub fn load_drive(opts: &SynthOptions) -> Result<Drive> {
    let d = match (&opts.drive, opts.world) {
        (DriveSpec::Kitti(seq), World::Street) => {
            let root = opts.kitti_root.as_ref().ok_or_else(|| {
                DataError::Invalid("a KITTI drive needs the KITTI root (--kitti-root)".into())
            })?;
            kitti_drive(root, seq)?
        }
        (DriveSpec::Procedural(s), World::Street) => {
            street_drive(*s, opts.frames.unwrap_or(1000).max(2), &opts.imu_noise)
        }
        (DriveSpec::Loop(s), World::Street) => loop_drive(*s, 2, &opts.imu_noise),
        (DriveSpec::Procedural(s), World::Drone) => {
            drone_flight(*s, opts.frames.unwrap_or(1200).max(2), &opts.imu_noise)
        }
        (d, World::Drone) => {
            return Err(DataError::Invalid(format!(
                "the drone world flies procedural drives only, not {d:?}"
            )))
        }
    };
    Ok(match opts.frames {
        Some(n) => d.truncated(n.max(2)),
        None => d,
    })
}

/// Writes frames, times, poses (re-based so frame 0 is the identity), calibration and IMU of
/// `drive` rendered by `r` in KITTI layout under `out`: `sequences/SEQ/image_2/NNNNNN.png`,
/// `sequences/SEQ/times.txt`, `sequences/SEQ/calib.txt`, `poses/SEQ.txt`, `imus/SEQ.mat`
/// (`imu_data_interp`). `progress` gets (frames written, total).
pub fn write_kitti_layout(
    out: &Path,
    seq: &str,
    r: &Renderer,
    drive: &Drive,
    mut progress: impl FnMut(usize, usize),
) -> Result<()> {
    use rayon::prelude::*;
    drive.validate()?;
    if drive.poses.len() != r.len() {
        return Err(DataError::Invalid(format!(
            "drive has {} frames, renderer {}",
            drive.poses.len(),
            r.len()
        )));
    }
    let seq_dir = out.join("sequences").join(seq);
    let img_dir = seq_dir.join("image_2");
    for d in [&img_dir, &out.join("poses"), &out.join("imus")] {
        std::fs::create_dir_all(d).map_err(|e| DataError::io(d, e))?;
    }
    let times: String = drive.times.iter().map(|t| format!("{t:e}\n")).collect();
    let tp = seq_dir.join("times.txt");
    std::fs::write(&tp, times).map_err(|e| DataError::io(&tp, e))?;
    let k = r.intrinsics();
    let pm = format!(
        "{:e} 0 {:e} 0 0 {:e} {:e} 0 0 0 1 0",
        k.fx, k.cx, k.fy, k.cy
    );
    let calib = format!("P0: {pm}\nP1: {pm}\nP2: {pm}\nP3: {pm}\nTr: 1 0 0 0 0 1 0 0 0 0 1 0\n");
    let cp = seq_dir.join("calib.txt");
    std::fs::write(&cp, calib).map_err(|e| DataError::io(&cp, e))?;
    let inv0 = drive.poses[0].inverse();
    let rebased: Vec<Pose> = drive.poses.iter().map(|p| inv0.compose(p)).collect();
    crate::kitti::write_poses(&out.join("poses").join(format!("{seq}.txt")), &rebased)?;
    let rows = drive.imu.len();
    let data = (0..6)
        .flat_map(|c| drive.imu.iter().map(move |s| s[c]))
        .collect();
    crate::mat::write_mat(
        &out.join("imus").join(format!("{seq}.mat")),
        &[crate::mat::MatArray {
            name: "imu_data_interp".into(),
            dims: vec![rows, 6],
            data,
        }],
    )?;
    let n = r.len();
    const CHUNK: usize = 8;
    for start in (0..n).step_by(CHUNK) {
        let end = (start + CHUNK).min(n);
        (start..end).into_par_iter().try_for_each(|i| {
            let (img, _) = r.render_frame(i)?;
            crate::image::write_png(&img_dir.join(format!("{i:06}.png")), &img)
        })?;
        progress(end, n);
    }
    Ok(())
}

/// The seed of the scene [`synth_to_folder`] builds: `opts.seed` mixed with the drive (the
/// KITTI number or the procedural seed), so each sequence gets its own buildings and light.
pub fn scene_seed(opts: &SynthOptions) -> u64 {
    let d = match &opts.drive {
        DriveSpec::Kitti(s) => s
            .bytes()
            .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(b as u64)),
        DriveSpec::Procedural(s) => s.wrapping_mul(3).wrapping_add(1),
        DriveSpec::Loop(s) => s.wrapping_mul(3).wrapping_add(2),
    };
    opts.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ d
}

/// The single entry point: loads or generates the drive, builds the scene and writes the
/// sequence in KITTI layout under `opts.out`.
pub fn synth_to_folder(opts: &SynthOptions, progress: impl FnMut(usize, usize)) -> Result<()> {
    let drive = load_drive(opts)?;
    let (dw, dh) = opts.world.default_size();
    let (w, h) = (opts.width.unwrap_or(dw), opts.height.unwrap_or(dh));
    let seq = rig::seq_name(opts)?;
    let r = match opts.world {
        World::Street => Renderer::street(drive.poses.clone(), scene_seed(opts), w, h)?,
        World::Drone => Renderer::drone(drive.poses.clone(), scene_seed(opts), w, h)?,
    };
    write_kitti_layout(&opts.out, &seq, &r, &drive, progress)
}

/// A sequence whose frames the renderer draws on demand: the drive's poses, times and IMU, and
/// a [`Renderer`] of the scene built for it, ready for [`crate::kitti::KittiSource::new`]
/// (training and adaptation without writing frames to disk).
pub fn rendered_sequence(opts: &SynthOptions) -> Result<crate::kitti::SequenceWithFrames> {
    let drive = load_drive(opts)?;
    let (w, h) = match opts.world {
        World::Street => (opts.width.unwrap_or(512), opts.height.unwrap_or(256)),
        World::Drone => (opts.width.unwrap_or(752), opts.height.unwrap_or(480)),
    };
    let renderer = match opts.world {
        World::Street => Renderer::street(drive.poses.clone(), scene_seed(opts), w, h)?,
        World::Drone => Renderer::drone(drive.poses.clone(), scene_seed(opts), w, h)?,
    };
    let name = opts.seq.clone().unwrap_or_else(|| match &opts.drive {
        DriveSpec::Kitti(s) => s.clone(),
        _ => "00".into(),
    });
    let seq = crate::kitti::KittiSequence::from_parts(crate::kitti::SequenceParts {
        name,
        poses: drive.poses,
        times: Some(drive.times),
        imu: Some(drive.imu),
        ..Default::default()
    })?;
    Ok((seq, Box::new(renderer)))
}

/// [`rendered_samples`] of the street world along `drive` at `(h, w)` (a KITTI drive reads its
/// poses, times and IMU under `kitti_root`), scene seed 0.
pub fn street_samples(
    drive: DriveSpec,
    kitti_root: Option<&Path>,
    (h, w): (usize, usize),
    n: usize,
) -> Result<vio_data::InMemorySource> {
    let mut o = SynthOptions::new(World::Street, drive, "");
    o.kitti_root = kitti_root.map(Path::to_path_buf);
    (o.height, o.width) = (Some(h), Some(w));
    rendered_samples(&o, n)
}

/// The first `n` samples of the sequence `opts` describes, rendered and held in memory: frame
/// pairs as the network takes them, IMU windows and relative-pose targets (benchmarks and
/// tests that want real frames, not noise).
pub fn rendered_samples(opts: &SynthOptions, n: usize) -> Result<vio_data::InMemorySource> {
    use vio_data::DataSource;
    let (h, w) = match opts.world {
        World::Street => (opts.height.unwrap_or(256), opts.width.unwrap_or(512)),
        World::Drone => (opts.height.unwrap_or(480), opts.width.unwrap_or(752)),
    };
    let mut o = opts.clone();
    (o.height, o.width) = (Some(h), Some(w));
    o.frames = Some(o.frames.map_or(n + 1, |f| f.max(n + 1)));
    let mut src = crate::kitti::KittiSource::new(vec![rendered_sequence(&o)?], h, w)?;
    let n = n.min(src.len());
    let mut data = vio_data::InMemorySource {
        h,
        w,
        pairs: Vec::with_capacity(n),
        imus: Vec::with_capacity(n),
        targets: Vec::with_capacity(n),
    };
    for i in 0..n {
        let (mut p, mut u, mut t) = (vec![0.0; 6 * h * w], [0.0; 66], [0.0; 6]);
        src.fill(i, &mut p, &mut u, &mut t)
            .map_err(|e| DataError::Invalid(format!("sample {i}: {e}")))?;
        data.pairs.push(p);
        data.imus.push(u);
        data.targets.push(t);
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_reject() {
        assert_eq!(
            DriveSpec::parse("kitti:07").unwrap(),
            DriveSpec::Kitti("07".into())
        );
        assert_eq!(
            DriveSpec::parse("procedural:42").unwrap(),
            DriveSpec::Procedural(42)
        );
        assert_eq!(DriveSpec::parse("loop:3").unwrap(), DriveSpec::Loop(3));
        for bad in ["kitti:", "kitti:../x", "procedural:x", "nothing", "fly:1"] {
            assert!(DriveSpec::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(World::parse("drone").unwrap(), World::Drone);
        assert!(World::parse("moon").is_err());
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        assert!(Renderer::street(vec![], 0, 64, 32).is_err());
        assert!(Renderer::street(vec![Pose::IDENTITY], 0, 0, 32).is_err());
        let nan = Pose {
            t: [f64::NAN, 0.0, 0.0],
            ..Pose::IDENTITY
        };
        assert!(Renderer::street(vec![nan], 0, 64, 32).is_err());
        let r = Renderer::street(vec![Pose::IDENTITY], 0, 64, 32).unwrap();
        assert!(r.render_frame(1).is_err());
        assert!(r.render_pose(&nan).is_err());
        // A standing camera still gets a street, with ground under it.
        let (_, depth) = r.render_frame(0).unwrap();
        assert!(depth[31 * 64 + 32].is_finite());
        // A trajectory spanning a continent is refused rather than exhausting memory.
        let far = Pose {
            t: [1e6, 0.0, 0.0],
            ..Pose::IDENTITY
        };
        assert!(Renderer::street(vec![Pose::IDENTITY, far], 0, 64, 32).is_err());
        let opts = SynthOptions::new(World::Drone, DriveSpec::Kitti("07".into()), "/nonexistent");
        assert!(load_drive(&opts).is_err());
        let opts = SynthOptions::new(World::Street, DriveSpec::Kitti("07".into()), "/nonexistent");
        assert!(load_drive(&opts).is_err());
    }
}
