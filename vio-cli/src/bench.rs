//! `ulvio bench`: per-frame latency, adaptation step, training throughput and peak memory, as a
//! table or one JSON object (`infer_ms`, `tta_step_ms`, `train_samples_per_s`, `peak_rss_mb`).

use autograd_lite::{Adam, Sgd};
use datasets::synth::DriveSpec;
use experiments::outln;
use std::time::Instant;
use tensor::Shape;
use vio_model::infer::Session;
use vio_model::train::{DataSource, InMemorySource, TrainConfig, Trainer};
use vio_model::InertialDecoderPolicy;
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
    /// The weights to time.
    pub weights: experiments::Weights,
}

/// Samples of a rendered street drive (procedural seed 1) at `h x w`: real frames, synthesised
/// IMU and targets, as the network sees them in use.
fn street_samples(h: usize, w: usize, n: usize) -> Result<InMemorySource, Error> {
    Ok(datasets::synth::street_samples(
        DriveSpec::Procedural(1),
        None,
        (h, w),
        n,
    )?)
}

type Error = Box<dyn std::error::Error + Send + Sync>;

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

/// Resets the resident-set high-water mark to the current size (Linux; elsewhere a no-op).
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

fn weights_name(o: &BenchOpts) -> String {
    o.weights.name()
}

/// Runs the measurements on the current thread pool and prints them.
pub fn run(o: &BenchOpts, threads: usize) -> Result<(), Error> {
    let load = |decoder: InertialDecoderPolicy| o.weights.load(decoder);
    let mut m = load(InertialDecoderPolicy::Fresh(0))?;
    let shape = Shape::from([1, 6, o.h, o.w]);
    let data = street_samples(o.h, o.w, 4)?;
    let frames = &data.pairs;
    let imu = &data.imus[0];
    // A stream of distinct frame pairs in, poses out: the memory of a run over a sequence,
    // counted from here (the renderer's scene is gone).
    reset_peak_rss();
    let mut session = Session::new();
    let t0 = Instant::now();
    let mut checksum = 0.0f32;
    for i in 0..o.frames {
        checksum += session
            .run(
                &m,
                &frames[i % frames.len()],
                shape,
                &data.imus[i % frames.len()],
            )?
            .fused[0];
    }
    let stream_ms = t0.elapsed().as_secs_f64() * 1e3 / o.frames.max(1) as f64;
    let rss = peak_rss_mb().unwrap_or(f64::NAN);
    let infer = median_ms(30, || {
        session
            .run(&m, &frames[0], shape, imu)
            .map(|p| p.fused[0])
            .unwrap_or(f32::NAN);
    });
    // Bytes a warm frame allocates, over 10 frames outside the timing harness.
    let a0 = tensor::alloc::allocated_bytes();
    for _ in 0..10 {
        session.run(&m, &frames[0], shape, imu)?;
    }
    let infer_alloc = (tensor::alloc::allocated_bytes() - a0) / 10;
    let mut adapter = Adapter::new(&mut m, Optimizer::Sgd(Sgd::new(1e-4)))?;
    let mut err = None;
    let tta = median_ms(30, || {
        if let Err(e) = adapter.step(&mut m, &frames[0], shape, imu) {
            err = Some(e);
        }
    });
    if let Some(e) = err {
        return Err(e.into());
    }
    let a0 = tensor::alloc::allocated_bytes();
    for _ in 0..10 {
        adapter.step(&mut m, &frames[0], shape, imu)?;
    }
    let tta_alloc = (tensor::alloc::allocated_bytes() - a0) / 10;
    let train = if o.train_steps > 0 {
        let mut tm = load(InertialDecoderPolicy::Absent)?;
        let mut data = street_samples(o.h, o.w, 16)?;
        let n = data.len();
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
        outln!(
            "{{\"infer_ms\": {infer:.3}, \"tta_step_ms\": {tta:.3}, \"train_samples_per_s\": {tr}, \"peak_rss_mb\": {rss:.1}, \"threads\": {threads}, \"height\": {}, \"width\": {}, \"stream_ms_per_pair\": {stream_ms:.3}, \"stream_pairs\": {}, \"weights\": \"{}\", \"infer_alloc_bytes_per_frame\": {infer_alloc}, \"tta_alloc_bytes_per_step\": {tta_alloc}, \"kernels\": \"{}\", \"cpu\": {}}}",
            o.h, o.w, o.frames, weights_name(o), tensor::simd::level(), format!("{:?}", tensor::simd::cpu_name())
        )?;
    } else {
        outln!(
            "UL-VIO on {threads} threads, {} x {}, weights {}, rendered street frames",
            o.h,
            o.w,
            weights_name(o)
        )?;
        outln!(
            "  {}, kernels {}",
            tensor::simd::cpu_name(),
            tensor::simd::level()
        )?;
        outln!("  inference per frame pair      {infer:8.3} ms (median of 30), {infer_alloc} bytes allocated a frame")?;
        outln!("  adaptation step (BN-only)     {tta:8.3} ms (median of 30), {tta_alloc} bytes allocated a step")?;
        match train {
            Some(v) => outln!("  training, batch 16            {v:8.1} samples/s")?,
            None => outln!("  training                      skipped (--train-steps 0)")?,
        }
        outln!("  stream of {} pairs            {stream_ms:8.3} ms a pair, peak RSS {rss:.1} MiB (before adaptation and training)", o.frames)?;
    }
    std::hint::black_box(checksum);
    Ok(())
}
