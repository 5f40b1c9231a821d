//! MATLAB v5 files (the KITTI IMU as released with UL-VIO), read as the loader reads them.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(arrays) = datasets::mat::parse_mat(data, Path::new("fuzz.mat")) {
        for a in &arrays {
            let _ = a.to_rows::<6>();
        }
    }
});
