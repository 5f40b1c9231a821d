//! Linear filters on HWC-interleaved f32 planes with edge-replicating borders (scipy's
//! `mode='nearest'`, ImageMagick's default "edge" virtual pixels), in place.
//!
//! Every filter is a weighted sum of shifted copies of the image. Rows are padded once with
//! replicated edge pixels so each tap is a plain slice; output rows run in parallel, and each
//! row is built in register-sized blocks that loop over all taps (one load and one
//! multiply-add per value and tap, no store traffic per tap).

use rayon::prelude::*;
use std::cell::RefCell;

/// One filter tap: the output at `(x, y)` gains `w * src(x + dx, y + dy)` (gather form).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Tap {
    pub dx: isize,
    pub dy: isize,
    pub w: f32,
}

thread_local! {
    static POOL: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// A buffer of `len` values (contents unspecified), reusing one this thread gave back:
/// multi-megabyte buffers freed every frame return to the OS, and faulting them in again
/// costs as much as the filters themselves.
pub(crate) fn take(len: usize) -> Vec<f32> {
    let mut v = POOL
        .with(|p| p.try_borrow_mut().ok().and_then(|mut p| p.pop()))
        .unwrap_or_default();
    v.resize(len, 0.0);
    v
}

/// Returns a buffer from [`take`] for reuse (at most four are kept per thread).
pub(crate) fn give(v: Vec<f32>) {
    POOL.with(|p| {
        if let Ok(mut p) = p.try_borrow_mut() {
            if p.len() < 4 {
                p.push(v);
            }
        }
    });
}

/// Values per block accumulated in registers: eight AVX2 vectors, enough independent sums to
/// hide the multiply-add latency.
const BLOCK: usize = 64;

tensor::multiversion! {
/// `out[i] = sum_k w_k src_k[i]` (fused multiply-adds), blockwise so the partial sums stay in
/// registers.
fn weighted_sum(out: &mut [f32], srcs: &[(&[f32], f32)]) {
    let start = out.len() - out.len() % BLOCK;
    for (b, o) in out[..start].chunks_exact_mut(BLOCK).enumerate() {
        let mut acc = [0.0f32; BLOCK];
        for &(s, w) in srcs {
            let s = &s[b * BLOCK..(b + 1) * BLOCK];
            acc.iter_mut()
                .zip(s)
                .for_each(|(a, s)| *a = w.mul_add(*s, *a));
        }
        o.copy_from_slice(&acc);
    }
    for (i, o) in out.iter_mut().enumerate().skip(start) {
        *o = srcs.iter().fold(0.0, |a, &(s, w)| w.mul_add(s[i], a));
    }
}
}

/// A copy of `src` with `pad` replicated edge pixels left and right of every row.
fn pad_rows(src: &[f32], width: usize, ch: usize, pad: usize) -> Vec<f32> {
    let (row, prow) = (width * ch, (width + 2 * pad) * ch);
    let mut out = take(src.len() / row * prow);
    out.par_chunks_mut(prow)
        .zip(src.par_chunks(row))
        .for_each(|(p, r)| {
            let (left, rest) = p.split_at_mut(pad * ch);
            let (mid, right) = rest.split_at_mut(row);
            left.chunks_exact_mut(ch)
                .for_each(|px| px.copy_from_slice(&r[..ch]));
            mid.copy_from_slice(r);
            right
                .chunks_exact_mut(ch)
                .for_each(|px| px.copy_from_slice(&r[row - ch..]));
        });
    out
}

/// Output rows per parallel task of a filter.
const ROWS: usize = 8;

/// `dst = taps * src` where `src` rows carry `pad` edge pixels each side (`pad >= |dx|`).
fn convolve_padded(
    src: &[f32],
    pad: usize,
    dst: &mut [f32],
    (width, height, ch): (usize, usize, usize),
    taps: &[Tap],
) {
    let (row, prow) = (width * ch, (width + 2 * pad) * ch);
    // Bands of rows per task: neighbouring output rows share most of their source rows,
    // which then stay in cache.
    dst.par_chunks_mut(row * ROWS)
        .enumerate()
        .for_each(|(b, band)| {
            let mut srcs: Vec<(&[f32], f32)> = Vec::with_capacity(taps.len());
            for (r, o) in band.chunks_exact_mut(row).enumerate() {
                let y = b * ROWS + r;
                srcs.clear();
                srcs.extend(taps.iter().map(|t| {
                    let sy = (y as isize + t.dy).clamp(0, height as isize - 1) as usize;
                    let x0 = sy * prow + (pad as isize + t.dx) as usize * ch;
                    (&src[x0..x0 + row], t.w)
                }));
                weighted_sum(o, &srcs);
            }
        });
}

/// Correlates the image in `data` with `taps`, in place.
pub(crate) fn convolve(data: &mut [f32], width: usize, height: usize, ch: usize, taps: &[Tap]) {
    let pad = taps.iter().map(|t| t.dx.unsigned_abs()).max().unwrap_or(0);
    let padded = pad_rows(data, width, ch, pad);
    convolve_padded(&padded, pad, data, (width, height, ch), taps);
    give(padded);
}

/// Applies the centred 1-D kernel `k` (odd length) along x, then along y, in place.
pub(crate) fn separable(data: &mut [f32], width: usize, height: usize, ch: usize, k: &[f32]) {
    let r = k.len() / 2;
    let along = |horizontal: bool| -> Vec<Tap> {
        k.iter()
            .enumerate()
            .map(|(i, &w)| {
                let d = i as isize - r as isize;
                let (dx, dy) = if horizontal { (d, 0) } else { (0, d) };
                Tap { dx, dy, w }
            })
            .collect()
    };
    let dims = (width, height, ch);
    let padded = pad_rows(data, width, ch, r);
    let mut tmp = take(data.len());
    convolve_padded(&padded, r, &mut tmp, dims, &along(true));
    convolve_padded(&tmp, 0, data, dims, &along(false));
    give(tmp);
    give(padded);
}

/// scipy.ndimage's Gaussian kernel: radius `int(truncate * sigma + 0.5)`, weights
/// `exp(-x^2 / (2 sigma^2))` normalised to sum 1 (computed in f64 as scipy does).
pub(crate) fn gaussian_kernel(sigma: f64, truncate: f64) -> Vec<f32> {
    let r = (truncate * sigma + 0.5) as i64;
    normalised((-r..=r).map(|x| (-0.5 * (x * x) as f64 / (sigma * sigma)).exp()))
}

/// OpenCV's `getGaussianKernel(ksize, sigma)` for a fixed odd `ksize` (ImageNet-C's disk
/// anti-aliasing uses 3 or 5 taps).
pub(crate) fn fixed_gaussian_kernel(ksize: usize, sigma: f64) -> Vec<f32> {
    let r = (ksize / 2) as i64;
    normalised((-r..=r).map(|x| (-0.5 * (x * x) as f64 / (sigma * sigma)).exp()))
}

/// A box filter of odd width `k`.
pub(crate) fn box_kernel(k: usize) -> Vec<f32> {
    vec![1.0 / k as f32; k]
}

fn normalised(w: impl Iterator<Item = f64>) -> Vec<f32> {
    let w: Vec<f64> = w.collect();
    let sum: f64 = w.iter().sum();
    w.iter().map(|v| (v / sum) as f32).collect()
}

/// ImageMagick's `-motion-blur radius x sigma + angle` kernel (MotionBlurImage): a one-sided
/// line of `2 * ceil(radius) + 1` taps at offsets `round(i cos a, i sin a)` weighted
/// `exp(-i^2 / (2 sigma^2))`, normalised; taps landing on the same pixel are merged.
pub(crate) fn motion_taps(radius: f32, sigma: f32, angle_deg: f32) -> Vec<Tap> {
    let n = 2 * radius.max(0.0).ceil() as usize + 1;
    let (sin, cos) = angle_deg.to_radians().sin_cos();
    let w = normalised((0..n).map(|i| (-((i * i) as f64) / (2.0 * (sigma as f64).powi(2))).exp()));
    let mut taps: Vec<Tap> = Vec::with_capacity(n);
    for (i, w) in w.into_iter().enumerate() {
        // ImageMagick rounds with ceil(v - 0.5).
        let dx = (i as f32 * cos - 0.5).ceil() as isize;
        let dy = (i as f32 * sin - 0.5).ceil() as isize;
        match taps.iter_mut().find(|t| t.dx == dx && t.dy == dy) {
            Some(t) => t.w += w,
            None => taps.push(Tap { dx, dy, w }),
        }
    }
    taps
}

/// Correlates the image in `data` with a flat disk of lattice points
/// `dx^2 + dy^2 <= radius^2` (weights 1/N), in place. Each disk row is a horizontal run,
/// summed in O(1) per pixel from row prefix sums, so the cost grows with the radius, not its
/// square.
pub(crate) fn disk(data: &mut [f32], width: usize, height: usize, ch: usize, radius: usize) {
    let r = radius as isize;
    let half: Vec<usize> = (-r..=r)
        .map(|dy| ((r * r - dy * dy) as f64).sqrt().floor() as usize)
        .collect();
    let n: usize = half.iter().map(|h| 2 * h + 1).sum();
    // prefix row y, entry j * ch + c: the sum of the first j padded pixels of channel c.
    let padded = pad_rows(data, width, ch, radius);
    let (wp, prow) = ((width + 2 * radius) * ch, (width + 2 * radius + 1) * ch);
    let mut prefix = take(height * prow);
    prefix
        .par_chunks_mut(prow)
        .zip(padded.par_chunks(wp))
        .for_each(|(p, row)| {
            let mut acc = [0.0f32; 3];
            p[..ch].fill(0.0);
            for (px, out) in row.chunks_exact(ch).zip(p[ch..].chunks_exact_mut(ch)) {
                for ((a, &v), o) in acc.iter_mut().zip(px).zip(out) {
                    *a += v;
                    *o = *a;
                }
            }
        });
    give(padded);
    let inv = 1.0 / n as f32;
    let row = width * ch;
    data.par_chunks_mut(row).enumerate().for_each(|(y, o)| {
        // Output pixel x covers padded pixels x + radius - h ..= x + radius + h: prefix entry
        // x + radius + h + 1 minus entry x + radius - h.
        let mut srcs: Vec<(&[f32], f32)> = Vec::with_capacity(2 * half.len());
        for (k, &h) in half.iter().enumerate() {
            let sy = (y as isize + k as isize - r).clamp(0, height as isize - 1) as usize;
            let p = &prefix[sy * prow..(sy + 1) * prow];
            srcs.push((&p[(radius + h + 1) * ch..][..row], inv));
            srcs.push((&p[(radius - h) * ch..][..row], -inv));
        }
        weighted_sum(o, &srcs);
    });
    give(prefix);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convolution_replicates_edges() {
        // Row of 4 grey pixels [1 2 3 4]: tap dx = +2 reads [3 4 4 4]; plus 2 x tap dx = -3
        // reads 2 x [1 1 1 1]. A second row [5 6 7 8] checks dy: tap (0, +1) on row 1 clamps
        // to row 1 itself.
        let mut d = vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        let taps = [
            Tap {
                dx: 2,
                dy: 0,
                w: 1.0,
            },
            Tap {
                dx: -3,
                dy: 0,
                w: 2.0,
            },
        ];
        convolve(&mut d, 4, 2, 1, &taps);
        assert_eq!(d, [5.0, 6.0, 6.0, 6.0, 17.0, 18.0, 18.0, 18.0]);
        let mut d = vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        convolve(
            &mut d,
            4,
            2,
            1,
            &[Tap {
                dx: 0,
                dy: 1,
                w: 1.0,
            }],
        );
        assert_eq!(d, [5.0, 6.0, 7.0, 8.0, 5.0, 6.0, 7.0, 8.0]);
        // Two channels, pixels (1,10) (2,20), shifted far right: all the edge pixel.
        let mut d = vec![1.0, 10.0, 2.0, 20.0];
        convolve(
            &mut d,
            2,
            1,
            2,
            &[Tap {
                dx: 9,
                dy: 0,
                w: 1.0,
            }],
        );
        assert_eq!(d, [2.0, 20.0, 2.0, 20.0]);
    }

    #[test]
    fn blocks_and_remainder_agree() {
        // 3 x 37 = 111 values: a full block of 64 and a remainder of 47, against the
        // direct sum of 0.5 * left neighbour + 0.25 * itself (edges replicated).
        let (w, ch) = (37, 3);
        let src: Vec<f32> = (0..w * ch).map(|i| (i * 7 % 11) as f32).collect();
        let mut d = src.clone();
        let taps = [
            Tap {
                dx: -1,
                dy: 0,
                w: 0.5,
            },
            Tap {
                dx: 0,
                dy: 0,
                w: 0.25,
            },
        ];
        convolve(&mut d, w, 1, ch, &taps);
        for x in 0..w {
            for c in 0..ch {
                let left = src[x.saturating_sub(1) * ch + c];
                assert_eq!(
                    d[x * ch + c],
                    0.5 * left + 0.25 * src[x * ch + c],
                    "{x} {c}"
                );
            }
        }
    }

    #[test]
    fn gaussian_kernel_matches_scipy() {
        // scipy.ndimage._gaussian_kernel1d(1.0, 0, 4) = exp(-x^2/2)/sum, x=-4..4:
        // centre 1/(1 + 2(e^-0.5 + e^-2 + e^-4.5 + e^-8)) = 0.39894346.
        let k = gaussian_kernel(1.0, 4.0);
        assert_eq!(k.len(), 9);
        assert!((k[4] - 0.398_943_46).abs() < 1e-7, "{}", k[4]);
        assert_eq!(gaussian_kernel(6.0, 4.0).len(), 49);
    }

    #[test]
    fn motion_kernel_follows_imagemagick() {
        // radius 2 -> 5 taps; angle 0 is a horizontal trail to the right (dx = 0..4);
        // sigma 1: weights e^(-i^2/2) normalised, first 1/(1+e^-.5+e^-2+e^-4.5+e^-8) = 0.57034966.
        let t = motion_taps(2.0, 1.0, 0.0);
        assert_eq!(
            t.iter().map(|t| (t.dx, t.dy)).collect::<Vec<_>>(),
            [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0)]
        );
        assert!((t[0].w - 0.570_349_66).abs() < 1e-6, "{}", t[0].w);
        // -90 degrees points up (y grows downwards): offsets (0, -i).
        let t = motion_taps(1.0, 5.0, -90.0);
        assert_eq!(
            t.iter().map(|t| (t.dx, t.dy)).collect::<Vec<_>>(),
            [(0, 0), (0, -1), (0, -2)]
        );
    }

    #[test]
    fn disk_spreads_a_point_evenly() {
        // Radius 2: rows dy = 0, +-1 have half-widths 2, 1 -> 5 + 3 + 3; dy = +-2: 1 each:
        // N = 13 lattice points, each weighted 1/13.
        let (w, h) = (9, 9);
        let mut src = vec![0.0; w * h];
        src[4 * w + 4] = 1.0;
        let mut out = src.clone();
        disk(&mut out, w, h, 1, 2);
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f32 - 4.0, y as f32 - 4.0);
                let want = if dx * dx + dy * dy <= 4.0 {
                    1.0 / 13.0
                } else {
                    0.0
                };
                assert!(
                    (out[y * w + x] - want).abs() < 1e-6,
                    "({x},{y}) {}",
                    out[y * w + x]
                );
            }
        }
    }
}
