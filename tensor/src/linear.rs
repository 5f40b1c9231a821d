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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dropout::SplitMix64;

    #[test]
    fn one_row_and_batches_match_an_f64_reference() {
        let mut r = SplitMix64(5);
        for (n, fin, fout) in [
            (1, 378, 378),
            (1, 13, 5),
            (1, 7, 3),
            (3, 378, 20),
            (16, 9, 4),
        ] {
            let mut v = |len: usize| (0..len).map(|_| r.uniform() - 0.5).collect::<Vec<f32>>();
            let (x, w, b) = (v(n * fin), v(fout * fin), v(fout));
            let mut y = vec![f32::NAN; n * fout];
            linear_forward(&x, n, fin, &w, fout, Some(&b), &mut y).unwrap();
            for (i, yi) in y.chunks_exact(fout).enumerate() {
                for (o, &got) in yi.iter().enumerate() {
                    let want = b[o] as f64
                        + (0..fin)
                            .map(|j| x[i * fin + j] as f64 * w[o * fin + j] as f64)
                            .sum::<f64>();
                    // Rounding of a `fin`-term sum of products below 0.25 in size.
                    let tol = 1e-6 * (fin as f64).sqrt().max(1.0);
                    assert!(
                        (got as f64 - want).abs() < tol,
                        "{n}x{fin}->{fout} [{i},{o}]: {got} vs {want}"
                    );
                }
            }
            let mut nb = vec![f32::NAN; n * fout];
            linear_forward(&x, n, fin, &w, fout, None, &mut nb).unwrap();
            // The bias enters the sum first or last: the two round apart by the same bound.
            let tol = 2e-6 * (fin as f32).sqrt().max(1.0);
            for (a, (c, o)) in y.iter().zip(nb.iter().zip(b.iter().cycle())) {
                assert!((a - (c + o)).abs() < tol, "without bias: {c} + {o} vs {a}");
            }
        }
    }
}
