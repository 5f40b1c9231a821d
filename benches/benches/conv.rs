//! conv2d forward, input-gradient and weight-gradient for the eight UL-VIO visual-encoder
//! layers (trained weights as the model loads them, subnormals flushed: `ULVIO_WEIGHTS`,
//! default the embedded ones; each named by a key, as the network's are, so that the direct
//! kernel keeps its reordered copy and the output channels whose weights are all zero are
//! skipped) at 256 x 512 (`ULVIO_SIZE=HxW` to change), batch 1, on 2 threads
//! (`ULVIO_THREADS` to change); and the whole encoder's conv + BatchNorm + LeakyReLU chain.
//! GFLOP/s count every multiply-add of the layer, the skipped channels' too, so a layer with
//! dead channels can show more than the FMA peak.
//!
//! `cargo bench -p ulvio-benches --bench conv`; criterion's "elem/s" is FLOP/s (2 per MAC). A table
//! of medians is printed first.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::time::Instant;
use tensor::batchnorm::batch_norm_eval;
use tensor::conv::{
    conv2d_backward_input, conv2d_backward_weight, conv2d_forward_keyed, Conv2dGeom,
};
use tensor::dropout::SplitMix64;
use tensor::{Scratch, Shape, Threads, WeightKey};
use vio_model::net::VISUAL_LAYERS;

struct Layer {
    name: &'static str,
    g: Conv2dGeom,
    x: Vec<f32>,
    w: Vec<f32>,
    key: Option<WeightKey>,
    y: Vec<f32>,
    dx: Vec<f32>,
    dw: Vec<f32>,
}

/// The eight layers at `h x w`: the trained weights of [`benches::bench_model`], and
/// uniform inputs and gradients.
fn layers(h: usize, w: usize) -> Vec<Layer> {
    let m = benches::bench_model(false);
    let trained = |name: &str| {
        let id = m
            .params()
            .id(&format!("visual_encoder.{name}.conv.weight"))?;
        Some(m.params().get(id).value.data().to_vec())
    };
    let mut rng = SplitMix64(1);
    let (mut h, mut w) = (h, w);
    VISUAL_LAYERS
        .iter()
        .enumerate()
        .map(|(slot, &(name, cin, cout, k, s))| {
            let g = Conv2dGeom::new(
                Shape::from([1, cin, h, w]),
                Shape::from([cout, cin, k, k]),
                [s, s],
                [k / 2, k / 2],
            )
            .unwrap();
            (h, w) = (g.oh, g.ow);
            let mut v = |n: usize| (0..n).map(|_| rng.uniform() - 0.5).collect::<Vec<f32>>();
            Layer {
                name,
                g,
                x: v(cin * g.h * g.w),
                w: trained(name).unwrap_or_else(|| v(cout * g.k())),
                key: Some(WeightKey { slot, version: 0 }),
                y: v(cout * g.oh * g.ow),
                dx: v(cin * g.h * g.w),
                dw: v(cout * g.k()),
            }
        })
        .collect()
}

/// `ULVIO_SIZE` as (height, width), 256 x 512 when unset.
fn bench_size() -> (usize, usize) {
    let s = std::env::var("ULVIO_SIZE").unwrap_or_else(|_| "256x512".into());
    s.split_once('x')
        .and_then(|(h, w)| Some((h.parse().ok()?, w.parse().ok()?)))
        .unwrap_or_else(|| panic!("ULVIO_SIZE must be HxW, got {s}"))
}

fn median_ms(mut f: impl FnMut()) -> f64 {
    for _ in 0..5 {
        f();
    }
    let mut t: Vec<f64> = (0..30)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn encoder_forward(ls: &mut [Layer], s: &mut Scratch) {
    // The activations chain: each layer's output feeds the next layer's input buffer.
    for i in 0..ls.len() {
        let (head, tail) = ls.split_at_mut(i + 1);
        let l = &mut head[i];
        conv2d_forward_keyed(&l.g, &l.x, (&l.w, l.key), &mut l.y, s).unwrap();
        let c = l.g.cout;
        let ones = [1.0f32; 512];
        let zeros = [0.0f32; 512];
        let out: &mut [f32] = match tail.first_mut() {
            Some(next) => &mut next.x,
            None => &mut l.dx[..0],
        };
        if !out.is_empty() {
            batch_norm_eval(
                &l.y,
                l.g.out_shape(),
                &ones[..c],
                &zeros[..c],
                &zeros[..c],
                &ones[..c],
                1e-5,
                Some(0.1),
                out,
            )
            .unwrap();
        }
    }
}

fn bench(c: &mut Criterion) {
    let threads = benches::bench_threads();
    let pool = Threads::new(threads).unwrap();
    let (h, w) = bench_size();
    let mut ls = layers(h, w);
    let mut s = Scratch::new();
    pool.install(|| {
        println!(
            "\n{threads} threads, {h} x {w}, batch 1, kernels {:?}: median ms (GFLOP/s of the \
             layer's full MACs)",
            tensor::simd::level()
        );
        println!(
            "{:<8} {:>8} {:>18} {:>18} {:>18}",
            "layer", "MMAC", "forward", "input grad", "weight grad"
        );
        let mut total = 0.0;
        for l in ls.iter_mut() {
            let gf = 2.0 * l.g.macs() as f64 / 1e9;
            let f = median_ms(|| {
                conv2d_forward_keyed(&l.g, &l.x, (&l.w, l.key), &mut l.y, &mut s).unwrap()
            });
            let di = median_ms(|| {
                conv2d_backward_input(&l.g, (&l.w, l.key), &l.y, (&mut l.dx, false), &mut s)
                    .unwrap()
            });
            let dw = median_ms(|| {
                conv2d_backward_weight(&l.g, &l.x, &l.y, &mut l.dw, false, &mut s).unwrap()
            });
            total += f;
            let cell = |ms: f64| format!("{ms:.3} ({:.0})", gf / ms * 1e3);
            println!(
                "{:<8} {:>8.1} {:>18} {:>18} {:>18}",
                l.name,
                l.g.macs() as f64 / 1e6,
                cell(f),
                cell(di),
                cell(dw)
            );
        }
        let enc = median_ms(|| encoder_forward(&mut ls, &mut s));
        println!(
            "sum of conv forwards {total:.3} ms; encoder convs + BN + LeakyReLU {enc:.3} ms\n"
        );
    });
    let mut group = c.benchmark_group(format!("conv2d_{h}x{w}"));
    for l in ls.iter_mut() {
        group.throughput(Throughput::Elements(2 * l.g.macs() as u64));
        group.bench_function(format!("{}/forward", l.name), |b| {
            b.iter(|| {
                pool.install(|| {
                    conv2d_forward_keyed(&l.g, &l.x, (&l.w, l.key), &mut l.y, &mut s).unwrap()
                })
            })
        });
        group.bench_function(format!("{}/input_grad", l.name), |b| {
            b.iter(|| {
                pool.install(|| {
                    conv2d_backward_input(&l.g, (&l.w, l.key), &l.y, (&mut l.dx, false), &mut s)
                        .unwrap()
                })
            })
        });
        group.bench_function(format!("{}/weight_grad", l.name), |b| {
            b.iter(|| {
                pool.install(|| {
                    conv2d_backward_weight(&l.g, &l.x, &l.y, &mut l.dw, false, &mut s).unwrap()
                })
            })
        });
    }
    group.finish();
    c.bench_function(&format!("visual_encoder_convs_{h}x{w}"), |b| {
        b.iter(|| pool.install(|| encoder_forward(&mut ls, &mut s)))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(std::time::Duration::from_millis(300)).measurement_time(std::time::Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
