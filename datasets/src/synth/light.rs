//! Lighting, sky, haze and the camera's response; all seeded per sequence and constant within
//! one, so a surface looks the same from every frame (no view-dependent terms).

use super::noise::{mix, scale, tnoise, Fp};
use tensor::dropout::SplitMix64;

/// The light of one sequence and the camera's exposure and white balance.
#[derive(Clone, Debug)]
pub struct Lighting {
    /// Unit vector towards the sun (world, y down).
    pub sun_dir: [f32; 3],
    /// Sun irradiance per channel (linear).
    pub sun: [f32; 3],
    /// Ambient light from the sky, reaching up-facing surfaces (per channel, linear).
    pub sky_ambient: [f32; 3],
    /// Ambient light bounced from the ground, reaching down-facing surfaces; vertical ones get
    /// the mean of the two.
    pub ground_ambient: [f32; 3],
    /// Sky colour straight up (linear).
    pub zenith: [f32; 3],
    /// Sky colour at the horizon (linear); also the haze colour distant surfaces fade to.
    pub horizon: [f32; 3],
    /// Distance (m) at which haze covers 63 % of a surface; infinite for none.
    pub fog_dist: f32,
    /// Cloud cover in [0, 1].
    pub clouds: f32,
    /// Seed of the cloud pattern's noise.
    pub cloud_seed: u32,
    /// Exposure times white balance, per channel.
    pub gain: [f32; 3],
    lut: Box<[u8; LUT_N]>,
}

const LUT_N: usize = 4096;
const LUT_MAX: f32 = 8.0;

fn tone_lut() -> Box<[u8; LUT_N]> {
    let mut lut = Box::new([0u8; LUT_N]);
    for (i, v) in lut.iter_mut().enumerate() {
        let x = i as f32 * (LUT_MAX / LUT_N as f32);
        let y = 1.0 - (-1.2 * x).exp();
        *v = (y.powf(1.0 / 2.2) * 255.0 + 0.5).clamp(0.0, 255.0) as u8;
    }
    lut
}

/// The fraction of haze over `x` haze distances: 1 - exp(-x^2) to second order near 0,
/// monotonic, without a transcendental.
#[inline]
fn haze(x: f32) -> f32 {
    let y = x * x;
    1.0 - 1.0 / (1.0 + y + 0.5 * y * y)
}

/// The tone-curve entry for exposed linear radiance `x`; fine enough that dark values step
/// by under one grey level.
#[inline]
#[allow(clippy::manual_clamp)]
fn tone_index(x: f32) -> u16 {
    // `max` first maps NaN to 0, as the saturating `as` cast of a NaN would (`clamp` keeps
    // the NaN).
    let v = x.max(0.0).min(LUT_MAX) * (LUT_N as f32 / LUT_MAX);
    // The integer part from the bits of 2^23 + floor(v) (exact, v <= 4096): unlike a
    // saturating `as` cast this vectorises.
    let i = (v.floor() + 8_388_608.0).to_bits() - 0x4b00_0000;
    i.min(LUT_N as u32 - 1) as u16
}

impl Lighting {
    /// A seeded outdoor light: sun elevation 12-65 degrees at any azimuth, colour
    /// temperature 4000-7500 K, one sequence in four overcast, haze 140-300 m, exposure
    /// 0.75-1.3 and a slight white-balance cast.
    pub fn outdoor(seed: u64) -> Lighting {
        let mut rng = SplitMix64(seed.wrapping_mul(0xa24b_aed4_963e_e407).wrapping_add(3));
        let mut u = move |a: f32, b: f32| a + (b - a) * rng.uniform();
        let el = u(12.0, 65.0).to_radians();
        let az = u(0.0, std::f32::consts::TAU);
        let overcast = u(0.0, 1.0) < 0.25;
        let temp = u(-0.75, 1.0);
        let warm_low = (1.0 - el.sin()).powi(2) * 0.25;
        let tint = [
            1.0 - 0.1 * temp + warm_low,
            1.0 - 0.02 * temp,
            1.0 + 0.14 * temp - warm_low,
        ];
        let (sun_i, amb_i) = if overcast { (0.35, 1.25) } else { (2.1, 0.55) };
        let zenith = if overcast {
            [0.45, 0.48, 0.52]
        } else {
            [0.10 + 0.05 * temp.max(0.0), 0.26, 0.68]
        };
        let horizon = if overcast {
            [0.72, 0.74, 0.77]
        } else {
            [0.62, 0.70, 0.82]
        };
        let wb_r = u(-0.05, 0.05);
        let wb_b = u(-0.05, 0.05);
        let exposure = u(0.75, 1.3);
        Lighting {
            sun_dir: [el.cos() * az.sin(), -el.sin(), el.cos() * az.cos()],
            sun: scale(tint, sun_i),
            sky_ambient: scale([0.55, 0.62, 0.78], amb_i),
            ground_ambient: scale([0.42, 0.40, 0.36], amb_i * 0.7),
            zenith,
            horizon,
            fog_dist: u(140.0, 300.0),
            clouds: if overcast { u(0.75, 1.0) } else { u(0.0, 0.6) },
            cloud_seed: u(0.0, 1e6) as u32,
            gain: [exposure * (1.0 + wb_r), exposure, exposure * (1.0 + wb_b)],
            lut: tone_lut(),
        }
    }

    /// A seeded indoor light: ceiling lights from above with some tilt, strong ambient
    /// bounce, no haze, exposure 0.7-1.3.
    pub fn indoor(seed: u64) -> Lighting {
        let mut rng = SplitMix64(seed.wrapping_mul(0x9fb2_1c65_1e98_df25).wrapping_add(5));
        let mut u = move |a: f32, b: f32| a + (b - a) * rng.uniform();
        let tilt = u(0.0, 0.5);
        let az = u(0.0, std::f32::consts::TAU);
        let exposure = u(0.7, 1.3);
        Lighting {
            sun_dir: [
                tilt * az.sin(),
                -1.0 / (1.0 + tilt * tilt).sqrt(),
                tilt * az.cos(),
            ],
            sun: [0.55, 0.55, 0.52],
            sky_ambient: [0.45, 0.45, 0.45],
            ground_ambient: [0.35, 0.35, 0.35],
            zenith: [0.05, 0.05, 0.05],
            horizon: [0.05, 0.05, 0.05],
            fog_dist: f32::INFINITY,
            clouds: 0.0,
            cloud_seed: 0,
            gain: [exposure; 3],
            lut: tone_lut(),
        }
    }

    /// Diffuse light on a surface of `albedo` with world normal `n`.
    #[inline]
    pub fn lit(&self, albedo: [f32; 3], n: &[f32; 3]) -> [f32; 3] {
        let e = self.irradiance(n);
        std::array::from_fn(|i| albedo[i] * e[i])
    }

    /// The light (sun and ambient) falling on a surface with world normal `n`, per channel:
    /// [`Lighting::lit`] is the albedo times this.
    #[inline]
    pub fn irradiance(&self, n: &[f32; 3]) -> [f32; 3] {
        let s = &self.sun_dir;
        let ns = (n[0] * s[0] + n[1] * s[1] + n[2] * s[2]).max(0.0);
        let up = 0.5 - 0.5 * n[1];
        std::array::from_fn(|i| {
            let amb = self.ground_ambient[i] + (self.sky_ambient[i] - self.ground_ambient[i]) * up;
            self.sun[i] * ns + amb
        })
    }

    /// The sky in world direction `d` (unit, y down); `fp` is the angular size of a pixel
    /// in radians. Below the horizon it is the haze colour, which distant ground fades to.
    pub fn sky(&self, d: &[f32; 3], fp: f32) -> [f32; 3] {
        let up = -d[1];
        if up <= 0.0 {
            return self.horizon;
        }
        let mut c = mix(self.horizon, self.zenith, up.sqrt());
        let s = &self.sun_dir;
        let cs = (d[0] * s[0] + d[1] * s[1] + d[2] * s[2]).max(0.0);
        let cs2 = cs * cs;
        let cs8 = cs2 * cs2 * cs2 * cs2;
        let glow = cs8 * 0.25 + cs8 * cs8 * cs8 * cs8 * 1.5;
        let g = glow * (1.0 - self.clouds * 0.7);
        for (ci, si) in c.iter_mut().zip(&self.sun) {
            *ci += si * g;
        }
        if self.clouds > 0.0 {
            // Clouds are a function of direction only, so they sit at infinity like the sky.
            let k = 1.0 / (up + 0.08);
            let n = 0.5
                + 2.0
                    * tnoise(
                        d[0] * k,
                        d[2] * k,
                        0.6,
                        Fp::new(fp * k * k),
                        self.cloud_seed,
                    );
            let lo = 1.0 - self.clouds * 0.9 - 0.1;
            let dens = ((n - lo) / 0.3).clamp(0.0, 1.0) * (up * 6.0).min(1.0);
            let shade = 0.55 + 0.45 * (1.0 - self.clouds) + 0.2 * (n - 0.5);
            let white = scale([0.95, 0.95, 0.97], shade);
            c = mix(c, white, dens * 0.9);
        }
        c
    }

    /// The 8-bit pixel for linear radiance `c`.
    #[inline]
    pub fn to_u8(&self, c: [f32; 3]) -> [u8; 3] {
        std::array::from_fn(|i| self.lut[tone_index(c[i] * self.gain[i]) as usize])
    }

    /// Finishes one row: hazes the linear radiance `rgb` (one plane per channel) by the
    /// distances `dist` (towards the horizon colour, by `1 - exp(-x^2)` to second order, `x`
    /// being `dist` over the haze distance; `dist` is left holding those fractions), then
    /// tone-maps it as [`Lighting::to_u8`] into `out` (`rgb` interleaved, or grey when `GREY`). `tone` is scratch of the row's length per channel. In passes
    /// over whole planes, so the arithmetic vectorises and only the table lookups are scalar.
    pub fn finish_row<const GREY: bool>(
        &self,
        rgb: &mut [Vec<f32>; 3],
        dist: &mut [f32],
        tone: &mut [Vec<u16>; 3],
        out: &mut [u8],
    ) {
        let n = dist.len();
        if self.fog_dist.is_finite() {
            let inv = 1.0 / self.fog_dist;
            for d in dist.iter_mut() {
                *d = haze(*d * inv);
            }
            for (plane, &h) in rgb.iter_mut().zip(&self.horizon) {
                for (c, &t) in plane[..n].iter_mut().zip(&*dist) {
                    *c += (h - *c) * t;
                }
            }
        }
        for ((plane, idx), &g) in rgb.iter().zip(tone.iter_mut()).zip(&self.gain) {
            for (i, &c) in idx[..n].iter_mut().zip(&plane[..n]) {
                *i = tone_index(c * g);
            }
        }
        let lut = &*self.lut;
        // The mask is a no-op (indices are at most LUT_N - 1) that drops the bounds checks.
        let at = |i: u16| lut[i as usize & (LUT_N - 1)];
        let (tr, tg, tb) = (&tone[0][..n], &tone[1][..n], &tone[2][..n]);
        if GREY {
            for (x, o) in out[..n].iter_mut().enumerate() {
                let (r, g, b) = (at(tr[x]) as u32, at(tg[x]) as u32, at(tb[x]) as u32);
                *o = ((r * 77 + g * 150 + b * 29 + 128) >> 8) as u8;
            }
        } else {
            for (x, o) in out[..3 * n].chunks_exact_mut(3).enumerate() {
                o.copy_from_slice(&[at(tr[x]), at(tg[x]), at(tb[x])]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tone_curve_is_monotonic_and_lighting_varies_by_seed() {
        let l = Lighting::outdoor(1);
        let mut last = 0;
        for i in 0..200 {
            let v = l.to_u8([i as f32 * 0.04; 3])[1];
            assert!(v >= last);
            last = v;
        }
        assert_eq!(l.to_u8([0.0; 3]), [0, 0, 0]);
        assert!(last > 250);
        let m = Lighting::outdoor(2);
        assert_ne!(l.sun_dir, m.sun_dir);
        // The sun is above the horizon (world y down).
        assert!(l.sun_dir[1] < 0.0 && m.sun_dir[1] < 0.0);
        // A surface facing the sun is brighter than one facing away.
        let up = [0.0, -1.0, 0.0];
        let down = [0.0, 1.0, 0.0];
        assert!(l.lit([0.5; 3], &up)[1] > l.lit([0.5; 3], &down)[1]);
    }
}
