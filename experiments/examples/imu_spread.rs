//! How still an IMU looks when the car stands and when it moves: the 3D spread of each pair's
//! accelerometer and gyroscope window about its mean (`vio_tta::Standstill::spread`), against
//! the true distance of the pair, on KITTI's real IMU (its training and test drives apart)
//! and on the procedural street drives' synthesised one (`ImuNoise::CAR`); and where the
//! standstill check (`Standstill::default()`, before its speed gate) would fire.
//!
//! `cargo run --release -p ulvio-experiments --example imu_spread [-- KITTI_ROOT]`
//! (default `../shared/data/kitti`).

use datasets::kitti::KittiSequence;
use datasets::synth::{street_drive, ImuNoise, IMU_PER_FRAME};
use vio_data::pose::relative_targets;
use vio_tta::Standstill;

/// Per pair: (true distance in m, accelerometer spread, gyroscope spread).
type Pairs = Vec<(f64, f64, f64)>;

fn window_of(samples: &[[f64; 6]]) -> vio_tta::imu::ImuWindow {
    std::array::from_fn(|j| samples[j].map(|v| v as f32))
}

/// A pair's distance from its relative-pose target `[rx, ry, rz, tx, ty, tz]`.
fn distance(target: &[f64; 6]) -> f64 {
    target[3..].iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn kitti(root: &std::path::Path, seq: &str) -> Result<Pairs, Box<dyn std::error::Error>> {
    let s = KittiSequence::open(root, seq)?;
    let mut out = Vec::new();
    for (i, target) in s.targets().iter().enumerate() {
        let (a, g) = Standstill::spread(&window_of(&s.imu_window(i)?));
        out.push((distance(target), a, g));
    }
    Ok(out)
}

fn procedural(seed: u64) -> Pairs {
    let d = street_drive(seed, 1000, &ImuNoise::CAR);
    relative_targets(&d.poses)
        .iter()
        .enumerate()
        .map(|(i, target)| {
            let (a, g) = Standstill::spread(&window_of(&d.imu[i * IMU_PER_FRAME..]));
            (distance(target), a, g)
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn report(name: &str, drives: &[Pairs]) {
    let z = Standstill::default();
    println!("{name}:");
    for (label, lo, hi) in [
        ("standing (< 0.2 m/s)", 0.0, 0.02),
        ("crawling (0.2-1 m/s)", 0.02, 0.1),
        ("moving (1-3 m/s)", 0.1, 0.3),
        ("moving (> 3 m/s)", 0.3, f64::INFINITY),
    ] {
        let sel: Vec<_> = drives
            .iter()
            .flatten()
            .filter(|p| p.0 >= lo && p.0 < hi)
            .collect();
        let still = sel.iter().filter(|p| z.looks_still((p.1, p.2))).count();
        println!(
            "  {label:22} {:6} pairs: accel spread median {:.4} m/s^2, gyro {:.5} rad/s; look still {still}",
            sel.len(),
            median(sel.iter().map(|p| p.1).collect()),
            median(sel.iter().map(|p| p.2).collect()),
        );
    }
    // Pairs where the check would fire (`pairs` still ones in a row), by the true speed.
    let (mut standing, mut fast) = (0, 0);
    for d in drives {
        let mut run = 0;
        for p in d {
            run = if z.looks_still((p.1, p.2)) {
                run + 1
            } else {
                0
            };
            if run >= z.pairs {
                if p.0 < 0.02 {
                    standing += 1;
                } else if p.0 > 0.1 {
                    fast += 1;
                }
            }
        }
    }
    println!("  the check fires standing on {standing} pairs, above 1 m/s on {fast} (the speed gate's to refuse)");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "../shared/data/kitti".into());
    let root = std::path::Path::new(&root);
    let train: Vec<_> = ["00", "01", "02", "04", "06", "08", "09"]
        .iter()
        .map(|s| kitti(root, s))
        .collect::<Result<_, _>>()?;
    let test: Vec<_> = ["05", "07", "10"]
        .iter()
        .map(|s| kitti(root, s))
        .collect::<Result<_, _>>()?;
    report(
        "KITTI training drives 00, 01, 02, 04, 06, 08, 09 (real IMU)",
        &train,
    );
    report("KITTI test drives 05, 07, 10 (real IMU)", &test);
    let tuning: Vec<_> = (21..=30).map(procedural).collect();
    report("procedural tuning drives 21-30 (ImuNoise::CAR)", &tuning);
    Ok(())
}
