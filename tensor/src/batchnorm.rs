//! BatchNorm over `[N, C, ...]` with PyTorch's semantics: training mode normalises with the
//! batch statistics (biased variance) and moves the running statistics by `momentum` towards
//! the batch mean and the *unbiased* variance; eval mode normalises with the running statistics.

use crate::error::ensure;
use crate::scratch::SyncPtr;
use crate::team::{for_each_chunk_mut, for_each_task};
use crate::{Result, Shape, TensorError};

/// Below this many elements the per-channel loops stay on one thread.
const PAR_MIN: usize = 1 << 15;

/// Per-channel sums of `f(n, c, plane)` over the batch, one f64 per channel.
fn per_channel<F>(c: usize, total: usize, out: &mut [f64], f: F)
where
    F: Fn(usize) -> f64 + Sync,
{
    if total >= PAR_MIN {
        for_each_chunk_mut(&mut out[..c], 1, |ci, o| o[0] = f(ci));
    } else {
        for (ci, o) in out.iter_mut().enumerate().take(c) {
            *o = f(ci);
        }
    }
}

/// Applies `f(plane index, channel, plane)` to every `[S]` plane of an `[N, C, S]` buffer.
fn per_plane<F>(y: &mut [f32], c: usize, s: usize, f: F)
where
    F: Fn(usize, usize, &mut [f32]) + Sync + Send,
{
    if y.len() >= PAR_MIN {
        for_each_chunk_mut(y, s, |i, p| f(i, i % c, p));
    } else {
        y.chunks_exact_mut(s)
            .enumerate()
            .for_each(|(i, p)| f(i, i % c, p));
    }
}

crate::multiversion! {
/// `y = act(x * k + b)` over a slice, `act` LeakyReLU of slope `slope` when given, else the
/// identity; `x` is `y` itself when `None`. The match on `slope` sits outside the loops, so each
/// is a branch-free select that vectorises: a branch per value on the sign of the data would
/// mispredict half the time.
pub(crate) fn affine_act(x: Option<&[f32]>, y: &mut [f32], k: f32, b: f32, slope: Option<f32>) {
    #[inline(always)]
    fn run(x: Option<&[f32]>, y: &mut [f32], f: impl Fn(f32) -> f32) {
        match x {
            Some(x) => y.iter_mut().zip(x).for_each(|(o, &v)| *o = f(v)),
            None => y.iter_mut().for_each(|o| *o = f(*o)),
        }
    }
    match slope {
        Some(a) => run(x, y, |v| {
            let t = v * k + b;
            if t > 0.0 {
                t
            } else {
                a * t
            }
        }),
        None => run(x, y, |v| v * k + b),
    }
}
}

/// `y = act(x * k[c] + b[c])` per channel, in one pass; in place when `x` is `None`.
fn affine(
    x: Option<&[f32]>,
    y: &mut [f32],
    c: usize,
    s: usize,
    slope: Option<f32>,
    kb: impl Fn(usize) -> (f32, f32) + Sync + Send,
) {
    per_plane(y, c, s, |i, ci, p| {
        let (k, b) = kb(ci);
        affine_act(x.map(|x| &x[i * s..(i + 1) * s]), p, k, b, slope);
    });
}

/// Eval mode's per-channel scale and shift, `(gamma / sqrt(var + eps), beta - mean * scale)`,
/// after checking the parameters against `len` values of `shape`; returns `(C, S)` too.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn eval_scale<'a>(
    op: &'static str,
    shape: Shape,
    len: usize,
    gamma: &'a [f32],
    beta: &'a [f32],
    running_mean: &'a [f32],
    running_var: &'a [f32],
    eps: f32,
) -> Result<(
    usize,
    usize,
    impl Fn(usize) -> (f32, f32) + Sync + Send + 'a,
)> {
    let lens = [
        ("gamma", gamma.len()),
        ("beta", beta.len()),
        ("running_mean", running_mean.len()),
        ("running_var", running_var.len()),
    ];
    let (_, c, s) = check(op, shape, len, &lens)?;
    Ok((c, s, move |ci: usize| {
        eval_kb(gamma[ci], beta[ci], running_mean[ci], running_var[ci], eps)
    }))
}

/// One channel's eval-mode scale and shift.
#[inline(always)]
fn eval_kb(gamma: f32, beta: f32, mean: f32, var: f32, eps: f32) -> (f32, f32) {
    let k = gamma / (var + eps).sqrt();
    (k, beta - mean * k)
}

/// Eval mode as a per-channel affine map: `scale = gamma / sqrt(running_var + eps)` and
/// `shift = beta - running_mean * scale`, exactly as [`batch_norm_eval`] applies them, for a
/// convolution to apply as it stores its output ([`crate::conv::Epilogue`]).
pub fn eval_affine(
    gamma: &[f32],
    beta: &[f32],
    running_mean: &[f32],
    running_var: &[f32],
    eps: f32,
    scale: &mut [f32],
    shift: &mut [f32],
) -> Result<()> {
    let c = gamma.len();
    for (name, l) in [
        ("beta", beta.len()),
        ("running_mean", running_mean.len()),
        ("running_var", running_var.len()),
        ("scale", scale.len()),
        ("shift", shift.len()),
    ] {
        ensure(l == c, "eval_affine", || {
            format!("{name} has {l} values, gamma has {c}")
        })?;
    }
    for ci in 0..c {
        (scale[ci], shift[ci]) =
            eval_kb(gamma[ci], beta[ci], running_mean[ci], running_var[ci], eps);
    }
    Ok(())
}

/// Runs `f` with two zeroed f64 buffers of `len` values: on the stack for the usual channel
/// counts, so that the per-frame path does not allocate.
fn with_sums<R>(len: usize, f: impl FnOnce(&mut [f64], &mut [f64]) -> R) -> R {
    const STACK: usize = 512;
    if len <= STACK {
        let (mut a, mut b) = ([0f64; STACK], [0f64; STACK]);
        f(&mut a[..len], &mut b[..len])
    } else {
        f(&mut vec![0.0; len], &mut vec![0.0; len])
    }
}

fn check(
    op: &'static str,
    shape: Shape,
    len: usize,
    params: &[(&str, usize)],
) -> Result<(usize, usize, usize)> {
    let (n, c, s) = shape.ncs(op)?;
    ensure(len == n * c * s, op, || {
        format!("buffer has {len} values, shape {shape} wants {}", n * c * s)
    })?;
    for (name, l) in params {
        ensure(*l == c, op, || {
            format!("{name} has {l} values, the input has {c} channels")
        })?;
    }
    Ok((n, c, s))
}

/// Eval mode: `y = (x - running_mean) / sqrt(running_var + eps) * gamma + beta`, followed by
/// LeakyReLU of slope `act` when given (one pass for the layer's tail).
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_eval(
    x: &[f32],
    shape: Shape,
    gamma: &[f32],
    beta: &[f32],
    running_mean: &[f32],
    running_var: &[f32],
    eps: f32,
    act: Option<f32>,
    y: &mut [f32],
) -> Result<()> {
    let (c, s, kb) = eval_scale(
        "batch_norm_eval",
        shape,
        x.len(),
        gamma,
        beta,
        running_mean,
        running_var,
        eps,
    )?;
    ensure(y.len() == x.len(), "batch_norm_eval", || {
        "output length differs from input".into()
    })?;
    affine(Some(x), y, c, s, act, kb);
    Ok(())
}

/// Eval-mode BatchNorm then, with `slope`, LeakyReLU, in place in one pass: the inference
/// path's fused layer tail.
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_eval_act_inplace(
    y: &mut [f32],
    shape: Shape,
    gamma: &[f32],
    beta: &[f32],
    running_mean: &[f32],
    running_var: &[f32],
    eps: f32,
    slope: Option<f32>,
) -> Result<()> {
    let (c, s, kb) = eval_scale(
        "batch_norm_eval_act_inplace",
        shape,
        y.len(),
        gamma,
        beta,
        running_mean,
        running_var,
        eps,
    )?;
    affine(None, y, c, s, slope, kb);
    Ok(())
}

/// Training mode: normalises with the batch statistics (then LeakyReLU of slope `act` when
/// given), updates the running statistics in place and writes, for the backward, the batch mean
/// and `1 / sqrt(biased variance + eps)` per channel into `saved_mean` and `saved_invstd`.
/// Errors when a channel has a single value.
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_train(
    x: &[f32],
    shape: Shape,
    gamma: &[f32],
    beta: &[f32],
    running_mean: &mut [f32],
    running_var: &mut [f32],
    eps: f32,
    momentum: f32,
    act: Option<f32>,
    y: &mut [f32],
    saved_mean: &mut [f32],
    saved_invstd: &mut [f32],
) -> Result<()> {
    const OP: &str = "batch_norm_train";
    let lens = [
        ("gamma", gamma.len()),
        ("beta", beta.len()),
        ("running_mean", running_mean.len()),
        ("running_var", running_var.len()),
        ("saved_mean", saved_mean.len()),
        ("saved_invstd", saved_invstd.len()),
    ];
    let (n, c, s) = check(OP, shape, x.len(), &lens)?;
    ensure(y.len() == x.len(), OP, || {
        "output length differs from input".into()
    })?;
    let m = n * s;
    if m < 2 {
        return Err(TensorError::SingleValueChannel(m, shape));
    }
    let plane = |ni: usize, ci: usize| &x[(ni * c + ci) * s..(ni * c + ci + 1) * s];
    with_sums(c, |mean, var| {
        per_channel(c, x.len(), mean, |ci| {
            (0..n)
                .map(|ni| chunked_sum(plane(ni, ci), |v| v))
                .sum::<f64>()
                / m as f64
        });
        per_channel(c, x.len(), var, |ci| {
            let mu = mean[ci] as f32;
            (0..n)
                .map(|ni| chunked_sum(plane(ni, ci), |v| (v - mu) * (v - mu)))
                .sum::<f64>()
                / m as f64
        });
        for ci in 0..c {
            saved_mean[ci] = mean[ci] as f32;
            saved_invstd[ci] = (1.0 / (var[ci] + eps as f64).sqrt()) as f32;
            running_mean[ci] = (1.0 - momentum) * running_mean[ci] + momentum * mean[ci] as f32;
            let unbiased = var[ci] * m as f64 / (m - 1) as f64;
            running_var[ci] = (1.0 - momentum) * running_var[ci] + momentum * unbiased as f32;
        }
    });
    let (mu, is) = (&*saved_mean, &*saved_invstd);
    affine(Some(x), y, c, s, act, |ci| {
        let k = gamma[ci] * is[ci];
        (k, beta[ci] - mu[ci] * k)
    });
    Ok(())
}

/// Calls `f(offset, g)` over one plane in chunks of [`GRAD_CHUNK`], with `g` the gradient of
/// the BatchNorm output: `dy`, or `dy` through LeakyReLU when `act` gives its slope and output.
/// Chunks keep the loops that use `g` plain zips that vectorise.
#[inline(always)]
fn grad_chunks(dy: &[f32], act: Option<(f32, &[f32])>, mut f: impl FnMut(usize, &[f32])) {
    let mut buf = [0f32; GRAD_CHUNK];
    for (k, d) in dy.chunks(GRAD_CHUNK).enumerate() {
        let off = k * GRAD_CHUNK;
        match act {
            Some((a, y)) => {
                let g = &mut buf[..d.len()];
                for ((o, &dv), &yv) in g.iter_mut().zip(d).zip(&y[off..off + d.len()]) {
                    *o = if yv > 0.0 { dv } else { a * dv };
                }
                f(off, g);
            }
            None => f(off, d),
        }
    }
}

const GRAD_CHUNK: usize = 256;

/// `sum f(x)`: f32 in 16 independent lanes within chunks of [`GRAD_CHUNK`] (so it vectorises),
/// f64 across chunks (so long planes stay accurate).
fn chunked_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f64 {
    const L: usize = 16;
    x.chunks(GRAD_CHUNK)
        .map(|c| {
            let mut acc = [0f32; L];
            let it = c.chunks_exact(L);
            let rest: f32 = it.remainder().iter().map(|&v| f(v)).sum();
            for xs in it {
                for l in 0..L {
                    acc[l] += f(xs[l]);
                }
            }
            (acc.iter().sum::<f32>() + rest) as f64
        })
        .sum()
}

crate::multiversion! {
/// `(sum g, sum g * (x - mu) * is)` with 16 independent lanes, so the reduction vectorises
/// (a single running sum would serialise on the add latency).
fn lane_sums(g: &[f32], x: &[f32], mu: f32, is: f32) -> (f32, f32) {
    const L: usize = 16;
    let (mut a, mut b) = ([0f32; L], [0f32; L]);
    let (gc, xc) = (g.chunks_exact(L), x.chunks_exact(L));
    let (gr, xr) = (gc.remainder(), xc.remainder());
    for (gs, xs) in gc.zip(xc) {
        for l in 0..L {
            a[l] += gs[l];
            b[l] += gs[l] * ((xs[l] - mu) * is);
        }
    }
    let (mut sa, mut sb) = (a.iter().sum::<f32>(), b.iter().sum::<f32>());
    for (&gv, &v) in gr.iter().zip(xr) {
        sa += gv;
        sb += gv * ((v - mu) * is);
    }
    (sa, sb)
}
}

/// `d = k g`, or `d += k g` unless `store`: eval mode's input gradient of a chunk.
#[inline(always)]
fn put_scaled(d: &mut [f32], g: &[f32], k: f32, store: bool) {
    let pairs = d.iter_mut().zip(g);
    match store {
        true => pairs.for_each(|(o, &gv)| *o = k * gv),
        false => pairs.for_each(|(o, &gv)| *o += k * gv),
    }
}

/// Gradients of either mode. `mean` and `invstd` are the ones the forward normalised with (the
/// saved batch statistics in training mode; the running ones, `1/sqrt(var+eps)`, in eval mode).
/// With `act = Some((slope, y))` the forward ended in LeakyReLU with output `y`, and `dy` is the
/// gradient of `y` (the sign of `y` is the sign of the BatchNorm output). Each of `dx`,
/// `dgamma`, `dbeta` that is given is added to (`dx = Some((dx, true))` is overwritten
/// instead, its old values never read: a gradient's first writer); skipped ones cost nothing.
#[allow(clippy::too_many_arguments)]
pub fn batch_norm_backward(
    x: &[f32],
    dy: &[f32],
    shape: Shape,
    gamma: &[f32],
    mean: &[f32],
    invstd: &[f32],
    training: bool,
    act: Option<(f32, &[f32])>,
    dx: Option<(&mut [f32], bool)>,
    dgamma: Option<&mut [f32]>,
    dbeta: Option<&mut [f32]>,
) -> Result<()> {
    const OP: &str = "batch_norm_backward";
    // With `store`, dx's old contents are never read: overwritten, not added to.
    let (mut dx, store) = match dx {
        Some((d, store)) => (Some(d), store),
        None => (None, false),
    };
    let lens = [
        ("gamma", gamma.len()),
        ("mean", mean.len()),
        ("invstd", invstd.len()),
    ];
    let (n, c, s) = check(OP, shape, x.len(), &lens)?;
    ensure(dy.len() == x.len(), OP, || {
        "output gradient length differs from input".into()
    })?;
    if let Some((_, y)) = act {
        ensure(y.len() == x.len(), OP, || {
            "activation output length differs from input".into()
        })?;
    }
    let m = (n * s) as f64;
    let need_sums = dgamma.is_some() || dbeta.is_some() || (training && dx.is_some());
    if let Some(d) = &dx {
        ensure(d.len() == x.len(), OP, || "input gradient length".into())?;
    }
    // In eval mode the input gradient needs none of the sums: it is added in their pass, each
    // chunk while it is in cache, instead of in a second pass over dy and y.
    let eval_dx = match (&mut dx, training, need_sums) {
        (Some(d), false, true) => Some(SyncPtr(d.as_mut_ptr())),
        _ => None,
    };
    with_sums(c, |sdy, sdyx| {
        // sum(g) and sum(g * xhat) per channel, in one pass over the channel's planes.
        if need_sums {
            let sums = |ci: usize| {
                let (mu, is) = (mean[ci], invstd[ci]);
                let k = gamma[ci] * invstd[ci];
                let (mut a, mut b) = (0f64, 0f64);
                for ni in 0..n {
                    let r = (ni * c + ci) * s..(ni * c + ci + 1) * s;
                    let (xp, yp) = (&x[r.clone()], act.map(|(sl, y)| (sl, &y[r.clone()])));
                    let start = r.start;
                    // f32 lanes within a chunk, f64 across chunks: accurate and vectorised.
                    grad_chunks(&dy[r], yp, |off, g| {
                        let (sa, sb) = lane_sums(g, &xp[off..off + g.len()], mu, is);
                        a += sa as f64;
                        b += sb as f64;
                        if let Some(p) = &eval_dx {
                            // SAFETY: this channel's task alone touches its planes of dx,
                            // whose length was checked against x's.
                            let d = unsafe {
                                std::slice::from_raw_parts_mut(p.get().add(start + off), g.len())
                            };
                            put_scaled(d, g, k, store);
                        }
                    });
                }
                (a, b)
            };
            if x.len() >= PAR_MIN {
                let (pa, pb) = (SyncPtr(sdy.as_mut_ptr()), SyncPtr(sdyx.as_mut_ptr()));
                for_each_task(c, |ci| {
                    let v = sums(ci);
                    // SAFETY: task ci alone writes element ci of each, both `c` long.
                    unsafe { (*pa.get().add(ci), *pb.get().add(ci)) = v };
                });
            } else {
                for ci in 0..c {
                    (sdy[ci], sdyx[ci]) = sums(ci);
                }
            }
        }
        if let Some(dg) = dgamma {
            ensure(dg.len() == c, OP, || "gamma gradient length".into())?;
            dg.iter_mut()
                .zip(sdyx.iter())
                .for_each(|(d, v)| *d += *v as f32);
        }
        if let Some(db) = dbeta {
            ensure(db.len() == c, OP, || "beta gradient length".into())?;
            db.iter_mut()
                .zip(sdy.iter())
                .for_each(|(d, v)| *d += *v as f32);
        }
        let Some(dx) = dx.filter(|_| eval_dx.is_none()) else {
            return Ok(());
        };
        let (sdy, sdyx) = (&*sdy, &*sdyx);
        let body = |i: usize, dxp: &mut [f32]| {
            let ci = i % c;
            let k = gamma[ci] * invstd[ci];
            let r = i * s..(i + 1) * s;
            let (xp, yp) = (&x[r.clone()], act.map(|(sl, y)| (sl, &y[r.clone()])));
            let (mdy, mdyx) = ((sdy[ci] / m) as f32, (sdyx[ci] / m) as f32);
            let (mu, is) = (mean[ci], invstd[ci]);
            grad_chunks(&dy[r], yp, |off, g| {
                let d = &mut dxp[off..off + g.len()];
                let xs = &xp[off..off + g.len()];
                let train = |gv: f32, v: f32| k * (gv - mdy - (v - mu) * is * mdyx);
                let pairs = d.iter_mut().zip(g);
                match (training, store) {
                    (true, true) => pairs.zip(xs).for_each(|((o, &gv), &v)| *o = train(gv, v)),
                    (true, false) => pairs.zip(xs).for_each(|((o, &gv), &v)| *o += train(gv, v)),
                    (false, _) => put_scaled(d, g, k, store),
                }
            });
        };
        if x.len() >= PAR_MIN {
            for_each_chunk_mut(dx, s, body);
        } else {
            dx.chunks_exact_mut(s)
                .enumerate()
                .for_each(|(i, p)| body(i, p));
        }
        Ok(())
    })
}
