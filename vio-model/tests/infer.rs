//! The tape-free inference path: f16 weights, other input sizes (the PyTorch parity and the
//! allocation count are in `infer_alloc.rs`, a binary of its own so no other test allocates
//! meanwhile).

use std::path::Path;
use tensor::dropout::SplitMix64;
use tensor::{Shape, Tensor};
use vio_model::infer::Session;
use vio_model::weights::{parse_safetensors, to_safetensors_bytes, StoreAs};
use vio_model::{ForwardOpts, InertialDecoderPolicy, UlVio};

mod common;
use common::{f32t, release};

#[test]
fn f16_weights_stay_within_1e3_of_f32() {
    let Some((m, gold)) = release() else { return };
    let bytes = to_safetensors_bytes(&m.to_checkpoint(), StoreAs::F16).unwrap();
    let (m16, _) = UlVio::from_checkpoint(
        &parse_safetensors(&bytes, Path::new("f16")).unwrap(),
        InertialDecoderPolicy::Absent,
    )
    .unwrap();
    let (pair, imu) = (f32t(&gold, "input.pair"), f32t(&gold, "input.imu"));
    let mut s = Session::new();
    let a = s
        .run(&m, pair.data(), pair.shape(), imu.data())
        .unwrap()
        .fused
        .to_vec();
    let b = s
        .run(&m16, pair.data(), pair.shape(), imu.data())
        .unwrap()
        .fused
        .to_vec();
    let d = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max);
    assert!(d < 1e-3, "f16 poses differ by {d}");
    assert!(d > 0.0, "f16 rounding must change something");
}

#[test]
fn other_sizes_and_batches_run_and_agree_with_the_tape() {
    // The numbers themselves are checked against PyTorch at 256 x 512 (golden.rs) and the
    // kernels against a direct convolution at arbitrary shapes (tensor's conv_vs_direct); here:
    // both forward paths handle other sizes alike, and a batch is its items run one by one
    // (the spec: every pair is independent).
    let mut m = UlVio::new(7, true);
    let mut rng = SplitMix64(1);
    for (n, h, w) in [
        (1, 64, 64),
        (2, 190, 510),
        (1, 97, 131),
        (1, 47, 127),
        (2, 5, 9),
        (1, 1, 1),
    ] {
        let pair = Tensor::from_vec(
            [n, 6, h, w],
            (0..n * 6 * h * w).map(|_| rng.uniform() - 0.5).collect(),
        )
        .unwrap();
        let imu =
            Tensor::from_vec([n, 11, 6], (0..n * 66).map(|_| rng.normal()).collect()).unwrap();
        let mut s = Session::new();
        let (fused, inertial) = {
            let p = s.run(&m, pair.data(), pair.shape(), imu.data()).unwrap();
            (p.fused.to_vec(), p.inertial.unwrap().to_vec())
        };
        assert_eq!(fused.len(), n * 6);
        m.graph.reset();
        let (pv, iv) = (
            m.graph.input(&pair, false).unwrap(),
            m.graph.input(&imu, false).unwrap(),
        );
        let out = m.forward(pv, iv, ForwardOpts::eval()).unwrap();
        let tape_f = m.graph.value(out.pose_fused).data().to_vec();
        let tape_i = m.graph.value(out.pose_inertial.unwrap()).data().to_vec();
        for (a, b) in fused
            .iter()
            .chain(&inertial)
            .zip(tape_f.iter().chain(&tape_i))
        {
            assert!((a - b).abs() < 1e-5, "{h}x{w}: session {a} vs tape {b}");
        }
        let plane = 6 * h * w;
        for j in 0..n {
            let one = s
                .run(
                    &m,
                    &pair.data()[j * plane..(j + 1) * plane],
                    Shape::from([1, 6, h, w]),
                    &imu.data()[j * 66..(j + 1) * 66],
                )
                .unwrap();
            for (a, b) in one.fused.iter().zip(&fused[j * 6..(j + 1) * 6]) {
                assert!(
                    (a - b).abs() < 1e-5,
                    "{h}x{w}: item {j} alone {a} vs in the batch {b}"
                );
            }
        }
    }
    // Any side PyTorch's network takes (each stride-2 layer maps n to ceil(n / 2) >= 1); an
    // empty side is refused.
    let mut s = Session::new();
    let err = s
        .run(&m, &[], Shape::from([1, 6, 0, 32]), &[0.0; 66])
        .unwrap_err();
    assert!(err.to_string().contains("H, W >= 1"), "{err}");
}

/// A 64 x 128 pair and an IMU window of uniform noise in [-0.5, 0.5) from `seed`.
fn noise_input(seed: u64) -> (Vec<f32>, Vec<f32>, Shape) {
    let mut rng = SplitMix64(seed);
    let (h, w) = (64, 128);
    let pair: Vec<f32> = (0..6 * h * w).map(|_| rng.uniform() - 0.5).collect();
    let imu: Vec<f32> = (0..66).map(|_| rng.uniform() - 0.5).collect();
    (pair, imu, Shape::from([1, 6, h, w]))
}

/// A session keeps the direct kernel's reordered weights between frames; changing a weight
/// (as training or loading does) must be seen by the next run of the same session.
#[test]
fn a_session_sees_weights_changed_between_runs() {
    let mut m = UlVio::new(3, true);
    let (pair, imu, shape) = noise_input(4);
    let mut s = Session::new();
    let before = s.run(&m, &pair, shape, &imu).unwrap().fused.to_vec();
    // conv1, conv3 and conv4_1 take the direct kernel (conv1 chained with conv2).
    for name in [
        "visual_encoder.conv1.conv.weight",
        "visual_encoder.conv3.conv.weight",
        "visual_encoder.conv4_1.conv.weight",
    ] {
        let id = m.params().id(name).unwrap();
        for v in m.params_mut().get_mut(id).value.data_mut() {
            *v *= -1.5;
        }
        let again = s.run(&m, &pair, shape, &imu).unwrap().fused.to_vec();
        let fresh = Session::new()
            .run(&m, &pair, shape, &imu)
            .unwrap()
            .fused
            .to_vec();
        assert_eq!(
            again, fresh,
            "{name} changed: the session used its old copy"
        );
        assert_ne!(again, before, "{name} changed nothing");
    }
}

/// Scaling the fused translation multiplies `tx, ty, tz` of the fused pose by the scale and
/// leaves its rotation and the inertial pose as they were, to the bit.
#[test]
fn the_fused_translation_scales_exactly() {
    let mut m = UlVio::new(5, true);
    let (pair, imu, shape) = noise_input(6);
    let mut s = Session::new();
    let run = |s: &mut Session, m: &UlVio| {
        let p = s.run(m, &pair, shape, &imu).unwrap();
        (p.fused.to_vec(), p.inertial.unwrap().to_vec())
    };
    let (f0, i0) = run(&mut s, &m);
    m.scale_fused_translation(0.97).unwrap();
    let (f1, i1) = run(&mut s, &m);
    assert_eq!(i0, i1);
    assert_eq!(f0[..3], f1[..3]);
    for k in 3..6 {
        assert!(
            (f1[k] - 0.97 * f0[k]).abs() <= 1e-6 * f0[k].abs().max(1e-3),
            "{k}"
        );
    }
    assert!(f0[3..] != f1[3..]);
    for bad in [0.0, -1.0, f32::NAN] {
        assert!(m.scale_fused_translation(bad).is_err());
    }
}
