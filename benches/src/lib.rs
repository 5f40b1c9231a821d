//! What the criterion benches in `benches/` share.

use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor};

/// The bench thread count: `ULVIO_THREADS`, default 2 (the target machine's cores).
pub fn bench_threads() -> usize {
    std::env::var("ULVIO_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2)
}

/// A tensor of uniform values in [-0.5, 0.5).
pub fn rand_tensor(shape: &[usize], rng: &mut SplitMix64) -> Tensor {
    let s = Shape::new(shape).expect("bench shapes have at most 4 dimensions");
    Tensor::from_vec(s, (0..s.numel()).map(|_| rng.uniform() - 0.5).collect()).expect("sized")
}
