//! Compressed image messages' payloads: JPEG (zune-jpeg) and PNG, chosen by the first byte as
//! the format string would choose them, through `datasets::bag::msg::decode_compressed`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, m)) = data.split_first() else {
        return;
    };
    let format = match sel % 3 {
        0 => "bgr8; jpeg compressed bgr8",
        1 => "png",
        _ => "",
    };
    if let Ok(img) = datasets::bag::msg::decode_compressed(format, m, 1 << 22) {
        assert_eq!(img.data.len(), img.width * img.height * img.channels);
    }
});
