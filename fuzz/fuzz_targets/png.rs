//! PNG frames.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(img) = datasets::image::decode_png(std::io::Cursor::new(data), Path::new("fuzz.png"))
    {
        let _ = img.to_rgb();
    }
});
