//! The adaptation step against inference, in one process, so that the host's slow minutes hit
//! both: `Session::run` and `Adapter::step` on the same rendered street pairs, alternating
//! frame by frame, then each 40 times in a row (as `ulvio bench` times them); median ms of
//! each, the step's forward alone (`Adapter::conv1` + `Adapter::finish` without an update), and
//! the step / inference ratio. 2 threads at 256 x 512 (`ULVIO_SIZE=HxW`), the embedded weights
//! (`ULVIO_WEIGHTS` to change). `cargo run --release -p ulvio-benches --example step_vs_infer`.

use std::time::Instant;
use tensor::Threads;
use vio_model::infer::Session;
use vio_tta::{Adapter, Optimizer};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Milliseconds `f` takes.
fn ms(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64() * 1e3
}

fn main() {
    let pool = Threads::new(2).unwrap();
    let (h, w) = std::env::var("ULVIO_SIZE")
        .ok()
        .and_then(|s| {
            let (h, w) = s.split_once('x')?;
            Some((h.parse().ok()?, w.parse().ok()?))
        })
        .unwrap_or((256, 512));
    let data = benches::street_samples(h, w, 4);
    let shape = tensor::Shape::from([1, 6, h, w]);
    let frozen = benches::bench_model(true);
    let mut m = benches::bench_model(true);
    let sgd = Optimizer::Sgd(autograd_lite::Sgd::new(1e-4));
    let mut adapter = Adapter::new(&mut m, sgd).unwrap();
    let mut s = Session::new();
    let (mut ti, mut tf, mut ts) = (vec![], vec![], vec![]);
    for i in 0..200 {
        let (p, imu) = (&data.pairs[i % 4], &data.imus[i % 4]);
        ti.push(ms(|| {
            pool.install(|| s.run(&frozen, p, shape, imu).unwrap());
        }));
        tf.push(ms(|| {
            pool.install(|| {
                tensor::flushed(|| {
                    tensor::with_team(|| {
                        adapter.conv1(&mut m, p, shape).unwrap();
                        adapter.finish(&mut m, imu, false).unwrap()
                    })
                })
            });
        }));
        ts.push(ms(|| {
            pool.install(|| adapter.step(&mut m, p, shape, imu).unwrap());
        }));
    }
    let (i, f, st) = (median(&mut ti), median(&mut tf), median(&mut ts));
    println!(
        "alternating: inference {i:.3} ms, step {st:.3} ms (its forward {f:.3}), step / inference {:.2}",
        st / i
    );
    let (p, imu) = (&data.pairs[0], &data.imus[0]);
    let mut bi: Vec<f64> = (0..40)
        .map(|_| {
            ms(|| {
                pool.install(|| s.run(&frozen, p, shape, imu).unwrap());
            })
        })
        .collect();
    let mut bs: Vec<f64> = (0..40)
        .map(|_| {
            ms(|| {
                pool.install(|| adapter.step(&mut m, p, shape, imu).unwrap());
            })
        })
        .collect();
    let (i, st) = (median(&mut bi), median(&mut bs));
    println!(
        "in a row:    inference {i:.3} ms, step {st:.3} ms, step / inference {:.2}",
        st / i
    );
}
