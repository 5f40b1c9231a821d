//! The forward of convolutions computed directly instead of through im2col: few output
//! channels (UL-VIO's conv1 and conv2: Cout 8 and 16), few input channels (conv3: 16), and the
//! deep layers with 64 outputs (conv4, conv4_1, conv5_1).
//!
//! With Cout = 8, im2col writes `Cin * kh * kw` column values for every 8 multiply-adds: the
//! copy, not the arithmetic, sets the pace. Here each band of input rows is copied once into a
//! zero-padded slab split by column phase (`ix mod stride`), so that the input values any tap
//! needs for 8 consecutive output columns are 8 consecutive floats. A block of 8 output
//! channels x 8 columns then lives in registers across all taps: one load feeds 8 FMAs.
//! Every block shape sums each output over the taps in the same order, so the AVX-512, AVX2,
//! NEON and scalar blocks give the same bits.

use crate::conv::{Conv2dGeom, Epilogue};
use crate::derived::{self, Form, LANES};
use crate::scratch::{Scratch, SyncPtr, WeightKey};
#[allow(unused_imports)]
use crate::simd::Level;

/// Whether [`crate::conv::conv2d_forward`] takes this path: for few output channels, where
/// im2col would write `K` values per 8 multiply-adds, and for strided layers with few input
/// channels and rows of 64+ outputs (conv3: 16 -> 64, 5x5, stride 2), where it is faster
/// than im2col + GEMM at both input sizes (docs/performance.md); and the [`deep`] layers.
pub(crate) fn takes(g: &Conv2dGeom) -> bool {
    g.cout <= 16 || (g.sw >= 2 && g.ow >= 64 && g.cin <= 16) || deep(g)
}

/// The deep layers with few output channels (conv4, conv4_1, conv5_1: 64 or 192 input
/// channels, 3x3, 64 outputs), which take the direct kernel (with AVX-512 in blocks of 8
/// channels x 48 pixels running on across output rows, [`band_wide`]): no im2col and no
/// per-call packing for a GEMM. With more output channels (conv5: 192, conv6: 378) on
/// rows of 8-16 pixels, faer's GEMM over im2col columns measured twice as fast.
fn deep(g: &Conv2dGeom) -> bool {
    g.cin >= 32 && g.kh >= 3 && g.kw >= 3 && g.cout <= 64
}

/// Pixels of an AVX-512 vector.
#[cfg(target_arch = "x86_64")]
const COLS: usize = 16;
/// Floats of slab a band aims at.
const SLAB_FLOATS: usize = 64 * 1024;
/// Floats a slab buffer holds past the band's slab, so that the AVX2 and NEON blocks load a
/// row's last pixels as a whole vector (the lanes past the row are computed, never stored).
const SLACK: usize = 16;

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

crate::multiversion! {
/// Copies input rows `iy0 ..` (padded coordinates) of `x [Cin, H, W]` into
/// `slab[ci][r][phase][j] = x[ci][iy0 + r - ph][j * sw + phase - pw]` (zero outside).
pub(crate) fn fill_slab(
    g: &Conv2dGeom,
    wq: usize,
    x: &[f32],
    iy0: usize,
    rows: usize,
    slab: &mut [f32],
) {
    let span = g.sw * wq;
    let phases = Phases::new(g, wq);
    for ci in 0..g.cin {
        for r in 0..rows {
            let dst = &mut slab[(ci * rows + r) * span..][..span];
            match (iy0 + r).checked_sub(g.ph).filter(|&iy| iy < g.h) {
                Some(iy) => phases.split(&x[(ci * g.h + iy) * g.w..][..g.w], dst),
                None => dst.fill(0.0),
            }
        }
    }
}
}

/// How one input row of `w` floats maps to its slab row of `sw` column phases of `wq` floats
/// (`slab[q * wq + j] = row[j * sw + q - pw]`, zero outside the row), with the interior
/// columns `lo..hi` (where every phase reads inside the row) worked out once per call, not
/// per row (two divisions a row were a quarter of the deep layers' time).
#[derive(Clone, Copy)]
pub(crate) struct Phases {
    sw: usize,
    pw: usize,
    w: usize,
    wq: usize,
    lo: usize,
    hi: usize,
}

impl Phases {
    pub(crate) fn new(g: &Conv2dGeom, wq: usize) -> Self {
        let (sw, pw, w) = (g.sw, g.pw, g.w);
        let lo = pw.div_ceil(sw).min(wq);
        let hi = ((w + pw) / sw).clamp(lo, wq);
        Phases {
            sw,
            pw,
            w,
            wq,
            lo,
            hi,
        }
    }

    /// The border columns `j` (outside `lo..hi`), with each phase's input column if inside
    /// the row.
    #[inline(always)]
    fn border(&self, mut f: impl FnMut(usize, Option<usize>)) {
        let (sw, pw) = (self.sw, self.pw);
        for j in (0..self.lo).chain(self.hi..self.wq) {
            for q in 0..sw {
                let ix = j * sw + q;
                f(
                    q * self.wq + j,
                    (ix >= pw && ix - pw < self.w).then(|| ix - pw),
                );
            }
        }
    }

    /// One input row split into its slab row.
    #[inline(always)]
    pub(crate) fn split(&self, src: &[f32], dst: &mut [f32]) {
        let (sw, wq, lo, hi) = (self.sw, self.wq, self.lo, self.hi);
        self.border(|d, s| dst[d] = s.map_or(0.0, |s| src[s]));
        if lo >= hi {
            return;
        }
        let src = &src[lo * sw - self.pw..];
        match sw {
            1 => dst[lo..hi].copy_from_slice(&src[..hi - lo]),
            2 => {
                let (even, odd) = dst.split_at_mut(wq);
                let pairs = src.chunks_exact(2);
                for ((e, o), c) in even[lo..hi].iter_mut().zip(&mut odd[lo..hi]).zip(pairs) {
                    (*e, *o) = (c[0], c[1]);
                }
            }
            _ => {
                for (j, c) in (lo..hi).zip(src.chunks_exact(sw)) {
                    for (q, &v) in c.iter().enumerate() {
                        dst[q * wq + j] = v;
                    }
                }
            }
        }
    }

    /// The adjoint of [`Phases::split`]: a slab row added back into its input row.
    #[inline(always)]
    pub(crate) fn merge_add(&self, src: &[f32], dst: &mut [f32]) {
        let (sw, wq, lo, hi) = (self.sw, self.wq, self.lo, self.hi);
        self.border(|s, d| {
            if let Some(d) = d {
                dst[d] += src[s];
            }
        });
        if lo >= hi {
            return;
        }
        let out = dst[lo * sw - self.pw..].chunks_exact_mut(sw);
        if sw == 2 {
            let (even, odd) = src.split_at(wq);
            for ((o, &e), &d) in out.zip(&even[lo..hi]).zip(&odd[lo..hi]) {
                o[0] += e;
                o[1] += d;
            }
        } else {
            for (j, o) in (lo..hi).zip(out) {
                for (q, v) in o.iter_mut().enumerate() {
                    *v += src[q * wq + j];
                }
            }
        }
    }
}

/// Where a band's output goes: channel `c`, row `oy`, column `ox` at
/// `base + c * cstride + (oy - row0) * ow + ox`; with `raw`, the values before the epilogue
/// go to the same place from `raw` too.
#[derive(Clone, Copy)]
struct Dst {
    base: SyncPtr,
    cstride: usize,
    row0: usize,
    raw: Option<SyncPtr>,
}

impl Dst {
    /// Where channel `c` starts, in the output and in `raw`.
    ///
    /// # Safety
    /// `c` must be a channel of the destination.
    unsafe fn channel(&self, c: usize) -> (*mut f32, Option<*mut f32>) {
        let at = c * self.cstride;
        (self.base.get().add(at), self.raw.map(|r| r.get().add(at)))
    }
}

/// A band ready for the vector blocks: its output rows, filled slab (with [`SLACK`] floats
/// past it) and tap offsets, where its outputs go, and the channel blocks to run.
struct Ready<'a> {
    g: &'a Conv2dGeom,
    lay: &'a Layout,
    wt: &'a [f32],
    rows: (usize, usize),
    slab: &'a [f32],
    offs: &'a [usize],
    dst: Dst,
    ep: Option<&'a Epilogue<'a>>,
    blks: std::ops::Range<usize>,
}

/// A band's slab: a buffer for [`band`] to fill, or one filled beforehand ([`fill_slabs`]).
enum Slab<'a> {
    Fill(&'a mut [f32]),
    Filled(&'a [f32]),
}

/// Output rows `oy0..oy1` of the image `x [Cin, H, W]` (the geometry's), through `slab` and
/// the tap offsets in `idx`, into `dst`.
///
/// # Safety
/// `dst` must be valid for every output value of the band, and no other thread may touch
/// them meanwhile; `wt` must be [`Form::Blocks`] of the geometry's `Cout` channels.
#[allow(clippy::too_many_arguments)]
unsafe fn band(
    g: &Conv2dGeom,
    lay: &Layout,
    wt: &[f32],
    x: &[f32],
    (oy0, oy1): (usize, usize),
    slab: Slab,
    idx: &mut Vec<usize>,
    dst: Dst,
    ep: Option<&Epilogue>,
    blks: std::ops::Range<usize>,
) {
    let rows = lay.slab_rows(g, oy1 - oy0);
    let len = g.cin * rows * g.sw * lay.wq;
    let slab: &[f32] = match slab {
        Slab::Fill(buf) => {
            fill_slab(g, lay.wq, x, oy0 * g.sh, rows, &mut buf[..len]);
            &buf[..len + SLACK]
        }
        Slab::Filled(slab) => &slab[..len + SLACK],
    };
    // Each tap's slab offset, computed once (the divisions by the stride stay out of the loop).
    idx.clear();
    for ci in 0..g.cin {
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                idx.push(((ci * rows + ky) * g.sw + kx % g.sw) * lay.wq + kx / g.sw);
            }
        }
    }
    let ready = Ready {
        g,
        lay,
        wt,
        rows: (oy0, oy1),
        slab,
        offs: &idx[..],
        dst,
        ep,
        blks,
    };
    #[cfg(target_arch = "x86_64")]
    match crate::simd::level() {
        Level::Avx512 => return band_wide(&ready),
        Level::Avx2 => return band_avx2(&ready),
        _ => {}
    }
    #[cfg(target_arch = "aarch64")]
    if crate::simd::level() == Level::Neon {
        return band_neon(&ready);
    }
    band_plain(&ready)
}

/// As [`band`] in plain Rust (the baseline level); the slab is filled and `offs` holds the
/// tap offsets.
///
/// # Safety
/// As [`band`].
unsafe fn band_plain(b: &Ready) {
    let (g, dst, (oy0, oy1)) = (b.g, b.dst, b.rows);
    let k = g.k();
    for oy in oy0..oy1 {
        for blk in b.blks.clone() {
            let wb = &b.wt[blk * k * LANES..][..k * LANES];
            let co0 = blk * LANES;
            let nco = (g.cout - co0).min(LANES);
            let row0 = (oy - oy0) * g.sh * g.sw * b.lay.wq;
            let mut ox0 = 0;
            while ox0 < g.ow {
                let width = (g.ow - ox0).min(LANES);
                // Every tap reads `width` floats at a column below ow + (kw - 1) / sw = wq.
                let xs = &b.slab[row0 + ox0..];
                let mut acc = [[0f32; LANES]; LANES];
                block_scalar(b.offs, xs, wb, width, &mut acc);
                for (c, a) in acc.iter_mut().enumerate().take(nco) {
                    let at = (co0 + c) * dst.cstride + (oy - dst.row0) * g.ow + ox0;
                    if let Some(raw) = dst.raw {
                        std::ptr::copy_nonoverlapping(a.as_ptr(), raw.get().add(at), width);
                    }
                    if let Some(ep) = b.ep {
                        ep.apply(co0 + c, &mut a[..width]);
                    }
                    // A constant length for the full blocks: a vector move, not a memcpy call.
                    match width {
                        LANES => {
                            std::ptr::copy_nonoverlapping(a.as_ptr(), dst.base.get().add(at), LANES)
                        }
                        _ => {
                            std::ptr::copy_nonoverlapping(a.as_ptr(), dst.base.get().add(at), width)
                        }
                    }
                }
                ox0 += width;
            }
        }
    }
}

/// `y = conv(x, w)` for the geometries [`takes`] picks, with `ep` applied as it is stored,
/// and with `raw` the values before it stored there too; lengths were checked by the caller.
/// With a `key`, output channels whose weights are all zero are not computed
/// ([`crate::derived`]): the bands of the live ones go to a worker's buffer and are stored
/// from there with the epilogue, and the dead ones are filled.
pub(crate) fn thin_forward(
    g: &Conv2dGeom,
    x: &[f32],
    (w, key): (&[f32], Option<WeightKey>),
    y: &mut [f32],
    raw: Option<&mut [f32]>,
    scratch: &mut Scratch,
    ep: Option<&Epilogue>,
) {
    let lay = Layout::new(g);
    let ohw = g.oh * g.ow;
    let bands = g.oh.div_ceil(lay.band_rows);
    let slab_len = g.cin * lay.slab_rows(g, lay.band_rows) * g.sw * lay.wq;
    // The reordered weights, shared by the workers (taken out of the scratch meanwhile).
    let d = derived::take(g, w, key, (0, Form::Blocks, false), scratch);
    let (d_ref, yp) = (&d, SyncPtr(y.as_mut_ptr()));
    let rawp = raw.map(|r| SyncPtr(r.as_mut_ptr()));
    // The computed channels' geometry; with channels skipped, a band's go to `buf.acc` first.
    let (skips, gl) = (
        d.skips(g),
        Conv2dGeom {
            cout: d.live.len(),
            ..*g
        },
    );
    let band_len = lay.band_rows * g.ow;
    // Too few bands to keep every thread busy twice over (the small late layers): split the
    // channel blocks too. The parts of a band then share its slab, filled once beforehand
    // (each filling it for itself copied the deep layers' inputs 4-6 times over).
    let nblk = gl.cout.div_ceil(LANES);
    let spatial = g.n * bands;
    let parts = crate::conv::channel_parts(spatial, nblk.max(1), 2);
    let slabs = (parts > 1).then(|| fill_slabs(g, &lay, x, slab_len, scratch));
    let (shared, buf_len) = (
        slabs.as_deref(),
        if parts > 1 { 0 } else { slab_len + SLACK },
    );
    let acc_len = if skips { gl.cout * band_len } else { 0 };
    scratch.run_dynamic(spatial * parts, buf_len, acc_len, |t, buf| {
        let (t, part) = (t / parts, t % parts);
        let blks = part * nblk / parts..(part + 1) * nblk / parts;
        let (ni, b) = (t / bands, t % bands);
        let oy0 = b * lay.band_rows;
        let oy1 = (oy0 + lay.band_rows).min(g.oh);
        let chw = g.cin * g.h * g.w;
        // SAFETY: inside `y` and `raw` (as long as `y`): image ni starts there.
        let (yi, rawi) = unsafe {
            (
                SyncPtr(yp.get().add(ni * g.cout * ohw)),
                rawp.map(|r| SyncPtr(r.get().add(ni * g.cout * ohw))),
            )
        };
        let dst = match skips {
            false => Dst {
                base: yi,
                cstride: ohw,
                row0: 0,
                raw: rawi,
            },
            true => Dst {
                base: SyncPtr(buf.acc.as_mut_ptr()),
                cstride: band_len,
                row0: oy0,
                raw: None,
            },
        };
        let slab = match shared {
            Some(all) => Slab::Filled(&all[t * slab_len..][..slab_len + SLACK]),
            None => Slab::Fill(&mut buf.col),
        };
        // SAFETY: task (ni, b, part) alone writes output rows oy0..oy1 of image ni in its
        // channels (and in `buf.acc`, the worker's, which holds every live channel's band).
        unsafe {
            let kernel_ep = if skips { None } else { ep };
            let x = &x[ni * chw..][..chw];
            band(
                &gl,
                &lay,
                &d_ref.blocks,
                x,
                (oy0, oy1),
                slab,
                &mut buf.idx,
                dst,
                kernel_ep,
                blks.clone(),
            );
            if skips {
                let chans = blks.start * LANES..(blks.end * LANES).min(gl.cout);
                let dead = derived::dead_share(g, gl.cout, part, parts);
                let out = derived::Out {
                    y: yi,
                    raw: rawi,
                    ep,
                };
                let band = (&buf.acc[chans.start * band_len..], band_len);
                derived::store_live(g, &d_ref.live, (chans, dead), band, (oy0, oy1), out);
            }
        }
    });
    if let Some(s) = slabs {
        scratch.slabs = s;
    }
    derived::give_back(scratch, key, 0, d);
}

/// Every band's slab (`slab_len` floats apart, band `b` of image `n` at `n * bands + b`),
/// filled by the team in runs of input channels; taken out of the scratch (give it back).
fn fill_slabs(
    g: &Conv2dGeom,
    lay: &Layout,
    x: &[f32],
    slab_len: usize,
    scratch: &mut Scratch,
) -> Vec<f32> {
    let bands = g.oh.div_ceil(lay.band_rows);
    let spatial = g.n * bands;
    let mut slabs = std::mem::take(&mut scratch.slabs);
    slabs.resize(spatial * slab_len + SLACK, 0.0);
    let runs = (2 * rayon::current_num_threads()).min(g.cin);
    let out = SyncPtr(slabs.as_mut_ptr());
    let span = g.sw * lay.wq;
    scratch.run_dynamic(spatial * runs, 0, 0, |t, _| {
        let (s, run) = (t / runs, t % runs);
        let (ni, b) = (s / bands, s % bands);
        let (c0, c1) = (run * g.cin / runs, (run + 1) * g.cin / runs);
        let oy0 = b * lay.band_rows;
        let rows = lay.slab_rows(g, (oy0 + lay.band_rows).min(g.oh) - oy0);
        let part = Conv2dGeom { cin: c1 - c0, ..*g };
        let plane = g.h * g.w;
        // SAFETY: task (s, run) alone writes channels c0..c1 of slab s, which lie inside it.
        let dst = unsafe {
            std::slice::from_raw_parts_mut(
                out.get().add(s * slab_len + c0 * rows * span),
                (c1 - c0) * rows * span,
            )
        };
        let src = &x[(ni * g.cin + c0) * plane..][..(c1 - c0) * plane];
        fill_slab(&part, lay.wq, src, oy0 * g.sh, rows, dst);
    });
    slabs
}

/// `y2 = conv2(conv1(x))`, each with its epilogue, both thin, without storing conv1's output:
/// each band of `y2` computes the rows of conv1 it needs (with their halo) into a buffer of
/// its own and runs conv2 on them while they are in cache. Shapes were checked by the caller.
#[allow(clippy::too_many_arguments)]
pub(crate) fn thin_chain_forward(
    (g1, w1, ep1): (&Conv2dGeom, &[f32], &Epilogue),
    (g2, w2, ep2): (&Conv2dGeom, &[f32], &Epilogue),
    x: &[f32],
    y2: &mut [f32],
    scratch: &mut Scratch,
    keys: [Option<WeightKey>; 2],
) {
    let (lay1, lay2) = (Layout::new(g1), Layout::new(g2));
    let bands = g2.oh.div_ceil(lay2.band_rows);
    // conv1 rows a band of conv2 needs, at most.
    let rows1 = lay2.slab_rows(g2, lay2.band_rows).min(g1.oh);
    let slab1 = g1.cin * lay1.slab_rows(g1, rows1) * g1.sw * lay1.wq;
    let slab2 = g2.cin * lay2.slab_rows(g2, lay2.band_rows) * g2.sw * lay2.wq;
    let t1_len = g1.cout * rows1 * g1.ow;
    let [k1, k2] = keys;
    // Every channel computed: the chained bands have no room to store live ones apart.
    let (d1, d2) = (
        derived::take(g1, w1, k1, (0, Form::Blocks, true), scratch),
        derived::take(g2, w2, k2, (1, Form::Blocks, true), scratch),
    );
    let (wt1, wt2) = (&d1.blocks[..], &d2.blocks[..]);
    let yp = SyncPtr(y2.as_mut_ptr());
    // conv1's slab is consumed before conv2's is filled: one buffer holds either.
    scratch.run_dynamic(g1.n * bands, slab1.max(slab2) + SLACK, t1_len, |t, buf| {
        let (ni, b) = (t / bands, t % bands);
        let oy0 = b * lay2.band_rows;
        let oy1 = (oy0 + lay2.band_rows).min(g2.oh);
        // conv1 rows r0..r1 feed conv2 rows oy0..oy1 (the rest is conv2's zero padding).
        let (r0, r1) = g2.reach((oy0, oy1));
        if r1 <= r0 {
            return;
        }
        let t1 = &mut buf.acc[..g1.cout * (r1 - r0) * g1.ow];
        let chw = g1.cin * g1.h * g1.w;
        // SAFETY: `t1` is this worker's, with room for rows r0..r1 of every channel.
        unsafe {
            let dst = Dst {
                base: SyncPtr(t1.as_mut_ptr()),
                cstride: (r1 - r0) * g1.ow,
                row0: r0,
                raw: None,
            };
            let x1 = &x[ni * chw..][..chw];
            band(
                g1,
                &lay1,
                wt1,
                x1,
                (r0, r1),
                Slab::Fill(&mut buf.col),
                &mut buf.idx,
                dst,
                Some(ep1),
                0..g1.cout.div_ceil(LANES),
            );
        }
        // conv2 reads `t1` as an image of rows r0..r1: its padding grows by r0, so that
        // padded row iy maps to t1 row iy - ph - r0.
        let g2t = Conv2dGeom {
            h: r1 - r0,
            ph: g2.ph + r0,
            ..*g2
        };
        let ohw = g2.oh * g2.ow;
        // SAFETY: task (ni, b) alone writes output rows oy0..oy1 of image ni.
        unsafe {
            let dst = Dst {
                base: SyncPtr(yp.get().add(ni * g2.cout * ohw)),
                cstride: ohw,
                row0: 0,
                raw: None,
            };
            band(
                &g2t,
                &lay2,
                wt2,
                t1,
                (oy0, oy1),
                Slab::Fill(&mut buf.col),
                &mut buf.idx,
                dst,
                Some(ep2),
                0..g2.cout.div_ceil(LANES),
            );
        }
    });
    derived::give_back(scratch, k1, 0, d1);
    derived::give_back(scratch, k2, 1, d2);
}

/// Up to three pixel vectors of a block: where each starts in the slab and in a channel's
/// output plane, and how many of its lanes are pixels; with rows of at most half a vector
/// (AVX-512 only), also where a second row in the upper half starts, and its width (0 for
/// none: a band's last odd row).
#[derive(Default)]
struct Vectors {
    n: usize,
    x: [usize; 3],
    y: [usize; 3],
    width: [usize; 3],
    x2: [usize; 3],
    y2: [usize; 3],
    width2: [usize; 3],
}

impl Vectors {
    /// The next group of a band's output pixels from `at` (row, column), `cols` at a time
    /// along each row and up to three vectors a group whatever rows they fall in, so that the
    /// deep layers' short rows still fill the registers; `at` moves past them.
    #[inline(always)]
    fn next(
        g: &Conv2dGeom,
        lay: &Layout,
        (oy0, oy1): (usize, usize),
        dst: &Dst,
        (cols, pair): (usize, bool),
        at: &mut (usize, usize),
    ) -> Vectors {
        let row = g.sh * g.sw * lay.wq;
        let (mut oy, mut ox) = *at;
        let mut v = Vectors::default();
        while v.n < 3 && oy < oy1 {
            let width = (g.ow - ox).min(cols);
            v.x[v.n] = (oy - oy0) * row + ox;
            v.y[v.n] = (oy - dst.row0) * g.ow + ox;
            v.width[v.n] = width;
            ox += width;
            if ox == g.ow {
                (oy, ox) = (oy + 1, 0);
                if pair && oy < oy1 {
                    v.x2[v.n] = v.x[v.n] + row;
                    v.y2[v.n] = v.y[v.n] + g.ow;
                    v.width2[v.n] = g.ow;
                    oy += 1;
                }
            }
            v.n += 1;
        }
        *at = (oy, ox);
        v
    }
}

/// [`band`] with AVX-512: the band's output pixels in groups of up to three vectors of 16
/// ([`Vectors::next`], the last of a row masked), each group run over channel blocks `blks`
/// with the same multiply-adds in the same order as [`band`]'s 8-column blocks. Rows of at
/// most 8 outputs (conv5_1 at 128 x 256) go two to a vector, one in each half. (Three vectors
/// of 24 accumulators are faster on the whole network than blocks of 8 x 32:
/// docs/performance.md.)
///
/// # Safety
/// As [`band`]; the slab is filled and `offs` holds the tap offsets.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn band_wide(b: &Ready) {
    let (g, dst, (oy0, oy1)) = (b.g, b.dst, b.rows);
    let k = g.k();
    let xs = b.slab.as_ptr();
    let pair = g.ow <= COLS / 2;
    let mut at = (oy0, 0);
    while at.0 < oy1 {
        let v = Vectors::next(g, b.lay, (oy0, oy1), &dst, (COLS, pair), &mut at);
        // The group's slab stays in cache across the channel blocks (the other order, each
        // block's weights kept across the groups, measured the same).
        for blk in b.blks.clone() {
            let wb = b.wt[blk * k * LANES..][..k * LANES].as_ptr();
            let co0 = blk * LANES;
            let nco = (g.cout - co0).min(LANES);
            let out = dst.channel(co0);
            let c = dst.cstride;
            let v = &v;
            // One block shape per vector count and row pairing (const parameters).
            macro_rules! block {
                ($n:literal, $pair:literal) => {
                    store_8xv(
                        block_8xv::<$n, $pair>(b.offs, xs, v, wb),
                        v,
                        out,
                        c,
                        nco,
                        b.ep,
                        co0,
                    )
                };
            }
            match (v.n, pair) {
                (3, false) => block!(3, false),
                (2, false) => block!(2, false),
                (_, false) => block!(1, false),
                (3, true) => block!(3, true),
                (2, true) => block!(2, true),
                (_, true) => block!(1, true),
            }
        }
    }
}

/// The AVX-512 lane mask of a vector's first `width` lanes, shifted up by `at` lanes.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn mask16(width: usize, at: usize) -> u16 {
    (((1u32 << width) - 1) << at) as u16
}

/// `a[c][v] = sum_t w[t][c] x[off_t + v.x[v]]` over every tap, for 8 channels and `V` pixel
/// vectors, in `8 V` AVX-512 accumulators: each tap's `V` loads and 8 broadcasts feed `8 V` FMAs.
///
/// # Safety
/// AVX-512F must be available; the slab at `xs` must hold each vector's lanes at every offset
/// in `offs`, and `w` 8 weights per tap.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn block_8xv<const V: usize, const PAIR: bool>(
    offs: &[usize],
    xs: *const f32,
    v: &Vectors,
    w: *const f32,
) -> [[std::arch::x86_64::__m512; V]; LANES] {
    use std::arch::x86_64::*;
    let mut a = [[_mm512_setzero_ps(); V]; LANES];
    let mut base = [xs; V];
    let mut base2 = [xs; V];
    let mut mask = [0u16; V];
    let mut mask2 = [0u16; V];
    for j in 0..V {
        base[j] = xs.add(v.x[j]);
        // Lane 8 + i reads the second row's float i: the masked load starts 8 floats early.
        base2[j] = xs.wrapping_add(v.x2[j]).wrapping_sub(COLS / 2);
        mask[j] = mask16(v.width[j], 0);
        mask2[j] = mask16(v.width2[j], COLS / 2);
    }
    for (t, &off) in offs.iter().enumerate() {
        let mut xv = [_mm512_setzero_ps(); V];
        for j in 0..V {
            xv[j] = _mm512_maskz_loadu_ps(mask[j], base[j].add(off));
            if PAIR {
                xv[j] = _mm512_mask_loadu_ps(xv[j], mask2[j], base2[j].wrapping_add(off));
            }
        }
        let wt = w.add(t * LANES);
        for (c, ac) in a.iter_mut().enumerate() {
            let wc = _mm512_set1_ps(*wt.add(c));
            for j in 0..V {
                ac[j] = _mm512_fmadd_ps(wc, xv[j], ac[j]);
            }
        }
    }
    a
}

/// Stores a [`block_8xv`] block's first `nco` channels, channel `c` at `out + c * cstride`,
/// with their epilogue applied in registers.
///
/// # Safety
/// AVX-512F must be available; each vector's lanes must be inside every channel's plane.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn store_8xv<const V: usize>(
    a: [[std::arch::x86_64::__m512; V]; LANES],
    v: &Vectors,
    (out, raw): (*mut f32, Option<*mut f32>),
    cstride: usize,
    nco: usize,
    ep: Option<&Epilogue>,
    co0: usize,
) {
    use std::arch::x86_64::*;
    // One vector (and its second row's half) at `to` (a macro: the intrinsics stay inline).
    macro_rules! put {
        ($to:expr, $c:expr, $j:expr, $r:expr) => {{
            let (to, c, j, r) = ($to, $c, $j, $r);
            _mm512_mask_storeu_ps(to.add(c * cstride + v.y[j]), mask16(v.width[j], 0), r);
            if v.width2[j] != 0 {
                let at = to
                    .wrapping_add(c * cstride + v.y2[j])
                    .wrapping_sub(COLS / 2);
                _mm512_mask_storeu_ps(at, mask16(v.width2[j], COLS / 2), r);
            }
        }};
    }
    for (c, ac) in a.iter().enumerate().take(nco) {
        for (j, &a) in ac.iter().enumerate() {
            if let Some(raw) = raw {
                put!(raw, c, j, a);
            }
            put!(out, c, j, epilogue_16(a, ep, co0 + c));
        }
    }
}

/// Channel `c`'s epilogue on 16 lanes in registers: the same operations, in the same order,
/// as [`Epilogue::apply`].
///
/// # Safety
/// AVX-512F must be available; `ep` must hold channel `c`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn epilogue_16(
    mut v: std::arch::x86_64::__m512,
    ep: Option<&Epilogue>,
    c: usize,
) -> std::arch::x86_64::__m512 {
    use std::arch::x86_64::*;
    if let Some(ep) = ep {
        let k = _mm512_set1_ps(ep.scale[c]);
        v = _mm512_add_ps(_mm512_mul_ps(v, k), _mm512_set1_ps(ep.shift[c]));
        if let Some(a) = ep.slope {
            // v where v > 0, else a * v (NaN compares false and stays NaN).
            let pos = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(v, _mm512_setzero_ps());
            v = _mm512_mask_blend_ps(pos, _mm512_mul_ps(v, _mm512_set1_ps(a)), v);
        }
    }
    v
}

/// Output channels of an AVX2 block: 4 channels x 3 vectors of 8 pixels are 12 of the 16
/// ymm registers, leaving 3 for the pixels and 1 for a weight (8 x 2 would spill).
#[cfg(target_arch = "x86_64")]
const AVX2_CH: usize = 4;

/// [`band`] with AVX2 and FMA: groups of up to three vectors of 8 pixels ([`Vectors::next`];
/// a row's last vector loaded whole from the slab's slack and stored masked), each run over
/// channel blocks `blks` in halves of [`AVX2_CH`] channels, with the same multiply-adds in
/// the same order as [`band`]'s blocks.
///
/// # Safety
/// As [`band`]; the slab is filled, holds [`SLACK`] floats past its end, and `offs` holds the
/// tap offsets.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn band_avx2(b: &Ready) {
    let (g, dst, (oy0, oy1)) = (b.g, b.dst, b.rows);
    let xs = b.slab.as_ptr();
    // The group's slab stays in cache across the channel blocks (the other order, each
    // block's weights kept across the groups, measured the same).
    let mut at = (oy0, 0);
    while at.0 < oy1 {
        let v = Vectors::next(g, b.lay, (oy0, oy1), &dst, (8, false), &mut at);
        for blk in b.blks.clone() {
            for c0 in (0..(g.cout - blk * LANES).min(LANES)).step_by(AVX2_CH) {
                part_avx2(g, b.wt, xs, b.offs, &v, &dst, b.ep, (blk, c0));
            }
        }
    }
}

/// One group of vectors `v` through channels `c0..c0 + 4` of channel block `blk`.
///
/// # Safety
/// As [`band_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn part_avx2(
    g: &Conv2dGeom,
    wt: &[f32],
    xs: *const f32,
    offs: &[usize],
    v: &Vectors,
    dst: &Dst,
    ep: Option<&Epilogue>,
    (blk, c0): (usize, usize),
) {
    let k = g.k();
    let co0 = blk * LANES;
    let nco = (g.cout - co0).min(LANES);
    let wb = wt[blk * k * LANES + c0..][..(k - 1) * LANES + AVX2_CH].as_ptr();
    let out = dst.channel(co0 + c0);
    let (c, n) = (dst.cstride, (nco - c0).min(AVX2_CH));
    macro_rules! block {
        ($n:literal) => {
            store_avx2(
                block_avx2::<$n>(offs, xs, v, wb),
                v,
                out,
                c,
                n,
                ep,
                co0 + c0,
            )
        };
    }
    match v.n {
        3 => block!(3),
        2 => block!(2),
        _ => block!(1),
    }
}

/// `a[c][v] = sum_t w[t][c] x[off_t + v.x[v]]` over every tap, for [`AVX2_CH`] channels (the
/// weights of tap `t` at `w + 8 t`) and `V` vectors of 8 pixels: each tap's `V` loads and 4
/// broadcasts feed `4 V` FMAs.
///
/// # Safety
/// AVX2 and FMA must be available; the slab at `xs` must hold 8 floats of each vector at every
/// offset in `offs`, and `w` [`AVX2_CH`] weights 8 floats apart per tap.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn block_avx2<const V: usize>(
    offs: &[usize],
    xs: *const f32,
    v: &Vectors,
    w: *const f32,
) -> [[std::arch::x86_64::__m256; V]; AVX2_CH] {
    use std::arch::x86_64::*;
    if V == 3 {
        let a = block_avx2_4x3(offs, [v.x[0], v.x[1], v.x[2]].map(|x| xs.add(x)), w);
        return std::array::from_fn(|c| std::array::from_fn(|j| a[c * 3 + j]));
    }
    let mut a = [[_mm256_setzero_ps(); V]; AVX2_CH];
    let mut base = [xs; V];
    for (b, &x) in base.iter_mut().zip(&v.x) {
        *b = xs.add(x);
    }
    for (t, &off) in offs.iter().enumerate() {
        let mut xv = [_mm256_setzero_ps(); V];
        for j in 0..V {
            xv[j] = _mm256_loadu_ps(base[j].add(off));
        }
        let wt = w.add(t * LANES);
        for (c, ac) in a.iter_mut().enumerate() {
            let wc = _mm256_broadcast_ss(&*wt.add(c));
            for j in 0..V {
                ac[j] = _mm256_fmadd_ps(wc, xv[j], ac[j]);
            }
        }
    }
    a
}

/// [`block_avx2`] for three vectors, in assembly: its 12 accumulators, 3 pixel vectors and a
/// broadcast weight take all 16 ymm registers, where LLVM spills an accumulator through the
/// stack every tap (a store-to-load chain that halves the speed). The same FMAs
/// (`acc = w * x + acc`) in the same order.
///
/// # Safety
/// AVX2 and FMA must be available; `offs` not empty, each base holding 8 floats at every
/// offset in `offs`, and `w` [`AVX2_CH`] weights 8 floats apart per tap.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn block_avx2_4x3(
    offs: &[usize],
    base: [*const f32; 3],
    w: *const f32,
) -> [std::arch::x86_64::__m256; 12] {
    use std::arch::x86_64::*;
    let mut a = [_mm256_setzero_ps(); 12];
    let [a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11] = &mut a;
    debug_assert!(!offs.is_empty());
    std::arch::asm!(
        "2:",
        "mov {o}, qword ptr [{offs}]",
        "vmovups ymm12, ymmword ptr [{b0} + 4*{o}]",
        "vmovups ymm13, ymmword ptr [{b1} + 4*{o}]",
        "vmovups ymm14, ymmword ptr [{b2} + 4*{o}]",
        "vbroadcastss ymm15, dword ptr [{w}]",
        "vfmadd231ps {a0}, ymm15, ymm12",
        "vfmadd231ps {a1}, ymm15, ymm13",
        "vfmadd231ps {a2}, ymm15, ymm14",
        "vbroadcastss ymm15, dword ptr [{w} + 4]",
        "vfmadd231ps {a3}, ymm15, ymm12",
        "vfmadd231ps {a4}, ymm15, ymm13",
        "vfmadd231ps {a5}, ymm15, ymm14",
        "vbroadcastss ymm15, dword ptr [{w} + 8]",
        "vfmadd231ps {a6}, ymm15, ymm12",
        "vfmadd231ps {a7}, ymm15, ymm13",
        "vfmadd231ps {a8}, ymm15, ymm14",
        "vbroadcastss ymm15, dword ptr [{w} + 12]",
        "vfmadd231ps {a9}, ymm15, ymm12",
        "vfmadd231ps {a10}, ymm15, ymm13",
        "vfmadd231ps {a11}, ymm15, ymm14",
        "add {offs}, 8",
        "add {w}, 32",
        "dec {n}",
        "jnz 2b",
        offs = inout(reg) offs.as_ptr() => _,
        n = inout(reg) offs.len() => _,
        w = inout(reg) w => _,
        o = out(reg) _,
        b0 = in(reg) base[0],
        b1 = in(reg) base[1],
        b2 = in(reg) base[2],
        a0 = inout(ymm_reg) *a0,
        a1 = inout(ymm_reg) *a1,
        a2 = inout(ymm_reg) *a2,
        a3 = inout(ymm_reg) *a3,
        a4 = inout(ymm_reg) *a4,
        a5 = inout(ymm_reg) *a5,
        a6 = inout(ymm_reg) *a6,
        a7 = inout(ymm_reg) *a7,
        a8 = inout(ymm_reg) *a8,
        a9 = inout(ymm_reg) *a9,
        a10 = inout(ymm_reg) *a10,
        a11 = inout(ymm_reg) *a11,
        out("ymm12") _,
        out("ymm13") _,
        out("ymm14") _,
        out("ymm15") _,
        options(nostack, readonly),
    );
    a
}

/// Stores a [`block_avx2`] block's first `n` channels, channel `c` at `out + c * cstride`,
/// with their epilogue applied in registers, each vector's lanes past its width masked off.
///
/// # Safety
/// AVX2 must be available; each vector's pixels must be inside every channel's plane.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn store_avx2<const V: usize>(
    a: [[std::arch::x86_64::__m256; V]; AVX2_CH],
    v: &Vectors,
    (out, raw): (*mut f32, Option<*mut f32>),
    cstride: usize,
    n: usize,
    ep: Option<&Epilogue>,
    co0: usize,
) {
    use std::arch::x86_64::*;
    let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    // One vector at `to`, its lanes past the row's width masked off (a macro: the
    // intrinsics stay inline).
    macro_rules! put {
        ($to:expr, $c:expr, $j:expr, $r:expr) => {{
            let (to, c, j, r): (*mut f32, usize, usize, __m256) = ($to, $c, $j, $r);
            let at = to.add(c * cstride + v.y[j]);
            if v.width[j] == 8 {
                _mm256_storeu_ps(at, r);
            } else {
                let mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(v.width[j] as i32), lanes);
                _mm256_maskstore_ps(at, mask, r);
            }
        }};
    }
    for (c, ac) in a.iter().enumerate().take(n) {
        for (j, &a) in ac.iter().enumerate() {
            if let Some(raw) = raw {
                put!(raw, c, j, a);
            }
            put!(out, c, j, epilogue_8(a, ep, co0 + c));
        }
    }
}

/// Channel `c`'s epilogue on 8 lanes in registers: the same operations, in the same order,
/// as [`Epilogue::apply`].
///
/// # Safety
/// AVX2 must be available; `ep` must hold channel `c`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn epilogue_8(
    mut v: std::arch::x86_64::__m256,
    ep: Option<&Epilogue>,
    c: usize,
) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    if let Some(ep) = ep {
        let k = _mm256_set1_ps(ep.scale[c]);
        v = _mm256_add_ps(_mm256_mul_ps(v, k), _mm256_set1_ps(ep.shift[c]));
        if let Some(a) = ep.slope {
            // v where v > 0, else a * v (NaN compares false and stays NaN).
            let pos = _mm256_cmp_ps::<_CMP_GT_OQ>(v, _mm256_setzero_ps());
            v = _mm256_blendv_ps(_mm256_mul_ps(v, _mm256_set1_ps(a)), v, pos);
        }
    }
    v
}

/// [`band`] with NEON: groups of up to three vectors of 4 pixels ([`Vectors::next`]; a row's
/// last vector loaded whole from the slab's slack, its lanes past the row not stored), each
/// run over channel blocks `blks` in 8 channels x 3 vectors: 24 of aarch64's 32 registers
/// accumulate, each tap's 8 weights are two loads used lane by lane.
///
/// # Safety
/// As [`band_avx2`].
#[cfg(target_arch = "aarch64")]
unsafe fn band_neon(b: &Ready) {
    let (g, dst, (oy0, oy1)) = (b.g, b.dst, b.rows);
    let k = g.k();
    let xs = b.slab.as_ptr();
    let mut at = (oy0, 0);
    while at.0 < oy1 {
        let v = Vectors::next(g, b.lay, (oy0, oy1), &dst, (4, false), &mut at);
        for blk in b.blks.clone() {
            let wb = b.wt[blk * k * LANES..][..k * LANES].as_ptr();
            let co0 = blk * LANES;
            let nco = (g.cout - co0).min(LANES);
            let out = dst.channel(co0);
            let (c, v) = (dst.cstride, &v);
            macro_rules! block {
                ($n:literal) => {
                    store_neon(
                        block_neon::<$n>(b.offs, xs, v, wb),
                        v,
                        out,
                        c,
                        nco,
                        b.ep,
                        co0,
                    )
                };
            }
            match v.n {
                3 => block!(3),
                2 => block!(2),
                _ => block!(1),
            }
        }
    }
}

/// `a[c][v] = sum_t w[t][c] x[off_t + v.x[v]]` over every tap, for 8 channels and `V` vectors
/// of 4 pixels.
///
/// # Safety
/// The slab at `xs` must hold 4 floats of each vector at every offset in `offs`, and `w` 8
/// weights per tap.
#[cfg(target_arch = "aarch64")]
#[inline]
unsafe fn block_neon<const V: usize>(
    offs: &[usize],
    xs: *const f32,
    v: &Vectors,
    w: *const f32,
) -> [[std::arch::aarch64::float32x4_t; V]; LANES] {
    use std::arch::aarch64::*;
    let mut a = [[vdupq_n_f32(0.0); V]; LANES];
    let mut base = [xs; V];
    for (b, &x) in base.iter_mut().zip(&v.x) {
        *b = xs.add(x);
    }
    for (t, &off) in offs.iter().enumerate() {
        let mut xv = [vdupq_n_f32(0.0); V];
        for j in 0..V {
            xv[j] = vld1q_f32(base[j].add(off));
        }
        let (w0, w1) = (vld1q_f32(w.add(t * LANES)), vld1q_f32(w.add(t * LANES + 4)));
        for j in 0..V {
            a[0][j] = vfmaq_laneq_f32::<0>(a[0][j], xv[j], w0);
            a[1][j] = vfmaq_laneq_f32::<1>(a[1][j], xv[j], w0);
            a[2][j] = vfmaq_laneq_f32::<2>(a[2][j], xv[j], w0);
            a[3][j] = vfmaq_laneq_f32::<3>(a[3][j], xv[j], w0);
            a[4][j] = vfmaq_laneq_f32::<0>(a[4][j], xv[j], w1);
            a[5][j] = vfmaq_laneq_f32::<1>(a[5][j], xv[j], w1);
            a[6][j] = vfmaq_laneq_f32::<2>(a[6][j], xv[j], w1);
            a[7][j] = vfmaq_laneq_f32::<3>(a[7][j], xv[j], w1);
        }
    }
    a
}

/// Stores a [`block_neon`] block's first `nco` channels, channel `c` at `out + c * cstride`,
/// with their epilogue applied in registers (the same operations, in the same order, as
/// [`Epilogue::apply`]); a vector narrower than 4 goes through a copy.
///
/// # Safety
/// Each vector's pixels must be inside every channel's plane.
#[cfg(target_arch = "aarch64")]
#[inline]
unsafe fn store_neon<const V: usize>(
    a: [[std::arch::aarch64::float32x4_t; V]; LANES],
    v: &Vectors,
    (out, raw): (*mut f32, Option<*mut f32>),
    cstride: usize,
    nco: usize,
    ep: Option<&Epilogue>,
    co0: usize,
) {
    use std::arch::aarch64::*;
    // One vector at `to`; one narrower than 4 through a copy.
    let put = |to: *mut f32, c: usize, j: usize, r: float32x4_t| {
        let at = to.add(c * cstride + v.y[j]);
        if v.width[j] == 4 {
            vst1q_f32(at, r);
        } else {
            let mut tmp = [0f32; 4];
            vst1q_f32(tmp.as_mut_ptr(), r);
            std::ptr::copy_nonoverlapping(tmp.as_ptr(), at, v.width[j]);
        }
    };
    for (c, ac) in a.iter().enumerate().take(nco) {
        for (j, &a) in ac.iter().enumerate() {
            if let Some(raw) = raw {
                put(raw, c, j, a);
            }
            let mut r = a;
            if let Some(ep) = ep {
                let (k, b) = (ep.scale[co0 + c], ep.shift[co0 + c]);
                r = vaddq_f32(vmulq_f32(r, vdupq_n_f32(k)), vdupq_n_f32(b));
                if let Some(s) = ep.slope {
                    // r where r > 0, else s * r (NaN compares false and stays NaN).
                    let pos = vcgtq_f32(r, vdupq_n_f32(0.0));
                    r = vbslq_f32(pos, r, vmulq_f32(r, vdupq_n_f32(s)));
                }
            }
            put(out, c, j, r);
        }
    }
}

crate::multiversion! {
/// The same block for any width up to 8, in plain Rust (the level without hand-written
/// kernels).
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
}
