//! Fully connected layers: `y [N, out] = x [N, in] W^T + b`, `W [out, in]` as PyTorch stores it.

use crate::error::ensure;
use crate::gemm::{gemm, View};
use crate::Result;

fn check(op: &'static str, x: usize, n: usize, fin: usize, w: usize, fout: usize) -> Result<()> {
    ensure(x == n * fin, op, || {
        format!("input has {x} values, want {n} x {fin}")
    })?;
    ensure(w == fout * fin, op, || {
        format!("weight has {w} values, want {fout} x {fin}")
    })
}

/// `y = x W^T + b` (`y` overwritten).
pub fn linear_forward(
    x: &[f32],
    n: usize,
    fin: usize,
    w: &[f32],
    fout: usize,
    b: Option<&[f32]>,
    y: &mut [f32],
) -> Result<()> {
    const OP: &str = "linear";
    check(OP, x.len(), n, fin, w.len(), fout)?;
    ensure(y.len() == n * fout, OP, || {
        format!("output has {} values, want {n} x {fout}", y.len())
    })?;
    if let Some(b) = b {
        ensure(b.len() == fout, OP, || {
            format!("bias has {} values, want {fout}", b.len())
        })?;
        for row in y.chunks_exact_mut(fout) {
            row.copy_from_slice(b);
        }
    }
    gemm(
        y,
        fout,
        View::new(x, n, fin),
        false,
        View::new(w, fout, fin),
        true,
        b.is_some(),
    );
    Ok(())
}

/// `dx += dy W`.
pub fn linear_backward_input(
    dy: &[f32],
    n: usize,
    fout: usize,
    w: &[f32],
    fin: usize,
    dx: &mut [f32],
) -> Result<()> {
    const OP: &str = "linear_backward_input";
    check(OP, dx.len(), n, fin, w.len(), fout)?;
    ensure(dy.len() == n * fout, OP, || {
        format!("output gradient has {} values, want {n} x {fout}", dy.len())
    })?;
    gemm(
        dx,
        fin,
        View::new(dy, n, fout),
        false,
        View::new(w, fout, fin),
        false,
        true,
    );
    Ok(())
}

/// `dw += dy^T x` and `db += sum_n dy`.
pub fn linear_backward_params(
    dy: &[f32],
    x: &[f32],
    n: usize,
    fin: usize,
    fout: usize,
    dw: Option<&mut [f32]>,
    db: Option<&mut [f32]>,
) -> Result<()> {
    const OP: &str = "linear_backward_params";
    ensure(dy.len() == n * fout, OP, || {
        format!("output gradient has {} values, want {n} x {fout}", dy.len())
    })?;
    if let Some(dw) = dw {
        check(OP, x.len(), n, fin, dw.len(), fout)?;
        gemm(
            dw,
            fin,
            View::new(dy, n, fout),
            true,
            View::new(x, n, fin),
            false,
            true,
        );
    }
    if let Some(db) = db {
        ensure(db.len() == fout, OP, || {
            format!("bias gradient has {} values, want {fout}", db.len())
        })?;
        for row in dy.chunks_exact(fout) {
            for (d, g) in db.iter_mut().zip(row) {
                *d += g;
            }
        }
    }
    Ok(())
}
