//! ROS 2 bags: MCAP records and chunks (zstd, lz4), then the CDR messages and images of the
//! first image, IMU and pose topics, through `datasets::bag::Recording`.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "common/read_bag.rs"]
mod read_bag;

fuzz_target!(|data: &[u8]| {
    read_bag::read(datasets::bag::BagFormat::Mcap, data);
});
