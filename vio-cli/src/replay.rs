//! `ulvio run` on a robot's recording (a ROS 2 or ROS 1 bag, an EuRoC ASL folder): the
//! replay of [`ulvio::replay`], then its trajectory written (TUM at the image stamps, KITTI,
//! an MCAP for Foxglove), its errors against the ground truth printed and plotted.

use datasets::bag::ReadSummary;
use datasets::foxglove::FoxgloveWriter;
use datasets::metrics::{odometry_errors, Align};
use datasets::trajectory::{read_trajectory, PoseFormat};
use datasets::tum::{associate, write_tum};
use experiments::outln;
use std::path::Path;
use ulvio::replay::{replay, Replay, ReplayOptions, Skipped};
use vio_data::pose::{chain, Pose};
use vio_model::InertialDecoderPolicy;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Largest gap between ground-truth and frame stamps that pairs them (s), as evo's default.
const MAX_GT_DIFF: f64 = 0.01;

/// What `ulvio run` needs to replay a recording.
pub struct ReplayArgs<'a> {
    /// The recording: a `.mcap`, a rosbag2 directory, a ROS 1 `.bag`, an EuRoC folder.
    pub path: &'a Path,
    /// Kalibr's `camchain-imucam.yaml`.
    pub calib: Option<&'a Path>,
    /// The image, IMU and ground-truth topics, when a recording has several of a kind.
    pub image_topic: Option<&'a str>,
    /// See `image_topic`.
    pub imu_topic: Option<&'a str>,
    /// See `image_topic`.
    pub gt_topic: Option<&'a str>,
    /// A ground-truth pose file (TUM or KITTI) instead of a topic.
    pub gt: Option<&'a Path>,
    /// The weights.
    pub weights: experiments::Weights,
    /// The network's input, height and width.
    pub size: (usize, usize),
    /// The trajectory file and its format.
    pub out: &'a Path,
    /// See `out`.
    pub format: PoseFormat,
    /// An MCAP file of the result for Foxglove.
    pub mcap: Option<&'a Path>,
    /// A plot of the trajectories from above.
    pub plot: Option<&'a Path>,
    /// Print the errors as JSON.
    pub json: bool,
}

/// Runs the recording and reports, on the current thread pool.
pub fn run(a: &ReplayArgs) -> Result<(), Error> {
    let model = a.weights.load(InertialDecoderPolicy::Absent)?;
    let opts = ReplayOptions::default()
        .with_calib(a.calib.map(Path::to_path_buf))
        .with_topics(
            a.image_topic.map(str::to_string),
            a.imu_topic.map(str::to_string),
            a.gt_topic.map(str::to_string),
        )
        .with_size(a.size);
    let bar = experiments::out::progress_bar(1, "reading [{bar:30}] {percent}% ({eta})");
    let r = replay(&model, a.path, &opts, &mut |done, total| {
        bar.set_length(total.max(1));
        bar.set_position(done);
        true
    })?;
    bar.finish_and_clear();
    for w in &r.warnings {
        experiments::errln!("warning: {w}");
    }
    let est = chain(&r.fused);
    match a.format {
        PoseFormat::Kitti => datasets::kitti::write_poses(a.out, &est)?,
        PoseFormat::Tum => write_tum(a.out, &r.times, &est)?,
    }
    if let Some(p) = a.mcap {
        let mut fx = FoxgloveWriter::create(p)?;
        for (t, pose) in r.times.iter().zip(&est) {
            fx.frame(*t, pose, None)?;
        }
        fx.finish()?;
    }
    let gt = match a.gt {
        Some(p) => {
            let t = read_trajectory(p, None)?;
            let stamps = t.times.clone().ok_or_else(|| {
                format!(
                    "{}: ground truth without times cannot be paired",
                    p.display()
                )
            })?;
            Some((stamps, t.poses))
        }
        None => (!r.ground_truth.is_empty()).then(|| r.ground_truth.iter().copied().unzip()),
    };
    report(a, &r, &est, gt)?;
    if !a.json {
        outln!("wrote {} ({})", a.out.display(), a.format)?;
        if let Some(p) = a.mcap {
            outln!("wrote {}", p.display())?;
        }
    }
    Ok(())
}

/// The errors against the ground truth, paired by stamp, each trajectory re-based on its
/// first paired pose.
fn errors(
    times: &[f64],
    est: &[Pose],
    gt: &(Vec<f64>, Vec<Pose>),
) -> Option<(
    usize,
    datasets::metrics::OdometryErrors,
    Vec<Pose>,
    Vec<Pose>,
)> {
    let pairs = associate(times, &gt.0, MAX_GT_DIFF);
    if pairs.len() < 2 {
        return None;
    }
    let (e0, g0) = (est[pairs[0].0], gt.1[pairs[0].1]);
    let e: Vec<Pose> = pairs
        .iter()
        .map(|&(i, _)| e0.relative_to(&est[i]))
        .collect();
    let g: Vec<Pose> = pairs
        .iter()
        .map(|&(_, j)| g0.relative_to(&gt.1[j]))
        .collect();
    Some((pairs.len(), odometry_errors(&e, &g, Align::Se3), e, g))
}

fn report(
    a: &ReplayArgs,
    r: &Replay,
    est: &[Pose],
    gt: Option<(Vec<f64>, Vec<Pose>)>,
) -> Result<(), Error> {
    let (summary, counts, times, fused, inertial): (&ReadSummary, &Skipped, _, _, _) = (
        &r.summary,
        &r.skipped,
        &r.times[..],
        &r.fused[..],
        &r.inertial[..],
    );
    let inertial_est = (!inertial.is_empty()).then(|| chain(inertial));
    let fused_err = gt.as_ref().and_then(|g| errors(times, est, g));
    let inertial_err = gt
        .as_ref()
        .zip(inertial_est.as_ref())
        .and_then(|(g, p)| errors(times, p, g));
    if a.json {
        let row = |e: &Option<(
            usize,
            datasets::metrics::OdometryErrors,
            Vec<Pose>,
            Vec<Pose>,
        )>| {
            e.as_ref()
                .map_or("null".into(), |(_, e, _, _)| crate::eval::to_json(e))
        };
        outln!(
            "{{\"recording\": \"{}\", \"pairs\": {}, \"paired_with_gt\": {}, \"fused\": {}, \"inertial\": {}, \"skipped\": {{\"decimated\": {}, \"before_imu\": {}, \"after_imu\": {}, \"nan_imu\": {}, \"repeated\": {}, \"late\": {}}}, \"gaps\": {}, \"truncated\": {}}}",
            a.path.display().to_string().replace('\\', "\\\\").replace('"', "\\\""),
            fused.len(),
            fused_err.as_ref().map_or(0, |e| e.0),
            row(&fused_err),
            row(&inertial_err),
            counts.decimated,
            counts.before_imu,
            counts.after_imu,
            summary.nan_imu,
            summary.repeated,
            summary.late,
            counts.gaps,
            summary.truncation.is_some()
        )?;
    } else {
        outln!(
            "{}: {} pairs of {} frames ({} IMU samples), weights {}, {}",
            a.path.display(),
            fused.len(),
            summary.frames,
            summary.imu,
            a.weights.name(),
            a.calib.map_or("no calibration".into(), |p| format!(
                "calibration {}",
                p.display()
            ))
        )?;
        let skips = [
            ("thinned to 10 Hz", counts.decimated),
            ("before the IMU starts", counts.before_imu),
            ("after the IMU ends", counts.after_imu),
        ];
        for (what, n) in skips.iter().filter(|(_, n)| *n > 0) {
            outln!("frames skipped {what}: {n}")?;
        }
        let sk = [
            ("IMU samples skipped for NaN", summary.nan_imu),
            ("messages skipped for a repeated stamp", summary.repeated),
            ("messages skipped for arriving late", summary.late),
            ("pairs spanning a dropped frame", counts.gaps),
        ];
        for (what, n) in sk.iter().filter(|(_, n)| *n > 0) {
            outln!("{what}: {n}")?;
        }
        if let Some(t) = &summary.truncation {
            outln!("{t}")?;
        }
        match &fused_err {
            Some((n, e, _, _)) => {
                outln!("against the ground truth ({n} frames paired by stamp):")?;
                crate::eval::print_table(
                    Align::Se3,
                    &[
                        ("fused", Ok(*e)),
                        (
                            "inertial-only",
                            inertial_err
                                .as_ref()
                                .map(|(_, e, _, _)| *e)
                                .ok_or("absent: the weights have no inertial decoder"),
                        ),
                    ],
                )?;
            }
            None if gt.is_some() => outln!("the ground truth pairs with fewer than 2 frames")?,
            None => {}
        }
    }
    if let Some(path) = a.plot {
        let mut series: Vec<(&str, Vec<Pose>)> = Vec::new();
        if let Some((_, _, e, g)) = &fused_err {
            series.push(("ground truth", g.clone()));
            series.push(("fused", e.clone()));
        } else {
            series.push(("fused", est.to_vec()));
        }
        let view: Vec<(&str, &[Pose])> = series.iter().map(|(n, p)| (*n, &p[..])).collect();
        let title = format!("{}, from above", a.path.display());
        experiments::plot::top_view(path, &title, &view)?;
        if !a.json {
            outln!("wrote {}", path.display())?;
        }
    }
    Ok(())
}
