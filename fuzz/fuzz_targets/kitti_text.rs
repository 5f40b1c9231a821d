//! KITTI text files: the same text as `poses/NN.txt`, `times.txt` and `calib.txt`.
#![no_main]
use datasets::kitti::{parse_calib, parse_poses, parse_times};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    // The readers take the file as UTF-8 (`read_to_string`); other bytes are an I/O error.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = parse_poses(text, Path::new("poses.txt"));
    let _ = parse_times(text, Path::new("times.txt"));
    let _ = parse_calib(text, Path::new("calib.txt"));
});
