//! Image corruptions, the paper's "environment simulator" (spec section 5): ImageNet-C's
//! speckle noise, Gaussian, defocus and motion blur, brightness, contrast and snow, and
//! Albumentations-style rain and shadows, each at severity 1..=5.
//!
//! One implementation per kind, on [`FloatImage`]: f32 values in [0, 1], **HWC interleaved**
//! (row-major, channels adjacent: the layout of [`Image`], so converting is a per-value map).
//! The u8 path ([`Corruption::apply`]) converts to it and back, rounding to nearest; ImageNet-C
//! truncates instead, which differs by at most 1/255. Borders replicate edge pixels (scipy's
//! `mode='nearest'`, ImageMagick's edge virtual pixels). Grey (1-channel) and RGB work alike.
//!
//! Randomness comes from [`Corruption::seed`] and, unless [`Corruption::fixed`], the frame
//! index: a clip can draw new rain every frame, or keep drops, shadows, flakes, noise and blur
//! angle in place (dirt on the lens).

mod blur;
mod filter;
mod photometric;
mod weather;

use crate::error::{DataError, Result};
use crate::image::{read_png, write_png, Image};
use rayon::prelude::*;
use std::fmt;
use std::path::Path;
use std::str::FromStr;
use tensor::dropout::SplitMix64;

/// Values per parallel task of the per-value passes: big enough that a 512 x 256 frame makes
/// a few tasks per thread, not thousands.
const PAR_CHUNK: usize = 32 * 1024;

/// A corruption kind; its [`Display`](fmt::Display) / [`FromStr`] names are the CLI's `--kind`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Speckle noise `clip(x + x N(0, c))`, c = .15 .2 .35 .45 .6 (ImageNet-C).
    Multiplicative,
    /// Gaussian blur, sigma = 1 2 3 4 6, truncated at 4 sigma (ImageNet-C / scikit-image).
    GaussianBlur,
    /// Slanted grey streaks, a 3 x 3 blur and a darkening (Albumentations' RandomRain).
    Rain,
    /// Motion-blurred flakes over a whitened image (ImageNet-C).
    Snow,
    /// Random polygons in the lower half at half lightness (Albumentations' RandomShadow).
    Shadow,
    /// HSV value `V + c`, c = .1 .2 .3 .4 .5 (ImageNet-C).
    Brightness,
    /// `(x - m) c + m` with m the channel mean, c = .4 .3 .2 .1 .05 (ImageNet-C).
    Contrast,
    /// Anti-aliased disk kernel, radius 3 4 6 8 10 (ImageNet-C).
    Defocus,
    /// One-sided Gaussian-weighted line kernel at a random angle in [-45, 45] degrees
    /// (ImageNet-C via ImageMagick).
    MotionBlur,
}

impl Kind {
    /// Every kind, in the order of the CLI's list.
    pub const ALL: [Kind; 9] = [
        Kind::Multiplicative,
        Kind::GaussianBlur,
        Kind::Rain,
        Kind::Snow,
        Kind::Shadow,
        Kind::Brightness,
        Kind::Contrast,
        Kind::Defocus,
        Kind::MotionBlur,
    ];

    /// The kind's short name: `multiplicative, blur, rain, snow, shadow, brightness,
    /// contrast, defocus, motion`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Multiplicative => "multiplicative",
            Kind::GaussianBlur => "blur",
            Kind::Rain => "rain",
            Kind::Snow => "snow",
            Kind::Shadow => "shadow",
            Kind::Brightness => "brightness",
            Kind::Contrast => "contrast",
            Kind::Defocus => "defocus",
            Kind::MotionBlur => "motion",
        }
    }

    /// Whether the kind draws random numbers (otherwise the seed is irrelevant).
    pub fn is_random(self) -> bool {
        matches!(
            self,
            Kind::Multiplicative | Kind::Rain | Kind::Snow | Kind::Shadow | Kind::MotionBlur
        )
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Kind {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Kind> {
        Kind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Kind::ALL.iter().map(|k| k.name()).collect();
                DataError::Invalid(format!(
                    "unknown corruption kind '{s}' (one of {})",
                    names.join(", ")
                ))
            })
    }
}

/// An f32 image, values in [0, 1], HWC interleaved: value `(y, x, c)` at
/// `(y * width + x) * channels + c`; `channels` is 1 (grey) or 3 (RGB).
#[derive(Clone, Debug, PartialEq)]
pub struct FloatImage {
    /// Columns, in pixels.
    pub width: usize,
    /// Rows, in pixels.
    pub height: usize,
    /// Values per pixel: 1 (grey) or 3 (RGB).
    pub channels: usize,
    /// `width * height * channels` values in [0, 1], row-major, channels interleaved.
    pub data: Vec<f32>,
}

impl FloatImage {
    /// `img` with each value divided by 255.
    pub fn from_u8(img: &Image) -> FloatImage {
        let mut data = filter::take(img.data.len());
        data.par_chunks_mut(PAR_CHUNK)
            .zip(img.data.par_chunks(PAR_CHUNK))
            .for_each(|(d, s)| {
                d.iter_mut()
                    .zip(s)
                    .for_each(|(d, &v)| *d = v as f32 / 255.0)
            });
        FloatImage {
            width: img.width,
            height: img.height,
            channels: img.channels,
            data,
        }
    }

    /// The 8-bit image, each value clipped to [0, 1], times 255, rounded to nearest (ties to
    /// even).
    pub fn to_u8(&self) -> Image {
        // Adding 2^23 leaves the rounded integer in the low mantissa bits: a vectorisable
        // rounding, where `as` casts check for saturation value by value. `max` sends NaN to 0
        // (`clamp` would keep it).
        #[allow(clippy::manual_clamp)]
        let round = |v: f32| (v.max(0.0).min(1.0) * 255.0 + 8_388_608.0).to_bits() as u8;
        let mut data = vec![0u8; self.data.len()];
        data.par_chunks_mut(PAR_CHUNK)
            .zip(self.data.par_chunks(PAR_CHUNK))
            .for_each(|(d, s)| d.iter_mut().zip(s).for_each(|(d, &v)| *d = round(v)));
        Image {
            width: self.width,
            height: self.height,
            channels: self.channels,
            data,
        }
    }

    /// Checks the shape: 1 or 3 channels, non-empty, `data` of `width * height * channels`.
    fn check(&self) -> Result<()> {
        if self.channels != 1 && self.channels != 3 {
            return Err(DataError::Invalid(format!(
                "corruptions need 1 or 3 channels, not {}",
                self.channels
            )));
        }
        if self.width == 0 || self.height == 0 {
            return Err(DataError::Invalid(format!(
                "cannot corrupt an empty {}x{} image",
                self.width, self.height
            )));
        }
        let n = self
            .width
            .checked_mul(self.height)
            .and_then(|n| n.checked_mul(self.channels));
        if n != Some(self.data.len()) {
            return Err(DataError::Invalid(format!(
                "a {}x{}x{} image needs {} values, has {}",
                self.width,
                self.height,
                self.channels,
                n.map_or("too many".into(), |n| n.to_string()),
                self.data.len()
            )));
        }
        Ok(())
    }
}

/// One corruption: a kind at a severity, with its random stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Corruption {
    /// Which corruption.
    pub kind: Kind,
    /// 1 (mild) to 5 (severe).
    pub severity: u8,
    /// The random stream for drops, polygons, flakes, noise and angles.
    pub seed: u64,
    /// Draw from `seed` alone, so every frame of a clip gets the same random layer; otherwise
    /// from `(seed, frame)`.
    pub fixed: bool,
}

impl Corruption {
    /// A corruption, checking the severity.
    pub fn new(kind: Kind, severity: u8, seed: u64, fixed: bool) -> Result<Corruption> {
        let c = Corruption {
            kind,
            severity,
            seed,
            fixed,
        };
        c.check()?;
        Ok(c)
    }

    fn check(&self) -> Result<()> {
        if (1..=5).contains(&self.severity) {
            Ok(())
        } else {
            Err(DataError::Invalid(format!(
                "{} severity {} outside 1..=5",
                self.kind, self.severity
            )))
        }
    }

    /// Corrupts frame `frame` of a clip (8-bit, through [`Corruption::apply_f32`]).
    pub fn apply(&self, img: &Image, frame: u64) -> Result<Image> {
        let mut f = FloatImage::from_u8(img);
        let r = self.apply_f32(&mut f, frame).map(|()| f.to_u8());
        filter::give(f.data);
        r
    }

    /// Corrupts frame `frame` of a clip in place; values end clipped to [0, 1].
    pub fn apply_f32(&self, img: &mut FloatImage, frame: u64) -> Result<()> {
        self.check()?;
        img.check()?;
        let s = self.severity as usize;
        let mut rng = SplitMix64(self.stream(frame));
        match self.kind {
            Kind::Multiplicative => photometric::speckle(img, s, rng.next_u64()),
            Kind::GaussianBlur => blur::gaussian(img, s),
            Kind::Contrast => photometric::contrast(img, s),
            Kind::Brightness => photometric::brightness(img, s),
            Kind::Defocus => blur::defocus(img, s),
            Kind::MotionBlur => blur::motion(img, s, &mut rng),
            Kind::Snow => weather::snow(img, s, &mut rng),
            Kind::Rain => weather::rain(img, s, &mut rng),
            Kind::Shadow => weather::shadow(img, s, &mut rng),
        }
        Ok(())
    }

    /// The state of this frame's random stream: from the seed, the kind (so two kinds with
    /// one seed do not share draws) and, unless fixed, the frame.
    fn stream(&self, frame: u64) -> u64 {
        let base = mix(self.seed ^ mix(self.kind as u64 + 1));
        if self.fixed {
            base
        } else {
            mix(base ^ mix(frame.wrapping_add(0x5EED)))
        }
    }
}

impl fmt::Display for Corruption {
    /// `KIND:SEVERITY`, e.g. `blur:3`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.kind, self.severity)
    }
}

/// Reads `input` (PNG), corrupts it as frame 0 and writes `output` (PNG).
pub fn corrupt_png(input: &Path, output: &Path, c: &Corruption) -> Result<()> {
    let img = read_png(input)?;
    let out = c
        .apply(&img, 0)
        .map_err(|e| DataError::Invalid(format!("{}: {e}", input.display())))?;
    write_png(output, &out)
}

/// SplitMix64's finaliser: decorrelates seeds that differ in a few bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of image row `y` under `seed`, so rows can be drawn in parallel.
fn row_rng(seed: u64, y: usize) -> SplitMix64 {
    SplitMix64(mix(seed ^ mix(y as u64 + 1)))
}

/// Four standard normals from one 64-bit draw: each 16-bit part picks one of 65536
/// equiprobable quantiles, `Phi^-1((i + 0.5) / 65536)`. This is the normal distribution
/// quantised to 65536 levels and cut at 4.3 sigma (variance 0.9997): indistinguishable after
/// 8-bit output, and a table look-up instead of a log, a square root and a sine each.
fn normals4(rng: &mut SplitMix64) -> [f32; 4] {
    let t = normal_table();
    let b = rng.next_u64();
    [b, b >> 16, b >> 32, b >> 48].map(|v| t[(v & 0xFFFF) as usize])
}

fn normal_table() -> &'static [f32] {
    static TABLE: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let n = 1usize << 16;
        let lower: Vec<f64> = (0..n / 2)
            .map(|i| inverse_normal_cdf((i as f64 + 0.5) / n as f64))
            .collect();
        // Exactly symmetric: the upper half mirrors the lower.
        let upper = lower.iter().rev().map(|z| -z);
        lower
            .iter()
            .copied()
            .chain(upper)
            .map(|z| z as f32)
            .collect()
    })
}

/// Acklam's rational approximation of the standard normal quantile (relative error below
/// 1.2e-9 on (0, 1)).
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let poly = |c: &[f64], x: f64| c.iter().fold(0.0, |acc, &k| acc * x + k);
    let tail = |q: f64| poly(&C, q) / (poly(&D, q) * q + 1.0);
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - 0.02425 {
        let q = p - 0.5;
        let r = q * q;
        poly(&A, r) * q / (poly(&B, r) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn u8_conversion_rounds_and_clips() {
        // 0.4 and 0.6 of a step round down and up; out-of-range values and NaN clip.
        let f = FloatImage {
            width: 8,
            height: 1,
            channels: 1,
            data: vec![-0.1, 0.0, 0.4 / 255.0, 0.6 / 255.0, 0.2, 1.0, 1.7, f32::NAN],
        };
        assert_eq!(f.to_u8().data, [0, 0, 0, 1, 51, 255, 255, 0]);
        let img = Image {
            width: 3,
            height: 1,
            channels: 1,
            data: vec![0, 51, 255],
        };
        assert_eq!(FloatImage::from_u8(&img).data, [0.0, 0.2, 1.0]);
    }

    #[test]
    fn normal_quantiles_match_tables() {
        // Standard normal quantiles (e.g. scipy.stats.norm.ppf): 0.975 -> 1.959963985,
        // 0.001 -> -3.090232306, 0.5 -> 0, 0.8413447461 (Phi(1)) -> 1.
        for (p, z) in [
            (0.975, 1.959_963_985),
            (0.001, -3.090_232_306),
            (0.5, 0.0),
            (0.841_344_746_1, 1.0),
        ] {
            assert!(
                (inverse_normal_cdf(p) - z).abs() < 1e-8,
                "{p}: {}",
                inverse_normal_cdf(p)
            );
        }
    }

    #[test]
    fn table_normals_have_unit_moments() {
        // 400k draws: mean within 5 standard errors (5 / sqrt(400k) = 0.008), variance within
        // 5 standard errors (sqrt(2 / n)) of 1; the four parts of one draw are uncorrelated
        // (E[ab] = 0, sd 1 / sqrt(n)).
        let mut rng = SplitMix64(7);
        let n = 100_000;
        let (mut s, mut ss, mut sab) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..n {
            let z = normals4(&mut rng);
            s += z.iter().map(|&v| v as f64).sum::<f64>();
            ss += z.iter().map(|&v| (v * v) as f64).sum::<f64>();
            sab += (z[0] * z[1] + z[2] * z[3]) as f64;
        }
        let m = 4.0 * n as f64;
        assert!((s / m).abs() < 0.008, "mean {}", s / m);
        assert!(
            (ss / m - 1.0).abs() < 5.0 * (2.0 / m).sqrt(),
            "var {}",
            ss / m
        );
        assert!((sab / (2 * n) as f64).abs() < 5.0 / ((2 * n) as f64).sqrt());
    }
}
