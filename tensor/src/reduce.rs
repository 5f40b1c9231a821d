//! Reductions over the spatial positions of `[N, C, S]`: global average pooling and the
//! per-channel mean and population standard deviation (the ddf's statistics).

use crate::error::ensure;
use crate::Result;

fn check(op: &'static str, x: usize, n: usize, c: usize, s: usize, out: usize) -> Result<()> {
    ensure(x == n * c * s && out == n * c && s > 0, op, || {
        format!("{x} values for [{n}, {c}, {s}] and {out} outputs for [{n}, {c}]")
    })
}

/// `y[n, c] = mean over S of x[n, c, :]`.
pub fn global_avg_pool(x: &[f32], n: usize, c: usize, s: usize, y: &mut [f32]) -> Result<()> {
    check("global_avg_pool", x.len(), n, c, s, y.len())?;
    for (o, p) in y.iter_mut().zip(x.chunks_exact(s)) {
        *o = (p.iter().map(|&v| v as f64).sum::<f64>() / s as f64) as f32;
    }
    Ok(())
}

/// `dx[n, c, :] += dy[n, c] / S`.
pub fn global_avg_pool_backward(
    dy: &[f32],
    n: usize,
    c: usize,
    s: usize,
    dx: &mut [f32],
) -> Result<()> {
    check("global_avg_pool_backward", dx.len(), n, c, s, dy.len())?;
    for (p, &g) in dx.chunks_exact_mut(s).zip(dy) {
        let g = g / s as f32;
        p.iter_mut().for_each(|v| *v += g);
    }
    Ok(())
}

/// Per `(n, c)`: the mean and the population (biased) standard deviation over S.
pub fn channel_mean_std(
    x: &[f32],
    n: usize,
    c: usize,
    s: usize,
    mean: &mut [f32],
    std: &mut [f32],
) -> Result<()> {
    check("channel_mean_std", x.len(), n, c, s, mean.len())?;
    check("channel_mean_std", x.len(), n, c, s, std.len())?;
    for ((p, m), sd) in x.chunks_exact(s).zip(mean.iter_mut()).zip(std.iter_mut()) {
        let mu = p.iter().map(|&v| v as f64).sum::<f64>() / s as f64;
        let var = p.iter().map(|&v| (v as f64 - mu).powi(2)).sum::<f64>() / s as f64;
        *m = mu as f32;
        *sd = var.sqrt() as f32;
    }
    Ok(())
}

/// `dx += dmean / S + dstd * (x - mean) / (S * std)` (nothing through a zero std).
#[allow(clippy::too_many_arguments)]
pub fn channel_mean_std_backward(
    x: &[f32],
    n: usize,
    c: usize,
    s: usize,
    mean: &[f32],
    std: &[f32],
    dmean: &[f32],
    dstd: &[f32],
    dx: &mut [f32],
) -> Result<()> {
    check("channel_mean_std_backward", x.len(), n, c, s, mean.len())?;
    ensure(
        dx.len() == x.len()
            && std.len() == mean.len()
            && dmean.len() == mean.len()
            && dstd.len() == mean.len(),
        "channel_mean_std_backward",
        || "buffer lengths differ".into(),
    )?;
    for (i, (d, p)) in dx.chunks_exact_mut(s).zip(x.chunks_exact(s)).enumerate() {
        let gm = dmean[i] / s as f32;
        let gs = if std[i] > 0.0 {
            dstd[i] / (s as f32 * std[i])
        } else {
            0.0
        };
        for (o, &v) in d.iter_mut().zip(p) {
            *o += gm + gs * (v - mean[i]);
        }
    }
    Ok(())
}
