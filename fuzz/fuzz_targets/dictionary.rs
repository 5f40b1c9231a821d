//! The adapter's dictionary file (vio-tta store), read for a fixed fresh model (seed 1, no
//! inertial decoder), the model `vio-cli/examples/fuzz_seeds.rs` writes its seed for.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use std::sync::OnceLock;
use vio_tta::dictionary::BnDictionary;

static SOURCE: OnceLock<BnDictionary> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let source = SOURCE.get_or_init(|| BnDictionary::new(&vio_model::UlVio::new(1, false)));
    let _ = vio_tta::store::parse(data, Path::new("fuzz.dict"), source);
});
