//! Elementwise kernels: LeakyReLU, add, multiply, scale. Outputs are overwritten; the
//! `*_backward` kernels add into their gradient buffers.

use crate::error::ensure;
use crate::team::for_each_chunk_mut;
use crate::Result;

/// Below this many values a kernel stays on one thread; above, chunks of [`CHUNK`] go to the
/// pool (the batch-16 training activations run to millions of values).
const PAR_MIN: usize = 1 << 16;
const CHUNK: usize = 1 << 14;

/// `f(&mut y[i], x[i])` for every i, in parallel chunks when large.
fn map1(y: &mut [f32], x: &[f32], f: impl Fn(&mut f32, f32) + Sync + Send) {
    if y.len() >= PAR_MIN {
        for_each_chunk_mut(y, CHUNK, |i, ys| {
            let xs = &x[i * CHUNK..];
            ys.iter_mut().zip(xs).for_each(|(o, &v)| f(o, v))
        });
    } else {
        y.iter_mut().zip(x).for_each(|(o, &v)| f(o, v));
    }
}

/// `f(&mut y[i], a[i], b[i])` for every i, in parallel chunks when large.
fn map2(y: &mut [f32], a: &[f32], b: &[f32], f: impl Fn(&mut f32, f32, f32) + Sync + Send) {
    if y.len() >= PAR_MIN {
        for_each_chunk_mut(y, CHUNK, |i, ys| {
            let (as_, bs) = (&a[i * CHUNK..], &b[i * CHUNK..]);
            ys.iter_mut()
                .zip(as_.iter().zip(bs))
                .for_each(|(o, (&p, &q))| f(o, p, q))
        });
    } else {
        y.iter_mut()
            .zip(a.iter().zip(b))
            .for_each(|(o, (&p, &q))| f(o, p, q));
    }
}

fn same(op: &'static str, a: usize, b: usize) -> Result<()> {
    ensure(a == b, op, || format!("lengths differ: {a} and {b}"))
}

/// `y = 0`, in parallel chunks when large (a frame's gradients, zeroed before its backward).
pub(crate) fn zero(y: &mut [f32]) {
    if y.len() >= PAR_MIN {
        for_each_chunk_mut(y, CHUNK, |_, c| c.fill(0.0));
    } else {
        y.fill(0.0);
    }
}

/// `y = x if x > 0 else slope * x`.
pub fn leaky_relu(x: &[f32], slope: f32, y: &mut [f32]) -> Result<()> {
    same("leaky_relu", x.len(), y.len())?;
    map1(y, x, |o, v| *o = if v > 0.0 { v } else { slope * v });
    Ok(())
}

/// LeakyReLU in place.
pub fn leaky_relu_inplace(y: &mut [f32], slope: f32) {
    let f = |v: &mut f32| *v = if *v > 0.0 { *v } else { slope * *v };
    if y.len() >= PAR_MIN {
        for_each_chunk_mut(y, CHUNK, |_, c| c.iter_mut().for_each(f));
    } else {
        y.iter_mut().for_each(f);
    }
}

/// `dx += dy * (1 if x > 0 else slope)`.
pub fn leaky_relu_backward(x: &[f32], dy: &[f32], slope: f32, dx: &mut [f32]) -> Result<()> {
    same("leaky_relu_backward", x.len(), dy.len())?;
    same("leaky_relu_backward", x.len(), dx.len())?;
    map2(dx, dy, x, |d, g, v| {
        *d += if v > 0.0 { g } else { slope * g }
    });
    Ok(())
}

/// `y = a + b`.
pub fn add(a: &[f32], b: &[f32], y: &mut [f32]) -> Result<()> {
    same("add", a.len(), b.len())?;
    same("add", a.len(), y.len())?;
    map2(y, a, b, |o, p, q| *o = p + q);
    Ok(())
}

/// `y = a * b`.
pub fn mul(a: &[f32], b: &[f32], y: &mut [f32]) -> Result<()> {
    same("mul", a.len(), b.len())?;
    same("mul", a.len(), y.len())?;
    map2(y, a, b, |o, p, q| *o = p * q);
    Ok(())
}

/// `y += s * x` (axpy): the backward of add and scale.
pub fn add_scaled(x: &[f32], s: f32, y: &mut [f32]) -> Result<()> {
    same("add_scaled", x.len(), y.len())?;
    map1(y, x, |o, v| *o += s * v);
    Ok(())
}

/// `y += a * b`: the backward of mul.
pub fn add_product(a: &[f32], b: &[f32], y: &mut [f32]) -> Result<()> {
    same("add_product", a.len(), b.len())?;
    same("add_product", a.len(), y.len())?;
    map2(y, a, b, |o, p, q| *o += p * q);
    Ok(())
}

/// Adds `bias[c]` to every value of channel `c` of an `[N, C, S]` buffer.
pub fn add_channel_bias(y: &mut [f32], c: usize, s: usize, bias: &[f32]) -> Result<()> {
    ensure(
        bias.len() == c && y.len().is_multiple_of((c * s).max(1)),
        "add_channel_bias",
        || {
            format!(
                "bias of {} for {} values of {c} channels x {s}",
                bias.len(),
                y.len()
            )
        },
    )?;
    for (i, p) in y.chunks_exact_mut(s).enumerate() {
        let b = bias[i % c];
        p.iter_mut().for_each(|v| *v += b);
    }
    Ok(())
}

/// `db[c] += sum of dy over channel c`: the backward of [`add_channel_bias`].
pub fn channel_bias_backward(dy: &[f32], c: usize, s: usize, db: &mut [f32]) -> Result<()> {
    ensure(
        db.len() == c && dy.len().is_multiple_of((c * s).max(1)),
        "channel_bias_backward",
        || {
            format!(
                "bias gradient of {} for {} values of {c} channels x {s}",
                db.len(),
                dy.len()
            )
        },
    )?;
    for (i, p) in dy.chunks_exact(s).enumerate() {
        db[i % c] += p.iter().sum::<f32>();
    }
    Ok(())
}
