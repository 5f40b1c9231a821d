//! The model gives the same poses, bit for bit, with every SIMD level the CPU offers capped
//! away (`tensor::simd::set_max_level`): what a CPU without AVX2 or AVX-512 computes. The
//! released weights on the PyTorch golden inputs, and one within 1e-4 of PyTorch's pose.

use tensor::simd::{set_max_level, Level};
use vio_model::infer::Session;

mod common;
use common::{f32t, release};

#[test]
fn the_fallback_kernels_give_the_same_poses() {
    let Some((m, gold)) = release() else { return };
    let (pair, imu) = (f32t(&gold, "input.pair"), f32t(&gold, "input.imu"));
    let mut s = Session::new();
    let mut pose = || {
        s.run(&m, pair.data(), pair.shape(), imu.data())
            .unwrap()
            .fused
            .to_vec()
    };
    let full = pose();
    for cap in [Level::Baseline, Level::Avx2] {
        set_max_level(Some(cap));
        let got = pose();
        set_max_level(None);
        let same = got
            .iter()
            .zip(&full)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{cap:?}: {got:?} against {full:?}");
    }
    let torch = f32t(&gold, "eval.pose_fused");
    let d = full
        .iter()
        .zip(torch.data())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(d < 1e-4, "{d} from PyTorch's pose");
}
