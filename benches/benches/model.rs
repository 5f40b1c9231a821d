//! Whole-network timings on 2 threads (`ULVIO_THREADS` to change): batch-1 inference per frame
//! pair at 256 x 512 (and 128 x 256, 376 x 1241), one adaptation step (eval-mode forward, the
//! BN-only backward, SGD on the visual gamma/beta), and a training step at batch 16 (train-mode
//! BatchNorm, dropout, Adam on everything), and the streaming `Odometry::push` on a shifted
//! frame (ddf, matching, the step on the matched row and the speed teacher's source-row
//! forward; the same without that forward, `source_every = 0`; and a clean frame, no step),
//! and the speed teacher's own share of a shifted pair: one `SpeedFilter::update`, the bank
//! that learns the IMU's noise against a single filter.
//! Trained weights (`ULVIO_WEIGHTS`, default the embedded ones) on rendered street frames, as
//! users run it.
//!
//! `cargo bench -p ulvio-benches --bench model`. Compare with `../shared/peers/bench_torch.py` and
//! `bench_torch_train.py` run in the same minute.

use autograd_lite::Sgd;
use benches::{bench_threads, street_samples};
use criterion::{criterion_group, criterion_main, Criterion};
use tensor::Threads;
use vio_model::infer::Session;
use vio_model::train::{TrainConfig, Trainer};
use vio_tta::{Adapter, Config, ImuSample, Odometry, Optimizer, SpeedFilter, SpeedTeacher};

fn bench(c: &mut Criterion) {
    let threads = bench_threads();
    let pool = Threads::new(threads).unwrap();
    let mut m = benches::bench_model(true);
    for (h, w) in [(256, 512), (128, 256), (376, 1241)] {
        let data = street_samples(h, w, 1);
        let shape = tensor::Shape::from([1, 6, h, w]);
        let mut s = Session::new();
        c.bench_function(&format!("infer_{h}x{w}_{threads}t"), |b| {
            b.iter(|| {
                pool.install(|| {
                    s.run(&m, &data.pairs[0], shape, &data.imus[0])
                        .unwrap()
                        .fused[0]
                })
            })
        });
    }
    let data = street_samples(256, 512, 1);
    let shape = tensor::Shape::from([1, 6, 256, 512]);
    let mut adapter = Adapter::new(&mut m, Optimizer::Sgd(Sgd::new(1e-4))).unwrap();
    c.bench_function(&format!("tta_step_256x512_{threads}t"), |b| {
        b.iter(|| {
            pool.install(|| {
                adapter
                    .step(&mut m, &data.pairs[0], shape, &data.imus[0])
                    .unwrap()
                    .loss
            })
        })
    });

    // The streaming step: frames of a rendered drive, the shifted domain a darkened copy of
    // them (matched to its row from the first frame), 10 IMU samples a frame from the drive's.
    let (h, w) = (256, 512);
    let data = street_samples(h, w, 8);
    let n3 = 3 * h * w;
    let dark = |p: &[f32]| p.iter().map(|v| 0.5 * v - 0.3).collect::<Vec<_>>();
    let clean_pairs: Vec<Vec<f32>> = data.pairs.iter().map(|p| p.to_vec()).collect();
    let dark_pairs: Vec<Vec<f32>> = data.pairs.iter().map(|p| dark(p)).collect();
    let cases: [(&str, u32, bool); 3] = [
        ("shifted", 1, true),
        ("shifted_no_source_forward", 0, true),
        ("clean", 1, false),
    ];
    for (name, every, shifted) in cases {
        let mut cfg = Config::new(w, h);
        if let Some(t) = cfg.speed.as_mut() {
            t.source_every = every;
        }
        let mut odo = Odometry::new(benches::bench_model(true), cfg).unwrap();
        pool.install(|| {
            odo.calibrate_source(&clean_pairs).unwrap();
            odo.add_domain(&dark_pairs).unwrap();
        });
        let frames: Vec<Vec<f32>> = (if shifted { &dark_pairs } else { &clean_pairs })
            .iter()
            .map(|p| p[..n3].to_vec())
            .collect();
        let (imus, pool, mut i) = (&data.imus, &pool, 0usize);
        let mut push = move |odo: &mut Odometry| {
            let t0 = i as f64 * 0.1;
            let imu = &imus[i % imus.len()];
            let samples: Vec<ImuSample> = (1..=10)
                .map(|j| {
                    let v = std::array::from_fn(|c| imu[6 * j + c]);
                    ImuSample::new(t0 + 0.01 * j as f64, v)
                })
                .collect();
            let f = frames[i % frames.len()].as_slice();
            i += 1;
            pool.install(|| {
                odo.push_imu_many(&samples).unwrap();
                odo.push(f, t0 + 0.1).unwrap()
            })
        };
        push(&mut odo);
        let e = push(&mut odo).expect("a second frame gives a pose");
        assert_eq!(
            e.domain.k,
            usize::from(shifted),
            "{name}: matched the wrong row"
        );
        c.bench_function(&format!("odometry_{name}_{h}x{w}_{threads}t"), |b| {
            b.iter(|| push(&mut odo))
        });
    }

    // The speed teacher alone on a shifted pair, after 200 clean ones.
    let window: vio_tta::ImuWindow =
        std::array::from_fn(|j| std::array::from_fn(|c| data.imus[0][6 * j + c]));
    for (name, learn_noise) in [("bank", true), ("single", false)] {
        let mut f = SpeedFilter::new(SpeedTeacher::default().with_learn_noise(learn_noise));
        for _ in 0..200 {
            f.update(&window, 0.1, 0.8, 0);
        }
        c.bench_function(&format!("speed_teacher_{name}"), |b| {
            b.iter(|| {
                f.update(&window, 0.1, 0.8, 1);
                f.predict(&window, 0.1)
            })
        });
    }

    // The training step is Trainer::step_on, over 16 samples held in memory.
    let mut m = benches::bench_model(false);
    let mut data = street_samples(256, 512, 16);
    let mut trainer = Trainer::new(TrainConfig::stage1(1), &mut m).unwrap();
    let idx: Vec<usize> = (0..16).collect();
    let mut g = c.benchmark_group("train");
    g.sample_size(10)
        .throughput(criterion::Throughput::Elements(16));
    g.bench_function(format!("train_step_b16_256x512_{threads}t"), |b| {
        b.iter(|| pool.install(|| trainer.step_on(&mut m, &mut data, &idx).unwrap()))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
