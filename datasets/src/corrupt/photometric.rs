//! Per-pixel corruptions: speckle noise, contrast, brightness, and the HLS lightness scaling the
//! shadows use. All work on HWC-interleaved f32 values in [0, 1].

use super::{normals4, row_rng, FloatImage};
use rayon::prelude::*;

/// Speckle noise spread per severity.
const SPECKLE: [f32; 5] = [0.15, 0.2, 0.35, 0.45, 0.6];

/// Contrast factor per severity.
const CONTRAST: [f32; 5] = [0.4, 0.3, 0.2, 0.1, 0.05];

/// Brightness (HSV value) increment per severity.
const BRIGHTNESS: [f32; 5] = [0.1, 0.2, 0.3, 0.4, 0.5];

/// ImageNet-C `speckle_noise`: `clip(x + x * N(0, c))`, one draw per value. Rows draw from
/// their own streams of `seed`, so the result does not depend on the thread count.
pub(crate) fn speckle(img: &mut FloatImage, severity: usize, seed: u64) {
    let c = SPECKLE[severity - 1];
    img.data
        .par_chunks_mut(img.width * img.channels)
        .enumerate()
        .for_each(|(y, r)| {
            let mut rng = row_rng(seed, y);
            for quad in r.chunks_mut(4) {
                for (x, n) in quad.iter_mut().zip(normals4(&mut rng)) {
                    *x = (*x + *x * c * n).clamp(0.0, 1.0);
                }
            }
        });
}

/// ImageNet-C `contrast`: `clip((x - m) * c + m)`, `m` the per-channel mean over H x W
/// (accumulated in f64, as numpy's mean is).
pub(crate) fn contrast(img: &mut FloatImage, severity: usize) {
    let (c, ch, data) = (CONTRAST[severity - 1], img.channels, &mut img.data[..]);
    // Work in runs of LANES values, a multiple of 1 and 3 channels, so value j of a run is
    // always channel j % ch: independent accumulators and a vectorisable update.
    const LANES: usize = 24;
    let full = data.len() - data.len() % LANES;
    let mut acc = [0.0f64; LANES];
    for run in data[..full].chunks_exact(LANES) {
        acc.iter_mut().zip(run).for_each(|(a, &v)| *a += v as f64);
    }
    acc.iter_mut()
        .zip(&data[full..])
        .for_each(|(a, &v)| *a += v as f64);
    let pixels = (data.len() / ch) as f64;
    let mean: Vec<f64> = (0..ch)
        .map(|k| acc.iter().skip(k).step_by(ch).sum::<f64>() / pixels)
        .collect();
    let m: [f32; LANES] = std::array::from_fn(|j| mean[j % ch] as f32);
    for run in data.chunks_mut(LANES) {
        run.iter_mut()
            .zip(&m)
            .for_each(|(v, &m)| *v = ((*v - m) * c + m).clamp(0.0, 1.0));
    }
}

/// ImageNet-C `brightness`: HSV `V = clip(V + c)` at fixed H and S. HSV to RGB is
/// `V * (1 - S g_k(H))` per channel, so with H and S fixed every channel scales by
/// `V' / V` (V = max channel); black (V = 0, S = 0) becomes grey `V'`. Grey images: `V = x`.
pub(crate) fn brightness(img: &mut FloatImage, severity: usize) {
    value_shift(&mut img.data, img.channels, BRIGHTNESS[severity - 1]);
}

/// `V = clip(V + c)` on every pixel of `data` (`ch` channels).
fn value_shift(data: &mut [f32], ch: usize, c: f32) {
    for px in data.chunks_exact_mut(ch) {
        let v = px.iter().fold(0.0f32, |a, &b| a.max(b));
        let v2 = (v + c).clamp(0.0, 1.0);
        if v > 0.0 {
            let k = v2 / v;
            px.iter_mut().for_each(|x| *x = (*x * k).clamp(0.0, 1.0));
        } else {
            px.iter_mut().for_each(|x| *x = v2);
        }
    }
}

/// Scales the HLS lightness of one pixel by `f` at fixed hue and saturation (Albumentations'
/// shadow: RGB -> HLS, `L *= f`, back). With `L = (max + min) / 2` and chroma
/// `C = max - min = S (1 - |2L - 1|)`, RGB is `L + C * (hue direction)`, so the new pixel is
/// `L' + (x - L) * C' / C` with `C' / C = (1 - |2L' - 1|) / (1 - |2L - 1|)`.
pub(crate) fn scale_lightness(px: &mut [f32], f: f32) {
    let (lo, hi) = px
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let l = 0.5 * (lo + hi);
    let l2 = f * l;
    let span = 1.0 - (2.0 * l - 1.0).abs();
    let k = if hi > lo && span > 0.0 {
        (1.0 - (2.0 * l2 - 1.0).abs()) / span
    } else {
        0.0
    };
    px.iter_mut()
        .for_each(|x| *x = (l2 + (*x - l) * k).clamp(0.0, 1.0));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lightness_halving_by_hand() {
        // (0.9, 0.7, 0.5): L = 0.7, C = 0.4, S = C / (1 - |2L - 1|) = 0.4 / 0.6, H = 30 deg.
        // L' = 0.35: C' = S (1 - |0.7 - 1|) = 0.46667, m = L' - C'/2 = 0.11667,
        // X = C' (1 - |H/60 mod 2 - 1|) = 0.23333 -> (C' + m, X + m, m) = (0.58333, 0.35, 0.11667).
        let mut px = [0.9, 0.7, 0.5];
        scale_lightness(&mut px, 0.5);
        for (a, b) in px.iter().zip([0.583_333, 0.35, 0.116_667]) {
            assert!((a - b).abs() < 1e-5, "{px:?}");
        }
        // Dark pixels (L <= 0.5) simply halve; grey pixels too.
        let mut px = [0.4, 0.1, 0.2];
        scale_lightness(&mut px, 0.5);
        for (a, b) in px.iter().zip([0.2, 0.05, 0.1]) {
            assert!((a - b).abs() < 1e-6, "{px:?}");
        }
        let mut g = [0.8];
        scale_lightness(&mut g, 0.5);
        assert!((g[0] - 0.4).abs() < 1e-6, "{g:?}");
    }

    #[test]
    fn brightness_scales_by_value_ratio() {
        // V = 0.5, V' = 0.8: every channel times 1.6. Black becomes grey c.
        let mut d = [0.5, 0.25, 0.0, 0.0, 0.0, 0.0];
        value_shift(&mut d, 3, 0.3);
        let want = [0.8, 0.4, 0.0, 0.3, 0.3, 0.3];
        d.iter()
            .zip(want)
            .for_each(|(a, b)| assert!((a - b).abs() < 1e-6, "{d:?}"));
    }
}
