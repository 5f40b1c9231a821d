//! EuRoC (ASL) files: the same text as the camera, IMU and ground-truth CSVs and `sensor.yaml`.
#![no_main]
use datasets::euroc::{parse_cam_csv, parse_groundtruth_csv, parse_imu_csv, parse_t_bs};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = parse_cam_csv(text, Path::new("cam0/data.csv"));
    let _ = parse_imu_csv(text, Path::new("imu0/data.csv"));
    let _ = parse_groundtruth_csv(text, Path::new("gt/data.csv"));
    let _ = parse_t_bs(Path::new("sensor.yaml"), text);
});
