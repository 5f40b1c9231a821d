//! The streaming step against the bare adaptation step, paired: `Odometry::push` on a shifted
//! frame (no source-row forward) and `Adapter::step` on the same pairs, alternating frame by
//! frame in one process so that the host's slow minutes hit both; median ms of each, 2
//! threads, 256 x 512, the embedded weights on rendered street frames.
//! `cargo run --release -p ulvio-benches --example push_vs_step`.

use std::time::Instant;
use tensor::Threads;
use vio_tta::{Adapter, Config, ImuSample, Odometry};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let pool = Threads::new(2).unwrap();
    let (h, w) = (256, 512);
    let n3 = 3 * h * w;
    let data = benches::street_samples(h, w, 8);
    let dark = |p: &[f32]| p.iter().map(|v| 0.5 * v - 0.3).collect::<Vec<_>>();
    let clean: Vec<Vec<f32>> = data.pairs.iter().map(|p| p.to_vec()).collect();
    let shifted: Vec<Vec<f32>> = data.pairs.iter().map(|p| dark(p)).collect();
    let mut cfg = Config::new(w, h);
    cfg.speed.as_mut().unwrap().source_every = 0;
    let mut odo = Odometry::new(benches::bench_model(true), cfg.clone()).unwrap();
    pool.install(|| {
        odo.calibrate_source(&clean).unwrap();
        odo.add_domain(&shifted).unwrap();
    });
    let mut m = benches::bench_model(true);
    let mut adapter = Adapter::new(&mut m, cfg.optimizer.clone()).unwrap();
    let shape = tensor::Shape::from([1, 6, h, w]);
    let (mut tp, mut ts) = (Vec::new(), Vec::new());
    for i in 0..120 {
        let t0 = i as f64 * 0.1;
        let imu = &data.imus[i % 8];
        let samples: Vec<ImuSample> = (1..=10)
            .map(|j| {
                ImuSample::new(
                    t0 + 0.01 * j as f64,
                    std::array::from_fn(|c| imu[6 * j + c]),
                )
            })
            .collect();
        let frame = &shifted[i % 8][..n3];
        let t = Instant::now();
        let e = pool.install(|| {
            odo.push_imu_many(&samples).unwrap();
            odo.push(frame, t0 + 0.1).unwrap()
        });
        let push = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        pool.install(|| adapter.step(&mut m, &shifted[i % 8], shape, imu).unwrap());
        let step = t.elapsed().as_secs_f64() * 1e3;
        if i >= 20 {
            assert_eq!(e.map(|e| e.domain.k), Some(1));
            tp.push(push);
            ts.push(step);
        }
    }
    // The ddf alone, on a conv1 output's worth of values (8 x 128 x 256).
    let norm = vio_tta::ddf::SourceNorm::from_model(&benches::bench_model(true)).unwrap();
    let o1: Vec<f32> = shifted[0][..8 * (h / 2) * (w / 2)].to_vec();
    let mut td: Vec<f64> = (0..100)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(vio_tta::ddf::ddf_from_conv1(&o1, &norm).unwrap());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!("ddf {:.3} ms", median(&mut td));
    // A frame's handling: the finiteness check (as `Odometry::push` folds it) and the frame
    // written into both pair buffers (the second half of this pair, the first of the next).
    let (mut pair, mut next) = (vec![0.0f32; 2 * n3], vec![0.0f32; 2 * n3]);
    let mut tf: Vec<f64> = (0..100)
        .map(|i| {
            let f = &shifted[i % 8][..n3];
            let t = Instant::now();
            let bad = f
                .chunks(256)
                .any(|c| c.iter().fold(false, |bad, v| bad | !v.is_finite()));
            next[n3..].copy_from_slice(f);
            pair[..n3].copy_from_slice(f);
            std::hint::black_box((bad, &pair, &next));
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!("frame check and copies {:.3} ms", median(&mut tf));
    let mut d: Vec<f64> = tp.iter().zip(&ts).map(|(a, b)| a - b).collect();
    println!(
        "push {:.2} ms, step {:.2} ms, push - step {:.2} ms (medians of {} pairs)",
        median(&mut tp),
        median(&mut ts),
        median(&mut d),
        d.len()
    );
}
