//! Camera frames as the network reads them.
//!
//! A [`Frame`] is an 8-bit image of any size, RGB or grey, row-major with channels interleaved
//! (as camera drivers and PNG decoders give them). [`Resizer::to_network`] writes it as the
//! network's input: resized to the model's `H x W` exactly as Pillow's
//! `Image.resize((W, H), Image.BILINEAR)` does (the reference pipeline's, antialiased when
//! shrinking; aspect ratio not kept), then channel-major (all of R, then G, then B) with each
//! value `v / 255 - 0.5`; a grey frame fills all three planes.
//!
//! Pillow resamples separably: a horizontal pass into an 8-bit intermediate, then a vertical
//! pass. For each output pixel `xx` the source centre is `(xx + 0.5) * scale`
//! (`scale = in / out`); the triangle filter is stretched by `max(scale, 1)` when shrinking.
//! The weights are normalised per output pixel and turned into fixed point with 22 fractional
//! bits (`PRECISION_BITS = 32 - 8 - 2`); sums start at half a unit and are shifted down and
//! clipped to 0..=255.

use rayon::prelude::*;

const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Largest side a frame may have, in pixels (camera frames are far smaller: KITTI's are
/// 1241 x 376, EuRoC's 752 x 480).
pub const MAX_SIDE: usize = 16_384;

/// How a frame's bytes hold its pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum PixelFormat {
    /// Three bytes a pixel, R, G, B.
    Rgb8,
    /// One byte a pixel, grey (read as R = G = B).
    Grey8,
}

impl PixelFormat {
    /// Bytes a pixel.
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Grey8 => 1,
        }
    }
}

/// What is wrong with a frame or an output buffer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameError {
    /// A side is zero or larger than [`MAX_SIDE`].
    #[error("a {width} x {height} frame: each side must be 1..={MAX_SIDE} pixels")]
    Size {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// The pixel bytes do not match the size and format.
    #[error("a {width} x {height} {format:?} frame needs {want} bytes, got {got}")]
    Bytes {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// The pixel format.
        format: PixelFormat,
        /// Bytes given.
        got: usize,
        /// Bytes the size and format need.
        want: usize,
    },
    /// Interleaved bytes to resize whose length is not `width * height * channels`.
    #[error("{width} x {height} x {channels} bytes to resize, got {got}")]
    Buffer {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// Bytes a pixel.
        channels: usize,
        /// Bytes given.
        got: usize,
    },
    /// The output buffer does not hold `3 x H x W` values.
    #[error("network input of {height} x {width} needs {want} values, the buffer holds {got}")]
    Output {
        /// The network input's height.
        height: usize,
        /// The network input's width.
        width: usize,
        /// Values in the buffer.
        got: usize,
        /// `3 * height * width`.
        want: usize,
    },
}

/// An 8-bit camera image borrowed from the caller: `width x height` pixels, rows top to
/// bottom, pixels left to right, channels interleaved as [`PixelFormat`] says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<'a> {
    width: usize,
    height: usize,
    format: PixelFormat,
    data: &'a [u8],
}

impl<'a> Frame<'a> {
    /// A frame of `width x height` pixels in `format`; `data` must hold exactly
    /// `width * height * format.channels()` bytes.
    pub fn new(
        width: usize,
        height: usize,
        format: PixelFormat,
        data: &'a [u8],
    ) -> Result<Self, FrameError> {
        if !(1..=MAX_SIDE).contains(&width) || !(1..=MAX_SIDE).contains(&height) {
            return Err(FrameError::Size { width, height });
        }
        let want = width * height * format.channels();
        if data.len() != want {
            return Err(FrameError::Bytes {
                width,
                height,
                format,
                got: data.len(),
                want,
            });
        }
        Ok(Frame {
            width,
            height,
            format,
            data,
        })
    }

    /// An RGB frame, 3 bytes a pixel.
    pub fn rgb8(width: usize, height: usize, data: &'a [u8]) -> Result<Self, FrameError> {
        Self::new(width, height, PixelFormat::Rgb8, data)
    }

    /// A grey frame, 1 byte a pixel.
    pub fn grey8(width: usize, height: usize, data: &'a [u8]) -> Result<Self, FrameError> {
        Self::new(width, height, PixelFormat::Grey8, data)
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixel format.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The pixel bytes, row-major, channels interleaved.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }
}

/// Fixed-point weights of a 1-D resampling: output pixel `i` reads source pixels
/// `start[i] .. start[i] + len[i]` with weights `k[i * ksize ..]`.
#[derive(Clone, Debug, Default)]
struct Coeffs {
    in_size: usize,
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

impl Coeffs {
    /// Pillow's `precompute_coeffs` with the bilinear filter, then `normalize_coeffs_8bpc`.
    fn new(in_size: usize, out_size: usize) -> Coeffs {
        let scale = in_size as f64 / out_size as f64;
        let filterscale = scale.max(1.0);
        let support = filterscale;
        let ksize = support.ceil() as usize * 2 + 1;
        let mut c = Coeffs {
            in_size,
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

    fn out_size(&self) -> usize {
        self.start.len()
    }

    /// These coefficients unless they already map `in_size` to `out_size`.
    fn ensure(&mut self, in_size: usize, out_size: usize) -> &Coeffs {
        if self.in_size != in_size || self.out_size() != out_size {
            *self = Coeffs::new(in_size, out_size);
        }
        self
    }
}

/// Pillow's `clip8`: the fixed-point sum back to 8 bits.
fn clip8(ss: i32) -> u8 {
    (ss >> PRECISION_BITS).clamp(0, 255) as u8
}

/// One pass: resamples `src` (`width x height x ch`) along x (`horizontal`) or y into `out`.
fn pass(
    src: &[u8],
    (width, height, ch): (usize, usize, usize),
    c: &Coeffs,
    horizontal: bool,
    out: &mut Vec<u8>,
) {
    let out_n = c.out_size();
    let (ow, oh) = if horizontal {
        (out_n, height)
    } else {
        (width, out_n)
    };
    out.clear();
    out.resize(ow * oh * ch, 0);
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
}

/// Resizes frames into the network's input, keeping its filter weights and intermediate
/// buffers between calls: once it has seen a frame size, a frame of that size allocates
/// nothing.
#[derive(Clone, Debug, Default)]
pub struct Resizer {
    horizontal: Coeffs,
    vertical: Coeffs,
    tmp: Vec<u8>,
    resized: Vec<u8>,
}

impl Resizer {
    /// A resizer with nothing cached yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// `src` (`width x height x ch` bytes, channels interleaved) resized to `ow x oh` exactly
    /// as Pillow's `Image.resize((ow, oh), Image.BILINEAR)` does for 8-bit images, each
    /// channel on its own; a pass whose size does not change is skipped, as in Pillow. The
    /// result (`ow x oh x ch` bytes) lives in the resizer until the next call. `src` must hold
    /// `width * height * ch` bytes.
    pub fn resize(
        &mut self,
        src: &[u8],
        (width, height, ch): (usize, usize, usize),
        (ow, oh): (usize, usize),
    ) -> Result<&[u8], FrameError> {
        if width.checked_mul(height).and_then(|n| n.checked_mul(ch)) != Some(src.len()) {
            return Err(FrameError::Buffer {
                width,
                height,
                channels: ch,
                got: src.len(),
            });
        }
        if ow == 0 || oh == 0 || width == 0 || height == 0 {
            self.resized.clear();
            self.resized.resize(ow * oh * ch, 0);
            return Ok(&self.resized);
        }
        let (cur, cw): (&[u8], usize) = if ow != width {
            let c = self.horizontal.ensure(width, ow);
            pass(src, (width, height, ch), c, true, &mut self.tmp);
            (&self.tmp, ow)
        } else {
            (src, width)
        };
        if oh != height {
            let c = self.vertical.ensure(height, oh);
            pass(cur, (cw, height, ch), c, false, &mut self.resized);
        } else {
            self.resized.clear();
            self.resized.extend_from_slice(cur);
        }
        Ok(&self.resized)
    }

    /// Writes `frame` as the network reads it at `height x width` (see the module docs):
    /// resized (unless already that size), then `3 x height x width` values `v / 255 - 0.5`,
    /// channel-major. `out` must hold `3 * height * width` values.
    pub fn to_network(
        &mut self,
        frame: &Frame,
        (height, width): (usize, usize),
        out: &mut [f32],
    ) -> Result<(), FrameError> {
        let want = 3 * height * width;
        if out.len() != want {
            return Err(FrameError::Output {
                height,
                width,
                got: out.len(),
                want,
            });
        }
        let ch = frame.format.channels();
        let px = if (frame.width, frame.height) == (width, height) {
            frame.data
        } else {
            self.resize(frame.data, (frame.width, frame.height, ch), (width, height))?
        };
        normalise(px, (width, height, ch), out);
        Ok(())
    }
}

/// `v / 255 - 0.5` for every 8-bit value.
fn lut() -> &'static [f32; 256] {
    static LUT: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|v| v as f32 / 255.0 - 0.5))
}

/// Interleaved 8-bit pixels (`w x h x ch`, ch 1 or 3) into channel-major network values.
fn normalise(px: &[u8], (w, h, ch): (usize, usize, usize), out: &mut [f32]) {
    let lut = lut();
    if w == 0 || h == 0 {
        return;
    }
    // Each task writes one row of one plane; rows keep the parallel split coarse.
    out.par_chunks_mut(w).enumerate().for_each(|(r, o)| {
        let (c, y) = (r / h, r % h);
        let b = if ch == 3 { c } else { 0 };
        let src = &px[y * w * ch..(y + 1) * w * ch];
        for (o, p) in o.iter_mut().zip(src.chunks_exact(ch)) {
            *o = lut[p[b] as usize];
        }
    });
}

/// [`Resizer::to_network`] with a resizer of its own (which allocates): for one-off frames.
pub fn to_network(
    frame: &Frame,
    (height, width): (usize, usize),
    out: &mut [f32],
) -> Result<(), FrameError> {
    Resizer::new().to_network(frame, (height, width), out)
}

/// `src` resized as [`Resizer::resize`] does, into a new buffer.
pub fn resize(
    src: &[u8],
    (width, height, ch): (usize, usize, usize),
    to: (usize, usize),
) -> Result<Vec<u8>, FrameError> {
    Ok(Resizer::new()
        .resize(src, (width, height, ch), to)?
        .to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An interleaved 8-bit image: `(width, height, channels, bytes)`.
    struct Image {
        width: usize,
        height: usize,
        channels: usize,
        data: Vec<u8>,
    }

    fn img(w: usize, h: usize, ch: usize, data: Vec<u8>) -> Image {
        Image {
            width: w,
            height: h,
            channels: ch,
            data,
        }
    }

    fn resize_bilinear_antialias(a: &Image, w: usize, h: usize) -> Image {
        img(
            w,
            h,
            a.channels,
            resize(&a.data, (a.width, a.height, a.channels), (w, h)).unwrap(),
        )
    }

    fn frame(a: &Image) -> Frame<'_> {
        let f = if a.channels == 3 {
            PixelFormat::Rgb8
        } else {
            PixelFormat::Grey8
        };
        Frame::new(a.width, a.height, f, &a.data).unwrap()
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
        assert_eq!(resize_bilinear_antialias(&a, 9, 4).data, a.data);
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
        to_network(&frame(&a), (1, 2), &mut out).unwrap();
        // R plane, G plane, B plane.
        let want = [0, 102, 51, 153, 255, 204].map(|v| v as f32 / 255.0 - 0.5);
        assert_eq!(out, want);
        assert_eq!(out[0], -0.5);
        assert_eq!(out[4], 0.5);
        let g = img(2, 1, 1, vec![51, 255]);
        to_network(&frame(&g), (1, 2), &mut out).unwrap();
        assert_eq!(
            out,
            [51, 255, 51, 255, 51, 255].map(|v| v as f32 / 255.0 - 0.5)
        );
        assert!(matches!(
            to_network(&frame(&g), (1, 2), &mut out[..5]),
            Err(FrameError::Output {
                want: 6,
                got: 5,
                ..
            })
        ));
    }

    #[test]
    fn resized_network_input_is_the_resize_then_the_normalisation() {
        // KITTI's size into the network's: the values are Pillow's resized bytes (checked
        // against Pillow above), each v / 255 - 0.5, R plane first.
        let a = pattern(1241, 376, 3);
        let mut out = vec![0.0; 3 * 256 * 512];
        let mut r = Resizer::new();
        r.to_network(&frame(&a), (256, 512), &mut out).unwrap();
        let px = resize_bilinear_antialias(&a, 512, 256).data;
        for (c, y, x) in [(0, 0, 0), (1, 100, 200), (2, 255, 511)] {
            let v = px[(y * 512 + x) * 3 + c];
            assert_eq!(out[c * 256 * 512 + y * 512 + x], v as f32 / 255.0 - 0.5);
        }
        // A second frame of the same size reuses the resizer's buffers and gives the same.
        let mut again = vec![0.0; out.len()];
        r.to_network(&frame(&a), (256, 512), &mut again).unwrap();
        assert_eq!(again, out);
    }

    #[test]
    fn frames_are_checked() {
        assert!(matches!(
            Frame::rgb8(2, 2, &[0; 11]),
            Err(FrameError::Bytes {
                want: 12,
                got: 11,
                ..
            })
        ));
        assert!(matches!(
            Frame::grey8(0, 2, &[]),
            Err(FrameError::Size { .. })
        ));
        assert!(matches!(
            resize(&[1, 2, 3], (2, 2, 1), (1, 1)),
            Err(FrameError::Buffer { got: 3, .. })
        ));
        // An empty source resizes to black of the asked size.
        assert_eq!(resize(&[], (0, 3, 1), (2, 1)).unwrap(), [0, 0]);
        assert!(matches!(
            Frame::grey8(MAX_SIDE + 1, 1, &[]),
            Err(FrameError::Size { .. })
        ));
        let f = Frame::grey8(3, 2, &[1, 2, 3, 4, 5, 6]).unwrap();
        assert_eq!((f.width(), f.height(), f.format().channels()), (3, 2, 1));
    }
}
