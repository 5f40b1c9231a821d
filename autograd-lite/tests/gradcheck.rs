//! Finite-difference checks of every op's backward: the analytic gradient of
//! `L = sum(f(inputs, params) * r)` (r random) against central differences of L.

use autograd_lite::{BnMode, BnParams, Graph, ParamId, Params, Var};
use proptest::prelude::*;
use tensor::dropout::SplitMix64;
use tensor::{Result, Shape, Tensor};

fn rand_tensor(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let s = Shape::new(shape).unwrap();
    Tensor::from_vec(
        s,
        (0..s.numel()).map(|_| rng.uniform() * 2.0 - 1.0).collect(),
    )
    .unwrap()
}

/// Values bounded away from zero (LeakyReLU's kink), in +-[0.2, 1.2].
fn away_from_zero(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let mut t = rand_tensor(shape, rng);
    t.data_mut()
        .iter_mut()
        .for_each(|v| *v = v.signum() * (0.2 + v.abs()));
    t
}

/// `[N, C, H, W]` whose values in each channel are spread out (evenly spaced, shuffled, with a
/// little noise), so that training-mode BatchNorm is smooth at the finite-difference step.
fn spread_per_channel(d: [usize; 4], rng: &mut SplitMix64) -> Tensor {
    let (n, c, s) = (d[0], d[1], d[2] * d[3]);
    let m = n * s;
    let mut t = Tensor::zeros(d);
    for ci in 0..c {
        let mut vals: Vec<f32> = (0..m)
            .map(|k| {
                -1.0 + 2.0 * k as f32 / (m.max(2) - 1) as f32
                    + 0.2 * (rng.uniform() - 0.5) / m as f32
            })
            .collect();
        for k in (1..m).rev() {
            vals.swap(k, (rng.next_u64() % (k as u64 + 1)) as usize);
        }
        for (k, v) in vals.into_iter().enumerate() {
            t.data_mut()[((k / s) * c + ci) * s + k % s] = v;
        }
    }
    t
}

type Build = dyn Fn(&mut Graph, &[Var]) -> Result<Var>;

struct Check {
    params: Params,
    inputs: Vec<Tensor>,
    eps: f32,
    tol: f32,
}

impl Check {
    fn loss(
        g: &mut Graph,
        inputs: &[Tensor],
        r: &Tensor,
        f: &Build,
        grad: bool,
    ) -> (Vec<Var>, f64) {
        g.reset();
        let vars: Vec<Var> = inputs.iter().map(|t| g.input(t, grad).unwrap()).collect();
        let y = f(g, &vars).unwrap();
        let rv = g.input(r, false).unwrap();
        let m = g.mul(y, rv).unwrap();
        let l = g.sum(m).unwrap();
        if grad {
            g.backward(l).unwrap();
        }
        let v = g.value(l).data()[0] as f64;
        (vars, v)
    }

    /// Runs the check; returns the graph for further assertions (frozen parameters etc.).
    fn run(self, f: &Build) -> Graph {
        let mut rng = SplitMix64(99);
        let mut g = Graph::new(self.params);
        g.reset();
        let vars: Vec<Var> = self
            .inputs
            .iter()
            .map(|t| g.input(t, true).unwrap())
            .collect();
        let y = f(&mut g, &vars).unwrap();
        let r = rand_tensor(g.value(y).dims(), &mut rng);
        let (vars, _) = Self::loss(&mut g, &self.inputs, &r, f, true);
        let input_grads: Vec<Tensor> = vars.iter().map(|&v| g.grad(v).unwrap().clone()).collect();
        let trainable: Vec<(ParamId, Tensor)> = g
            .params
            .iter()
            .filter(|(_, p)| p.requires_grad)
            .map(|(id, p)| (id, p.grad.clone()))
            .collect();
        let (eps, tol) = (self.eps, self.tol);
        let compare = |what: &str, ana: &Tensor, num: &[(usize, f64)]| {
            let scale = ana.max_abs().max(1.0);
            for &(j, n) in num {
                let a = ana.data()[j] as f64;
                assert!(
                    (a - n).abs() <= (tol * scale) as f64,
                    "{what}[{j}]: analytic {a} vs numeric {n}"
                );
            }
        };
        // A sample of each tensor's elements, to bound the cost.
        let sample = |len: usize, rng: &mut SplitMix64| -> Vec<usize> {
            if len <= 24 {
                (0..len).collect()
            } else {
                (0..24)
                    .map(|_| (rng.next_u64() % len as u64) as usize)
                    .collect()
            }
        };
        let mut inputs = self.inputs.clone();
        for k in 0..inputs.len() {
            let mut num = vec![];
            for j in sample(inputs[k].numel(), &mut rng) {
                let x0 = inputs[k].data()[j];
                inputs[k].data_mut()[j] = x0 + eps;
                let lp = Self::loss(&mut g, &inputs, &r, f, false).1;
                inputs[k].data_mut()[j] = x0 - eps;
                let lm = Self::loss(&mut g, &inputs, &r, f, false).1;
                inputs[k].data_mut()[j] = x0;
                num.push((j, (lp - lm) / (2.0 * eps as f64)));
            }
            compare(&format!("input {k}"), &input_grads[k], &num);
        }
        for (id, ana) in &trainable {
            let mut num = vec![];
            for j in sample(ana.numel(), &mut rng) {
                let x0 = g.params.get(*id).value.data()[j];
                g.params.get_mut(*id).value.data_mut()[j] = x0 + eps;
                let lp = Self::loss(&mut g, &inputs, &r, f, false).1;
                g.params.get_mut(*id).value.data_mut()[j] = x0 - eps;
                let lm = Self::loss(&mut g, &inputs, &r, f, false).1;
                g.params.get_mut(*id).value.data_mut()[j] = x0;
                num.push((j, (lp - lm) / (2.0 * eps as f64)));
            }
            compare(&g.params.get(*id).name.clone(), ana, &num);
        }
        g
    }
}

fn bn_params(p: &mut Params, c: usize, rng: &mut SplitMix64) -> BnParams {
    let mut gamma = rand_tensor(&[c], rng);
    gamma.data_mut().iter_mut().for_each(|v| *v += 1.5);
    let mut var = rand_tensor(&[c], rng);
    var.data_mut().iter_mut().for_each(|v| *v = v.abs() + 0.5);
    BnParams {
        gamma: p.add("bn.weight", gamma),
        beta: p.add("bn.bias", rand_tensor(&[c], rng)),
        running_mean: p.add_buffer("bn.running_mean", rand_tensor(&[c], rng)),
        running_var: p.add_buffer("bn.running_var", var),
        eps: 1e-5,
        momentum: 0.1,
    }
}

#[allow(clippy::too_many_arguments)]
fn check_conv(
    n: usize,
    cin: usize,
    h: usize,
    w: usize,
    cout: usize,
    k: usize,
    s: usize,
    pad: usize,
    frozen: bool,
    seed: u64,
) {
    let mut rng = SplitMix64(seed);
    let mut p = Params::new();
    let wid = p.add("w", rand_tensor(&[cout, cin, k, k], &mut rng));
    p.set_requires_grad(wid, !frozen);
    let g = Check {
        params: p,
        inputs: vec![rand_tensor(&[n, cin, h, w], &mut rng)],
        eps: 1e-2,
        tol: 2e-3,
    }
    .run(&move |g, x| {
        let wv = g.param(wid);
        g.conv2d(x[0], wv, s, pad)
    });
    assert_eq!(
        g.params.get(wid).has_grad,
        !frozen,
        "frozen weights get no gradient"
    );
    assert_eq!(
        g.params.get(wid).grad.numel() == 0,
        frozen,
        "and no buffer for one"
    );
}

#[test]
fn conv2d_named_cases() {
    check_conv(1, 1, 7, 9, 3, 3, 2, 1, false, 1); // stride 2, odd H and W, Cin 1, batch 1
    check_conv(3, 2, 9, 7, 4, 5, 2, 2, false, 2); // batch 3, kernel 5
    check_conv(3, 2, 6, 5, 2, 3, 1, 0, true, 3); // frozen weight, no padding
    check_conv(1, 3, 5, 5, 8, 1, 1, 0, false, 4); // 1x1
}

#[test]
fn conv1d_with_bias() {
    let mut rng = SplitMix64(5);
    let mut p = Params::new();
    let w = p.add("w", rand_tensor(&[4, 3, 3], &mut rng));
    let b = p.add("b", rand_tensor(&[4], &mut rng));
    Check {
        params: p,
        inputs: vec![rand_tensor(&[2, 3, 11], &mut rng)],
        eps: 1e-2,
        tol: 2e-3,
    }
    .run(&move |g, x| {
        let (wv, bv) = (g.param(w), g.param(b));
        let y = g.conv1d(x[0], wv, 1, 1)?;
        g.channel_bias(y, bv)
    });
}

#[test]
fn linear_with_and_without_bias() {
    let mut rng = SplitMix64(6);
    let mut p = Params::new();
    let w = p.add("w", rand_tensor(&[5, 7], &mut rng));
    let b = p.add("b", rand_tensor(&[5], &mut rng));
    Check {
        params: p.clone(),
        inputs: vec![rand_tensor(&[3, 7], &mut rng)],
        eps: 1e-2,
        tol: 2e-3,
    }
    .run(&move |g, x| {
        let (wv, bv) = (g.param(w), g.param(b));
        g.linear(x[0], wv, Some(bv))
    });
    Check {
        params: p,
        inputs: vec![rand_tensor(&[1, 7], &mut rng)],
        eps: 1e-2,
        tol: 2e-3,
    }
    .run(&move |g, x| {
        let wv = g.param(w);
        g.linear(x[0], wv, None)
    });
}

fn check_bn(n: usize, c: usize, h: usize, w: usize, mode: BnMode, seed: u64) {
    let mut rng = SplitMix64(seed);
    let mut p = Params::new();
    let bn = bn_params(&mut p, c, &mut rng);
    let x = spread_per_channel([n, c, h, w], &mut rng);
    Check {
        params: p,
        inputs: vec![x],
        eps: 1e-2,
        tol: 5e-3,
    }
    .run(&move |g, x| g.batch_norm(x[0], bn, mode));
}

/// BatchNorm with LeakyReLU fused in, each channel's beta chosen so that no pre-activation
/// lies near LeakyReLU's kink (the middle of the widest gap around zero, worked out in f64).
fn check_bn_act(n: usize, c: usize, h: usize, w: usize, mode: BnMode, seed: u64) {
    let mut rng = SplitMix64(seed);
    let mut p = Params::new();
    let bn = bn_params(&mut p, c, &mut rng);
    let x = spread_per_channel([n, c, h, w], &mut rng);
    let s = h * w;
    for ci in 0..c {
        let vals: Vec<f64> = (0..n)
            .flat_map(|ni| x.data()[(ni * c + ci) * s..][..s].iter().map(|&v| v as f64))
            .collect();
        let (mu, var) = match mode {
            BnMode::Train => {
                let mu = vals.iter().sum::<f64>() / vals.len() as f64;
                (
                    mu,
                    vals.iter().map(|v| (v - mu).powi(2)).sum::<f64>() / vals.len() as f64,
                )
            }
            BnMode::Eval => (
                p.get(bn.running_mean).value.data()[ci] as f64,
                p.get(bn.running_var).value.data()[ci] as f64,
            ),
        };
        let g = p.get(bn.gamma).value.data()[ci] as f64;
        let mut pre: Vec<f64> = vals
            .iter()
            .map(|v| g * (v - mu) / (var + 1e-5).sqrt())
            .collect();
        pre.sort_by(f64::total_cmp);
        let mid = pre
            .windows(2)
            .map(|w| ((w[1] - w[0]).abs(), (w[0] + w[1]) / 2.0))
            .filter(|(_, m)| m.abs() < 0.6)
            .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a })
            .1;
        p.get_mut(bn.beta).value.data_mut()[ci] = -mid as f32;
    }
    Check {
        params: p,
        inputs: vec![x],
        eps: 1e-3,
        tol: 5e-3,
    }
    .run(&move |g, x| g.batch_norm_act(x[0], bn, mode, Some(0.1)));
}

#[test]
fn batch_norm_with_fused_leaky_relu() {
    check_bn_act(3, 4, 3, 5, BnMode::Train, 17);
    check_bn_act(2, 3, 4, 4, BnMode::Eval, 19);
}

/// The fused convolution + eval-mode BatchNorm against finite differences: the input, the
/// weights and gamma/beta, at the direct kernel's geometry (few outputs, stride 2) and the
/// GEMM's (more outputs, stride 1). No activation: its kink would spoil the differences
/// (`tests/fused.rs` checks the activated op against the unfused two, bit for bit).
#[test]
fn conv2d_bn_act_in_eval_mode() {
    for (i, &(cin, cout, s, h, w)) in [(3, 8, 2, 9, 11), (4, 24, 1, 6, 7)].iter().enumerate() {
        let mut rng = SplitMix64(40 + i as u64);
        let mut p = Params::new();
        let wid = p.add("w", rand_tensor(&[cout, cin, 3, 3], &mut rng));
        let bn = bn_params(&mut p, cout, &mut rng);
        Check {
            params: p,
            inputs: vec![rand_tensor(&[1, cin, h, w], &mut rng)],
            eps: 1e-2,
            tol: 2e-3,
        }
        .run(&move |g, x| {
            let wv = g.param(wid);
            g.conv2d_bn_act(x[0], wv, (s, 1), bn, BnMode::Eval, None)
        });
    }
}

#[test]
fn batch_norm_both_modes() {
    check_bn(3, 4, 3, 5, BnMode::Train, 7);
    check_bn(1, 2, 2, 3, BnMode::Train, 8);
    check_bn(2, 3, 4, 4, BnMode::Eval, 9);
    check_bn(1, 1, 1, 1, BnMode::Eval, 10);
}

#[test]
fn pointwise_and_layout_ops() {
    let mut rng = SplitMix64(11);
    let a = away_from_zero(&[2, 3, 4], &mut rng);
    let b = rand_tensor(&[2, 3, 4], &mut rng);
    let c = rand_tensor(&[2, 5, 4], &mut rng);
    let tol = 2e-3;
    let ck = |inputs: Vec<Tensor>, f: &Build| {
        Check {
            params: Params::new(),
            inputs,
            eps: 1e-2,
            tol,
        }
        .run(f)
    };
    ck(vec![a.clone()], &|g, x| g.leaky_relu(x[0], 0.1));
    ck(vec![a.clone(), b.clone()], &|g, x| g.add(x[0], x[1]));
    ck(vec![a.clone(), b.clone()], &|g, x| g.mul(x[0], x[1]));
    ck(vec![a.clone()], &|g, x| g.mul(x[0], x[0])); // the same value on both sides
    ck(vec![a.clone()], &|g, x| g.scale(x[0], -2.5));
    ck(vec![a.clone(), c], &|g, x| g.concat(x[0], x[1]));
    ck(vec![a.clone()], &|g, x| g.avg_pool(x[0]));
    ck(vec![a.clone()], &|g, x| g.mean_std(x[0]));
    ck(vec![a.clone()], &|g, x| g.transpose(x[0]));
    ck(vec![a.clone()], &|g, x| g.reshape(x[0], [4, 6]));
    ck(vec![a.clone()], &|g, x| g.dropout(x[0], 0.3, 42));
    ck(vec![a.clone()], &|g, x| g.sum(x[0]));
    let p = rand_tensor(&[3, 6], &mut rng);
    let t = rand_tensor(&[3, 6], &mut rng);
    ck(vec![p, t], &|g, x| {
        g.weighted_sq_err(x[0], x[1], &[100.0, 100.0, 100.0, 1.0, 1.0, 1.0])
    });
}

#[test]
fn a_small_ulvio_like_chain() {
    // conv -> BN(train) -> pool -> linear -> concat with a conv1d branch -> loss, all at once.
    let mut rng = SplitMix64(12);
    let mut p = Params::new();
    let w1 = p.add("w1", rand_tensor(&[4, 2, 3, 3], &mut rng));
    let bn = bn_params(&mut p, 4, &mut rng);
    let lw = p.add("lw", rand_tensor(&[3, 4], &mut rng));
    let cw = p.add("cw", rand_tensor(&[2, 6, 3], &mut rng));
    let hw = p.add("hw", rand_tensor(&[6, 25], &mut rng));
    let hb = p.add("hb", rand_tensor(&[6], &mut rng));
    let inputs = vec![
        rand_tensor(&[2, 2, 7, 9], &mut rng),
        rand_tensor(&[2, 11, 6], &mut rng),
        rand_tensor(&[2, 6], &mut rng),
    ];
    Check {
        params: p,
        inputs,
        eps: 1e-2,
        tol: 5e-3,
    }
    .run(&move |g, x| {
        let (w1v, lwv, cwv, hwv, hbv) = (
            g.param(w1),
            g.param(lw),
            g.param(cw),
            g.param(hw),
            g.param(hb),
        );
        let h = g.conv2d(x[0], w1v, 2, 1)?;
        let h = g.batch_norm(h, bn, BnMode::Train)?;
        let h = g.avg_pool(h)?;
        let v = g.linear(h, lwv, None)?; // [2, 3]
        let t = g.transpose(x[1])?; // [2, 6, 11]
        let i = g.conv1d(t, cwv, 1, 1)?; // [2, 2, 11]
        let i = g.reshape(i, [2, 22])?;
        let f = g.concat(v, i)?; // [2, 25]
        let pose = g.linear(f, hwv, Some(hbv))?; // [2, 6]
        g.weighted_sq_err(pose, x[2], &[100.0, 100.0, 100.0, 1.0, 1.0, 1.0])
    });
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn conv2d_random(n in 1usize..4, cin in 1usize..4, h in 1usize..10, w in 1usize..10, cout in 1usize..5,
                     k in 1usize..6, s in 1usize..3, pad in 0usize..3, frozen: bool, seed in 0u64..1000) {
        prop_assume!(h + 2 * pad >= k && w + 2 * pad >= k);
        check_conv(n, cin, h, w, cout, k, s, pad, frozen, seed);
    }

    #[test]
    fn batch_norm_random(n in 1usize..4, c in 1usize..4, h in 1usize..5, w in 1usize..5, train: bool, seed in 0u64..1000) {
        prop_assume!(!train || n * h * w > 1);
        check_bn(n, c, h, w, if train { BnMode::Train } else { BnMode::Eval }, seed);
    }

    #[test]
    fn linear_random(n in 1usize..5, fin in 1usize..9, fout in 1usize..9, seed in 0u64..1000) {
        let mut rng = SplitMix64(seed);
        let mut p = Params::new();
        let w = p.add("w", rand_tensor(&[fout, fin], &mut rng));
        let b = p.add("b", rand_tensor(&[fout], &mut rng));
        Check { params: p, inputs: vec![rand_tensor(&[n, fin], &mut rng)], eps: 1e-2, tol: 2e-3 }.run(&move |g, x| {
            let (wv, bv) = (g.param(w), g.param(b));
            g.linear(x[0], wv, Some(bv))
        });
    }
}
