//! ROS messages in both wire formats (CDR with its encapsulation header, ROS 1): the first
//! byte picks the wire and the message type, the rest is the message; images are then turned
//! into frames.
#![no_main]
use datasets::bag::msg;
use datasets::bag::Wire;
use libfuzzer_sys::fuzz_target;

const MAX_PIXELS: usize = 1 << 20;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, m)) = data.split_first() else {
        return;
    };
    let wire = if sel & 0x80 != 0 {
        Wire::Ros1
    } else {
        Wire::Cdr
    };
    match sel & 0x07 {
        0 => {
            if let Ok(img) = msg::decode_image(m, wire) {
                let _ = msg::raw_to_frame(&img, MAX_PIXELS);
            }
        }
        1 => {
            if let Ok(c) = msg::decode_compressed_image(m, wire) {
                let _ = msg::decode_compressed(&c.format, c.data, MAX_PIXELS);
            }
        }
        2 => {
            let _ = msg::decode_imu(m, wire);
        }
        3 => {
            let _ = msg::decode_pose_stamped(m, wire);
        }
        _ => {
            let _ = msg::decode_odometry(m, wire);
        }
    }
});
