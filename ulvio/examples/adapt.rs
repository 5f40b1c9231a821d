//! Test-time adaptation on a sequence whose second half is blurred (Gaussian, severity 3):
//! once without a blur row in the dictionary (blurred pairs match the frozen source) and once
//! with one (they match it, and it adapts against the inertial pose). Prints the translation
//! error of the blurred pairs. The folder as `stream_sequence` takes:
//! `cargo run --release -p ulvio --example adapt -- DIR 07 [FRAMES]`.
use ulvio::datasets::corrupt::{Corruption, Kind};
use ulvio::datasets::kitti::{FrameProvider, KittiSequence};
use ulvio::datasets::resize::as_frame;
use ulvio::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seq = KittiSequence::open(
        args.get(1).ok_or("usage: DIR SEQ [FRAMES]")?.as_ref(),
        &args[2],
    )?;
    let n = args
        .get(3)
        .map_or(Ok(seq.len()), |s| s.parse())?
        .min(seq.len());
    let (imu, blur) = (
        seq.imu_samples().ok_or("no IMU")?,
        Corruption::new(Kind::GaussianBlur, 3, 0, true)?,
    );
    let mut png = seq.png_frames()?;
    let clean: Vec<_> = (0..n).map(|i| png.frame(i)).collect::<Result<_, _>>()?;
    let blurred: Vec<_> = clean
        .iter()
        .map(|f| blur.apply(f, 0))
        .collect::<Result<_, _>>()?;
    let frame = |i: usize| if i < n / 2 { &clean[i] } else { &blurred[i] };
    for with_row in [false, true] {
        let mut odo = Odometry::new(UlVio::embedded()?, Config::new(512, 256))?;
        odo.calibrate_source_frames(
            &clean[..17]
                .iter()
                .map(as_frame)
                .collect::<Result<Vec<_>, _>>()?,
        )?;
        if with_row {
            odo.add_domain_frames(
                &blurred[..17]
                    .iter()
                    .map(as_frame)
                    .collect::<Result<Vec<_>, _>>()?,
            )?;
        }
        let (mut err, mut adapted, mut next) = (0.0, 0, 0);
        for i in 0..n {
            let t = seq.time(i);
            while let Some(s) = imu.get(next).filter(|s| s.time <= t) {
                odo.push_imu(*s)?;
                next += 1;
            }
            let Some(e) = odo.push_frame(&as_frame(frame(i))?, t)? else {
                continue;
            };
            if i > n / 2 {
                let t = &seq.targets()[i - 1];
                err += ((e.fused.tx as f64 - t[3]).powi(2)
                    + (e.fused.ty as f64 - t[4]).powi(2)
                    + (e.fused.tz as f64 - t[5]).powi(2))
                .sqrt();
                adapted += usize::from(e.update == Update::Applied);
            }
        }
        println!(
            "blur row {with_row}: {:.4} m a blurred pair, {adapted} steps",
            err / (n - n / 2 - 1) as f64
        );
    }
    Ok(())
}
