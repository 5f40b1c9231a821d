//! Helpers the convolution tests share.
#![allow(dead_code)]

use tensor::conv::Conv2dGeom;
use tensor::dropout::SplitMix64;
use tensor::Shape;

/// `n` values uniform in [-1, 1), reproducible from `seed`.
pub fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut r = SplitMix64(seed);
    (0..n).map(|_| r.uniform() * 2.0 - 1.0).collect()
}

/// A `k x k` convolution of `[n, cin, h, w]` into `cout` channels at stride `s`, padded `k / 2`.
pub fn geom(
    n: usize,
    cin: usize,
    (h, w): (usize, usize),
    cout: usize,
    k: usize,
    s: usize,
) -> Conv2dGeom {
    Conv2dGeom::new(
        Shape::from([n, cin, h, w]),
        Shape::from([cout, cin, k, k]),
        [s, s],
        [k / 2, k / 2],
    )
    .unwrap()
}

/// The values' bit patterns, for comparisons that must be exact.
pub fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}
