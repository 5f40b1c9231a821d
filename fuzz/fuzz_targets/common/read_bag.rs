//! What the bag targets share: a recording read from bytes, then the events of its first
//! image, IMU and pose topics.

pub fn read(format: datasets::bag::BagFormat, data: &[u8]) {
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
