//! ROS 1 bags (format 2.0): records, chunks (none, bz2, lz4), connections, then the ROS 1 messages and images of the
//! first image, IMU and pose topics, through `datasets::bag::Recording`.
#![no_main]
use libfuzzer_sys::fuzz_target;

#[path = "common/read_bag.rs"]
mod read_bag;

fuzz_target!(|data: &[u8]| {
    read_bag::read(datasets::bag::BagFormat::Ros1, data);
});
