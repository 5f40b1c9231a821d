//! Moving values without arithmetic: channel concatenation and the transpose of the last two
//! dimensions (the IMU window `[N, 11, 6]` to Conv1d's `[N, 6, 11]`).

use crate::error::ensure;
use crate::Result;

/// `y [N, Ca + Cb, S]` = `a [N, Ca, S]` then `b [N, Cb, S]` on the channel axis.
pub fn concat_channels(
    a: &[f32],
    ca: usize,
    b: &[f32],
    cb: usize,
    n: usize,
    s: usize,
    y: &mut [f32],
) -> Result<()> {
    ensure(
        a.len() == n * ca * s && b.len() == n * cb * s && y.len() == n * (ca + cb) * s,
        "concat_channels",
        || {
            format!(
                "lengths {}, {}, {} do not fit [{n}, {ca}|{cb}, {s}]",
                a.len(),
                b.len(),
                y.len()
            )
        },
    )?;
    for ((row, pa), pb) in y
        .chunks_exact_mut((ca + cb) * s)
        .zip(a.chunks_exact(ca * s))
        .zip(b.chunks_exact(cb * s))
    {
        row[..ca * s].copy_from_slice(pa);
        row[ca * s..].copy_from_slice(pb);
    }
    Ok(())
}

/// The backward of [`concat_channels`]: adds the parts of `dy` into `da` and/or `db`.
pub fn concat_channels_backward(
    dy: &[f32],
    ca: usize,
    cb: usize,
    n: usize,
    s: usize,
    da: Option<&mut [f32]>,
    db: Option<&mut [f32]>,
) -> Result<()> {
    ensure(
        dy.len() == n * (ca + cb) * s,
        "concat_channels_backward",
        || format!("{} values for [{n}, {ca}+{cb}, {s}]", dy.len()),
    )?;
    let w = (ca + cb) * s;
    if let Some(da) = da {
        ensure(da.len() == n * ca * s, "concat_channels_backward", || {
            "first gradient length".into()
        })?;
        for (d, row) in da.chunks_exact_mut(ca * s).zip(dy.chunks_exact(w)) {
            d.iter_mut().zip(&row[..ca * s]).for_each(|(o, g)| *o += g);
        }
    }
    if let Some(db) = db {
        ensure(db.len() == n * cb * s, "concat_channels_backward", || {
            "second gradient length".into()
        })?;
        for (d, row) in db.chunks_exact_mut(cb * s).zip(dy.chunks_exact(w)) {
            d.iter_mut().zip(&row[ca * s..]).for_each(|(o, g)| *o += g);
        }
    }
    Ok(())
}

/// `y [N, C, R] = x [N, R, C]` transposed per batch item; with `add`, `y +=` instead.
pub fn transpose_last2(
    x: &[f32],
    n: usize,
    r: usize,
    c: usize,
    y: &mut [f32],
    add: bool,
) -> Result<()> {
    ensure(
        x.len() == n * r * c && y.len() == x.len(),
        "transpose_last2",
        || format!("lengths {} and {} for [{n}, {r}, {c}]", x.len(), y.len()),
    )?;
    for (xs, ys) in x.chunks_exact(r * c).zip(y.chunks_exact_mut(r * c)) {
        for i in 0..r {
            for j in 0..c {
                let v = xs[i * c + j];
                let o = &mut ys[j * r + i];
                *o = if add { *o + v } else { v };
            }
        }
    }
    Ok(())
}
