//! Row-major f32 GEMM for aarch64, where faer's generic GEMM allocates its packing buffers on
//! every call: here they live per thread and only grow, so a warm thread allocates nothing.
//!
//! BLIS-style blocking: `KC x NC` panels of B packed into `NR`-column strips, `MC x KC` blocks
//! of A into `MR`-row strips, and an `MR x NR` NEON micro-kernel. Every output is one chain of
//! fused multiply-adds over k in increasing order, from 0 or from the old value (partial sums
//! go through `dst` unchanged between panels), so its bits do not depend on the blocking or the
//! callers' tiles and equal those of a scalar `mul_add` loop.

use std::arch::aarch64::{float32x4_t, vdupq_n_f32, vfmaq_laneq_f32, vld1q_f32, vst1q_f32};
use std::cell::RefCell;

use crate::gemm::View;

/// Rows of a micro-tile: two q registers of A per k.
const MR: usize = 8;
/// Columns of a micro-tile: three q registers of B per k; 8 x 3 accumulators + 5 operands fit
/// in the 32 q registers.
const NR: usize = 12;
/// Depth of a packed panel: a `KC x NR` strip of B (12 KiB) stays in L1.
const KC: usize = 256;
/// Rows of A packed at once (128 KiB, for L2).
const MC: usize = 16 * MR;
/// Columns of B packed at once.
const NC: usize = 42 * NR;

thread_local! {
    static PACK_A: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
    static PACK_B: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// An operand as element strides: its `(i, j)` is `data[i * rs + j * cs]`.
#[derive(Clone, Copy)]
struct Op<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a> Op<'a> {
    fn new(v: View<'a>, t: bool) -> Self {
        assert!(v.cols <= v.stride && v.data.len() >= crate::gemm::span(v.rows, v.cols, v.stride));
        if t {
            Op {
                data: v.data,
                rows: v.cols,
                cols: v.rows,
                rs: 1,
                cs: v.stride,
            }
        } else {
            Op {
                data: v.data,
                rows: v.rows,
                cols: v.cols,
                rs: v.stride,
                cs: 1,
            }
        }
    }
}

/// `dst (+)= op(a) * op(b)`, as [`crate::gemm::gemm_raw`].
///
/// # Safety
/// `dst` must be valid for an `op(a).rows x op(b).cols` block with row stride `ldc`, and no
/// other thread may touch that block meanwhile.
pub(crate) unsafe fn gemm(
    dst: *mut f32,
    ldc: usize,
    a: View<'_>,
    ta: bool,
    b: View<'_>,
    tb: bool,
    accumulate: bool,
) {
    let (a, b) = (Op::new(a, ta), Op::new(b, tb));
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(b.rows, k, "inner dimensions differ");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                std::ptr::write_bytes(dst.add(i * ldc), 0, n);
            }
        }
        return;
    }
    PACK_A.with_borrow_mut(|pa| {
        PACK_B.with_borrow_mut(|pb| {
            for jc in (0..n).step_by(NC) {
                let nc = NC.min(n - jc);
                for pc in (0..k).step_by(KC) {
                    let kc = KC.min(k - pc);
                    // Columns of B are its lines: along a line j steps by `cs`, along k by `rs`.
                    pack::<NR>(pb, b.data, jc, nc, b.cs, pc, kc, b.rs);
                    // After the first panel the partial sums are in `dst`.
                    let load = accumulate || pc > 0;
                    for ic in (0..m).step_by(MC) {
                        let mc = MC.min(m - ic);
                        pack::<MR>(pa, a.data, ic, mc, a.rs, pc, kc, a.cs);
                        for jr in (0..nc).step_by(NR) {
                            let bp = pb[jr * kc..].as_ptr();
                            for ir in (0..mc).step_by(MR) {
                                let c = dst.add((ic + ir) * ldc + jc + jr);
                                let (mr, nr) = (MR.min(mc - ir), NR.min(nc - jr));
                                tile(kc, pa[ir * kc..].as_ptr(), bp, c, ldc, mr, nr, load);
                            }
                        }
                    }
                }
            }
        })
    });
}

/// Packs `len` lines (rows of A or columns of B) from line `first`, over k in
/// `p0..p0 + kc`, into `buf` as strips of `W` lines: strip `s` holds for each k its `W`
/// values, zero past the last line. Line `l`, step `p` is `data[l * ls + p * ks]`.
#[allow(clippy::too_many_arguments)]
fn pack<const W: usize>(
    buf: &mut Vec<f32>,
    data: &[f32],
    first: usize,
    len: usize,
    ls: usize,
    p0: usize,
    kc: usize,
    ks: usize,
) {
    let need = len.div_ceil(W) * W * kc;
    if buf.len() < need {
        buf.resize(need, 0.0);
    }
    for (s, strip) in buf[..need].chunks_exact_mut(W * kc).enumerate() {
        let l0 = first + s * W;
        let w = W.min(first + len - l0);
        if ls == 1 {
            // The lines are adjacent: each k is one contiguous run.
            for (p, out) in strip.chunks_exact_mut(W).enumerate() {
                let at = l0 + (p0 + p) * ks;
                out[..w].copy_from_slice(&data[at..at + w]);
                out[w..].fill(0.0);
            }
        } else {
            // Line by line, reading along k (contiguous when `ks == 1`).
            for r in 0..W {
                if r < w {
                    let at = (l0 + r) * ls + p0 * ks;
                    for p in 0..kc {
                        strip[p * W + r] = data[at + p * ks];
                    }
                } else {
                    for p in 0..kc {
                        strip[p * W + r] = 0.0;
                    }
                }
            }
        }
    }
}

/// The `mr x nr` (at most `MR x NR`) tile of C at `c`: the micro-kernel in place when full,
/// else on a copy that is written back in part.
///
/// # Safety
/// `a` and `b` hold `kc` steps of a packed strip each; `c` is valid for the tile.
#[allow(clippy::too_many_arguments)]
unsafe fn tile(
    kc: usize,
    a: *const f32,
    b: *const f32,
    c: *mut f32,
    ldc: usize,
    mr: usize,
    nr: usize,
    load: bool,
) {
    if mr == MR && nr == NR {
        return kernel(kc, a, b, c, ldc, load);
    }
    let mut t = [0.0f32; MR * NR];
    if load {
        for i in 0..mr {
            std::ptr::copy_nonoverlapping(c.add(i * ldc), t[i * NR..].as_mut_ptr(), nr);
        }
    }
    kernel(kc, a, b, t.as_mut_ptr(), NR, load);
    for i in 0..mr {
        std::ptr::copy_nonoverlapping(t[i * NR..].as_ptr(), c.add(i * ldc), nr);
    }
}

/// `C (MR x NR at c, row stride ldc) = (load ? C : 0) + A B` over `kc` packed steps, each
/// accumulator one fused multiply-add per step.
///
/// # Safety
/// As [`tile`], with a full tile at `c`.
#[inline(always)]
unsafe fn kernel(kc: usize, a: *const f32, b: *const f32, c: *mut f32, ldc: usize, load: bool) {
    let mut acc: [[float32x4_t; 3]; MR] = [[vdupq_n_f32(0.0); 3]; MR];
    if load {
        for (i, row) in acc.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = vld1q_f32(c.add(i * ldc + 4 * j));
            }
        }
    }
    for p in 0..kc {
        let (ap, bp) = (a.add(p * MR), b.add(p * NR));
        let (a0, a1) = (vld1q_f32(ap), vld1q_f32(ap.add(4)));
        let bv = [vld1q_f32(bp), vld1q_f32(bp.add(4)), vld1q_f32(bp.add(8))];
        // Row `i` of the tile += a[i] * b, with a[i] a lane of `a0` / `a1`.
        macro_rules! row {
            ($i:literal, $a:ident, $lane:literal) => {
                for j in 0..3 {
                    acc[$i][j] = vfmaq_laneq_f32::<$lane>(acc[$i][j], bv[j], $a);
                }
            };
        }
        row!(0, a0, 0);
        row!(1, a0, 1);
        row!(2, a0, 2);
        row!(3, a0, 3);
        row!(4, a1, 0);
        row!(5, a1, 1);
        row!(6, a1, 2);
        row!(7, a1, 3);
    }
    for (i, row) in acc.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            vst1q_f32(c.add(i * ldc + 4 * j), *v);
        }
    }
}
