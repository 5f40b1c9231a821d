//! Writes the seed corpora of the bag fuzz targets (`bag_mcap`, `bag_ros1`, `ros_msgs`,
//! `compressed_image`) with this crate's own writers and synthetic values:
//!
//! ```sh
//! cargo run --release -p ulvio-datasets --example bag_fuzz_seeds -- fuzz/corpus
//! ```

use datasets::bag::msg::{self, Header, Stamp};
use datasets::bag::{
    BagWrite, ImageCodec, McapCompression, McapWriter, Ros1Compression, Ros1Writer, Wire,
};
use datasets::image::Image;
use std::path::Path;
use vio_data::pose::{rot_from_euler, Pose};
use vio_data::ImuSample;

fn frame(w: usize, h: usize, ch: usize) -> Image {
    let mut img = Image::new(w, h, ch);
    img.data
        .iter_mut()
        .enumerate()
        .for_each(|(i, v)| *v = (i * 7 % 200) as u8 + 20);
    img
}

fn drive(w: &mut dyn BagWrite, codec: ImageCodec, ch: usize) {
    for i in 0..6 {
        let t = 100.0 + i as f64 * 0.005;
        let s = ImuSample::new(t, [0.1, 0.0, 9.8, 0.0, 0.01 * i as f32, 0.0]);
        w.write_imu("/imu", &s, "imu").unwrap();
        if i % 3 == 0 {
            w.write_image("/cam", t, &frame(8, 4, ch), codec, "cam")
                .unwrap();
            let p = Pose {
                r: rot_from_euler([0.0, 0.1, 0.0]),
                t: [i as f64, 0.0, 0.0],
            };
            w.write_pose("/gt", t, &p, "world").unwrap();
        }
    }
}

fn put(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join(name), bytes).unwrap();
}

fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "fuzz/corpus".into());
    let out = Path::new(&out);
    let tmp = std::env::temp_dir().join(format!("ulvio-bag-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let codecs = [
        ("rgb", ImageCodec::Rgb8, 3),
        ("grey", ImageCodec::Rgb8, 1),
        ("png", ImageCodec::Png, 3),
        ("jpeg", ImageCodec::Jpeg(80), 3),
    ];
    for (cname, comp) in [
        ("none", McapCompression::None),
        ("zstd", McapCompression::Zstd),
        ("lz4", McapCompression::Lz4),
    ] {
        for (iname, codec, ch) in codecs {
            let p = tmp.join("seed.mcap");
            let mut w = Box::new(McapWriter::create(&p, comp).unwrap());
            drive(w.as_mut(), codec, ch);
            w.finish().unwrap();
            put(
                &out.join("bag_mcap"),
                &format!("seed-{cname}-{iname}"),
                &std::fs::read(&p).unwrap(),
            );
        }
    }
    for (cname, comp) in [
        ("none", Ros1Compression::None),
        ("bz2", Ros1Compression::Bz2),
        ("lz4", Ros1Compression::Lz4),
    ] {
        for (iname, codec, ch) in codecs {
            let p = tmp.join("seed.bag");
            let mut w = Box::new(
                Ros1Writer::create(&p, comp)
                    .unwrap()
                    .with_chunk_threshold(600),
            );
            drive(w.as_mut(), codec, ch);
            w.finish().unwrap();
            let mut b = std::fs::read(&p).unwrap();
            put(&out.join("bag_ros1"), &format!("seed-{cname}-{iname}"), &b);
            // And cut short, as power loss leaves a bag.
            b.truncate(b.len() * 2 / 3);
            put(
                &out.join("bag_ros1"),
                &format!("seed-{cname}-{iname}-cut"),
                &b,
            );
        }
    }
    let header = Header {
        stamp: Stamp {
            sec: 100,
            nanosec: 5,
        },
        frame_id: "f".into(),
    };
    let rgb = frame(4, 3, 3);
    let png = msg::encode_png(&rgb).unwrap();
    let jpeg = msg::encode_jpeg(&frame(8, 8, 3), 75).unwrap();
    let grey_jpeg = msg::encode_jpeg(&frame(8, 8, 1), 75).unwrap();
    for (wname, wire, bit) in [("cdr", Wire::Cdr, 0u8), ("ros1", Wire::Ros1, 0x80)] {
        let mut msgs: Vec<(String, u8, Vec<u8>)> = Vec::new();
        for enc in ["rgb8", "bgra8", "mono16"] {
            let bpp = match enc {
                "rgb8" => 3,
                "bgra8" => 4,
                _ => 2,
            };
            let data = vec![90u8; 4 * 3 * bpp + 3];
            let m = msg::RawImage {
                header: header.clone(),
                height: 3,
                width: 4,
                encoding: enc.into(),
                is_bigendian: false,
                step: (4 * bpp + 1) as u32,
                data: &data,
            };
            msgs.push((format!("image-{enc}"), 0, msg::encode_image(&m, wire)));
        }
        for (n, f, d) in [
            ("png", "png", &png),
            ("jpeg", "bgr8; jpeg compressed bgr8", &jpeg),
        ] {
            let m = msg::CompressedImage {
                header: header.clone(),
                format: f.into(),
                data: d,
            };
            msgs.push((
                format!("compressed-{n}"),
                1,
                msg::encode_compressed_image(&m, wire),
            ));
        }
        let imu = msg::Imu {
            header: header.clone(),
            orientation: [0.0, 0.0, 0.0, 1.0],
            angular_velocity: [0.1, 0.2, 0.3],
            linear_acceleration: [0.0, 0.0, 9.8],
        };
        msgs.push(("imu".into(), 2, msg::encode_imu(&imu, wire)));
        let pose = msg::PoseMsg {
            header: header.clone(),
            position: [1.0, 2.0, 3.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        msgs.push(("pose".into(), 3, msg::encode_pose_stamped(&pose, wire)));
        msgs.push((
            "odometry".into(),
            4,
            msg::encode_odometry(&pose, "base", wire),
        ));
        for (name, sel, bytes) in msgs {
            let mut b = vec![sel | bit];
            b.extend_from_slice(&bytes);
            put(&out.join("ros_msgs"), &format!("{wname}-{name}"), &b);
        }
    }
    for (name, sel, d) in [
        ("jpeg", 0u8, &jpeg),
        ("jpeg-grey", 0, &grey_jpeg),
        ("png", 1, &png),
        ("png-sniffed", 2, &png),
    ] {
        let mut b = vec![sel];
        b.extend_from_slice(d);
        put(&out.join("compressed_image"), name, &b);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    println!("seeds written under {}", out.display());
}
