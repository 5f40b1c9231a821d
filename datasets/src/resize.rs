//! Resizing as PIL does (`Image.resize((w, h), Image.BILINEAR)`, Pillow's `ImagingResample`
//! for 8-bit images), and the network's input layout.
//!
//! Pillow resamples separably: a horizontal pass into an 8-bit intermediate, then a vertical
//! pass. For each output pixel `xx` the source centre is `(xx + 0.5) * scale`
//! (`scale = in / out`); the triangle filter is stretched by `max(scale, 1)` when shrinking,
//! which is what makes the downscale antialiased. The weights are normalised per output pixel
//! and turned into fixed point with 22 fractional bits (`PRECISION_BITS = 32 - 8 - 2`); sums
//! start at half a unit and are shifted down and clipped to 0..=255.

use crate::error::{DataError, Result};
use crate::image::Image;
use rayon::prelude::*;

const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Fixed-point weights of a 1-D resampling: output pixel `i` reads source pixels
/// `start[i] .. start[i] + len[i]` with weights `k[i * ksize ..]`.
struct Coeffs {
    ksize: usize,
    start: Vec<usize>,
    len: Vec<usize>,
    k: Vec<i32>,
}

fn triangle(x: f64) -> f64 {
    let x = x.abs();
    if x < 1.0 {
        1.0 - x
    } else {
        0.0
    }
}

/// Pillow's `precompute_coeffs` with the bilinear filter, then `normalize_coeffs_8bpc`.
fn coeffs(in_size: usize, out_size: usize) -> Coeffs {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = filterscale;
    let ksize = support.ceil() as usize * 2 + 1;
    let mut c = Coeffs {
        ksize,
        start: Vec::with_capacity(out_size),
        len: Vec::with_capacity(out_size),
        k: vec![0; out_size * ksize],
    };
    let ss = 1.0 / filterscale;
    let mut w = vec![0.0f64; ksize];
    for xx in 0..out_size {
        let center = (xx as f64 + 0.5) * scale;
        // C's `(int)` truncates toward zero, as `as i64` does.
        let xmin = ((center - support + 0.5) as i64).max(0);
        let xmax = ((center + support + 0.5) as i64).min(in_size as i64);
        let n = (xmax - xmin).clamp(0, ksize as i64) as usize;
        let mut total = 0.0;
        for (x, wx) in w.iter_mut().enumerate().take(n) {
            *wx = triangle(((x as i64 + xmin) as f64 - center + 0.5) * ss);
            total += *wx;
        }
        for (x, &wx) in w.iter().enumerate().take(n) {
            let v = if total != 0.0 { wx / total } else { wx };
            // The weights are never negative, so rounding is `(int)(0.5 + v * 2^22)`.
            c.k[xx * ksize + x] = (0.5 + v * (1u32 << PRECISION_BITS) as f64) as i32;
        }
        c.start.push(xmin as usize);
        c.len.push(n);
    }
    c
}

/// Pillow's `clip8`: the fixed-point sum back to 8 bits.
fn clip8(ss: i32) -> u8 {
    (ss >> PRECISION_BITS).clamp(0, 255) as u8
}

/// One pass: resamples `src` (`width x height x ch`) along x (`horizontal`) or y.
fn pass(
    src: &[u8],
    (width, height, ch): (usize, usize, usize),
    c: &Coeffs,
    horizontal: bool,
) -> Vec<u8> {
    let out_n = c.start.len();
    let (ow, oh) = if horizontal {
        (out_n, height)
    } else {
        (width, out_n)
    };
    let mut out = vec![0u8; ow * oh * ch];
    // Distance between neighbouring source pixels along the pass.
    let step = if horizontal { ch } else { width * ch };
    for y in 0..oh {
        for x in 0..ow {
            let (i, base) = if horizontal {
                (x, y * width * ch)
            } else {
                (y, x * ch)
            };
            let k = &c.k[i * c.ksize..i * c.ksize + c.len[i]];
            let first = base + c.start[i] * step;
            for b in 0..ch {
                let mut ss = 1i32 << (PRECISION_BITS - 1);
                for (j, &kj) in k.iter().enumerate() {
                    ss += src[first + j * step + b] as i32 * kj;
                }
                out[(y * ow + x) * ch + b] = clip8(ss);
            }
        }
    }
    out
}

/// `img` resized to `w x h` exactly as Pillow's `Image.resize((w, h), Image.BILINEAR)` does
/// for 8-bit images (any channel count, each channel on its own). A pass whose size does not
/// change is skipped, as in Pillow. An image whose data length disagrees with its size is read
/// as if padded with zeros (or cut) to the right length.
pub fn resize_bilinear_antialias(img: &Image, w: usize, h: usize) -> Image {
    let (iw, ih, ch) = (img.width, img.height, img.channels);
    if w == 0 || h == 0 {
        return Image::new(w, h, ch);
    }
    let fixed;
    let mut data: &[u8] = &img.data;
    if data.len() != iw * ih * ch {
        let mut d = img.data.clone();
        d.resize(iw * ih * ch, 0);
        fixed = d;
        data = &fixed;
    }
    let horiz;
    let (mut cur, mut cw) = (data, iw);
    if w != iw {
        horiz = pass(data, (iw, ih, ch), &coeffs(iw, w), true);
        cur = &horiz;
        cw = w;
    }
    let out = if h != ih {
        pass(cur, (cw, ih, ch), &coeffs(ih, h), false)
    } else {
        cur.to_vec()
    };
    Image {
        width: w,
        height: h,
        channels: ch,
        data: out,
    }
}

/// Writes `img` as the network reads a frame: CHW floats `v/255 - 0.5`, R, G, B planes (a grey
/// image fills all three). `out` must hold `3 * height * width` values.
pub fn to_network_input(img: &Image, out: &mut [f32]) -> Result<()> {
    let n = img.width * img.height;
    if out.len() != 3 * n || img.data.len() != n * img.channels || !matches!(img.channels, 1 | 3) {
        return Err(DataError::Invalid(format!(
            "network input: a {}x{}x{} image ({} bytes) into {} values (want {})",
            img.width,
            img.height,
            img.channels,
            img.data.len(),
            out.len(),
            3 * n
        )));
    }
    let lut: [f32; 256] = std::array::from_fn(|v| v as f32 / 255.0 - 0.5);
    // Each task writes one row of one plane; rows keep the parallel split coarse.
    let (w, ch) = (img.width, img.channels);
    if n == 0 {
        return Ok(());
    }
    out.par_chunks_mut(w).enumerate().for_each(|(r, o)| {
        let (c, y) = (r / img.height, r % img.height);
        let b = if ch == 3 { c } else { 0 };
        let src = &img.data[y * w * ch..(y + 1) * w * ch];
        for (o, px) in o.iter_mut().zip(src.chunks_exact(ch)) {
            *o = lut[px[b] as usize];
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: usize, h: usize, ch: usize, data: Vec<u8>) -> Image {
        Image {
            width: w,
            height: h,
            channels: ch,
            data,
        }
    }

    /// The test pattern also used to make the Pillow reference values below.
    fn pattern(w: usize, h: usize, ch: usize) -> Image {
        let mut d = Vec::with_capacity(w * h * ch);
        for y in 0..h {
            for x in 0..w {
                for c in 0..ch {
                    d.push(((x * 7 + y * 13 + c * 50 + (x * y) % 31) % 256) as u8);
                }
            }
        }
        img(w, h, ch, d)
    }

    #[test]
    fn identity_and_constant() {
        let a = pattern(9, 4, 3);
        assert_eq!(resize_bilinear_antialias(&a, 9, 4), a);
        let c = img(13, 7, 3, [17u8, 200, 99].repeat(13 * 7));
        for (w, h) in [(5, 3), (20, 11), (13, 2), (1, 1), (0, 4)] {
            let r = resize_bilinear_antialias(&c, w, h);
            assert_eq!(r.data, [17u8, 200, 99].repeat(w * h), "{w}x{h}");
        }
    }

    #[test]
    fn hand_computed_1d_cases() {
        // 4 -> 2: scale 2, support 2, centres 1 and 3. Output 0 reads pixels 0..3 with
        // triangle((x - 1 + 0.5) / 2) = 0.75, 0.75, 0.25, normalised 3/7, 3/7, 1/7:
        // (3*0 + 3*70 + 140) / 7 = 50. Output 1 reads pixels 1..4 with 1/7, 3/7, 3/7:
        // (70 + 3*140 + 3*210) / 7 = 160.
        let r = resize_bilinear_antialias(&img(4, 1, 1, vec![0, 70, 140, 210]), 2, 1);
        assert_eq!(r.data, vec![50, 160]);
        // 2 -> 4: scale 0.5, support 1, centres 0.25, 0.75, 1.25, 1.75. Output 0 reads only
        // pixel 0; output 1 reads pixels 0, 1 with triangle(-0.25) = 0.75 and
        // triangle(0.75) = 0.25: 0.75*10 + 0.25*50 = 20; output 2 mirrors it:
        // 0.25*10 + 0.75*50 = 40; output 3 reads only pixel 1.
        let r = resize_bilinear_antialias(&img(2, 1, 1, vec![10, 50]), 4, 1);
        assert_eq!(r.data, vec![10, 20, 40, 50]);
        // The same along y (the vertical pass).
        let r = resize_bilinear_antialias(&img(1, 2, 1, vec![10, 50]), 1, 4);
        assert_eq!(r.data, vec![10, 20, 40, 50]);
    }

    #[test]
    fn matches_pillow() {
        // Reference outputs of Pillow 13.0.0, `Image.fromarray(pattern).resize((w, h),
        // Image.BILINEAR)`, for the pattern above (RGB unless the channel count is 1).
        // (width, height, channels, new width, new height) and the output.
        type Case = ((usize, usize, usize, usize, usize), &'static [u8]);
        #[rustfmt::skip]
        let cases: [Case; 5] = [
            ((7, 5, 3, 3, 2), &[20, 70, 120, 37, 87, 137, 54, 104, 154, 48, 98, 148, 69, 119,
                169, 90, 140, 190]),
            ((7, 5, 3, 10, 8), &[0, 50, 100, 4, 54, 104, 9, 59, 109, 14, 64, 114, 19, 69, 119,
                23, 73, 123, 28, 78, 128, 33, 83, 133, 38, 88, 138, 42, 92, 142, 6, 56, 106, 10,
                60, 110, 15, 65, 115, 21, 71, 121, 26, 76, 126, 30, 80, 130, 35, 85, 135, 41, 91,
                141, 46, 96, 146, 50, 100, 150, 14, 64, 114, 18, 68, 118, 24, 74, 124, 30, 80,
                130, 35, 85, 135, 41, 91, 141, 46, 96, 146, 52, 102, 152, 58, 108, 158, 62, 112,
                162, 22, 72, 122, 27, 77, 127, 33, 83, 133, 39, 89, 139, 45, 95, 145, 51, 101,
                151, 57, 107, 157, 63, 113, 163, 69, 119, 169, 74, 124, 174, 30, 80, 130, 35,
                85, 135, 42, 92, 142, 49, 99, 149, 55, 105, 155, 61, 111, 161, 67, 117, 167, 75,
                125, 175, 81, 131, 181, 86, 136, 186, 38, 88, 138, 43, 93, 143, 51, 101, 151,
                58, 108, 158, 65, 115, 165, 71, 121, 171, 78, 128, 178, 86, 136, 186, 93, 143,
                193, 98, 148, 198, 46, 96, 146, 52, 102, 152, 60, 110, 160, 67, 117, 167, 74,
                124, 174, 82, 132, 182, 89, 139, 189, 97, 147, 197, 104, 154, 204, 110, 160,
                210, 52, 102, 152, 58, 108, 158, 66, 116, 166, 73, 123, 173, 81, 131, 181, 89,
                139, 189, 97, 147, 197, 104, 154, 204, 112, 162, 212, 118, 168, 218]),
            ((7, 5, 3, 7, 3), &[6, 56, 106, 13, 63, 113, 20, 70, 120, 28, 78, 128, 35, 85, 135,
                43, 93, 143, 50, 100, 150, 26, 76, 126, 35, 85, 135, 44, 94, 144, 53, 103, 153,
                62, 112, 162, 71, 121, 171, 80, 130, 180, 46, 96, 146, 57, 107, 157, 68, 118,
                168, 78, 128, 178, 89, 139, 189, 99, 149, 199, 110, 160, 210]),
            ((7, 5, 3, 4, 5), &[4, 54, 104, 15, 65, 115, 27, 77, 127, 38, 88, 138, 17, 67, 117,
                30, 80, 130, 44, 94, 144, 57, 107, 157, 31, 81, 131, 45, 95, 145, 61, 111, 161,
                75, 125, 175, 44, 94, 144, 60, 110, 160, 78, 128, 178, 94, 144, 194, 58, 108,
                158, 75, 125, 175, 95, 145, 195, 112, 162, 212]),
            ((11, 6, 1, 4, 3), &[18, 38, 58, 78, 43, 67, 92, 113, 69, 97, 119, 130]),
        ];
        for ((w, h, ch, ow, oh), want) in cases {
            let r = resize_bilinear_antialias(&pattern(w, h, ch), ow, oh);
            assert_eq!((r.width, r.height, r.channels), (ow, oh, ch));
            assert_eq!(r.data, want, "{w}x{h}x{ch} -> {ow}x{oh}");
        }
        // A 9 -> 2 shrink (scale 4.5, 9 or 10 taps), from the same Pillow.
        let r = resize_bilinear_antialias(
            &img(9, 1, 1, vec![200, 3, 77, 255, 0, 128, 64, 9, 250]),
            2,
            1,
        );
        assert_eq!(r.data, vec![107, 98]);
    }

    #[test]
    fn matches_pillow_at_kitti_size() {
        // KITTI's 1241 x 376 to the network's 512 x 256 (non-integer scales 2.42 and 1.47).
        // Pillow 13.0.0 gives these pixels, this sum, and sum(v[i] * (i % 9973)) over the
        // flattened HWC output.
        let r = resize_bilinear_antialias(&pattern(1241, 376, 3), 512, 256);
        let px = |y: usize, x: usize| &r.data[(y * 512 + x) * 3..(y * 512 + x) * 3 + 3];
        assert_eq!(px(0, 0), [12, 62, 112]);
        assert_eq!(px(100, 200), [206, 46, 50]);
        assert_eq!(px(255, 511), [181, 44, 94]);
        assert_eq!(px(17, 333), [112, 162, 212]);
        let sum: u64 = r.data.iter().map(|&v| v as u64).sum();
        assert_eq!(sum, 50_134_987);
        let wsum: u64 = r
            .data
            .iter()
            .enumerate()
            .map(|(i, &v)| v as u64 * (i % 9973) as u64)
            .sum();
        assert_eq!(wsum, 248_414_593_691);
    }

    #[test]
    fn network_input_layout() {
        let a = img(2, 1, 3, vec![0, 51, 255, 102, 153, 204]);
        let mut out = vec![0.0; 6];
        to_network_input(&a, &mut out).unwrap();
        // R plane, G plane, B plane.
        let want = [0, 102, 51, 153, 255, 204].map(|v| v as f32 / 255.0 - 0.5);
        assert_eq!(out, want);
        assert_eq!(out[0], -0.5);
        assert_eq!(out[4], 0.5);
        let g = img(2, 1, 1, vec![51, 255]);
        to_network_input(&g, &mut out).unwrap();
        assert_eq!(
            out,
            [51, 255, 51, 255, 51, 255].map(|v| v as f32 / 255.0 - 0.5)
        );
        assert!(to_network_input(&g, &mut out[..5]).is_err());
    }
}
