//! Runs a KITTI-layout sequence (`ulvio synth --drive kitti:07 --out DIR`) through UL-VIO with its
//! second half blurred and a blur row adapting: `outside-app DIR 07`.
use ulvio::datasets::corrupt::{Corruption, Kind};
use ulvio::datasets::{geometry::Pose as Gt, kitti::*, metrics, resize::as_frame};
use ulvio::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seq = KittiSequence::open(args.get(1).ok_or("usage: DIR SEQ")?.as_ref(), &args[2])?;
    let (imu, mut png, n) = (seq.imu().ok_or("no IMU")?, seq.png_frames()?, seq.len());
    let blur = Corruption::new(Kind::GaussianBlur, 3, 0, true)?;
    let clean: Vec<_> = (0..n).map(|i| png.frame(i)).collect::<Result<_, _>>()?;
    let frames: Vec<_> = (0..n)
        .map(|i| {
            if i < n / 2 {
                Ok(clean[i].clone())
            } else {
                blur.apply(&clean[i], 0)
            }
        })
        .collect::<Result<_, _>>()?;
    let mut odo = Odometry::new(UlVio::embedded()?, Config::new(256, 512))?;
    odo.calibrate_source_frames(
        &clean[..17]
            .iter()
            .map(as_frame)
            .collect::<Result<Vec<_>, _>>()?,
    )?;
    let blurred: Vec<_> = clean[..17]
        .iter()
        .map(|f| blur.apply(f, 0))
        .collect::<Result<_, _>>()?;
    odo.add_domain_frames(
        &blurred
            .iter()
            .map(as_frame)
            .collect::<Result<Vec<_>, _>>()?,
    )?;
    let (mut est, mut ms, mut steps) = (vec![Gt::IDENTITY], vec![], 0);
    for (i, f) in frames.iter().enumerate() {
        // Frames at 10 Hz and IMU rows at 100 Hz on one 10 ms grid.
        let rows = (10 * i.max(1) - 9..=10 * i).chain((i == 0).then_some(0));
        let samples: Vec<_> = rows
            .map(|r| ImuSample::new(r as f64 * 0.01, imu[r].map(|v| v as f32)))
            .collect();
        if let Some(e) = odo.push_frame(&as_frame(f)?, (10 * i) as f64 * 0.01, &samples)? {
            est.push(Gt::from_kitti(&std::array::from_fn(|k| {
                e.pose[k / 4][k % 4]
            })));
            ms.push(e.elapsed.as_secs_f64() * 1e3);
            steps += usize::from(e.update == Update::Applied);
        }
    }
    ms.sort_by(f64::total_cmp);
    let err = metrics::kitti_rel_errors(&est, seq.poses()).ok_or("shorter than 100 m")?;
    println!(
        "t_rel {:.2} %, r_rel {:.2} deg/100 m, {steps} adaptation steps, median {:.2} ms a frame",
        err.t_rel,
        err.r_rel,
        ms[ms.len() / 2]
    );
    Ok(())
}
