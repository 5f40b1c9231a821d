//! Cheap deterministic procedural textures: integer hashing, value noise with octaves that fade
//! out below the pixel footprint (so distant texture does not shimmer from frame to frame), and
//! anti-aliased box masks for hard-edged patterns (windows, lane marks, bricks).

/// A well-mixed 32-bit hash of two lattice coordinates and a seed.
#[inline]
pub fn hash2(ix: i32, iy: i32, seed: u32) -> u32 {
    let mut h =
        (ix as u32).wrapping_mul(0x8da6_b343) ^ (iy as u32).wrapping_mul(0xd816_3841) ^ seed;
    h = (h ^ (h >> 13)).wrapping_mul(0x5bd1_e995);
    h ^ (h >> 15)
}

/// A hash mapped to [0, 1).
#[inline]
pub fn unit(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Quintic fade: value noise built with it has continuous first and second derivatives.
#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Value noise in [0, 1) on the unit lattice.
#[inline]
pub fn value2(x: f32, y: f32, seed: u32) -> f32 {
    let (xf, yf) = (x.floor(), y.floor());
    let (ix, iy) = (xf as i32, yf as i32);
    let (tx, ty) = (fade(x - xf), fade(y - yf));
    let a = unit(hash2(ix, iy, seed));
    let b = unit(hash2(ix + 1, iy, seed));
    let c = unit(hash2(ix, iy + 1, seed));
    let d = unit(hash2(ix + 1, iy + 1, seed));
    let ab = a + (b - a) * tx;
    let cd = c + (d - c) * tx;
    ab + (cd - ab) * ty
}

/// A pixel's footprint in metres (or texture units) with its reciprocal, so the many
/// filtered patterns of a pixel multiply instead of divide.
#[derive(Clone, Copy, Debug)]
pub struct Fp {
    /// The footprint (kept at least 1e-5 by [`Fp::new`]).
    pub m: f32,
    /// `1 / m`.
    pub inv: f32,
}

impl Fp {
    /// The footprint `m` (clamped away from 0).
    #[inline]
    pub fn new(m: f32) -> Fp {
        let m = m.max(1e-5);
        Fp { m, inv: 1.0 / m }
    }
}

/// How much of a feature of size `cell` survives when one pixel covers `fp` (same units):
/// 1 when the feature spans 4 pixels or more, 0 below 2 pixels.
#[inline]
pub fn lod(cell: f32, fp: Fp) -> f32 {
    ((cell * fp.inv - 2.0) * 0.5).clamp(0.0, 1.0)
}

/// Fractal value noise, zero mean, roughly in [-0.5, 0.5]: `octaves` octaves starting at
/// lattice cell 1 (in the units of `x`, `y`), each half the size and amplitude of the last;
/// octaves finer than the pixel footprint `fp` fade to their mean.
pub fn fbm(x: f32, y: f32, seed: u32, octaves: u32, fp: f32) -> f32 {
    let (mut sum, mut amp, mut freq, mut norm) = (0.0, 1.0, 1.0, 0.0);
    for o in 0..octaves {
        let w = lod(1.0 / freq, Fp::new(fp));
        norm += amp;
        if w <= 0.0 {
            break;
        }
        sum += amp * w * (value2(x * freq, y * freq, seed.wrapping_add(o * 0x9e37)) - 0.5);
        amp *= 0.5;
        freq *= 2.0;
    }
    if norm > 0.0 {
        sum / norm * 1.6
    } else {
        0.0
    }
}

/// Side of the tiling noise texture, texels.
const TEX: usize = 256;

/// Where each mip level starts in [`NoiseTex::quads`]: level `l` (side `256 >> l`) follows
/// the smaller-numbered, larger levels.
const LEVEL_OFF: [u32; 16] = {
    let mut off = [0u32; 16];
    let mut l = 1;
    while l < 16 {
        let n = if l <= 9 { (TEX >> (l - 1)) as u32 } else { 0 };
        off[l] = off[l - 1] + n * n;
        l += 1;
    }
    off
};

/// Entries of [`NoiseTex::quads`]: the 87381 of the pyramid rounded up to a power of two, so
/// masking an index proves it in bounds.
const QUADS: usize = 1 << 17;

/// The low bits of the integer `xf` (in two's complement), for |xf| < 2^22: the mantissa of
/// 1.5 * 2^23 + xf. Cheaper than a saturating `as` cast; beyond 2^22 texels (coordinates far
/// outside any scene) it still gives a deterministic in-range texel, just another one.
#[inline(always)]
fn wrap_bits(xf: f32) -> u32 {
    (xf + 12_582_912.0).to_bits()
}

/// A tiling fractal value-noise texture (256 x 256 texels, 5 octaves with lattice cells of
/// 32 down to 2 texels) with its mip pyramid. One trilinear lookup replaces evaluating the
/// octaves per pixel and band-limits the noise to the pixel footprint, so distant surfaces
/// neither shimmer nor cost more.
pub struct NoiseTex {
    /// The 9 mip levels, level `l` of side `256 >> l` stored row by row from
    /// `LEVEL_OFF[l]`, quantised to 8 bits (value = (b - 128) / 128). Entry `(x, y)` packs
    /// the four texels a bilinear lookup there reads, `(x, y)`, `(x + 1, y)`, `(x, y + 1)`
    /// and `(x + 1, y + 1)` (wrapping), one byte each, so a lookup is a single 4-byte load;
    /// the part of the pyramid a frame touches stays in the L2 cache.
    quads: Box<[u32; QUADS]>,
}

impl NoiseTex {
    fn build() -> NoiseTex {
        let mut base = vec![0.0f32; TEX * TEX];
        let mut amp = 1.0;
        let mut cell = 32usize;
        while cell >= 2 {
            let p = (TEX / cell) as i32;
            let seed = cell as u32 * 0x9e37_79b9;
            for y in 0..TEX {
                for x in 0..TEX {
                    let (fx, fy) = (x as f32 / cell as f32, y as f32 / cell as f32);
                    let (ix, iy) = (fx.floor() as i32, fy.floor() as i32);
                    let (tx, ty) = (fade(fx - ix as f32), fade(fy - iy as f32));
                    // Lattice values wrap with the tile's period.
                    let v = |i: i32, j: i32| unit(hash2(i.rem_euclid(p), j.rem_euclid(p), seed));
                    let ab = v(ix, iy) + (v(ix + 1, iy) - v(ix, iy)) * tx;
                    let cd = v(ix, iy + 1) + (v(ix + 1, iy + 1) - v(ix, iy + 1)) * tx;
                    base[y * TEX + x] += amp * (ab + (cd - ab) * ty - 0.5);
                }
            }
            amp *= 0.55;
            cell /= 2;
        }
        let mean = base.iter().sum::<f32>() / base.len() as f32;
        let dev =
            (base.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / base.len() as f32).sqrt();
        base.iter_mut().for_each(|v| *v = (*v - mean) / dev * 0.25);
        let mut data = base;
        let mut n = TEX;
        for l in 1..9 {
            let prev = LEVEL_OFF[l - 1] as usize;
            let m = n / 2;
            for i in 0..m * m {
                let (x, y) = (2 * (i % m), 2 * (i / m));
                let v = 0.25
                    * (data[prev + y * n + x]
                        + data[prev + y * n + x + 1]
                        + data[prev + (y + 1) * n + x]
                        + data[prev + (y + 1) * n + x + 1]);
                data.push(v);
            }
            n = m;
        }
        let mut quads: Box<[u32; QUADS]> = vec![0u32; QUADS]
            .into_boxed_slice()
            .try_into()
            .unwrap_or_else(|_| unreachable!());
        for (l, &off) in LEVEL_OFF[..9].iter().enumerate() {
            let (n, off) = (TEX >> l, off as usize);
            let byte = |x: usize, y: usize| {
                let v = data[off + (y % n) * n + x % n];
                (v * 128.0 + 128.0).round().clamp(0.0, 255.0) as u8
            };
            for y in 0..n {
                for x in 0..n {
                    quads[off + y * n + x] = u32::from_le_bytes([
                        byte(x, y),
                        byte(x + 1, y),
                        byte(x, y + 1),
                        byte(x + 1, y + 1),
                    ]);
                }
            }
        }
        NoiseTex { quads }
    }

    /// Bilinear lookup in level `l` (at most 8) at its texel coordinates `(x, y)`, in the
    /// stored byte units (0 to 255).
    #[inline(always)]
    fn bilinear(&self, l: u32, x: f32, y: f32) -> f32 {
        let sh = 8 - l;
        let m = (1u32 << sh) - 1;
        let (x, y) = (x - 0.5, y - 0.5);
        let (xf, yf) = (x.floor(), y.floor());
        let (x0, y0) = (wrap_bits(xf) & m, wrap_bits(yf) & m);
        let i = LEVEL_OFF[l as usize & 15] + (y0 << sh) + x0;
        let [a, b, c, d] = self.quads[i as usize & (QUADS - 1)]
            .to_le_bytes()
            .map(f32::from);
        let (tx, ty) = (x - xf, y - yf);
        let ab = a + (b - a) * tx;
        let cd = c + (d - c) * tx;
        ab + (cd - ab) * ty
    }

    /// The noise at texel coordinates `(x, y)` filtered for a footprint of `fp` texels:
    /// zero mean, standard deviation 0.25 when sharp, smaller when filtered.
    #[inline]
    pub fn sample(&self, x: f32, y: f32, fp: f32) -> f32 {
        // log2 from the float's bits (error under 0.09 of a level, continuous).
        // (The bits of a positive float fit an i32, whose conversion is cheaper than a u32's.)
        let lv = ((fp.max(1.0).to_bits() as i32 as f32) * (1.0 / 8_388_608.0) - 127.0).min(8.0);
        let l0 = lv as u32;
        let f = lv - l0 as f32;
        // 2^-l0, exactly.
        let s0 = f32::from_bits((127 - l0) << 23);
        let a = self.bilinear(l0, x * s0, y * s0);
        // Both levels unconditionally (f is 0 at level 8 and for sharp footprints, so the
        // mix is then `a` exactly): cheaper than a branch that mispredicts along surfaces.
        let b = self.bilinear((l0 + 1).min(8), x * s0 * 0.5, y * s0 * 0.5);
        (a + (b - a) * f - 128.0) * (1.0 / 128.0)
    }
}

/// The shared noise texture, built on first use.
pub fn tex() -> &'static NoiseTex {
    static T: std::sync::OnceLock<NoiseTex> = std::sync::OnceLock::new();
    T.get_or_init(NoiseTex::build)
}

/// Noise of features about `1 / freq` metres at `(x, y)` metres for a footprint of `fp`
/// metres; `offset` decorrelates different uses of the same texture.
#[inline]
pub fn tnoise(x: f32, y: f32, freq: f32, fp: Fp, offset: u32) -> f32 {
    let o = (offset % 4099) as f32 * 61.7;
    // Features of the texture's coarsest octave are 32 texels: scale so they are 1 / freq m.
    let k = 32.0 * freq;
    tex().sample(x * k + o, y * k - o * 0.7, fp.m * k)
}

/// Coverage in [0, 1] of the band `lo <= x < hi` for a pixel whose footprint is `fp` (a box
/// filter of that width, so edges are anti-aliased and thin bands fade instead of flickering).
#[inline]
pub fn band(x: f32, lo: f32, hi: f32, fp: Fp) -> f32 {
    let a = ((x - lo) * fp.inv + 0.5).clamp(0.0, 1.0);
    let b = ((x - hi) * fp.inv + 0.5).clamp(0.0, 1.0);
    a - b
}

/// Coverage of a periodic band: `x mod period` in `[lo, hi)` (with `0 <= lo < hi <= period`);
/// for thin or distant patterns it tends to the band's duty cycle.
#[inline]
pub fn periodic_band(x: f32, period: f32, lo: f32, hi: f32, fp: Fp) -> f32 {
    let duty = (hi - lo) * (1.0 / period);
    if fp.m > period * 0.5 {
        return duty;
    }
    let m = x - (x * (1.0 / period)).floor() * period;
    // The neighbouring copies of the band catch the part of the filter that wraps.
    let c = band(m, lo, hi, fp)
        + band(m, lo + period, hi + period, fp)
        + band(m, lo - period, hi - period, fp);
    let w = lod(period, fp);
    c * w + duty * (1.0 - w)
}

/// Linear interpolation of colours.
#[inline]
pub fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// A colour scaled by `s`.
#[inline]
pub fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_noise_is_continuous_and_hits_lattice_values() {
        // At a lattice point the noise is that point's hash.
        assert_eq!(value2(3.0, -2.0, 7), unit(hash2(3, -2, 7)));
        // Continuity across a cell border.
        let a = value2(4.0 - 1e-4, 1.3, 7);
        let b = value2(4.0 + 1e-4, 1.3, 7);
        assert!((a - b).abs() < 1e-3);
        // Another seed gives another field.
        assert_ne!(value2(0.5, 0.5, 1), value2(0.5, 0.5, 2));
    }

    #[test]
    fn band_coverage_integrates_to_band_width() {
        // Sampling the coverage densely integrates to the band's width, whatever the filter.
        for fp in [0.01f32, 0.3, 1.0] {
            let n = 20000;
            let s: f32 = (0..n)
                .map(|i| band(-5.0 + 10.0 * i as f32 / n as f32, 1.0, 2.5, Fp::new(fp)))
                .sum::<f32>()
                * 10.0
                / n as f32;
            assert!((s - 1.5).abs() < 0.01, "fp {fp}: {s}");
        }
        // A footprint wider than the period gives the duty cycle.
        assert!((periodic_band(0.3, 1.0, 0.0, 0.25, Fp::new(5.0)) - 0.25).abs() < 1e-6);
        // A sharp periodic band is 1 inside, 0 outside, in every period.
        let f = Fp::new(0.001);
        assert_eq!(periodic_band(7.1, 1.0, 0.0, 0.25, f), 1.0);
        assert_eq!(periodic_band(-2.5, 1.0, 0.0, 0.25, f), 0.0);
    }

    #[test]
    fn texture_noise_tiles_and_filters_to_its_mean() {
        let t = tex();
        // Periodic with the tile.
        assert!(
            (t.sample(10.3, 20.7, 0.5) - t.sample(10.3 + 256.0, 20.7 - 512.0, 0.5)).abs() < 1e-4
        );
        // Continuous.
        assert!((t.sample(10.0, 20.0, 0.5) - t.sample(10.01, 20.0, 0.5)).abs() < 0.01);
        // Filtered over the whole tile it is the mean, 0.
        assert!(t.sample(3.0, 4.0, 1e6).abs() < 1e-4);
        // Sharp, its spread is about 0.25.
        let n = 4096;
        let sd = ((0..n)
            .map(|i| t.sample(i as f32 * 0.37, i as f32 * 0.61, 0.5).powi(2))
            .sum::<f32>()
            / n as f32)
            .sqrt();
        assert!((sd - 0.25).abs() < 0.05, "{sd}");
    }

    #[test]
    fn fbm_fades_fine_octaves() {
        // With a huge footprint every octave fades: the result is the mean, 0.
        assert_eq!(fbm(12.3, 4.5, 9, 4, 100.0), 0.0);
        assert!(fbm(12.3, 4.5, 9, 4, 0.01).abs() <= 0.8);
    }
}
