//! `ulvio bench`: per-frame latency, adaptation step, training throughput and peak memory, as a
//! table or one JSON object (`infer_ms`, `tta_step_ms`, `train_samples_per_s`, `peak_rss_mb`).

use autograd_lite::{Adam, Sgd};
use std::time::Instant;
use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor};
use vio_model::infer::Session;
use vio_model::train::{InMemorySource, TrainConfig, Trainer};
use vio_model::UlVio;
use vio_tta::{Adapter, Optimizer};

/// What to measure.
pub struct BenchOpts {
    pub h: usize,
    pub w: usize,
    /// Frame pairs of the streamed "sequence" whose peak memory is reported.
    pub frames: usize,
    /// Training steps at batch 16 to time (0 skips training).
    pub train_steps: usize,
    pub json: bool,
}

/// Median of `n` timings of `f`, in milliseconds, after 3 warm-up calls.
fn median_ms(n: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..3 {
        f();
    }
    let mut t: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The resident-set high-water mark (VmHWM) in MiB, on Linux.
fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

fn rand(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let s = Shape::new(shape).expect("rank <= 4");
    Tensor::from_vec(s, (0..s.numel()).map(|_| rng.uniform() - 0.5).collect()).expect("sized")
}

/// Runs the measurements on the current thread pool and prints them.
pub fn run(o: &BenchOpts, threads: usize) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let mut rng = SplitMix64(0);
    let mut m = UlVio::new(0, true);
    let shape = Shape::from([1, 6, o.h, o.w]);
    // A stream of distinct frame pairs in, poses out: the memory of a run over a sequence.
    let frames: Vec<Tensor> = (0..4).map(|_| rand(&[1, 6, o.h, o.w], &mut rng)).collect();
    let imu = rand(&[1, 11, 6], &mut rng);
    let mut session = Session::new();
    let t0 = Instant::now();
    let mut checksum = 0.0f32;
    for i in 0..o.frames {
        checksum += session
            .run(&m, frames[i % frames.len()].data(), shape, imu.data())?
            .fused[0];
    }
    let stream_ms = t0.elapsed().as_secs_f64() * 1e3 / o.frames.max(1) as f64;
    let rss = peak_rss_mb().unwrap_or(f64::NAN);
    let infer = median_ms(30, || {
        session
            .run(&m, frames[0].data(), shape, imu.data())
            .map(|p| p.fused[0])
            .unwrap_or(f32::NAN);
    });
    // Bytes a warm frame allocates, over 10 frames outside the timing harness.
    let a0 = tensor::alloc::allocated_bytes();
    for _ in 0..10 {
        session.run(&m, frames[0].data(), shape, imu.data())?;
    }
    let infer_alloc = (tensor::alloc::allocated_bytes() - a0) / 10;
    let mut adapter = Adapter::new(&mut m, Optimizer::Sgd(Sgd::new(1e-4)))?;
    let mut err = None;
    let tta = median_ms(30, || {
        if let Err(e) = adapter.step(&mut m, frames[0].data(), shape, imu.data()) {
            err = Some(e);
        }
    });
    if let Some(e) = err {
        return Err(e.into());
    }
    let a0 = tensor::alloc::allocated_bytes();
    for _ in 0..10 {
        adapter.step(&mut m, frames[0].data(), shape, imu.data())?;
    }
    let tta_alloc = (tensor::alloc::allocated_bytes() - a0) / 10;
    let train = if o.train_steps > 0 {
        let mut tm = UlVio::new(1, false);
        let n = 16;
        let mut data = InMemorySource {
            h: o.h,
            w: o.w,
            pairs: (0..n)
                .map(|_| rand(&[6, o.h, o.w], &mut rng).into_vec())
                .collect(),
            imus: (0..n)
                .map(|_| std::array::from_fn(|_| rng.normal()))
                .collect(),
            targets: (0..n)
                .map(|_| std::array::from_fn(|_| rng.normal() * 0.1))
                .collect(),
        };
        let mut t = Trainer::new(TrainConfig::stage1(1), &mut tm)?;
        t.opt = Adam::new(1e-4, 5e-6);
        let idx: Vec<usize> = (0..n).collect();
        let mut err = None;
        let ms = median_ms(o.train_steps, || {
            if let Err(e) = t.step_on(&mut tm, &mut data, &idx) {
                err = Some(e);
            }
        });
        if let Some(e) = err {
            return Err(e.into());
        }
        Some(n as f64 / ms * 1e3)
    } else {
        None
    };
    if o.json {
        let tr = train.map_or("null".to_string(), |v| format!("{v:.2}"));
        println!(
            "{{\"infer_ms\": {infer:.3}, \"tta_step_ms\": {tta:.3}, \"train_samples_per_s\": {tr}, \"peak_rss_mb\": {rss:.1}, \"threads\": {threads}, \"height\": {}, \"width\": {}, \"stream_ms_per_pair\": {stream_ms:.3}, \"stream_pairs\": {}, \"infer_alloc_bytes_per_frame\": {infer_alloc}, \"tta_alloc_bytes_per_step\": {tta_alloc}}}",
            o.h, o.w, o.frames
        );
    } else {
        println!("UL-VIO on {threads} threads, {} x {}", o.h, o.w);
        println!("  inference per frame pair      {infer:8.3} ms (median of 30), {infer_alloc} bytes allocated a frame");
        println!("  adaptation step (BN-only)     {tta:8.3} ms (median of 30), {tta_alloc} bytes allocated a step");
        match train {
            Some(v) => println!("  training, batch 16            {v:8.1} samples/s"),
            None => println!("  training                      skipped (--train-steps 0)"),
        }
        println!("  stream of {} pairs            {stream_ms:8.3} ms a pair, peak RSS {rss:.1} MiB (before adaptation and training)", o.frames);
    }
    std::hint::black_box(checksum);
    Ok(())
}
