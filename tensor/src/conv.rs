//! 2-D convolution (and 1-D, as height 1), NCHW, no bias: forward as im2col + GEMM (or, for
//! the shapes where that loses, directly: the crate's `thin` module), backward as GEMMs over
//! the same columns (dW = dY x Col^T; dX = col2im(W^T x dY)).
//!
//! Work is tiled into bands of output rows (a few hundred pixels a band) so that a band's
//! columns stay in cache; workers take contiguous runs of bands (see [`crate::scratch`]) and
//! each GEMM inside is single-threaded.

use crate::derived::{self, Form};
use crate::error::ensure;
use crate::gemm::{gemm, gemm_raw, View};
use crate::scratch::{Scratch, SyncPtr, WeightKey, WorkerBuf};
use crate::{Result, Shape};

/// Floats of im2col columns a band aims at (fits L2 with room for the output).
const BAND_FLOATS: usize = 64 * 1024;

/// Everything about one convolution's shapes, checked once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv2dGeom {
    /// Batch size N.
    pub n: usize,
    /// Input channels Cin.
    pub cin: usize,
    /// Input height H, in pixels (1 for a 1-D convolution).
    pub h: usize,
    /// Input width W, in pixels (the length L for a 1-D convolution).
    pub w: usize,
    /// Output channels Cout.
    pub cout: usize,
    /// Kernel height (1 for a 1-D convolution).
    pub kh: usize,
    /// Kernel width.
    pub kw: usize,
    /// Vertical stride, at least 1.
    pub sh: usize,
    /// Horizontal stride, at least 1.
    pub sw: usize,
    /// Zero padding added above and below the input, in rows.
    pub ph: usize,
    /// Zero padding added left and right of the input, in columns.
    pub pw: usize,
    /// Output height: `(h + 2 ph - kh) / sh + 1`.
    pub oh: usize,
    /// Output width: `(w + 2 pw - kw) / sw + 1`.
    pub ow: usize,
}

impl Conv2dGeom {
    /// Geometry of `x [N, Cin, H, W]` convolved with `w [Cout, Cin, kh, kw]`.
    pub fn new(x: Shape, w: Shape, stride: [usize; 2], pad: [usize; 2]) -> Result<Self> {
        const OP: &str = "conv2d";
        ensure(x.rank() == 4, OP, || {
            format!("input must be [N, C, H, W], got {x}")
        })?;
        ensure(w.rank() == 4, OP, || {
            format!("weight must be [Cout, Cin, kh, kw], got {w}")
        })?;
        let (xd, wd) = (x.dims(), w.dims());
        ensure(xd[1] == wd[1], OP, || {
            format!(
                "input {x} has {} channels, weight {w} wants {}",
                xd[1], wd[1]
            )
        })?;
        Self::build(OP, xd, wd, stride, pad)
    }

    /// Geometry of a 1-D convolution of `x [N, Cin, L]` with `w [Cout, Cin, k]`, as height 1.
    pub fn conv1d(x: Shape, w: Shape, stride: usize, pad: usize) -> Result<Self> {
        const OP: &str = "conv1d";
        ensure(x.rank() == 3, OP, || {
            format!("input must be [N, C, L], got {x}")
        })?;
        ensure(w.rank() == 3, OP, || {
            format!("weight must be [Cout, Cin, k], got {w}")
        })?;
        let (xd, wd) = (x.dims(), w.dims());
        ensure(xd[1] == wd[1], OP, || {
            format!(
                "input {x} has {} channels, weight {w} wants {}",
                xd[1], wd[1]
            )
        })?;
        Self::build(
            OP,
            &[xd[0], xd[1], 1, xd[2]],
            &[wd[0], wd[1], 1, wd[2]],
            [1, stride],
            [0, pad],
        )
    }

    fn build(
        op: &'static str,
        x: &[usize],
        w: &[usize],
        s: [usize; 2],
        p: [usize; 2],
    ) -> Result<Self> {
        let (n, cin, h, wi) = (x[0], x[1], x[2], x[3]);
        let (cout, kh, kw) = (w[0], w[2], w[3]);
        ensure(s[0] > 0 && s[1] > 0, op, || {
            "stride must be positive".into()
        })?;
        ensure(n > 0 && cin > 0 && cout > 0 && kh > 0 && kw > 0, op, || {
            format!("empty input {x:?} or weight {w:?}")
        })?;
        ensure(h + 2 * p[0] >= kh && wi + 2 * p[1] >= kw, op, || {
            format!("kernel {kh}x{kw} larger than padded input {h}x{wi} (padding {p:?})")
        })?;
        let oh = (h + 2 * p[0] - kh) / s[0] + 1;
        let ow = (wi + 2 * p[1] - kw) / s[1] + 1;
        Ok(Conv2dGeom {
            n,
            cin,
            h,
            w: wi,
            cout,
            kh,
            kw,
            sh: s[0],
            sw: s[1],
            ph: p[0],
            pw: p[1],
            oh,
            ow,
        })
    }

    /// Rows of the im2col matrix: `Cin * kh * kw`.
    pub fn k(&self) -> usize {
        self.cin * self.kh * self.kw
    }

    /// Multiply-accumulates of the forward pass.
    pub fn macs(&self) -> usize {
        self.n * self.cout * self.oh * self.ow * self.k()
    }

    /// `[N, Cout, OH, OW]`.
    pub fn out_shape(&self) -> Shape {
        Shape::from([self.n, self.cout, self.oh, self.ow])
    }

    /// Output rows per band: about [`BAND_FLOATS`] of columns, and tall enough that bands two
    /// apart never touch the same input rows (the backward scatters even bands, then odd ones).
    fn band_rows(&self) -> usize {
        let min = (self.kh.saturating_sub(self.sh)).div_ceil(self.sh).max(1);
        balanced_rows(self.oh, (BAND_FLOATS / self.k()) / self.ow, min)
    }

    fn bands(&self) -> usize {
        self.oh.div_ceil(self.band_rows())
    }

    /// The input rows `r0..r1` (inside the image) that output rows `oy0..oy1` reach.
    pub(crate) fn reach(&self, (oy0, oy1): (usize, usize)) -> (usize, usize) {
        let r0 = (oy0 * self.sh).saturating_sub(self.ph).min(self.h);
        let r1 = ((oy1 - 1) * self.sh + self.kh)
            .saturating_sub(self.ph)
            .min(self.h);
        (r0, r1.max(r0))
    }

    fn band(&self, b: usize) -> (usize, usize) {
        let r = self.band_rows();
        (b * r, ((b + 1) * r).min(self.oh))
    }

    /// The output columns `ox` whose input column `ox * sw + kx - pw` lies inside the image.
    #[inline]
    fn valid_cols(&self, kx: usize) -> (usize, usize) {
        let lo = if kx >= self.pw {
            0
        } else {
            (self.pw - kx).div_ceil(self.sw)
        };
        let last = self.w - 1 + self.pw;
        let hi = if last >= kx {
            ((last - kx) / self.sw + 1).min(self.ow)
        } else {
            0
        };
        (lo.min(self.ow), hi.max(lo.min(self.ow)))
    }

    /// The input row of output row `oy` and kernel row `ky`, if inside the image.
    #[inline]
    fn in_row(&self, oy: usize, ky: usize) -> Option<usize> {
        (oy * self.sh + ky)
            .checked_sub(self.ph)
            .filter(|&iy| iy < self.h)
    }
}

/// Rows per band for `total` rows: at most about `want` (at least `min`), picked so that the
/// static split over the workers (contiguous runs of bands) gives the busiest worker as few
/// rows as possible; among equals, the tallest bands (16 rows in bands of 3 leave one worker 9
/// rows and the other 7; bands of 2 give 8 and 8).
pub(crate) fn balanced_rows(total: usize, want: usize, min: usize) -> usize {
    let workers = rayon::current_num_threads().max(1);
    let total = total.max(1);
    let hi = want.max(min).min(total).max(1);
    let busiest = |rows: usize| {
        let bands = total.div_ceil(rows);
        (0..workers.min(bands))
            .map(|w| {
                (w * bands / workers..(w + 1) * bands / workers)
                    .map(|b| rows.min(total - b * rows))
                    .sum::<usize>()
            })
            .max()
            .unwrap_or(total)
    };
    // Bands shorter than half the wanted height cost more in GEMM calls than they save.
    let lo = min.max(hi / 2).max(1);
    (lo..=hi).rev().min_by_key(|&r| busiest(r)).unwrap_or(hi)
}

/// Parts to split the output channels into (at most `blocks` of them) when `spatial` tasks
/// cannot give each thread of the pool `per_thread` tasks: 1 when they can.
pub(crate) fn channel_parts(spatial: usize, blocks: usize, per_thread: usize) -> usize {
    let want = per_thread * rayon::current_num_threads();
    if spatial >= want {
        1
    } else {
        want.div_ceil(spatial.max(1)).min(blocks).max(1)
    }
}

crate::multiversion! {
/// Unfolds output rows `oy0..oy1` of one image `x [Cin, H, W]` into `col [K, P]`: row
/// `(ci, ky, kx)` holds, for each output pixel, the input value it multiplies. Copies row
/// segments; nothing is divided per element.
fn im2col(g: &Conv2dGeom, x: &[f32], oy0: usize, oy1: usize, col: &mut [f32]) {
    let (ow, p) = (g.ow, (oy1 - oy0) * g.ow);
    for ci in 0..g.cin {
        let plane = &x[ci * g.h * g.w..(ci + 1) * g.h * g.w];
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                let r = (ci * g.kh + ky) * g.kw + kx;
                let dst = &mut col[r * p..(r + 1) * p];
                let (lo, hi) = g.valid_cols(kx);
                for (seg, oy) in dst.chunks_exact_mut(ow).zip(oy0..oy1) {
                    let Some(iy) = g.in_row(oy, ky).filter(|_| lo < hi) else {
                        seg.fill(0.0);
                        continue;
                    };
                    let row = &plane[iy * g.w..(iy + 1) * g.w];
                    seg[..lo].fill(0.0);
                    seg[hi..].fill(0.0);
                    gather(&mut seg[lo..hi], &row[lo * g.sw + kx - g.pw..], g.sw);
                }
            }
        }
    }
}
}

crate::multiversion! {
/// [`im2col`] for strides above 1: the band's input rows are first split by column phase
/// into `slab` (zero-padded, as the thin forward's), where every column row is a contiguous
/// run, so each input value is deinterleaved once instead of once per kernel column.
fn im2col_phased(
    g: &Conv2dGeom,
    x: &[f32],
    oy0: usize,
    oy1: usize,
    slab: &mut [f32],
    col: &mut [f32],
) {
    let (ow, p) = (g.ow, (oy1 - oy0) * g.ow);
    let wq = g.ow + (g.kw - 1) / g.sw;
    let rows = (oy1 - oy0 - 1) * g.sh + g.kh;
    let slab = &mut slab[..g.cin * rows * g.sw * wq];
    crate::thin::fill_slab(g, wq, x, oy0 * g.sh, rows, slab);
    for ci in 0..g.cin {
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                let r = (ci * g.kh + ky) * g.kw + kx;
                let dst = &mut col[r * p..(r + 1) * p];
                for (j, seg) in dst.chunks_exact_mut(ow).enumerate() {
                    let base = ((ci * rows + j * g.sh + ky) * g.sw + kx % g.sw) * wq + kx / g.sw;
                    seg.copy_from_slice(&slab[base..base + ow]);
                }
            }
        }
    }
}
}

/// `dst[j] = src[j * stride]`. The common strides get loops of their own, with the stride a
/// constant, so that LLVM turns them into vector shuffles.
#[inline(always)]
fn gather(dst: &mut [f32], src: &[f32], stride: usize) {
    match stride {
        1 => dst.copy_from_slice(&src[..dst.len()]),
        2 => {
            // Fixed-size chunks: LLVM turns each into loads and a shuffle.
            let n = dst.len();
            let full = (n / 8).min(src.len() / 16);
            for (o, s) in dst[..8 * full]
                .chunks_exact_mut(8)
                .zip(src.chunks_exact(16))
            {
                for i in 0..8 {
                    o[i] = s[2 * i];
                }
            }
            for j in 8 * full..n {
                dst[j] = src[2 * j];
            }
        }
        _ => dst
            .iter_mut()
            .zip(src.iter().step_by(stride))
            .for_each(|(o, &v)| *o = v),
    }
}

crate::multiversion! {
/// The adjoint of [`im2col`] for stride 1: adds `col [K, P]` back into the image at
/// `dx [Cin, H, W]` (strided convolutions take [`col2im_add_phased`]).
///
/// # Safety
/// `dx` must point to a whole image gradient, and no other thread may touch the input rows
/// that output rows `oy0..oy1` reach, in any channel, meanwhile.
unsafe fn col2im_add(g: &Conv2dGeom, col: &[f32], oy0: usize, oy1: usize, dx: *mut f32) {
    debug_assert_eq!(g.sw, 1);
    let (ow, p) = (g.ow, (oy1 - oy0) * g.ow);
    // The input rows this band reaches: only they are borrowed.
    let (r0, r1) = g.reach((oy0, oy1));
    for ci in 0..g.cin {
        let rows = std::slice::from_raw_parts_mut(dx.add((ci * g.h + r0) * g.w), (r1 - r0) * g.w);
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                let r = (ci * g.kh + ky) * g.kw + kx;
                let src = &col[r * p..(r + 1) * p];
                let (lo, hi) = g.valid_cols(kx);
                for (seg, oy) in src.chunks_exact(ow).zip(oy0..oy1) {
                    let Some(iy) = g.in_row(oy, ky).filter(|_| lo < hi) else {
                        continue;
                    };
                    let row = &mut rows[(iy - r0) * g.w..(iy - r0 + 1) * g.w];
                    let dst = &mut row[lo + kx - g.pw..hi + kx - g.pw];
                    dst.iter_mut().zip(&seg[lo..hi]).for_each(|(o, &v)| *o += v);
                }
            }
        }
    }
}
}

crate::multiversion! {
/// [`col2im_add`] for strides above 1: the taps' contiguous rows are first summed into a
/// zero-padded slab split by column phase (`ix mod sw`, as the thin forward's slab), where
/// every add is unit-stride, and each slab row is then merged into `dx` once.
///
/// # Safety
/// As [`col2im_add`]; `slab` must hold `Cin * rows * sw * wq` floats (see [`phased_slab_len`]).
unsafe fn col2im_add_phased(
    g: &Conv2dGeom,
    col: &[f32],
    oy0: usize,
    oy1: usize,
    slab: &mut [f32],
    dx: *mut f32,
) {
    let (ow, p) = (g.ow, (oy1 - oy0) * g.ow);
    let wq = g.ow + (g.kw - 1) / g.sw;
    let rows = (oy1 - oy0 - 1) * g.sh + g.kh;
    let span = g.sw * wq;
    let phases = crate::thin::Phases::new(g, wq);
    let slab = &mut slab[..g.cin * rows * span];
    slab.fill(0.0);
    for ci in 0..g.cin {
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                let r = (ci * g.kh + ky) * g.kw + kx;
                let src = &col[r * p..(r + 1) * p];
                for (j, seg) in src.chunks_exact(ow).enumerate() {
                    let base = ((ci * rows + j * g.sh + ky) * g.sw + kx % g.sw) * wq + kx / g.sw;
                    slab[base..base + ow]
                        .iter_mut()
                        .zip(seg)
                        .for_each(|(o, &v)| *o += v);
                }
            }
        }
    }
    for ci in 0..g.cin {
        for r in 0..rows {
            let Some(iy) = (oy0 * g.sh + r).checked_sub(g.ph).filter(|&iy| iy < g.h) else {
                continue;
            };
            let row = std::slice::from_raw_parts_mut(dx.add((ci * g.h + iy) * g.w), g.w);
            phases.merge_add(&slab[(ci * rows + r) * span..][..span], row);
        }
    }
}
}

/// The slab floats [`col2im_add_phased`] needs for the tallest band.
fn phased_slab_len(g: &Conv2dGeom) -> usize {
    g.cin * ((g.band_rows() - 1) * g.sh + g.kh) * g.sw * (g.ow + (g.kw - 1) / g.sw)
}

fn check_len(op: &'static str, what: &str, got: usize, want: usize) -> Result<()> {
    ensure(got == want, op, || {
        format!("{what} has {got} values, the geometry wants {want}")
    })
}

/// What a forward convolution does to each output value of channel `c` as it stores it:
/// `act(v * scale[c] + shift[c])`, `act` LeakyReLU of slope `slope` when given. With
/// [`crate::batchnorm::eval_affine`]'s scale and shift this is eval-mode BatchNorm and the
/// activation after it, applied while the band is still in cache instead of in passes of
/// their own.
#[derive(Clone, Copy, Debug)]
pub struct Epilogue<'a> {
    /// Per-channel multiplier, `Cout` values.
    pub scale: &'a [f32],
    /// Per-channel offset added after `scale`, `Cout` values.
    pub shift: &'a [f32],
    /// Negative slope of the LeakyReLU applied last; `None` for no activation.
    pub slope: Option<f32>,
}

impl Epilogue<'_> {
    /// Applies channel `c`'s map to `v` in place.
    #[inline]
    pub(crate) fn apply(&self, c: usize, v: &mut [f32]) {
        crate::batchnorm::affine_act(None, v, self.scale[c], self.shift[c], self.slope);
    }

    /// Channel `c`'s map of `x` into `y`.
    #[inline]
    pub(crate) fn apply_from(&self, c: usize, x: &[f32], y: &mut [f32]) {
        crate::batchnorm::affine_act(Some(x), y, self.scale[c], self.shift[c], self.slope);
    }
}

/// `y [N, Cout, OH, OW] = conv(x [N, Cin, H, W], w [Cout, Cin, kh, kw])`; `y` is overwritten.
pub fn conv2d_forward(
    g: &Conv2dGeom,
    x: &[f32],
    w: &[f32],
    y: &mut [f32],
    scratch: &mut Scratch,
) -> Result<()> {
    forward(g, x, (w, None), (y, None), scratch, None)
}

/// [`conv2d_forward`] with a `key` naming `w`'s values: the direct kernel keeps its reordered
/// copy of them in `scratch` for the next call with the same key (as
/// [`conv2d_forward_fused`]'s), which a graph's forward, frame after frame on frozen weights,
/// would otherwise redo every call.
pub fn conv2d_forward_keyed(
    g: &Conv2dGeom,
    x: &[f32],
    (w, key): (&[f32], Option<WeightKey>),
    y: &mut [f32],
    scratch: &mut Scratch,
) -> Result<()> {
    forward(g, x, (w, key), (y, None), scratch, None)
}

/// [`conv2d_forward`] with `ep` applied to every output value as it is stored (eval-mode
/// BatchNorm and LeakyReLU fused into the convolution); `ep` needs `Cout` values of each.
/// With a `key` naming `w`'s values, the direct kernel keeps its reordered copy of them in
/// `scratch` for the next call with the same key (inference, frame after frame, on weights
/// that do not change).
pub fn conv2d_forward_fused(
    g: &Conv2dGeom,
    x: &[f32],
    (w, key): (&[f32], Option<WeightKey>),
    y: &mut [f32],
    scratch: &mut Scratch,
    ep: &Epilogue,
) -> Result<()> {
    check_len(
        "conv2d_forward_fused",
        "epilogue scale",
        ep.scale.len(),
        g.cout,
    )?;
    check_len(
        "conv2d_forward_fused",
        "epilogue shift",
        ep.shift.len(),
        g.cout,
    )?;
    forward(g, x, (w, key), (y, None), scratch, Some(ep))
}

/// [`conv2d_forward_fused`] that also stores the convolution's own output, before `ep`, into
/// `raw`: for a graph's forward, whose backward needs the BatchNorm's input beside the
/// activation. Both are written from registers in one pass, the same bits as
/// [`conv2d_forward_keyed`] into `raw` followed by eval-mode BatchNorm and LeakyReLU into `y`.
pub fn conv2d_forward_fused_raw(
    g: &Conv2dGeom,
    x: &[f32],
    (w, key): (&[f32], Option<WeightKey>),
    (raw, y): (&mut [f32], &mut [f32]),
    scratch: &mut Scratch,
    ep: &Epilogue,
) -> Result<()> {
    const OP: &str = "conv2d_forward_fused_raw";
    check_len(OP, "epilogue scale", ep.scale.len(), g.cout)?;
    check_len(OP, "epilogue shift", ep.shift.len(), g.cout)?;
    check_len(OP, "raw output", raw.len(), y.len())?;
    forward(g, x, (w, key), (y, Some(raw)), scratch, Some(ep))
}

/// Whether [`conv2d_chain_forward_fused`] can run `g1` then `g2`.
pub fn can_chain(g1: &Conv2dGeom, g2: &Conv2dGeom) -> bool {
    crate::thin::takes(g1)
        && crate::thin::takes(g2)
        && g2.n == g1.n
        && g2.cin == g1.cout
        && (g2.h, g2.w) == (g1.oh, g1.ow)
}

/// Two convolutions in a row, each with its epilogue: `y2 = conv2(conv1(x))` without
/// storing conv1's output, which each band of `y2` recomputes (with its halo) into a
/// per-worker buffer and consumes while it is in cache. Both layers must take the direct
/// kernel (UL-VIO's conv1 and conv2, with 8 and 16 output channels; see [`can_chain`]), and
/// `second`'s input must be `first`'s output. Equals two [`conv2d_forward_fused`] calls to
/// the last bit. `keys` name the two layers' weights as [`conv2d_forward_fused`]'s key does.
pub fn conv2d_chain_forward_fused(
    first: (&Conv2dGeom, &[f32], &Epilogue),
    second: (&Conv2dGeom, &[f32], &Epilogue),
    x: &[f32],
    y2: &mut [f32],
    scratch: &mut Scratch,
    keys: [Option<WeightKey>; 2],
) -> Result<()> {
    const OP: &str = "conv2d_chain_forward_fused";
    let ((g1, w1, e1), (g2, w2, e2)) = (first, second);
    ensure(can_chain(g1, g2), OP, || {
        format!(
            "cannot chain {g1:?} into {g2:?}: both must take the direct kernel, and the \
             second must read the first's output"
        )
    })?;
    check_len(OP, "input", x.len(), g1.n * g1.cin * g1.h * g1.w)?;
    check_len(OP, "first weight", w1.len(), g1.cout * g1.k())?;
    check_len(OP, "second weight", w2.len(), g2.cout * g2.k())?;
    check_len(OP, "output", y2.len(), g2.n * g2.cout * g2.oh * g2.ow)?;
    for (e, c) in [(e1, g1.cout), (e2, g2.cout)] {
        check_len(OP, "epilogue scale", e.scale.len(), c)?;
        check_len(OP, "epilogue shift", e.shift.len(), c)?;
    }
    crate::thin::thin_chain_forward((g1, w1, e1), (g2, w2, e2), x, y2, scratch, keys);
    Ok(())
}

fn forward(
    g: &Conv2dGeom,
    x: &[f32],
    (w, key): (&[f32], Option<WeightKey>),
    (y, raw): (&mut [f32], Option<&mut [f32]>),
    scratch: &mut Scratch,
    ep: Option<&Epilogue>,
) -> Result<()> {
    const OP: &str = "conv2d_forward";
    let (k, ohw) = (g.k(), g.oh * g.ow);
    check_len(OP, "input", x.len(), g.n * g.cin * g.h * g.w)?;
    check_len(OP, "weight", w.len(), g.cout * k)?;
    check_len(OP, "output", y.len(), g.n * g.cout * ohw)?;
    if crate::thin::takes(g) {
        crate::thin::thin_forward(g, x, (w, key), y, raw, scratch, ep);
        return Ok(());
    }
    let bands = g.bands();
    // Too few bands to keep every thread busy (the small late layers): split output channels.
    let spatial = g.n * bands;
    let chunks = |rows: usize| {
        let parts = channel_parts(spatial, rows.div_ceil(8), 1);
        (parts, rows.div_ceil(parts))
    };
    // faer sums a one-row product in another order than a taller one's rows (which agree
    // whatever their number): skip channels only where no chunk, dense or not, has one row.
    let single = |rows: usize| {
        let (parts, per) = chunks(rows);
        (0..parts).any(|c| (rows - (c * per).min(rows)).min(per) == 1)
    };
    // With a key, only the channels with a nonzero weight ([`crate::derived`]): their rows
    // of W, the GEMM's product into `buf.acc` past the slab, stored from there.
    let d = derived::take(g, w, key, (0, Form::Rows, false), scratch);
    let live = Some(&d).filter(|d| d.skips(g) && !single(d.live.len()) && !single(g.cout));
    let (wl, nlive) = live.map_or((w, g.cout), |d| (&d.rows[..], d.live.len()));
    let (co_chunks, co_per) = chunks(nlive);
    let yp = SyncPtr(y.as_mut_ptr());
    let rawp = raw.map(|r| SyncPtr(r.as_mut_ptr()));
    let col_len = k * g.band_rows() * g.ow;
    let slab_len = if g.sw > 1 { phased_slab_len(g) } else { 0 };
    let prod_len = if live.is_some() {
        co_per * g.band_rows() * g.ow
    } else {
        0
    };
    scratch.run_dynamic(
        spatial * co_chunks,
        col_len,
        slab_len + prod_len,
        |t, buf| {
            let (s, cc) = (t / co_chunks, t % co_chunks);
            let (ni, b) = (s / bands, s % bands);
            let (oy0, oy1) = g.band(b);
            let (co0, co1) = (cc * co_per, ((cc + 1) * co_per).min(nlive));
            let p = (oy1 - oy0) * g.ow;
            let (slab, prod_buf) = buf.acc.split_at_mut(slab_len);
            if co0 < co1 {
                let col = &mut buf.col[..k * p];
                let xi = &x[ni * g.cin * g.h * g.w..(ni + 1) * g.cin * g.h * g.w];
                if g.sw > 1 {
                    im2col_phased(g, xi, oy0, oy1, slab, col);
                } else {
                    im2col(g, xi, oy0, oy1, col);
                }
                let wv = View {
                    data: &wl[co0 * k..co1 * k],
                    rows: co1 - co0,
                    cols: k,
                    stride: k,
                };
                if live.is_some() {
                    let prod = &mut prod_buf[..(co1 - co0) * p];
                    gemm(prod, p, wv, false, View::new(col, k, p), false, false);
                } else {
                    // SAFETY: task (ni, b, cc) writes only rows co0..co1, pixels of band b, of
                    // image ni.
                    unsafe { gemm_band(g, (ni, oy0, p), (co0, co1), wv, col, (yp, rawp), ep) };
                }
            }
            if let Some(d) = live {
                let dead = derived::dead_share(g, nlive, cc, co_chunks);
                // SAFETY: as above, for the live channels co0..co1 and the dead ones of this
                // chunk's share.
                unsafe {
                    let base = |p: SyncPtr| SyncPtr(p.get().add(ni * g.cout * g.oh * g.ow));
                    let out = derived::Out {
                        y: base(yp),
                        raw: rawp.map(base),
                        ep,
                    };
                    let chans = co0..co1.max(co0);
                    derived::store_live(g, &d.live, (chans, dead), (prod_buf, p), (oy0, oy1), out);
                }
            }
        },
    );
    derived::give_back(scratch, key, 0, d);
    Ok(())
}

/// The GEMM for rows `co0..co1` of W (`wv`) over a band's columns, into those channels'
/// band of image `ni` (`p` pixels from output row `oy0`) of `y`, with `ep` applied; with
/// `raw`, the product goes there and the epilogue reads it from there.
///
/// # Safety
/// No other thread may touch those values meanwhile.
unsafe fn gemm_band(
    g: &Conv2dGeom,
    (ni, oy0, p): (usize, usize, usize),
    (co0, co1): (usize, usize),
    wv: View,
    col: &[f32],
    (yp, rawp): (SyncPtr, Option<SyncPtr>),
    ep: Option<&Epilogue>,
) {
    let (k, ohw) = (g.k(), g.oh * g.ow);
    let at = ni * g.cout * ohw + co0 * ohw + oy0 * g.ow;
    let dst = yp.get().add(at);
    let prod = rawp.map_or(dst, |r| r.get().add(at));
    gemm_raw(prod, ohw, wv, false, View::new(col, k, p), false, false);
    if let Some(ep) = ep {
        for co in co0..co1 {
            let row = std::slice::from_raw_parts_mut(dst.add((co - co0) * ohw), p);
            match rawp {
                Some(_) => {
                    let src = std::slice::from_raw_parts(prod.add((co - co0) * ohw), p);
                    ep.apply_from(co, src, row)
                }
                None => ep.apply(co, row),
            }
        }
    }
}

/// The `p` outputs from row `oy0` of image `ni` in `y [N, Cout, OH, OW]` (a band's output
/// or its gradient), as a `Cout x p` view.
fn band_view<'a>(g: &Conv2dGeom, y: &'a [f32], ni: usize, oy0: usize, p: usize) -> View<'a> {
    let ohw = g.oh * g.ow;
    let off = ni * g.cout * ohw + oy0 * g.ow;
    View {
        data: &y[off..off + (g.cout - 1) * ohw + p],
        rows: g.cout,
        cols: p,
        stride: ohw,
    }
}

/// One band `b` of image `ni`'s input gradient, for the input channels of `gc` (a copy of
/// `g` with fewer `cin`): `dcol = Wc^T x dY` for the band, `wv` holding those channels'
/// columns of W, then scattered into `dx`, which points at the first of those channels.
///
/// # Safety
/// `dx` must point to `gc.cin` whole input planes, and no other thread may touch the input
/// rows this band reaches in them meanwhile.
unsafe fn input_grad_band(
    g: &Conv2dGeom,
    gc: &Conv2dGeom,
    (wv, live): (View, Option<&[usize]>),
    dy: &[f32],
    (ni, b): (usize, usize),
    buf: &mut WorkerBuf,
    dx: *mut f32,
) {
    let (oy0, oy1) = g.band(b);
    let p = (oy1 - oy0) * g.ow;
    let (col, gathered) = buf.col.split_at_mut(gc.k() * g.band_rows() * g.ow);
    let col = &mut col[..gc.k() * p];
    let dyv = match live {
        None => band_view(g, dy, ni, oy0, p),
        Some(live) => {
            // The live channels' rows of the band, side by side.
            let all = band_view(g, dy, ni, oy0, p);
            let rows = &mut gathered[..live.len() * p];
            for (r, &co) in rows.chunks_exact_mut(p).zip(live) {
                r.copy_from_slice(&all.data[co * all.stride..][..p]);
            }
            View::new(rows, live.len(), p)
        }
    };
    gemm(col, p, wv, true, dyv, false, false);
    if g.sw > 1 {
        col2im_add_phased(gc, col, oy0, oy1, &mut buf.acc, dx);
    } else {
        col2im_add(gc, col, oy0, oy1, dx);
    }
}

/// `dw (+)= dY x Col^T`, summed over the batch: the weight gradient. With `accumulate` false
/// `dw` is overwritten.
pub fn conv2d_backward_weight(
    g: &Conv2dGeom,
    x: &[f32],
    dy: &[f32],
    dw: &mut [f32],
    accumulate: bool,
    scratch: &mut Scratch,
) -> Result<()> {
    const OP: &str = "conv2d_backward_weight";
    let (k, ohw) = (g.k(), g.oh * g.ow);
    check_len(OP, "input", x.len(), g.n * g.cin * g.h * g.w)?;
    check_len(OP, "output gradient", dy.len(), g.n * g.cout * ohw)?;
    check_len(OP, "weight gradient", dw.len(), g.cout * k)?;
    let bands = g.bands();
    let col_len = k * g.band_rows() * g.ow;
    let workers = scratch.run(g.n * bands, col_len, g.cout * k, |t, buf| {
        let (ni, b) = (t / bands, t % bands);
        let (oy0, oy1) = g.band(b);
        let p = (oy1 - oy0) * g.ow;
        let col = &mut buf.col[..k * p];
        let xi = &x[ni * g.cin * g.h * g.w..(ni + 1) * g.cin * g.h * g.w];
        im2col(g, xi, oy0, oy1, col);
        let dyv = band_view(g, dy, ni, oy0, p);
        gemm(
            &mut buf.acc,
            k,
            dyv,
            false,
            View::new(col, k, p),
            true,
            true,
        );
    });
    if !accumulate {
        dw.fill(0.0);
    }
    for wb in workers {
        for (d, a) in dw.iter_mut().zip(&wb.acc) {
            *d += a;
        }
    }
    Ok(())
}

/// Zeroes rows `r0..r1` of every one of the `cin` planes at `dx` (`h x w` each).
///
/// # Safety
/// `dx` must point to `cin` whole planes, and no other thread may touch those rows meanwhile.
unsafe fn zero_rows(dx: *mut f32, (cin, h, w): (usize, usize, usize), (r0, r1): (usize, usize)) {
    for ci in 0..cin {
        std::slice::from_raw_parts_mut(dx.add((ci * h + r0) * w), (r1 - r0) * w).fill(0.0);
    }
}

/// `dx += col2im(W^T x dY)`: the input gradient, added to what `dx` holds. With
/// `(dx, true)` it is stored instead, `dx`'s old contents never read (a gradient's first
/// writer): each band's rows are zeroed by its own task just before they are summed into,
/// rather than the whole buffer beforehand; the same bits as zeroing `dx` and adding. With a
/// `key` naming `w`'s values, the sums leave out the output channels whose weights are all
/// zero ([`conv2d_forward_keyed`]'s dead channels), whose terms add ±0: the same values, and
/// the same bits but for the sign of a sum that is exactly zero (a -0 that such a term would
/// have turned into +0).
pub fn conv2d_backward_input(
    g: &Conv2dGeom,
    (w, key): (&[f32], Option<WeightKey>),
    dy: &[f32],
    (dx, store): (&mut [f32], bool),
    scratch: &mut Scratch,
) -> Result<()> {
    const OP: &str = "conv2d_backward_input";
    let (k, ohw, chw) = (g.k(), g.oh * g.ow, g.cin * g.h * g.w);
    check_len(OP, "weight", w.len(), g.cout * k)?;
    check_len(OP, "output gradient", dy.len(), g.n * g.cout * ohw)?;
    check_len(OP, "input gradient", dx.len(), g.n * chw)?;
    // With a key, the sums run over the live output channels only (their weights' rows, and
    // `dy`'s gathered band by band next to the columns).
    let d = derived::take(g, w, key, (0, Form::Rows, false), scratch);
    let live = Some(&d).filter(|d| d.skips(g) && !d.live.is_empty());
    let (wl, nk) = live.map_or((w, g.cout), |d| (&d.rows[..], d.live.len()));
    let live_list = live.map(|d| &d.live[..]);
    let bands = g.bands();
    let gathered = if live.is_some() {
        nk * g.band_rows() * g.ow
    } else {
        0
    };
    let col_len = k * g.band_rows() * g.ow + gathered;
    let dxp = SyncPtr(dx.as_mut_ptr());
    let slab_len = if g.sw > 1 { phased_slab_len(g) } else { 0 };
    let threads = rayon::current_num_threads();
    if g.n * (bands / 2) < 2 * threads && g.cin >= 2 * threads {
        // Too few bands for the two phases below to keep every worker busy (the small late
        // layers): split the input channels instead. A task owns its channels' planes, so it
        // runs every band in order, with no phases.
        let chunks = threads.min(g.cin);
        let per = g.cin.div_ceil(chunks);
        let taps = g.kh * g.kw;
        scratch.run_dynamic(g.n * chunks, col_len, slab_len, |t, buf| {
            let (ni, c) = (t / chunks, t % chunks);
            let (c0, c1) = (c * per, ((c + 1) * per).min(g.cin));
            if c0 >= c1 {
                return;
            }
            let gc = Conv2dGeom { cin: c1 - c0, ..*g };
            if store {
                // SAFETY: task (ni, c) alone touches channels c0..c1 of image ni.
                unsafe {
                    let planes = dxp.get().add(ni * chw + c0 * g.h * g.w);
                    zero_rows(planes, (c1 - c0, g.h, g.w), (0, g.h));
                }
            }
            let kc = (c1 - c0) * taps;
            // Columns c0 * taps.. of W: the weights these channels' taps see.
            let wv = View {
                data: &wl[c0 * taps..(nk - 1) * k + c1 * taps],
                rows: nk,
                cols: kc,
                stride: k,
            };
            for b in 0..bands {
                // SAFETY: task (ni, c) alone touches channels c0..c1 of image ni.
                unsafe {
                    let dxi = dxp.get().add(ni * chw + c0 * g.h * g.w);
                    input_grad_band(g, &gc, (wv, live_list), dy, (ni, b), buf, dxi);
                }
            }
        });
    } else {
        input_grad_phases(g, (wl, nk, live_list), dy, (dxp, store), col_len, scratch);
    }
    derived::give_back(scratch, key, 0, d);
    Ok(())
}

/// [`conv2d_backward_input`] band by band over all the input channels, even bands first, then
/// odd: `nk` rows of `wl`, over the channels `live` names (all when `None`).
fn input_grad_phases(
    g: &Conv2dGeom,
    (wl, nk, live_list): (&[f32], usize, Option<&[usize]>),
    dy: &[f32],
    (dxp, store): (SyncPtr, bool),
    col_len: usize,
    scratch: &mut Scratch,
) {
    let (k, chw, bands) = (g.k(), g.cin * g.h * g.w, g.bands());
    let slab_len = if g.sw > 1 { phased_slab_len(g) } else { 0 };
    if store {
        // Rows no band reaches (none where the kernel is at least the stride) are zero.
        let mut next = 0;
        for b in 0..=bands {
            let (r0, r1) = if b < bands {
                g.reach(g.band(b))
            } else {
                (g.h, g.h)
            };
            for ni in 0..g.n {
                // SAFETY: no task runs yet; inside image ni's planes.
                unsafe {
                    zero_rows(
                        dxp.get().add(ni * chw),
                        (g.cin, g.h, g.w),
                        (next.min(r0), r0),
                    )
                };
            }
            next = next.max(r1);
        }
    }
    // Even bands first, then odd: bands two apart touch disjoint input rows.
    for phase in 0..2 {
        let per_image = (bands + 1 - phase) / 2;
        // Within a phase tasks are independent: first come, first served.
        scratch.run_dynamic(g.n * per_image, col_len, slab_len, |t, buf| {
            let (ni, b) = (t / per_image, 2 * (t % per_image) + phase);
            // SAFETY: within a phase, tasks reach disjoint input rows of their image.
            unsafe {
                let dxi = dxp.get().add(ni * chw);
                if store {
                    // The rows of this band's reach that nothing has written: all of it for an
                    // even band; for an odd one, what its even neighbours do not reach.
                    let (mut r0, mut r1) = g.reach(g.band(b));
                    if phase == 1 {
                        r0 = r0.max(g.reach(g.band(b - 1)).1);
                        if b + 1 < bands {
                            r1 = r1.min(g.reach(g.band(b + 1)).0);
                        }
                    }
                    if r0 < r1 {
                        zero_rows(dxi, (g.cin, g.h, g.w), (r0, r1));
                    }
                }
                let wv = View::new(wl, nk, k);
                input_grad_band(g, g, (wv, live_list), dy, (ni, b), buf, dxi);
            }
        });
    }
}
