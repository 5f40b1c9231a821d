//! Whole-network timings on 2 threads (`ULVIO_THREADS` to change): batch-1 inference per frame
//! pair at 256 x 512 (and 128 x 256, 376 x 1241), one adaptation step (eval-mode forward, the
//! BN-only backward, SGD on the visual gamma/beta), and a training step at batch 16 (train-mode
//! BatchNorm, dropout, Adam on everything). Trained weights (`ULVIO_WEIGHTS`, default the
//! embedded ones) on rendered street frames, as users run it.
//!
//! `cargo bench -p ulvio-benches --bench model`. Compare with `../shared/peers/bench_torch.py` and
//! `bench_torch_train.py` run in the same minute.

use autograd_lite::Sgd;
use benches::{bench_threads, street_samples};
use criterion::{criterion_group, criterion_main, Criterion};
use tensor::Threads;
use vio_model::infer::Session;
use vio_model::train::{TrainConfig, Trainer};
use vio_tta::{Adapter, Optimizer};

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
