//! The forward of convolutions with few output channels (UL-VIO's conv1 and conv2: Cout 8
//! and 16), computed directly instead of through im2col.
//!
//! With Cout = 8, im2col writes `Cin * kh * kw` column values for every 8 multiply-adds: the
//! copy, not the arithmetic, sets the pace. Here each band of input rows is copied once into a
//! zero-padded slab split by column phase (`ix mod stride`), so that the input values any tap
//! needs for 8 consecutive output columns are 8 consecutive floats. A block of 8 output
//! channels x 8 columns then lives in registers across all taps: one load feeds 8 FMAs.

use crate::conv::{Conv2dGeom, Epilogue};
use crate::scratch::{Scratch, SyncPtr};

/// Whether [`crate::conv::conv2d_forward`] takes this path: for few output channels, where
/// im2col would write `K` values per 8 multiply-adds. (Tried for the strided layers with
/// rows of 64+ outputs too: conv3 gained ~10 % at 256 x 512, but the whole inference at
/// 376 x 1241, where conv3 and conv4 took it, was ~20 % slower.)
pub(crate) fn takes(g: &Conv2dGeom) -> bool {
    g.cout <= 16
}

/// Output channels of a register block.
const LANES: usize = 8;
/// Output columns of a register block at most (16 with AVX-512, else 8).
const COLS: usize = 16;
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
        let want = SLAB_FLOATS.saturating_sub(fixed) / per_out_row;
        let band_rows = crate::conv::balanced_rows(g.oh, want, 1);
        Layout { wq, band_rows }
    }

    fn slab_rows(&self, g: &Conv2dGeom, rows: usize) -> usize {
        (rows - 1) * g.sh + g.kh
    }
}

/// Copies input rows `iy0 ..` (padded coordinates) of `x [Cin, H, W]` into
/// `slab[ci][r][phase][j] = x[ci][iy0 + r - ph][j * sw + phase - pw]` (zero outside).
fn fill_slab(g: &Conv2dGeom, lay: &Layout, x: &[f32], iy0: usize, rows: usize, slab: &mut [f32]) {
    let span = g.sw * lay.wq;
    for ci in 0..g.cin {
        for r in 0..rows {
            let dst = &mut slab[(ci * rows + r) * span..][..span];
            match (iy0 + r).checked_sub(g.ph).filter(|&iy| iy < g.h) {
                Some(iy) => split_row(&x[(ci * g.h + iy) * g.w..][..g.w], g.sw, g.pw, lay.wq, dst),
                None => dst.fill(0.0),
            }
        }
    }
}

/// `dst[q * wq + j] = src[j * sw + q - pw]` (zero outside `src`): one input row, zero-padded
/// and split into its `sw` column phases.
fn split_row(src: &[f32], sw: usize, pw: usize, wq: usize, dst: &mut [f32]) {
    let w = src.len();
    let at = |ix: usize| {
        if ix >= pw && ix - pw < w {
            src[ix - pw]
        } else {
            0.0
        }
    };
    // Interior columns j, where every phase reads inside `src`: a plain deinterleave.
    let lo = pw.div_ceil(sw).min(wq);
    let hi = ((w + pw) / sw).clamp(lo, wq);
    for j in (0..lo).chain(hi..wq) {
        for q in 0..sw {
            dst[q * wq + j] = at(j * sw + q);
        }
    }
    if lo < hi {
        let chunks = src[lo * sw - pw..].chunks_exact(sw);
        if sw == 2 {
            let (even, odd) = dst.split_at_mut(wq);
            for ((e, o), c) in even[lo..hi].iter_mut().zip(&mut odd[lo..hi]).zip(chunks) {
                (*e, *o) = (c[0], c[1]);
            }
        } else {
            for (j, c) in (lo..hi).zip(chunks) {
                for (q, &v) in c.iter().enumerate() {
                    dst[q * wq + j] = v;
                }
            }
        }
    }
}

/// `y = conv(x, w)` for the geometries [`takes`] picks; lengths were checked by the caller.
pub(crate) fn thin_forward(
    g: &Conv2dGeom,
    x: &[f32],
    w: &[f32],
    y: &mut [f32],
    scratch: &mut Scratch,
    ep: Option<&Epilogue>,
) {
    let lay = Layout::new(g);
    let (k, ohw) = (g.k(), g.oh * g.ow);
    let bands = g.oh.div_ceil(lay.band_rows);
    let slab_len = g.cin * lay.slab_rows(g, lay.band_rows) * g.sw * lay.wq;
    let blocks = g.cout.div_ceil(LANES);
    let yp = SyncPtr(y.as_mut_ptr());
    // Weights as [block][tap][8 channels], zero past Cout: one contiguous row per tap. Built
    // once per call and shared by the workers (taken out of the scratch meanwhile).
    let mut wt = std::mem::take(&mut scratch.shared);
    wt.clear();
    wt.resize(blocks * k * LANES, 0.0);
    for (co, wc) in w.chunks_exact(k).enumerate() {
        let (blk, c) = (co / LANES, co % LANES);
        for (tap, &v) in wc.iter().enumerate() {
            wt[(blk * k + tap) * LANES + c] = v;
        }
    }
    let wt_ref = &wt;
    scratch.run_dynamic(g.n * bands, slab_len, 0, |t, buf| {
        let wt = wt_ref;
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
        let wide = wide();
        for oy in oy0..oy1 {
            for blk in 0..blocks {
                let wb = &wt[blk * k * LANES..][..k * LANES];
                let co0 = blk * LANES;
                let nco = (g.cout - co0).min(LANES);
                let row0 = (oy - oy0) * g.sh * g.sw * lay.wq;
                let mut ox0 = 0;
                while ox0 < g.ow {
                    // The widest block that fits: 16 columns with AVX-512, 8 with AVX2.
                    let rest = g.ow - ox0;
                    let width = match rest {
                        COLS.. if wide => COLS,
                        LANES.. => LANES,
                        _ => rest,
                    };
                    let xs = &slab[row0 + ox0..];
                    if width == COLS && nco == LANES {
                        // SAFETY: as below; the block's 8 output rows of 16 floats lie in
                        // rows co0.. of this task's band, which no other task writes.
                        unsafe {
                            let dst = yp.get().add((ni * g.cout + co0) * ohw + oy * g.ow + ox0);
                            block_16_store(offs, xs, wb, dst, ohw, ep, co0);
                        }
                        ox0 += width;
                        continue;
                    }
                    let mut acc = [[0f32; COLS]; LANES];
                    // SAFETY: every tap reads `width` floats at a column below
                    // ow + (kw - 1) / sw = wq, and the feature was detected.
                    match width {
                        COLS => unsafe { block_16(offs, xs, wb, &mut acc) },
                        LANES => unsafe { block_8(offs, xs, wb, &mut acc) },
                        _ => block_scalar(offs, xs, wb, width, &mut acc),
                    }
                    for (c, a) in acc.iter_mut().enumerate().take(nco) {
                        if let Some(ep) = ep {
                            ep.apply(co0 + c, &mut a[..width]);
                        }
                        // SAFETY: task (ni, b) alone writes output rows oy0..oy1 of image ni.
                        unsafe {
                            let dst = yp
                                .get()
                                .add((ni * g.cout + co0 + c) * ohw + oy * g.ow + ox0);
                            // Constant lengths for the full blocks, so the copy is two
                            // vector moves instead of a call to memcpy.
                            match width {
                                COLS => std::ptr::copy_nonoverlapping(a.as_ptr(), dst, COLS),
                                LANES => std::ptr::copy_nonoverlapping(a.as_ptr(), dst, LANES),
                                _ => std::ptr::copy_nonoverlapping(a.as_ptr(), dst, width),
                            }
                        }
                    }
                    ox0 += width;
                }
            }
        }
    });
    scratch.shared = wt;
}

/// Whether the 16-column AVX-512 block can run here.
fn wide() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The sums of one 8-channel x 16-column block over every tap,
/// `a[c][l] = sum_t w[t][c] x[off_t + l]`, in AVX-512 registers: one load feeds 8 FMAs of
/// 16 lanes.
///
/// # Safety
/// AVX-512F must be available; `x` must hold 16 floats at every offset in `offs`, `w` 8 per tap.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn taps_16(offs: &[usize], x: &[f32], w: &[f32]) -> [std::arch::x86_64::__m512; LANES] {
    use std::arch::x86_64::*;
    let (xp, wp) = (x.as_ptr(), w.as_ptr());
    let mut a = [_mm512_setzero_ps(); LANES];
    for (t, &off) in offs.iter().enumerate() {
        let xv = _mm512_loadu_ps(xp.add(off));
        let wt = wp.add(t * LANES);
        for (c, ac) in a.iter_mut().enumerate() {
            *ac = _mm512_fmadd_ps(_mm512_set1_ps(*wt.add(c)), xv, *ac);
        }
    }
    a
}

/// [`taps_16`] into `acc`.
///
/// # Safety
/// As [`taps_16`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn block_16(offs: &[usize], x: &[f32], w: &[f32], acc: &mut [[f32; COLS]; LANES]) {
    use std::arch::x86_64::*;
    for (c, ac) in taps_16(offs, x, w).iter().enumerate() {
        _mm512_storeu_ps(acc[c].as_mut_ptr(), *ac);
    }
}

/// [`taps_16`] with the epilogue of channels `co0..co0 + 8` applied in registers (the same
/// operations, in the same order, as [`Epilogue::apply`]), stored straight to
/// `dst + c * stride`: no round trip through a buffer.
///
/// # Safety
/// As [`taps_16`]; `dst + c * stride` must be valid for 16 floats for each `c < 8`, and `ep`
/// must hold channels up to `co0 + 8`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn block_16_store(
    offs: &[usize],
    x: &[f32],
    w: &[f32],
    dst: *mut f32,
    stride: usize,
    ep: Option<&Epilogue>,
    co0: usize,
) {
    use std::arch::x86_64::*;
    for (c, mut v) in taps_16(offs, x, w).into_iter().enumerate() {
        if let Some(ep) = ep {
            let k = _mm512_set1_ps(ep.scale[co0 + c]);
            v = _mm512_add_ps(_mm512_mul_ps(v, k), _mm512_set1_ps(ep.shift[co0 + c]));
            if let Some(a) = ep.slope {
                // v where v > 0, else a * v (NaN compares false and stays NaN).
                let pos = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(v, _mm512_setzero_ps());
                v = _mm512_mask_blend_ps(pos, _mm512_mul_ps(v, _mm512_set1_ps(a)), v);
            }
        }
        _mm512_storeu_ps(dst.add(c * stride), v);
    }
}

#[cfg(not(target_arch = "x86_64"))]
#[allow(clippy::too_many_arguments)]
unsafe fn block_16_store(
    offs: &[usize],
    x: &[f32],
    w: &[f32],
    dst: *mut f32,
    stride: usize,
    ep: Option<&Epilogue>,
    co0: usize,
) {
    let mut acc = [[0f32; COLS]; LANES];
    block_scalar(offs, x, w, COLS, &mut acc);
    for (c, a) in acc.iter_mut().enumerate() {
        if let Some(ep) = ep {
            ep.apply(co0 + c, a);
        }
        std::ptr::copy_nonoverlapping(a.as_ptr(), dst.add(c * stride), COLS);
    }
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn block_16(offs: &[usize], x: &[f32], w: &[f32], acc: &mut [[f32; COLS]; LANES]) {
    block_scalar(offs, x, w, COLS, acc)
}

/// The 8-column block in AVX2 registers (where AVX-512 is missing).
///
/// # Safety
/// `x` must hold 8 floats at every offset in `offs`, and `w` 8 per tap.
#[inline(always)]
unsafe fn block_8(offs: &[usize], x: &[f32], w: &[f32], acc: &mut [[f32; COLS]; LANES]) {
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

/// The same block for any width up to 16, in plain Rust (the last columns of a row, and
/// targets without AVX2).
fn block_scalar(
    offs: &[usize],
    x: &[f32],
    w: &[f32],
    width: usize,
    acc: &mut [[f32; COLS]; LANES],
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
