//! Trained weights hold subnormal floats: loading flushes them, the kernels run on threads that
//! flush them, the poses do not change, and the caller's floating-point mode is left alone (the
//! adaptation step's check is in vio-tta's tests).

#![cfg(feature = "training")]

use tensor::{FloatMode, Shape};
use vio_model::infer::Session;
use vio_model::train::{InMemorySource, TrainConfig, Trainer};
use vio_model::weights::{read_safetensors, Value};
use vio_model::{InertialDecoderPolicy, UlVio};

mod common;
use common::f32t;
use test_support::shared;

#[test]
fn subnormal_weights_give_the_flushed_poses_and_leave_the_caller_alone() {
    let (Some(w), Some(g)) = (
        shared("weights/ulvio_v1.safetensors"),
        shared("golden/ulvio_v1_golden.safetensors"),
    ) else {
        return;
    };
    let ck = read_safetensors(&w).unwrap();
    // Counted here, independently of the loader.
    let subnormals: usize = ck
        .tensors
        .iter()
        .map(|(_, v)| match v {
            Value::F32(t) => t.data().iter().filter(|x| x.is_subnormal()).count(),
            _ => 0,
        })
        .sum();
    assert!(subnormals > 70_000, "the release holds {subnormals}");
    let (flushed, report) = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent).unwrap();
    assert_eq!(report.subnormals_flushed, subnormals);
    assert!(flushed
        .params()
        .iter()
        .all(|(_, p)| p.value.data().iter().all(|x| !x.is_subnormal())));
    // The same model with the subnormal values written back.
    let (mut raw, _) = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent).unwrap();
    for (name, v) in &ck.tensors {
        if let (Value::F32(t), Some(id)) = (v, raw.params().id(name)) {
            raw.params_mut()
                .get_mut(id)
                .value
                .data_mut()
                .copy_from_slice(t.data());
        }
    }
    let gold = read_safetensors(&g).unwrap();
    let (pair, imu) = (f32t(&gold, "input.pair"), f32t(&gold, "input.imu"));
    let mode = FloatMode::current();
    let mut s = Session::new();
    let a = s
        .run(&flushed, pair.data(), pair.shape(), imu.data())
        .unwrap()
        .fused
        .to_vec();
    let b = s
        .run(&raw, pair.data(), pair.shape(), imu.data())
        .unwrap()
        .fused
        .to_vec();
    assert_eq!(a, b, "subnormal weights changed the pose");
    let want = f32t(&gold, "eval.pose_fused");
    for (x, y) in a.iter().zip(want.data()) {
        assert!(
            (x - y).abs() <= 1e-4,
            "{a:?} against PyTorch {:?}",
            want.data()
        );
    }
    assert_eq!(FloatMode::current(), mode);
    assert!(!mode.flushes_subnormals());
    assert!(std::hint::black_box(f32::MIN_POSITIVE * 0.5).is_subnormal());
}

#[test]
fn a_training_step_and_inference_leave_the_caller_mode_alone() {
    let mode = FloatMode::current();
    let mut m = UlVio::new(3, true);
    let (h, w) = (64, 64);
    let mut data = InMemorySource {
        h,
        w,
        pairs: (0..2)
            .map(|k| {
                (0..6 * h * w)
                    .map(|i| ((i * 7 + k) % 13) as f32 / 26.0)
                    .collect()
            })
            .collect(),
        imus: vec![[0.1; 66]; 2],
        targets: vec![[0.01; 6]; 2],
    };
    let mut t = Trainer::new(TrainConfig::stage1(1), &mut m).unwrap();
    let loss = t.step_on(&mut m, &mut data, &[0, 1]).unwrap();
    assert!(loss.is_finite());
    assert_eq!(FloatMode::current(), mode);
    let mut s = Session::new();
    s.run(&m, &data.pairs[0], Shape::from([1, 6, h, w]), &data.imus[0])
        .unwrap();
    assert_eq!(FloatMode::current(), mode);
}
