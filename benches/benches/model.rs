//! Whole-network timings on 2 threads (`ULVIO_THREADS` to change): batch-1 inference per frame
//! pair at 256 x 512 (and 128 x 256, 376 x 1241), one adaptation step (eval-mode forward, the
//! BN-only backward, SGD on the visual gamma/beta), and a training step at batch 16 (train-mode
//! BatchNorm, dropout, Adam on everything).
//!
//! `cargo bench -p benches --bench model`. Compare with `../shared/peers/bench_torch.py` and
//! `bench_torch_train.py` run in the same minute.

use autograd_lite::{Adam, Sgd};
use criterion::{criterion_group, criterion_main, Criterion};
use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor, Threads};
use vio_model::infer::Session;
use vio_model::net::{pose_loss, ALPHA};
use vio_model::{ForwardOpts, UlVio};
use vio_tta::{Adapter, Optimizer};

fn rand(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let s = Shape::new(shape).unwrap();
    Tensor::from_vec(s, (0..s.numel()).map(|_| rng.uniform() - 0.5).collect()).unwrap()
}

fn train_step(
    m: &mut UlVio,
    pair: &Tensor,
    imu: &Tensor,
    target: &Tensor,
    opt: &mut Adam,
    seed: u64,
) {
    m.graph.reset();
    let p = m
        .graph
        .input_with(pair.shape(), false, |d| d.copy_from_slice(pair.data()))
        .unwrap();
    let i = m
        .graph
        .input_with(imu.shape(), false, |d| d.copy_from_slice(imu.data()))
        .unwrap();
    let out = m.forward(p, i, ForwardOpts::train(Some(seed))).unwrap();
    let t = m
        .graph
        .input_with(target.shape(), false, |d| d.copy_from_slice(target.data()))
        .unwrap();
    let loss = pose_loss(&mut m.graph, out.pose_fused, t, ALPHA).unwrap();
    m.graph.params.zero_grad();
    m.graph.backward(loss).unwrap();
    opt.step(&mut m.graph.params);
}

fn bench(c: &mut Criterion) {
    let threads: usize = std::env::var("ULVIO_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2);
    let pool = Threads::new(threads).unwrap();
    let mut rng = SplitMix64(0);
    let mut m = UlVio::new(0, true);
    let imu = rand(&[1, 11, 6], &mut rng);
    for (h, w) in [(256, 512), (128, 256), (376, 1241)] {
        let pair = rand(&[1, 6, h, w], &mut rng);
        let mut s = Session::new();
        c.bench_function(&format!("infer_{h}x{w}_{threads}t"), |b| {
            b.iter(|| {
                pool.install(|| {
                    s.run(&m, pair.data(), pair.shape(), imu.data())
                        .unwrap()
                        .fused[0]
                })
            })
        });
    }
    let pair = rand(&[1, 6, 256, 512], &mut rng);
    let mut adapter = Adapter::new(&mut m, Optimizer::Sgd(Sgd::new(1e-4))).unwrap();
    c.bench_function(&format!("tta_step_256x512_{threads}t"), |b| {
        b.iter(|| {
            pool.install(|| {
                adapter
                    .step(&mut m, pair.data(), pair.shape(), imu.data())
                    .unwrap()
                    .loss
            })
        })
    });

    let mut m = UlVio::new(0, false);
    let (pair, imu, target) = (
        rand(&[16, 6, 256, 512], &mut rng),
        rand(&[16, 11, 6], &mut rng),
        rand(&[16, 6], &mut rng),
    );
    let mut adam = Adam::new(1e-4, 5e-6);
    let mut seed = 0;
    let mut g = c.benchmark_group("train");
    g.sample_size(10)
        .throughput(criterion::Throughput::Elements(16));
    g.bench_function(format!("train_step_b16_256x512_{threads}t"), |b| {
        b.iter(|| {
            seed += 1;
            pool.install(|| train_step(&mut m, &pair, &imu, &target, &mut adam, seed))
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
