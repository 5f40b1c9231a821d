//! PyTorch `.pth` checkpoints (zip + pickle).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = vio_model::pth::read_pth_bytes(data, "fuzz.pth");
});
