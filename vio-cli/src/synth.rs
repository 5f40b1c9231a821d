//! `ulvio synth`: a synthetic sequence, as the KITTI-layout folder the training reads, or
//! through any sensor rig (camera, lens, IMU rate and mounting, clock offset, frame rate) as
//! a robot would record it: a ROS 2 bag, a ROS 1 bag or a folder, with its Kalibr
//! calibration and ground truth (`datasets::synth::rig`).

use datasets::synth::rig::{
    parse_camera, parse_distortion, parse_image_codec, parse_rotation, DEFAULT_START_TIME,
};
use datasets::synth::{synth_rig, synth_to_folder, DriveSpec, RigFormat, SensorRig};
use datasets::synth::{SynthOptions, World};
use experiments::{out, outln};
use std::path::PathBuf;
use vio_data::camera::{CameraModel, Distortion, Pinhole};

/// The options of `ulvio synth`.
#[derive(clap::Args)]
pub struct SynthArgs {
    /// street (a road world along the drive) or drone (a room, grey camera).
    #[arg(long, default_value = "street")]
    pub world: String,
    /// kitti:NN (a real KITTI trajectory and IMU), procedural:SEED or loop:SEED.
    #[arg(long)]
    pub drive: String,
    /// Root of the real KITTI poses, times and IMU, for kitti:NN drives.
    #[arg(long, default_value = "../shared/data/kitti")]
    pub kitti_root: PathBuf,
    /// Output root. kitti: sequences/NN/image_2, poses/NN.txt, imus/NN.mat (and, with any
    /// sensor flag below, frames.csv, imu0.csv); mcap: the ROS 2 bag directory ros2/;
    /// rosbag: ros1.bag. With any sensor flag or a bag format, also camchain-imucam.yaml,
    /// imu.yaml (Kalibr) and gt.tum (the camera's poses at the frame stamps).
    #[arg(long)]
    pub out: PathBuf,
    /// Frame size as HxW in the world's own camera (default: 256x512 streets, 480x752
    /// drone); see --camera for any other.
    #[arg(long, value_parser = crate::parse_size)]
    pub size: Option<(usize, usize)>,
    /// Render only the first N frames of the drive.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Scene seed (layout, facades, light).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The camera, pinhole:W,H,FX,FY,CX,CY in pixels (cx 0 is the centre of the leftmost
    /// pixel, as in Kalibr and OpenCV), e.g. pinhole:640,480,460,460,320,240.
    #[arg(long)]
    pub camera: Option<String>,
    /// The camera's lens: none, radtan:K1,K2,P1,P2 or equidistant:K1,K2,K3,K4 (Kalibr's
    /// models). The frames are rendered as a wider pinhole image and resampled through it.
    #[arg(long, allow_hyphen_values = true)]
    pub distortion: Option<String>,
    /// IMU samples a second (default: the drive's own, 10 per frame interval). The drive's
    /// IMU is resampled by linear interpolation between its samples: for kitti:NN drives the
    /// real 100 Hz KITTI IMU (so a higher rate adds no content above 50 Hz), for the others
    /// the synthesised 100 Hz (street) or 200 Hz (drone) one with its noise.
    #[arg(long)]
    pub imu_rate: Option<f64>,
    /// How the IMU is mounted: RX,RY,RZ in degrees, its axes in the body frame (x forward,
    /// y left, z up) being Rz(RZ) Ry(RY) Rx(RX); the samples are rotated into that mount
    /// and T_cam_imu written to match.
    #[arg(long, allow_hyphen_values = true)]
    pub imu_rotation: Option<String>,
    /// Seconds the IMU's stamps run late: t_imu = t_cam + S (Kalibr's timeshift_cam_imu).
    #[arg(long, allow_hyphen_values = true)]
    pub time_offset: Option<f64>,
    /// Frames a second (default: the drive's own frame times); the camera's poses between
    /// the drive's are interpolated (slerp, and linearly for the position).
    #[arg(long)]
    pub frame_rate: Option<f64>,
    /// kitti (the folder), mcap (a ROS 2 bag: rosbag2 directory with MCAP storage) or
    /// rosbag (a ROS 1 bag, format 2.0).
    #[arg(long, default_value = "kitti")]
    pub format: String,
    /// How bags store frames: raw (sensor_msgs/Image, bgr8), rgb8, jpeg, jpeg:QUALITY or
    /// png (sensor_msgs/CompressedImage, on /cam0/image_raw/compressed).
    #[arg(long, default_value = "raw")]
    pub image_codec: String,
    /// The first frame's stamp in seconds (default 1.7e9; the others keep the drive's
    /// spacing).
    #[arg(long)]
    pub start_time: Option<f64>,
    /// Points a side at which each pixel of a distorted camera samples the render (1-8).
    #[arg(long, default_value_t = 2)]
    pub supersample: usize,
}

type Error = Box<dyn std::error::Error>;

impl SynthArgs {
    /// Whether any flag asks for more than the training folder.
    fn wants_rig(&self) -> bool {
        self.camera.is_some()
            || self.distortion.is_some()
            || self.imu_rate.is_some()
            || self.imu_rotation.is_some()
            || self.time_offset.is_some()
            || self.frame_rate.is_some()
            || self.start_time.is_some()
            || self.format != "kitti"
    }

    /// The rig the flags describe.
    fn rig(&self, world: World) -> Result<SensorRig, Error> {
        let pinhole = match (&self.camera, self.size) {
            (Some(_), Some(_)) => {
                return Err("--camera gives the size: drop --size".into());
            }
            (Some(c), None) => parse_camera(c)?,
            (None, size) => {
                let (base, (h, w)) = match world {
                    World::Street => (Pinhole::KITTI_P2, size.unwrap_or((256, 512))),
                    World::Drone => (Pinhole::EUROC_CAM0, size.unwrap_or((480, 752))),
                };
                base.scaled(w, h)
            }
        };
        let distortion = match &self.distortion {
            Some(d) => parse_distortion(d)?,
            None => Distortion::None,
        };
        let mut rig = SensorRig::training(512, 256)?;
        rig.camera = CameraModel::new(pinhole, distortion)?;
        rig.imu_rate = self.imu_rate;
        if let Some(r) = &self.imu_rotation {
            rig.imu_rotation = parse_rotation(r)?;
        }
        rig.time_offset = self.time_offset.unwrap_or(0.0);
        rig.frame_rate = self.frame_rate;
        rig.start_time = self.start_time.unwrap_or(DEFAULT_START_TIME);
        rig.supersample = self.supersample;
        rig.validate()?;
        Ok(rig)
    }
}

/// Runs `ulvio synth`.
pub fn run(a: &SynthArgs) -> Result<(), Error> {
    let world = World::parse(&a.world)?;
    let mut o = SynthOptions::new(world, DriveSpec::parse(&a.drive)?, &a.out);
    o.kitti_root = Some(a.kitti_root.clone());
    o.frames = a.frames;
    o.seed = a.seed;
    let bar = out::progress_bar(0, "rendering [{bar:30}] {pos}/{len} frames ({eta})");
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    if !a.wants_rig() {
        if let Some((h, w)) = a.size {
            (o.height, o.width) = (Some(h), Some(w));
        }
        synth_to_folder(&o, progress)?;
        bar.finish_and_clear();
        outln!("wrote {}", a.out.display())?;
        return Ok(());
    }
    let rig = a.rig(world)?;
    let format = RigFormat::parse(&a.format)?;
    let codec = parse_image_codec(&a.image_codec)?;
    let s = synth_rig(&o, &rig, format, codec, progress)?;
    bar.finish_and_clear();
    let k = rig.camera.intrinsics();
    outln!(
        "wrote {} ({} frames of {} x {}, {:?}; {} IMU samples{})",
        s.recording.display(),
        s.frames,
        k.width,
        k.height,
        rig.camera.distortion(),
        s.imu,
        rig.imu_rate
            .map_or(String::new(), |r| format!(" at {r} Hz"))
    )?;
    outln!(
        "wrote {}, {} and {}",
        s.camchain.display(),
        a.out.join(datasets::synth::rig::names::IMU_YAML).display(),
        s.gt.display()
    )?;
    if !matches!(rig.camera.distortion(), Distortion::None) {
        outln!(
            "rendered as a {} x {} pinhole (fx {:.1}, fy {:.1}) resampled through the lens, \
             {} x {} points a pixel",
            s.render.width,
            s.render.height,
            s.render.fx,
            s.render.fy,
            rig.supersample,
            rig.supersample
        )?;
    }
    if s.lens_coverage < 0.999 {
        experiments::errln!(
            "warning: the lens model sees {:.1} % of its own pixels (beyond where it folds \
             over the frames are black)",
            100.0 * s.lens_coverage
        );
    }
    if s.network_coverage < 0.999 {
        experiments::errln!(
            "warning: the camera sees {:.1} % of the network's view: `ulvio run --calib` fills \
             the rest grey",
            100.0 * s.network_coverage
        );
    }
    Ok(())
}
