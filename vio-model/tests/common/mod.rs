//! What several test binaries share: the released model, and tensors of the golden file by
//! name.
#![allow(dead_code)]

use tensor::Tensor;
use test_support::shared;
use vio_model::weights::{read_safetensors, Checkpoint, Value};
use vio_model::{InertialDecoderPolicy, UlVio};

/// The f32 tensor called `name` in `ck` (panics naming it when absent: a test fixture error).
pub fn f32t<'a>(ck: &'a Checkpoint, name: &str) -> &'a Tensor {
    match ck.get(name) {
        Some(Value::F32(t)) => t,
        _ => panic!("no f32 tensor `{name}`"),
    }
}

/// The released model (no inertial decoder) and the golden file, or `None` when `../shared`
/// is absent ([`test_support::shared`]).
pub fn release() -> Option<(UlVio, Checkpoint)> {
    let (Some(w), Some(g)) = (
        shared("weights/ulvio_v1.safetensors"),
        shared("golden/ulvio_v1_golden.safetensors"),
    ) else {
        return None;
    };
    let (m, _) = UlVio::from_checkpoint(
        &read_safetensors(&w).unwrap(),
        InertialDecoderPolicy::Absent,
    )
    .unwrap();
    Some((m, read_safetensors(&g).unwrap()))
}
