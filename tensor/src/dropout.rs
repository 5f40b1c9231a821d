//! Seeded dropout masks: the same seed gives the same mask on every machine.

use crate::{Result, TensorError};

/// SplitMix64: a small, well-mixed generator; enough for masks and test data.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f32 {
        let u = 1.0 - self.uniform();
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    }
}

/// Fills `mask` with `0` (probability `p`) or `1 / (1 - p)`, as PyTorch's training-mode
/// dropout scales the kept values.
pub fn dropout_mask(p: f32, seed: u64, mask: &mut [f32]) -> Result<()> {
    if !(0.0..1.0).contains(&p) {
        return Err(TensorError::Arg {
            op: "dropout",
            msg: format!("probability {p} outside [0, 1)"),
        });
    }
    let keep = 1.0 / (1.0 - p);
    let mut rng = SplitMix64(seed);
    mask.iter_mut()
        .for_each(|m| *m = if rng.uniform() < p { 0.0 } else { keep });
    Ok(())
}
