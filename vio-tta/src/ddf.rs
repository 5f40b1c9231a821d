//! The domain distinctive feature (spec section 4): 32 statistics of conv1's output that tell
//! the domains apart.
//!
//! `ddf = [mean(o1) 8, std(o1) 8, mean(i2) 8, std(i2) 8]`, per channel over the `H/2 x W/2`
//! positions, std the population (biased) one: `o1` is conv1's output before BatchNorm and `i2`
//! the same after BatchNorm and LeakyReLU. `i2` is always computed with the *source* row's conv1
//! BatchNorm ([`SourceNorm`]), not the row being adapted, so that a domain's ddf does not drift
//! as its row adapts.

use crate::TtaError;
use tensor::batchnorm::eval_affine;
use vio_model::net::{BN_EPS, LEAKY};
use vio_model::UlVio;

/// conv1's output channels.
pub const CONV1_CHANNELS: usize = 8;
/// Values in a ddf.
pub const DDF_LEN: usize = 4 * CONV1_CHANNELS;

/// A domain distinctive feature: `[mean(o1) 8, std(o1) 8, mean(i2) 8, std(i2) 8]`.
pub type Ddf = [f32; DDF_LEN];

/// conv1's source BatchNorm in eval mode as a per-channel affine map,
/// `i2 = LeakyReLU(o1 * scale + shift)` with `scale = gamma / sqrt(running_var + eps)` and
/// `shift = beta - running_mean * scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SourceNorm {
    /// Per-channel scale.
    pub scale: [f32; CONV1_CHANNELS],
    /// Per-channel shift.
    pub shift: [f32; CONV1_CHANNELS],
}

impl SourceNorm {
    /// conv1's BatchNorm as the model holds it now: call it while the model has its source
    /// (unadapted) gamma/beta.
    pub fn from_model(model: &UlVio) -> Result<Self, TtaError> {
        let bn = model.visual.layers[0].bn;
        let p = model.params();
        let v = |id| p.get(id).value.data();
        let mut n = SourceNorm {
            scale: [0.0; CONV1_CHANNELS],
            shift: [0.0; CONV1_CHANNELS],
        };
        eval_affine(
            v(bn.gamma),
            v(bn.beta),
            v(bn.running_mean),
            v(bn.running_var),
            BN_EPS,
            &mut n.scale,
            &mut n.shift,
        )?;
        Ok(n)
    }
}

/// The ddf of conv1's output `o1 [1, 8, H/2, W/2]` (channel-major, `values.len() = 8 x plane`),
/// with `i2` from `norm`. One pass over `o1`, sums in f64.
pub fn ddf_from_conv1(o1: &[f32], norm: &SourceNorm) -> Result<Ddf, TtaError> {
    let plane = o1.len() / CONV1_CHANNELS;
    if plane == 0 || o1.len() != CONV1_CHANNELS * plane {
        return Err(TtaError::Arg(format!(
            "conv1 output of {} values is not {CONV1_CHANNELS} non-empty planes",
            o1.len()
        )));
    }
    let c = CONV1_CHANNELS;
    let mut d = [0.0; DDF_LEN];
    for (ch, x) in o1.chunks_exact(plane).enumerate() {
        let [s1, q1, s2, q2] = channel_sums(x, norm.scale[ch], norm.shift[ch]);
        let n = plane as f64;
        let (m1, m2) = (s1 / n, s2 / n);
        d[ch] = m1 as f32;
        d[c + ch] = (q1 / n - m1 * m1).max(0.0).sqrt() as f32;
        d[2 * c + ch] = m2 as f32;
        d[3 * c + ch] = (q2 / n - m2 * m2).max(0.0).sqrt() as f32;
    }
    Ok(d)
}

/// Partial sums per statistic, so that eight values go through as one vector (one running
/// sum a value at a time took 0.45 ms on a 256 x 512 pair's conv1 output, the AVX2 path 0.09
/// ms: `benches/examples/push_vs_step.rs`).
const LANES: usize = 8;

/// `[sum o, sum o^2, sum i, sum i^2]` over one channel's values `x`, with
/// `i = LeakyReLU(o * k + b)` in f32 and the sums in f64, value `j` of every [`LANES`] into
/// partial sum `j`. Every path gives the same bits (as `tensor::simd` promises for its kernels).
fn channel_sums(x: &[f32], k: f32, b: f32) -> [f64; 4] {
    #[cfg(target_arch = "x86_64")]
    if tensor::simd::level() >= tensor::simd::Level::Avx2 {
        // SAFETY: the CPU has AVX2 (the tensor kernels' run-time choice, which
        // `tensor::simd::set_max_level` can cap).
        return unsafe { channel_sums_avx2(x, k, b) };
    }
    let mut acc = [[0f64; LANES]; 4];
    add_lanes(&mut acc, x, k, b);
    reduce(&acc)
}

/// Adds values `x` into `acc`, value `j` into partial sum `j % LANES` (`x` starts a lane 0).
fn add_lanes(acc: &mut [[f64; LANES]; 4], x: &[f32], k: f32, b: f32) {
    for (j, &v) in x.iter().enumerate() {
        let l = j % LANES;
        let t = v * k + b;
        let (v, a) = (f64::from(v), f64::from(if t > 0.0 { t } else { LEAKY * t }));
        acc[0][l] += v;
        acc[1][l] += v * v;
        acc[2][l] += a;
        acc[3][l] += a * a;
    }
}

fn reduce(acc: &[[f64; LANES]; 4]) -> [f64; 4] {
    acc.map(|a| a.iter().sum())
}

/// [`channel_sums`] eight values at a time: the f32 affine map and LeakyReLU on a vector, each
/// half widened to f64 into its four partial sums.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn channel_sums_avx2(x: &[f32], k: f32, b: f32) -> [f64; 4] {
    use std::arch::x86_64::*;
    let (vk, vb, vl) = (_mm256_set1_ps(k), _mm256_set1_ps(b), _mm256_set1_ps(LEAKY));
    let zero = _mm256_setzero_ps();
    // Per statistic, lanes 0-3 and 4-7.
    let mut v = [[_mm256_setzero_pd(); 2]; 4];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        // SAFETY: `c` holds LANES = 8 f32; unaligned loads are allowed.
        let o = unsafe { _mm256_loadu_ps(c.as_ptr()) };
        let t = _mm256_add_ps(_mm256_mul_ps(o, vk), vb);
        let i = _mm256_blendv_ps(
            _mm256_mul_ps(t, vl),
            t,
            _mm256_cmp_ps::<_CMP_GT_OQ>(t, zero),
        );
        for (s, w) in [(0, o), (2, i)] {
            let halves = [
                _mm256_cvtps_pd(_mm256_castps256_ps128(w)),
                _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(w)),
            ];
            for (h, d) in halves.into_iter().enumerate() {
                v[s][h] = _mm256_add_pd(v[s][h], d);
                v[s + 1][h] = _mm256_add_pd(v[s + 1][h], _mm256_mul_pd(d, d));
            }
        }
    }
    let mut acc = [[0f64; LANES]; 4];
    for (a, halves) in acc.iter_mut().zip(&v) {
        // SAFETY: each half stores 4 f64 into its half of the 8-lane array.
        unsafe {
            _mm256_storeu_pd(a.as_mut_ptr(), halves[0]);
            _mm256_storeu_pd(a.as_mut_ptr().add(4), halves[1]);
        }
    }
    add_lanes(&mut acc, rest, k, b);
    reduce(&acc)
}

/// The Euclidean distance between two ddfs (summed in f64).
pub fn distance(a: &Ddf, b: &Ddf) -> f32 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        .sqrt() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The statistics summed one value after another, as the definition reads.
    fn serial(x: &[f32], k: f32, b: f32) -> [f64; 4] {
        let mut s = [0f64; 4];
        for &v in x {
            let t = v * k + b;
            let a = f64::from(if t > 0.0 { t } else { LEAKY * t });
            let v = f64::from(v);
            s = [s[0] + v, s[1] + v * v, s[2] + a, s[3] + a * a];
        }
        s
    }

    #[test]
    fn partial_sums_agree_with_one_running_sum() {
        // Lengths around the lane count, and a plane's worth; values of both signs.
        for n in [1, 7, 8, 9, 63, 32768] {
            let x: Vec<f32> = (0..n)
                .map(|i| ((i * 7919 % 1000) as f32 - 400.0) / 97.0)
                .collect();
            let (got, want) = (channel_sums(&x, 1.7, -0.3), serial(&x, 1.7, -0.3));
            for (g, w) in got.iter().zip(want) {
                assert!(
                    (g - w).abs() <= 1e-12 * w.abs().max(1.0),
                    "n {n}: {got:?} {want:?}"
                );
            }
            // The portable path gives the vector path's bits.
            let mut acc = [[0f64; LANES]; 4];
            add_lanes(&mut acc, &x, 1.7, -0.3);
            assert_eq!(reduce(&acc), got, "n {n}");
        }
    }
}
