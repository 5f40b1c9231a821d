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
        let (k, b) = (norm.scale[ch], norm.shift[ch]);
        let (mut s1, mut q1, mut s2, mut q2) = (0f64, 0f64, 0f64, 0f64);
        for &v in x {
            let t = v * k + b;
            let a = if t > 0.0 { t } else { LEAKY * t };
            let (v, a) = (v as f64, a as f64);
            s1 += v;
            q1 += v * v;
            s2 += a;
            q2 += a * a;
        }
        let n = plane as f64;
        let (m1, m2) = (s1 / n, s2 / n);
        d[ch] = m1 as f32;
        d[c + ch] = (q1 / n - m1 * m1).max(0.0).sqrt() as f32;
        d[2 * c + ch] = m2 as f32;
        d[3 * c + ch] = (q2 / n - m2 * m2).max(0.0).sqrt() as f32;
    }
    Ok(d)
}

/// The Euclidean distance between two ddfs (summed in f64).
pub fn distance(a: &Ddf, b: &Ddf) -> f32 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        .sqrt() as f32
}
