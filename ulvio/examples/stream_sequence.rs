//! Runs a sequence frame by frame through the odometry (embedded weights) and scores it.
//! The sequence is a KITTI-layout folder, e.g. one `ulvio synth --drive kitti:07 --out DIR`
//! renders: `cargo run --release -p ulvio --example stream_sequence -- DIR 07`.
use ulvio::datasets::kitti::{FrameProvider, KittiSequence};
use ulvio::datasets::{geometry::Pose as Gt, metrics, resize::as_frame};
use ulvio::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seq = KittiSequence::open(args.get(1).ok_or("usage: DIR SEQ")?.as_ref(), &args[2])?;
    let (imu, mut frames) = (seq.imu().ok_or("no IMU")?, seq.png_frames()?);
    let time = |i: usize| {
        seq.times()
            .map_or(0.1 * i as f64, |t| t[i.min(seq.len() - 1)])
    };
    // IMU row r is taken at frame r / 10, plus (r % 10) tenths of the interval to the next.
    let imu_time =
        |r: usize| time(r / 10) + (r % 10) as f64 / 10.0 * (time(r / 10 + 1) - time(r / 10));
    let mut odo = Odometry::new(UlVio::embedded()?, Config::new(256, 512))?;
    let clean: Vec<_> = (0..17).map(|i| frames.frame(i)).collect::<Result<_, _>>()?;
    odo.calibrate_source_frames(&clean.iter().map(as_frame).collect::<Result<Vec<_>, _>>()?)?;
    let mut est = vec![Gt::IDENTITY];
    for i in 0..seq.len() {
        let samples: Vec<ImuSample> = (10 * i.max(1) - 9..=10 * i)
            .chain((i == 0).then_some(0))
            .map(|r| ImuSample::new(imu_time(r), imu[r].map(|v| v as f32)))
            .collect();
        if let Some(e) = odo.push_frame(&as_frame(&frames.frame(i)?)?, time(i), &samples)? {
            est.push(Gt::from_kitti(&std::array::from_fn(|k| {
                e.pose[k / 4][k % 4]
            })));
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
