//! Where an adaptation step's time goes: forward, backward and update, median ms of each, on
//! 2 threads at 256 x 512. `cargo run --release -p ulvio-benches --example tta_phases`.

use std::time::Instant;
use tensor::dropout::SplitMix64;
use tensor::{Shape, Threads};
use vio_model::net::{pose_loss, ALPHA};
use vio_model::{ForwardOpts, UlVio};

fn main() {
    let pool = Threads::new(2).unwrap();
    let mut rng = SplitMix64(0);
    let (h, w) = (256, 512);
    let pair: Vec<f32> = (0..6 * h * w).map(|_| rng.uniform() - 0.5).collect();
    let imu: Vec<f32> = (0..66).map(|_| rng.normal()).collect();
    let mut m = UlVio::new(0, true);
    let _ = vio_tta::Adapter::new(
        &mut m,
        vio_tta::Optimizer::Sgd(autograd_lite::Sgd::new(1e-4)),
    )
    .unwrap();
    let (mut tf, mut tb) = (vec![], vec![]);
    pool.install(|| {
        for it in 0..40 {
            let t0 = Instant::now();
            m.graph.reset();
            let p = m
                .graph
                .input_with(Shape::from([1, 6, h, w]), false, |d| {
                    d.copy_from_slice(&pair)
                })
                .unwrap();
            let i = m
                .graph
                .input_with(Shape::from([1, 11, 6]), false, |d| d.copy_from_slice(&imu))
                .unwrap();
            let out = m.forward(p, i, ForwardOpts::eval()).unwrap();
            let l = m
                .graph
                .input_with(Shape::from([1, 6]), false, |d| d.fill(0.0))
                .unwrap();
            let loss = pose_loss(&mut m.graph, out.pose_fused, l, ALPHA).unwrap();
            let t1 = Instant::now();
            m.graph.params.zero_grad();
            m.graph.backward(loss).unwrap();
            let t2 = Instant::now();
            if it >= 5 {
                tf.push((t1 - t0).as_secs_f64() * 1e3);
                tb.push((t2 - t1).as_secs_f64() * 1e3);
            }
        }
    });
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "forward {:.3} ms, backward {:.3} ms",
        med(&mut tf),
        med(&mut tb)
    );
}
