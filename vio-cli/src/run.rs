//! `ulvio run`: a sequence through the network frame pair by frame pair; the fused trajectory
//! (chained from the identity, spec section 2) written as a KITTI or TUM pose file, its errors
//! and those of the inertial-only poses printed, and on request a plot of the trajectories
//! from above.

use datasets::kitti::{write_poses, KittiSequence, KittiSource, SequenceWithFrames};
use datasets::metrics::{odometry_errors, Align};
use datasets::schedule::{Schedule, ScheduledFrames};
use datasets::synth::{rendered_sequence, DriveSpec, SynthOptions, World};
use datasets::trajectory::PoseFormat;
use datasets::tum::write_tum;
use experiments::outln;
use std::path::PathBuf;
use tensor::Shape;
use vio_data::pose::{chain, Pose};
use vio_model::infer::Session;
use vio_model::train::{DataSource, IMU_VALUES, POSE_VALUES};
use vio_model::InertialDecoderPolicy;

/// The options of `ulvio run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The weights (.safetensors or .pth); default: the embedded ones.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// What to run: a robot's recording (a ROS 2 bag: `.mcap` or a rosbag2 directory; a ROS 1
    /// `.bag`), or with --seq a KITTI root (poses/NN.txt, sequences/NN/times.txt, imus/NN.mat
    /// and, without --world, the images sequences/NN/image_2/*.png).
    #[arg(long, alias = "bag")]
    pub data: PathBuf,
    /// The KITTI sequence, e.g. 07.
    #[arg(long)]
    pub seq: Option<String>,
    /// Kalibr's camchain-imucam.yaml for a recording: each frame undistorted into the
    /// network's camera, the IMU rotated into its body frame and put on the camera's clock.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// The recording's image topic (needed when it has more than one).
    #[arg(long)]
    pub image_topic: Option<String>,
    /// The recording's IMU topic (needed when it has more than one).
    #[arg(long)]
    pub imu_topic: Option<String>,
    /// The recording's ground-truth topic (PoseStamped or Odometry, of the camera).
    #[arg(long)]
    pub gt_topic: Option<String>,
    /// A ground-truth file of the camera's poses (TUM, or KITTI) for a recording.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Also write the result as an MCAP file for Foxglove.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// Render this synthetic world (street) along the sequence's poses, with its IMU, instead
    /// of reading its images.
    #[arg(long, value_parser = parse_world)]
    pub world: Option<World>,
    /// The frames A..B to run (B not included, as a Rust range; A.. runs to the end).
    #[arg(long, value_parser = parse_frames)]
    pub frames: Option<Frames>,
    /// Format of the written trajectory: kitti, or tum (with the sequence's frame times).
    #[arg(long, default_value = "kitti")]
    pub format: PoseFormat,
    /// Where to write the fused trajectory.
    #[arg(long)]
    pub out: PathBuf,
    /// Draw the trajectories from above (x-z plane) into this SVG file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Corrupt the frames as this schedule says, e.g. `stationary:blur:3` or
    /// `shift:blur:3:22:88` (see `datasets::schedule::Schedule::parse`).
    #[arg(long, default_value = "clean")]
    pub schedule: String,
    /// Seed of the schedule's random corruptions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the errors as one JSON object (`fused`, `inertial`, and `corr_t_err`, the
    /// correlation of the two poses' per-pair translation errors) instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Network input size as HxW (frames are resized to it).
    #[arg(long, default_value = "256x512", value_parser = crate::parse_size)]
    pub size: (usize, usize),
}

/// Frames `start..end` (`end` `None`: to the last).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frames {
    pub start: usize,
    pub end: Option<usize>,
}

/// "10..200" -> 10..200, "10.." -> 10 to the end, "..200" -> 0..200.
fn parse_frames(s: &str) -> Result<Frames, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("`{s}`: expected A..B, e.g. 0..200"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("`{v}` is not a frame number"))
    };
    let start = if a.trim().is_empty() { 0 } else { num(a)? };
    let end = if b.trim().is_empty() {
        None
    } else {
        Some(num(b)?)
    };
    Ok(Frames { start, end })
}

pub(crate) fn parse_world(s: &str) -> Result<World, String> {
    World::parse(s).map_err(|e| e.to_string())
}

type Error = Box<dyn std::error::Error + Send + Sync>;

/// The sequence and where its frames come from: rendered in `world`, or its PNG files.
fn open_sequence(
    a: &RunArgs,
    seq: &str,
    frames: Option<usize>,
) -> Result<SequenceWithFrames, Error> {
    Ok(match a.world {
        Some(world) => {
            let mut o = SynthOptions::new(world, DriveSpec::Kitti(seq.to_string()), "unused");
            o.kitti_root = Some(a.data.clone());
            (o.height, o.width) = (Some(a.size.0), Some(a.size.1));
            o.frames = frames;
            rendered_sequence(&o)?
        }
        None => {
            let s = KittiSequence::open(&a.data, seq)?;
            let f = s.png_frames()?;
            (s, Box::new(f))
        }
    })
}

fn to_f64(v: &[f32]) -> [f64; 6] {
    std::array::from_fn(|k| f64::from(v[k]))
}

/// Runs the sequence or recording and reports, on the current thread pool.
pub fn run(a: &RunArgs) -> Result<(), Error> {
    let Some(seq) = a.seq.as_deref() else {
        if !ulvio::replay::is_recording(&a.data) {
            return Err(format!(
                "{}: not a recording (.mcap, rosbag2 directory, .bag); a KITTI root needs --seq",
                a.data.display()
            )
            .into());
        }
        return crate::replay::run(&crate::replay::ReplayArgs {
            path: &a.data,
            calib: a.calib.as_deref(),
            image_topic: a.image_topic.as_deref(),
            imu_topic: a.imu_topic.as_deref(),
            gt_topic: a.gt_topic.as_deref(),
            gt: a.gt.as_deref(),
            weights: experiments::Weights::from_arg(a.weights.clone()),
            size: a.size,
            out: &a.out,
            format: a.format,
            mcap: a.mcap.as_deref(),
            plot: a.plot.as_deref(),
            json: a.json,
        });
    };
    run_kitti(a, seq)
}

/// Runs a KITTI sequence (its images, or rendered along its poses).
fn run_kitti(a: &RunArgs, seq_name: &str) -> Result<(), Error> {
    // Without a decoder in the weights, none: a freshly initialised one would say nothing.
    let weights = experiments::Weights::from_arg(a.weights.clone());
    let model = weights.load(InertialDecoderPolicy::Absent)?;
    let range = a.frames.unwrap_or(Frames {
        start: 0,
        end: None,
    });
    let start = range.start;
    if let Some(end) = range.end.filter(|&e| start.saturating_add(2) > e) {
        return Err(format!("frames {start}..{end}: a run needs 2 frames or more").into());
    }
    let schedule = Schedule::parse(&a.schedule, a.seed, false)?;
    let (seq, frames) = open_sequence(a, seq_name, range.end)?;
    let seq_frames: SequenceWithFrames = ScheduledFrames::apply((seq, frames), schedule);
    let seq = &seq_frames.0;
    let n = seq.len();
    let end = range.end.unwrap_or(n);
    if end > n || start.saturating_add(2) > end {
        return Err(format!(
            "frames {start}..{end}: sequence {} has {n} frames",
            seq_name
        )
        .into());
    }
    // The ground truth re-based on the first frame run, as the estimate is.
    let gt: Vec<Pose> = seq.poses()[start..end]
        .iter()
        .map(|p| seq.poses()[start].relative_to(p))
        .collect();
    let times = seq.times().map(|t| t[start..end].to_vec());
    let imu_file = seq.files().imu.clone();
    let (h, w) = a.size;
    let mut src = KittiSource::new(vec![seq_frames], h, w)?;
    let (mut pair, mut imu, mut target) = (
        vec![0.0; 6 * h * w],
        vec![0.0; IMU_VALUES],
        vec![0.0; POSE_VALUES],
    );
    let (mut fused, mut inertial, mut targets) = (Vec::new(), Vec::new(), Vec::new());
    let mut session = Session::new();
    let bar = experiments::out::progress_bar(
        (end - start - 1) as u64,
        "running [{bar:30}] {pos}/{len} pairs ({eta})",
    );
    for i in start..end - 1 {
        src.fill(i, &mut pair, &mut imu, &mut target)?;
        if let Some(k) = imu.iter().position(|v| !v.is_finite()) {
            let row = 10 * i + k / 6;
            return Err(format!(
                "{}: IMU row {row} (pair {i}, frames {i} to {}) holds a non-finite value: the \
                 network cannot take it",
                imu_file.display(),
                i + 1
            )
            .into());
        }
        let y = session.run(&model, &pair, Shape::from([1, 6, h, w]), &imu)?;
        fused.push(to_f64(y.fused));
        targets.push(to_f64(&target));
        if let Some(yi) = y.inertial {
            inertial.push(to_f64(yi));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let est = chain(&fused);
    match a.format {
        PoseFormat::Kitti => write_poses(&a.out, &est)?,
        PoseFormat::Tum => {
            let times = times.ok_or_else(|| format!("sequence {} has no frame times", seq_name))?;
            write_tum(&a.out, &times, &est)?
        }
    }
    let source = a.world.map_or("images".into(), |wd| {
        format!("{} world", format!("{wd:?}").to_lowercase())
    });
    let inertial_est = (!inertial.is_empty()).then(|| chain(&inertial));
    let inertial_row = match &inertial_est {
        Some(p) => Ok(odometry_errors(p, &gt, Align::Se3)),
        None => Err("absent: the weights have no inertial decoder"),
    };
    let fused_row = odometry_errors(&est, &gt, Align::Se3);
    let corr = (!inertial.is_empty()).then(|| {
        let err = |y: &[[f64; 6]]| -> Vec<f64> {
            y.iter()
                .zip(&targets)
                .map(|(p, t)| (3..6).map(|c| (p[c] - t[c]).powi(2)).sum::<f64>().sqrt())
                .collect()
        };
        pearson(&err(&fused), &err(&inertial))
    });
    if a.json {
        let row = |e: &datasets::metrics::OdometryErrors| crate::eval::to_json(e);
        outln!(
            "{{\"seq\": \"{}\", \"frames\": [{start}, {end}], \"schedule\": \"{}\", \"fused\": {}, \"inertial\": {}, \"corr_t_err\": {}}}",
            seq_name,
            a.schedule,
            row(&fused_row),
            inertial_row.as_ref().map_or("null".into(), row),
            corr.map_or("null".into(), |r| format!("{r:.4}"))
        )?;
    } else {
        outln!(
            "sequence {} frames {start}..{end} ({source}, {h}x{w}, {}), weights {}",
            seq_name,
            a.schedule,
            weights.name()
        )?;
        outln!("wrote {} ({})", a.out.display(), a.format)?;
        print_errors(&fused_row, inertial_row, corr)?;
    }
    if let Some(path) = &a.plot {
        let title = format!(
            "KITTI {} frames {start}..{end} ({source}), from above",
            seq_name
        );
        let mut series = vec![("ground truth", &gt[..]), ("fused", &est[..])];
        if let Some(p) = &inertial_est {
            series.push(("inertial-only", &p[..]));
        }
        experiments::plot::top_view(path, &title, &series)?;
        if !a.json {
            outln!("wrote {}", path.display())?;
        }
    }
    Ok(())
}

fn print_errors(
    fused: &datasets::metrics::OdometryErrors,
    inertial: Result<datasets::metrics::OdometryErrors, &str>,
    corr: Option<f64>,
) -> Result<(), experiments::out::StdoutError> {
    crate::eval::print_table(
        Align::Se3,
        &[("fused", Ok(*fused)), ("inertial-only", inertial)],
    )?;
    if let Some(r) = corr {
        outln!("correlation of the per-pair translation errors, fused and inertial: {r:.3}")?;
    }
    Ok(())
}

/// Pearson's correlation of `x` and `y`.
fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len()) as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    sxy / (sxx * syy).sqrt()
}
