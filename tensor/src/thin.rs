//! The forward of convolutions with few output channels (UL-VIO's conv1 and conv2: Cout 8
//! and 16), computed directly instead of through im2col.
//!
//! With Cout = 8, im2col writes `Cin * kh * kw` column values for every 8 multiply-adds: the
//! copy, not the arithmetic, sets the pace. Here each band of input rows is copied once into a
//! zero-padded slab split by column phase (`ix mod stride`), so that the input values any tap
//! needs for 8 consecutive output columns are 8 consecutive floats. A block of 8 output
//! channels x 8 columns then lives in registers across all taps: one load feeds 8 FMAs.

use crate::conv::Conv2dGeom;
use crate::scratch::{Scratch, SyncPtr};

/// Output channels up to which [`crate::conv::conv2d_forward`] takes this path.
pub(crate) const THIN_COUT: usize = 16;
const LANES: usize = 8;
/// Floats of slab a band aims at.
const SLAB_FLOATS: usize = 64 * 1024;

struct Layout {
    /// Floats per phase row: output columns plus the taps' reach.
    wq: usize,
    band_rows: usize,
}

impl Layout {
    fn new(g: &Conv2dGeom) -> Self {
        let wq = g.ow + (g.kw - 1) / g.sw;
        let per_out_row = g.cin * g.sh * g.sw * wq;
        let fixed = g.cin * g.kh * g.sw * wq;
        let band_rows = (SLAB_FLOATS.saturating_sub(fixed) / per_out_row).clamp(1, g.oh);
        Layout { wq, band_rows }
    }

    fn slab_rows(&self, g: &Conv2dGeom, rows: usize) -> usize {
        (rows - 1) * g.sh + g.kh
    }
}

/// Copies input rows `iy0 ..` (padded coordinates) of `x [Cin, H, W]` into
/// `slab[ci][r][phase][j] = x[ci][iy0 + r - ph][j * sw + phase - pw]` (zero outside).
fn fill_slab(g: &Conv2dGeom, lay: &Layout, x: &[f32], iy0: usize, rows: usize, slab: &mut [f32]) {
    let wq = lay.wq;
    for ci in 0..g.cin {
        for r in 0..rows {
            let iy = (iy0 + r).checked_sub(g.ph).filter(|&iy| iy < g.h);
            for q in 0..g.sw {
                let dst = &mut slab[((ci * rows + r) * g.sw + q) * wq..][..wq];
                let Some(iy) = iy else {
                    dst.fill(0.0);
                    continue;
                };
                let src = &x[(ci * g.h + iy) * g.w..][..g.w];
                // Column j reads ix = j * sw + q - pw: valid for j in [lo, hi).
                let lo = if q >= g.pw {
                    0
                } else {
                    (g.pw - q).div_ceil(g.sw)
                }
                .min(wq);
                let hi = if g.w + g.pw > q {
                    (g.w + g.pw - q).div_ceil(g.sw).min(wq)
                } else {
                    0
                }
                .max(lo);
                dst[..lo].fill(0.0);
                dst[hi..].fill(0.0);
                if lo < hi {
                    let start = lo * g.sw + q - g.pw;
                    for (o, &v) in dst[lo..hi]
                        .iter_mut()
                        .zip(src[start..].iter().step_by(g.sw))
                    {
                        *o = v;
                    }
                }
            }
        }
    }
}

/// `y = conv(x, w)` for `g.cout <= THIN_COUT`; lengths were checked by the caller.
pub(crate) fn thin_forward(
    g: &Conv2dGeom,
    x: &[f32],
    w: &[f32],
    y: &mut [f32],
    scratch: &mut Scratch,
) {
    let lay = Layout::new(g);
    let (k, ohw) = (g.k(), g.oh * g.ow);
    let bands = g.oh.div_ceil(lay.band_rows);
    let slab_len = g.cin * lay.slab_rows(g, lay.band_rows) * g.sw * lay.wq;
    let blocks = g.cout.div_ceil(LANES);
    let yp = SyncPtr(y.as_mut_ptr());
    scratch.run(g.n * bands, slab_len, blocks * k * LANES, |t, buf| {
        let (ni, b) = (t / bands, t % bands);
        let oy0 = b * lay.band_rows;
        let oy1 = (oy0 + lay.band_rows).min(g.oh);
        let rows = lay.slab_rows(g, oy1 - oy0);
        let slab = &mut buf.col[..g.cin * rows * g.sw * lay.wq];
        fill_slab(
            g,
            &lay,
            &x[ni * g.cin * g.h * g.w..][..g.cin * g.h * g.w],
            oy0 * g.sh,
            rows,
            slab,
        );
        // Weights as [block][tap][8 channels], zero past Cout: one contiguous row per tap.
        let wt = &mut buf.acc;
        for (i, v) in wt.iter_mut().enumerate() {
            let (blk, rest) = (i / (k * LANES), i % (k * LANES));
            let (tap, c) = (rest / LANES, rest % LANES);
            let co = blk * LANES + c;
            *v = if co < g.cout { w[co * k + tap] } else { 0.0 };
        }
        // Each tap's slab offset, computed once (the divisions by the stride stay out of the loop).
        buf.idx.clear();
        for ci in 0..g.cin {
            for ky in 0..g.kh {
                for kx in 0..g.kw {
                    buf.idx
                        .push(((ci * rows + ky) * g.sw + kx % g.sw) * lay.wq + kx / g.sw);
                }
            }
        }
        let offs = &buf.idx;
        for oy in oy0..oy1 {
            for blk in 0..blocks {
                let wb = &wt[blk * k * LANES..][..k * LANES];
                let co0 = blk * LANES;
                let nco = (g.cout - co0).min(LANES);
                let row0 = (oy - oy0) * g.sh * g.sw * lay.wq;
                let mut ox0 = 0;
                while ox0 < g.ow {
                    let width = (g.ow - ox0).min(LANES);
                    let mut acc = [[0f32; LANES]; LANES];
                    if width == LANES {
                        // SAFETY: every tap reads 8 floats at a column < ow + (kw - 1) / sw = wq.
                        unsafe { block_8x8(offs, &slab[row0 + ox0..], wb, &mut acc) };
                    } else {
                        block_scalar(offs, &slab[row0 + ox0..], wb, width, &mut acc);
                    }
                    for (c, a) in acc.iter().enumerate().take(nco) {
                        // SAFETY: task (ni, b) alone writes output rows oy0..oy1 of image ni.
                        unsafe {
                            let dst = yp
                                .get()
                                .add((ni * g.cout + co0 + c) * ohw + oy * g.ow + ox0);
                            std::ptr::copy_nonoverlapping(a.as_ptr(), dst, width);
                        }
                    }
                    ox0 += LANES;
                }
            }
        }
    });
}

/// One 8-channel x 8-column block, over every tap: `acc[c][l] = sum_t w[t][c] * x[off_t + l]`.
///
/// # Safety
/// `x` must hold 8 floats at every offset in `offs`, and `w` 8 per tap.
#[inline(always)]
unsafe fn block_8x8(offs: &[usize], x: &[f32], w: &[f32], acc: &mut [[f32; LANES]; LANES]) {
    #[cfg(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    ))]
    {
        use std::arch::x86_64::*;
        let (xp, wp) = (x.as_ptr(), w.as_ptr());
        let mut a = [_mm256_setzero_ps(); LANES];
        for (t, &off) in offs.iter().enumerate() {
            let xv = _mm256_loadu_ps(xp.add(off));
            let wt = wp.add(t * LANES);
            for (c, ac) in a.iter_mut().enumerate() {
                *ac = _mm256_fmadd_ps(_mm256_broadcast_ss(&*wt.add(c)), xv, *ac);
            }
        }
        for (c, ac) in a.iter().enumerate() {
            _mm256_storeu_ps(acc[c].as_mut_ptr(), *ac);
        }
    }
    #[cfg(not(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    )))]
    block_scalar(offs, x, w, LANES, acc);
}

/// The same block for any width up to 8, in plain Rust (the last columns of a row, and
/// targets without AVX2).
fn block_scalar(
    offs: &[usize],
    x: &[f32],
    w: &[f32],
    width: usize,
    acc: &mut [[f32; LANES]; LANES],
) {
    for (t, &off) in offs.iter().enumerate() {
        let xr = &x[off..][..width];
        for (a, &wc) in acc.iter_mut().zip(&w[t * LANES..][..LANES]) {
            for (o, &v) in a.iter_mut().zip(xr) {
                *o = wc.mul_add(v, *o);
            }
        }
    }
}
