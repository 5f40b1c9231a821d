//! safetensors weights: parsed, then handed to the model loader as `ulvio` would.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use vio_model::{weights::parse_safetensors, InertialDecoderPolicy, UlVio};

fuzz_target!(|data: &[u8]| {
    if let Ok(ck) = parse_safetensors(data, Path::new("fuzz.safetensors")) {
        let _ = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent);
    }
});
