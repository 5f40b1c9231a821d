//! What several test binaries share: where `../shared` is, the released model, and tensors of
//! the golden file by name.
#![allow(dead_code)]

use std::path::PathBuf;
use tensor::Tensor;
use vio_model::weights::{read_safetensors, Checkpoint, Value};
use vio_model::{InertialDecoderPolicy, UlVio};

/// `../shared` from the repository root.
pub fn shared() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared")
}

/// The f32 tensor called `name` in `ck` (panics naming it when absent: a test fixture error).
pub fn f32t<'a>(ck: &'a Checkpoint, name: &str) -> &'a Tensor {
    match ck.get(name) {
        Some(Value::F32(t)) => t,
        _ => panic!("no f32 tensor `{name}`"),
    }
}

/// The released model (no inertial decoder) and the golden file, or `None` (printing that the
/// test skips) when `../shared` is absent.
pub fn release() -> Option<(UlVio, Checkpoint)> {
    let (w, g) = (
        shared().join("weights/ulvio_v1.safetensors"),
        shared().join("golden/ulvio_v1_golden.safetensors"),
    );
    if !w.exists() || !g.exists() {
        println!("skipping: shared weights or golden file absent");
        return None;
    }
    let (m, _) = UlVio::from_checkpoint(
        &read_safetensors(&w).unwrap(),
        InertialDecoderPolicy::Absent,
    )
    .unwrap();
    Some((m, read_safetensors(&g).unwrap()))
}
