//! Runs a KITTI-layout sequence (`ulvio synth --drive kitti:07 --out DIR`) through UL-VIO with its
//! second half blurred and a blur row adapting: `outside-app DIR 07`.
use ulvio::datasets::corrupt::{Corruption, Kind};
use ulvio::datasets::{image::Image, kitti::*, metrics, resize::as_frame, DataError};
use ulvio::prelude::*;

fn frames(v: &[Image]) -> Result<Vec<Frame<'_>>, DataError> {
    v.iter().map(as_frame).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seq = KittiSequence::open(args.get(1).ok_or("usage: DIR SEQ")?.as_ref(), &args[2])?;
    let (imu, n) = (seq.imu_samples().ok_or("no IMU")?, seq.len());
    let mut png = seq.png_frames()?;
    let blur = Corruption::new(Kind::GaussianBlur, 3, 0, true)?;
    let clean: Vec<_> = (0..n).map(|i| png.frame(i)).collect::<Result<_, _>>()?;
    let dim: Vec<_> = clean
        .iter()
        .map(|f| blur.apply(f, 0))
        .collect::<Result<_, _>>()?;
    let mut odo = Odometry::new(UlVio::embedded()?, Config::new(512, 256))?;
    odo.calibrate_source_frames(&frames(&clean[..17])?)?;
    odo.add_domain_frames(&frames(&dim[..17])?)?;
    let (mut est, mut next) = (vec![Pose::IDENTITY], 0);
    for i in 0..n {
        while let Some(s) = imu.get(next).filter(|s| s.time <= seq.time(i)) {
            odo.push_imu(*s)?;
            next += 1;
        }
        let f = [&clean[i], &dim[i]][usize::from(2 * i >= n)];
        est.extend(odo.push_frame(&as_frame(f)?, seq.time(i))?.map(|e| e.pose));
    }
    let err = metrics::kitti_rel_errors(&est, seq.poses()).ok_or("shorter than 100 m")?;
    println!("t_rel {:.2} %, r_rel {:.2} deg/100 m", err.t_rel, err.r_rel);
    Ok(())
}
