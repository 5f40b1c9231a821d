//! `Graph::conv2d_bn_act` is `Graph::conv2d` then `Graph::batch_norm_act`, to the bit: the
//! activation, the loss and every gradient (BatchNorm gamma and beta, the input, the conv
//! weights), at the direct kernel's and the GEMM's geometries, on a first run and a re-run of
//! the same graph (where the fused op's buffers have been swapped once).

use autograd_lite::{BnMode, BnParams, Graph, ParamId, Params, Var};
use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor, Threads};

fn rand(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let s = Shape::new(shape).unwrap();
    Tensor::from_vec(s, (0..s.numel()).map(|_| rng.uniform() - 0.5).collect()).unwrap()
}

struct Net {
    w: ParamId,
    bn: BnParams,
    head: ParamId,
}

fn net(p: &mut Params, cin: usize, cout: usize, k: usize, rng: &mut SplitMix64) -> Net {
    let mut var = rand(&[cout], rng);
    var.data_mut().iter_mut().for_each(|v| *v = v.abs() + 0.5);
    Net {
        w: p.add("w", rand(&[cout, cin, k, k], rng)),
        bn: BnParams {
            gamma: p.add("bn.weight", rand(&[cout], rng)),
            beta: p.add("bn.bias", rand(&[cout], rng)),
            running_mean: p.add_buffer("bn.running_mean", rand(&[cout], rng)),
            running_var: p.add_buffer("bn.running_var", var),
            eps: 1e-5,
            momentum: 0.1,
        },
        head: p.add("head", rand(&[6, cout], rng)),
    }
}

/// One forward and backward; every value and gradient it makes, as bits.
fn run(g: &mut Graph, n: &Net, x: &Tensor, (s, pad): (usize, usize), fused: bool) -> Vec<u32> {
    g.reset();
    let xv = g.input(x, true).unwrap();
    let w = g.param(n.w);
    let y = if fused {
        g.conv2d_bn_act(xv, w, (s, pad), n.bn, BnMode::Eval, Some(0.1))
            .unwrap()
    } else {
        let h = g.conv2d(xv, w, s, pad).unwrap();
        g.batch_norm_act(h, n.bn, BnMode::Eval, Some(0.1)).unwrap()
    };
    let pooled = g.avg_pool(y).unwrap();
    let head = g.param(n.head);
    let pose = g.linear(pooled, head, None).unwrap();
    let target = g.input(&Tensor::zeros(Shape::from([1, 6])), false).unwrap();
    let loss = g.weighted_sq_err(pose, target, &[1.0; 6]).unwrap();
    g.params.zero_grad();
    g.backward(loss).unwrap();
    let grad = |g: &Graph, v: Var| g.grad(v).unwrap().data().to_vec();
    let mut out = g.value(y).data().to_vec();
    out.extend(g.value(loss).data());
    out.extend(grad(g, xv));
    for id in [n.bn.gamma, n.bn.beta, n.w] {
        out.extend(g.params.get(id).grad.data());
    }
    out.into_iter().map(f32::to_bits).collect()
}

#[test]
fn the_fused_op_is_the_two_ops() {
    let pool = Threads::new(2).unwrap();
    // (cin, cout, k, stride, h, w): the direct kernel (few outputs; 64 x 64 deep), and
    // im2col + GEMM (more outputs), at strides 1 and 2.
    for (i, &(cin, cout, k, s, h, w)) in [
        (6, 8, 5, 2, 30, 44),
        (64, 64, 3, 2, 10, 22),
        (64, 64, 3, 1, 7, 11),
        (16, 96, 3, 2, 9, 13),
        (8, 40, 3, 1, 6, 9),
    ]
    .iter()
    .enumerate()
    {
        let mut rng = SplitMix64(i as u64 + 1);
        let mut p = Params::new();
        let n = net(&mut p, cin, cout, k, &mut rng);
        let x = rand(&[1, cin, h, w], &mut rng);
        let (mut two, mut one) = (Graph::new(p.clone()), Graph::new(p));
        pool.install(|| {
            let want = run(&mut two, &n, &x, (s, k / 2), false);
            for pass in 0..2 {
                let got = run(&mut one, &n, &x, (s, k / 2), true);
                assert_eq!(got.len(), want.len());
                let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
                assert_eq!(differ, 0, "case {i}, run {pass}: {differ} values differ");
            }
        });
    }
}
