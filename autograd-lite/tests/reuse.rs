//! Re-running the same graph frame after frame allocates nothing once warm, and gives the same
//! numbers as a fresh graph.

use autograd_lite::{BnMode, BnParams, Graph, Params};
use tensor::dropout::SplitMix64;
use tensor::{Tensor, Threads};

#[global_allocator]
static A: tensor::alloc::CountingAlloc = tensor::alloc::CountingAlloc;

fn rand(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let s = tensor::Shape::new(shape).unwrap();
    Tensor::from_vec(s, (0..s.numel()).map(|_| rng.uniform() - 0.5).collect()).unwrap()
}

/// A frame: conv (frozen) -> BN (eval, gamma/beta trainable) -> LeakyReLU -> conv -> pool ->
/// linear -> loss against a pseudo-label: the adaptation step's shape.
fn frame(
    g: &mut Graph,
    x: &Tensor,
    label: &Tensor,
    ids: &(
        autograd_lite::ParamId,
        BnParams,
        autograd_lite::ParamId,
        autograd_lite::ParamId,
    ),
) -> f32 {
    let (w1, bn, w2, lw) = *ids;
    g.reset();
    let xv = g
        .input_with(x.shape(), false, |d| d.copy_from_slice(x.data()))
        .unwrap();
    let (w1, w2, lw) = (g.param(w1), g.param(w2), g.param(lw));
    let h = g.conv2d(xv, w1, 2, 2).unwrap();
    let h = g.batch_norm(h, bn, BnMode::Eval).unwrap();
    let h = g.leaky_relu(h, 0.1).unwrap();
    let h = g.conv2d(h, w2, 2, 1).unwrap();
    let h = g.avg_pool(h).unwrap();
    let y = g.linear(h, lw, None).unwrap();
    let t = g
        .input_with(label.shape(), false, |d| d.copy_from_slice(label.data()))
        .unwrap();
    let l = g
        .weighted_sq_err(y, t, &[100.0, 100.0, 100.0, 1.0, 1.0, 1.0])
        .unwrap();
    g.backward(l).unwrap();
    g.value(l).data()[0]
}

#[test]
fn warm_reruns_do_not_allocate() {
    let mut rng = SplitMix64(3);
    let mut p = Params::new();
    let w1 = p.add("w1", rand(&[8, 6, 5, 5], &mut rng));
    let bn = BnParams {
        gamma: p.add("g", Tensor::full([8], 1.0)),
        beta: p.add("b", Tensor::zeros([8])),
        running_mean: p.add_buffer("rm", Tensor::zeros([8])),
        running_var: p.add_buffer("rv", Tensor::full([8], 1.0)),
        eps: 1e-5,
        momentum: 0.1,
    };
    let w2 = p.add("w2", rand(&[16, 8, 3, 3], &mut rng));
    let lw = p.add("lw", rand(&[6, 16], &mut rng));
    p.set_requires_grad_where(false, |n| n.starts_with('w') || n == "lw");
    let ids = (w1, bn, w2, lw);
    let x = rand(&[1, 6, 64, 128], &mut rng);
    let label = rand(&[1, 6], &mut rng);
    let pool = Threads::new(2).unwrap();
    let mut g = Graph::new(p);
    pool.install(|| {
        let first = frame(&mut g, &x, &label, &ids);
        let gamma_grad = g.params.get(bn.gamma).grad.clone();
        g.params.zero_grad();
        frame(&mut g, &x, &label, &ids);
        g.params.zero_grad();
        // The fewest of three warm frames: a per-frame allocation shows in every frame, while a
        // stray one of the test harness's own threads cannot hide it.
        let (mut allocs, mut again) = (usize::MAX, 0.0);
        for _ in 0..3 {
            g.params.zero_grad();
            let before = tensor::alloc::allocations();
            again = frame(&mut g, &x, &label, &ids);
            allocs = allocs.min(tensor::alloc::allocations() - before);
        }
        assert_eq!(allocs, 0, "a warm frame allocated {allocs} times");
        assert_eq!(first, again, "same inputs, same loss");
        assert_eq!(g.params.get(bn.gamma).grad, gamma_grad, "same gradient");
        // Only gamma/beta got gradients; the frozen convs and linear got none.
        assert!(
            g.params.get(bn.beta).has_grad
                && !g.params.get(w1).has_grad
                && !g.params.get(w2).has_grad
        );
    });
}
