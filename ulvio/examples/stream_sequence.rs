//! Runs a sequence frame by frame through the odometry (embedded weights) and scores it.
//! The sequence is a KITTI-layout folder, e.g. one `ulvio synth --drive kitti:07 --out DIR`
//! renders: `cargo run --release -p ulvio --example stream_sequence -- DIR 07`.
use ulvio::datasets::kitti::{FrameProvider, KittiSequence};
use ulvio::datasets::{metrics, resize::as_frame};
use ulvio::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seq = KittiSequence::open(args.get(1).ok_or("usage: DIR SEQ")?.as_ref(), &args[2])?;
    let (imu, mut frames) = (seq.imu_samples().ok_or("no IMU")?, seq.png_frames()?);
    let mut odo = Odometry::new(UlVio::embedded()?, Config::new(512, 256))?;
    let clean: Vec<_> = (0..17).map(|i| frames.frame(i)).collect::<Result<_, _>>()?;
    odo.calibrate_source_frames(&clean.iter().map(as_frame).collect::<Result<Vec<_>, _>>()?)?;
    let (mut est, mut next) = (vec![Pose::IDENTITY], 0);
    for i in 0..seq.len() {
        // The IMU samples up to this frame's time go in first.
        let t = seq.time(i);
        while let Some(s) = imu.get(next).filter(|s| s.time <= t) {
            odo.push_imu(*s)?;
            next += 1;
        }
        if let Some(e) = odo.push_frame(&as_frame(&frames.frame(i)?)?, t)? {
            est.push(e.pose);
            if i % 100 == 0 {
                let ms = e.elapsed.as_secs_f64() * 1e3;
                println!("frame {i}: domain {}, {ms:.1} ms", e.domain.k);
            }
        }
    }
    let err = metrics::kitti_rel_errors(&est, seq.poses()).ok_or("shorter than 100 m")?;
    println!("t_rel {:.2} %, r_rel {:.2} deg/100 m", err.t_rel, err.r_rel);
    Ok(())
}
