//! Soak run of the streaming API (not in CI; `training/soak.sh` runs it): FRAMES frames through
//! one [`vio_tta::Odometry`] over the embedded weights, the domain changing every pass over a
//! rendered street drive (clean, dark, washed-out, ...), with the resident memory printed every
//! 1,000 frames and, at the end, the clean-domain error of the adapted odometry beside the
//! source model's on the same clean frames.
//!
//! The drive (procedural, rendered once, `BASE` pairs) is replayed pass after pass to save
//! rendering; each pass is a new stream ([`vio_tta::Odometry::reset`]), so the jump back to its
//! start is never taken for motion, while the dictionary and proxies carry over. The domains
//! are photometric shifts of the rendered frames, chosen to look nothing like each other.
//!
//! `cargo run --release -p ulvio-cli --example soak -- [FRAMES] [HxW]` (default 20000 128x256)

use datasets::synth::{street_samples, DriveSpec};
use std::time::Instant;
use vio_tta::{Config, ImuSample, Odometry};

type Error = Box<dyn std::error::Error>;

/// Pairs of the drive replayed each pass.
const BASE: usize = 120;
/// Seconds between frames.
const DT: f64 = 0.1;
/// The domains cycled through, pass by pass.
const DOMAINS: usize = 3;

/// Domain `d`'s look of a clean frame value (`v / 255 - 0.5`).
fn look(d: usize, v: f32) -> f32 {
    match d {
        0 => v,
        1 => 0.3 * v - 0.3,
        _ => 0.4 * v + 0.25,
    }
}

/// `VmRSS` and `VmHWM` of this process, in MiB (0 where /proc is not there).
fn rss_mib() -> (f64, f64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib = |key: &str| {
        s.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (kib("VmRSS:") / 1024.0, kib("VmHWM:") / 1024.0)
}

/// The rendered drive: single frames (`BASE + 1`), IMU windows and targets (`BASE`).
struct Drive {
    frames: Vec<Vec<f32>>,
    imus: Vec<[f32; 66]>,
    targets: Vec<[f32; 6]>,
}

impl Drive {
    fn frame(&self, d: usize, i: usize) -> Vec<f32> {
        self.frames[i].iter().map(|&v| look(d, v)).collect()
    }

    fn pair(&self, d: usize, i: usize) -> Vec<f32> {
        [self.frame(d, i), self.frame(d, i + 1)].concat()
    }

    /// The IMU samples to give with frame `i` of a pass starting at time `t0`: window `i - 1`'s
    /// samples after its start (for frame 0, window 0's first sample).
    fn imu(&self, i: usize, t0: f64) -> Vec<ImuSample> {
        let sample = |w: usize, j: usize| {
            let v: [f32; 6] = std::array::from_fn(|c| self.imus[w][6 * j + c]);
            // The last sample at exactly the next frame's time (computed as the frame's is).
            let t = if j == 10 {
                t0 + (w + 1) as f64 * DT
            } else {
                t0 + (w as f64 + j as f64 / 10.0) * DT
            };
            ImuSample::new(t, v)
        };
        if i == 0 {
            return vec![sample(0, 0)];
        }
        (1..=10).map(|j| sample(i - 1, j)).collect()
    }
}

/// Mean translation (m) and rotation (rad) error of one clean pass, as `(t, r)`.
fn clean_pass(o: &mut Odometry, drive: &Drive, t0: f64) -> Result<(f64, f64), Error> {
    o.reset();
    let (mut et, mut er, mut n) = (0.0, 0.0, 0);
    for i in 0..=BASE {
        let t = t0 + i as f64 * DT;
        o.push_imu_many(&drive.imu(i, t0))?;
        if let Some(e) = o.push(&drive.frame(0, i), t)? {
            let g = &drive.targets[i - 1];
            let d = |a: usize| {
                (0..3)
                    .map(|k| f64::from(e.fused.to_array()[a + k] - g[a + k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            et += d(3);
            er += d(0);
            n += 1;
        }
    }
    Ok((et / n as f64, er / n as f64))
}

fn main() -> Result<(), Error> {
    let mut args = std::env::args().skip(1);
    let total: usize = args.next().map_or(Ok(20_000), |s| s.parse())?;
    let (h, w) = match args.next() {
        Some(s) => {
            let (h, w) = s.split_once('x').ok_or("size is HxW")?;
            (h.parse()?, w.parse()?)
        }
        None => (128, 256),
    };
    let t_start = Instant::now();
    let s = street_samples(DriveSpec::Procedural(3), None, (h, w), BASE)?;
    let n3 = 3 * h * w;
    let mut frames = vec![s.pairs[0][..n3].to_vec()];
    frames.extend(s.pairs.iter().map(|p| p[n3..].to_vec()));
    let drive = Drive {
        frames,
        imus: s.imus,
        targets: s.targets,
    };
    drop(s.pairs);
    let source = vio_model::UlVio::embedded()?;
    let mut o = Odometry::new(source.clone_weights(), Config::new(w, h))?;
    o.calibrate_source((0..16).map(|i| drive.pair(0, i)))?;
    for d in 1..DOMAINS {
        o.add_domain((0..16).map(|i| drive.pair(d, i)))?;
    }
    println!(
        "soak: {total} frames of {h}x{w}, {DOMAINS} domains cycling every {} frames, set up in {:.1} s",
        BASE + 1,
        t_start.elapsed().as_secs_f64()
    );
    println!(
        "{:>7} {:>9} {:>9} {:>8} {:>9} {:>8}",
        "frames", "rss_MiB", "peak_MiB", "secs", "matched%", "skipped"
    );
    let (mut matched, mut estimates, mut skipped) = (0usize, 0usize, 0usize);
    let mut t0 = 0.0;
    let t_run = Instant::now();
    let mut f = 0;
    'passes: for pass in 0.. {
        let d = pass % DOMAINS;
        o.reset();
        for i in 0..=BASE {
            if f == total {
                break 'passes;
            }
            let t = t0 + i as f64 * DT;
            o.push_imu_many(&drive.imu(i, t0))?;
            if let Some(e) = o.push(&drive.frame(d, i), t)? {
                estimates += 1;
                matched += usize::from(e.domain.k == d);
                skipped += usize::from(matches!(e.update, vio_tta::Update::Skipped));
            }
            f += 1;
            if f % 1000 == 0 {
                let (rss, hwm) = rss_mib();
                println!(
                    "{f:>7} {rss:>9.1} {hwm:>9.1} {:>8.1} {:>9.2} {skipped:>8}",
                    t_run.elapsed().as_secs_f64(),
                    100.0 * matched as f64 / estimates.max(1) as f64
                );
            }
        }
        t0 += (BASE as f64 + 2.0) * DT;
    }
    let (at, ar) = clean_pass(&mut o, &drive, t0)?;
    let mut reference = Odometry::new(source.clone_weights(), Config::new(w, h))?;
    reference.calibrate_source((0..16).map(|i| drive.pair(0, i)))?;
    let (st, sr) = clean_pass(&mut reference, &drive, t0)?;
    let rel = |a: f64, s: f64| 100.0 * (a - s) / s;
    println!("clean pass after the soak: mean translation error {at:.6} m, rotation {ar:.6} rad");
    println!("source model on the same pass: translation {st:.6} m, rotation {sr:.6} rad");
    println!(
        "difference: translation {:+.3} %, rotation {:+.3} %",
        rel(at, st),
        rel(ar, sr)
    );
    Ok(())
}
