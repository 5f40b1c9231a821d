//! ROS 2 bags: MCAP records and chunks (zstd, lz4), then the CDR messages and images of the
//! first image, IMU and pose topics, through `datasets::bag::Recording`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    read(datasets::bag::BagFormat::Mcap, data);
});

fn read(format: datasets::bag::BagFormat, data: &[u8]) {
    use datasets::bag::{ReadOptions, Recording, Selection};
    let opts = ReadOptions::default()
        .with_max_record_bytes(16 << 20)
        .with_max_pixels(1 << 20);
    let Ok(rec) = Recording::from_bytes(format, "fuzz", data.to_vec(), opts) else {
        return;
    };
    let first = |f: fn(datasets::bag::MessageKind) -> bool| {
        rec.topics()
            .iter()
            .find(|t| f(t.kind))
            .map(|t| t.topic.clone())
    };
    let sel = Selection {
        image: first(|k| k.is_image()),
        imu: first(|k| k == datasets::bag::MessageKind::Imu),
        pose: first(|k| k.is_pose()),
    };
    let _ = rec.select(None, None, None);
    if let Ok(events) = rec.events(&sel) {
        let mut events = events;
        for e in &mut events {
            if e.is_err() {
                break;
            }
        }
        let _ = (events.summary(), events.progress());
    }
}
