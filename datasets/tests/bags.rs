//! The bag writers and readers round trip (MCAP and ROS 1, every chunk compression and image
//! codec), and bad input gives typed errors or counted skips, never a panic: truncated bags, a
//! record length past the end of the file, a huge declared length, an unknown compression, an
//! image shorter than its rows, an unreadable encoding, stamps backwards, NaN IMU samples.

use datasets::bag::{
    BagError, BagFormat, BagWrite, Event, ImageCodec, McapCompression, McapWriter, ReadOptions,
    Recording, Ros1Compression, Ros1Writer,
};
use datasets::image::Image;
use std::path::{Path, PathBuf};
use vio_data::pose::{rot_from_euler, Pose};
use vio_data::ImuSample;

const T0: f64 = 1_700_000_000.0;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-bags-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn frame(k: usize, channels: usize) -> Image {
    let (w, h) = (32, 16);
    let mut img = Image::new(w, h, channels);
    for y in 0..h {
        for x in 0..w {
            for c in 0..channels {
                // Smooth, so that JPEG keeps it close.
                img.data[(y * w + x) * channels + c] =
                    ((30 + x * 3 + y * 3 + c * 20 + k) % 256) as u8;
            }
        }
    }
    img
}

fn imu(i: usize) -> ImuSample {
    let t = T0 + i as f64 * 0.005;
    let v = i as f32 * 0.01;
    ImuSample::new(t, [0.1 + v, -0.2, 9.81, 0.01, v, -0.03])
}

fn pose(k: usize) -> Pose {
    Pose {
        r: rot_from_euler([0.01 * k as f64, 0.02, -0.03]),
        t: [k as f64, 0.5, -0.25],
    }
}

/// One second: frames at 10 Hz (each written after the IMU samples up to it), IMU at 200 Hz,
/// poses with the frames.
fn write_drive(w: &mut dyn BagWrite, codec: ImageCodec, channels: usize) {
    for i in 0..200 {
        w.write_imu("/imu0", &imu(i), "imu").unwrap();
        if i % 20 == 0 {
            let k = i / 20;
            let t = T0 + k as f64 * 0.1;
            w.write_image("/cam0/image_raw", t, &frame(k, channels), codec, "cam0")
                .unwrap();
            w.write_pose("/gt", t, &pose(k), "world").unwrap();
        }
    }
}

fn mcap_dir(name: &str, compression: McapCompression, codec: ImageCodec, ch: usize) -> PathBuf {
    let d = tmp(name).join("bag");
    let mut w = Box::new(McapWriter::create_dir(&d, compression).unwrap());
    write_drive(w.as_mut(), codec, ch);
    w.finish().unwrap();
    d
}

fn ros1_bag(name: &str, compression: Ros1Compression, codec: ImageCodec, ch: usize) -> PathBuf {
    let p = tmp(name).join("drive.bag");
    let mut w = Box::new(
        Ros1Writer::create(&p, compression)
            .unwrap()
            .with_chunk_threshold(4096),
    );
    write_drive(w.as_mut(), codec, ch);
    w.finish().unwrap();
    p
}

struct Read {
    frames: Vec<(f64, Image)>,
    imu: Vec<ImuSample>,
    poses: Vec<(f64, Pose)>,
    summary: datasets::bag::ReadSummary,
}

fn read(rec: &Recording) -> Result<Read, BagError> {
    let sel = rec.select(None, None, None)?;
    let mut ev = rec.events(&sel)?;
    let mut r = Read {
        frames: Vec::new(),
        imu: Vec::new(),
        poses: Vec::new(),
        summary: Default::default(),
    };
    let mut last = f64::NEG_INFINITY;
    let mut progress = 0;
    while let Some(e) = ev.next() {
        let e = e?;
        assert!(e.time() >= last, "out of order: {} after {last}", e.time());
        last = e.time();
        assert!(ev.progress().read >= progress);
        progress = ev.progress().read;
        match e {
            Event::Frame { time, frame } => r.frames.push((time, frame)),
            Event::Imu(s) => r.imu.push(s),
            Event::Pose { time, pose } => r.poses.push((time, pose)),
        }
    }
    r.summary = ev.summary();
    assert_eq!(ev.progress().read, ev.progress().total);
    Ok(r)
}

fn check_drive(r: &Read, exact_pixels: bool, channels: usize) {
    assert_eq!(r.imu.len(), 200);
    assert_eq!(r.frames.len(), 10);
    assert_eq!(r.poses.len(), 10);
    for (i, s) in r.imu.iter().enumerate() {
        let want = imu(i);
        assert!((s.time - want.time).abs() < 1e-6);
        assert_eq!(s.values, want.values);
    }
    for (k, (t, f)) in r.frames.iter().enumerate() {
        assert!((t - (T0 + k as f64 * 0.1)).abs() < 1e-6);
        let want = frame(k, channels);
        assert_eq!((f.width, f.height, f.channels), (32, 16, channels));
        if exact_pixels {
            assert_eq!(f.data, want.data, "frame {k}");
        } else {
            let mad = f
                .data
                .iter()
                .zip(&want.data)
                .map(|(&a, &b)| a.abs_diff(b) as f64)
                .sum::<f64>()
                / f.data.len() as f64;
            assert!(mad < 2.0, "JPEG frame {k}: {mad}");
        }
    }
    for (k, (t, p)) in r.poses.iter().enumerate() {
        assert!((t - (T0 + k as f64 * 0.1)).abs() < 1e-6);
        let want = pose(k);
        for i in 0..3 {
            assert!((p.t[i] - want.t[i]).abs() < 1e-12);
            for j in 0..3 {
                assert!((p.r[i][j] - want.r[i][j]).abs() < 1e-9);
            }
        }
    }
    let s = &r.summary;
    assert_eq!((s.nan_imu, s.repeated, s.late, s.bad_poses), (0, 0, 0, 0));
    assert_eq!(s.truncation, None);
    let (_, gap) = s.largest_imu_gap.unwrap();
    assert!((gap - 0.005).abs() < 1e-6);
}

#[test]
fn mcap_round_trips_every_compression_and_codec() {
    for (i, compression) in [
        McapCompression::None,
        McapCompression::Zstd,
        McapCompression::Lz4,
    ]
    .into_iter()
    .enumerate()
    {
        for (j, (codec, exact, ch)) in [
            (ImageCodec::Rgb8, true, 3),
            (ImageCodec::Bgr8, true, 3),
            (ImageCodec::Png, true, 3),
            (ImageCodec::Jpeg(95), false, 3),
            (ImageCodec::Rgb8, true, 1),
            (ImageCodec::Jpeg(95), false, 1),
        ]
        .into_iter()
        .enumerate()
        {
            let d = mcap_dir(&format!("mcap-{i}-{j}"), compression, codec, ch);
            let rec = Recording::open(&d).unwrap();
            assert_eq!(rec.format(), BagFormat::Ros2Dir);
            let names: Vec<_> = rec.topics().iter().map(|t| t.topic.as_str()).collect();
            assert_eq!(names, ["/imu0", "/cam0/image_raw", "/gt"]);
            assert_eq!(
                rec.topics().iter().map(|t| t.count).collect::<Vec<_>>(),
                [Some(200), Some(10), Some(10)]
            );
            let sel = rec.select(None, None, None).unwrap();
            assert_eq!(sel.pose.as_deref(), Some("/gt"));
            check_drive(&read(&rec).unwrap(), exact, ch);
            let yaml = std::fs::read_to_string(d.join("metadata.yaml")).unwrap();
            assert!(yaml.contains("message_count: 220"), "{yaml}");
            assert!(yaml.contains("- bag_0.mcap"));
        }
    }
}

#[test]
fn ros1_round_trips_every_compression_and_codec() {
    for (i, compression) in [
        Ros1Compression::None,
        Ros1Compression::Bz2,
        Ros1Compression::Lz4,
    ]
    .into_iter()
    .enumerate()
    {
        for (j, (codec, exact, ch)) in [
            (ImageCodec::Bgr8, true, 3),
            (ImageCodec::Png, true, 3),
            (ImageCodec::Jpeg(95), false, 3),
            (ImageCodec::Rgb8, true, 1),
        ]
        .into_iter()
        .enumerate()
        {
            let p = ros1_bag(&format!("ros1-{i}-{j}"), compression, codec, ch);
            let rec = Recording::open(&p).unwrap();
            assert_eq!(rec.format(), BagFormat::Ros1);
            assert_eq!(
                rec.topics()
                    .iter()
                    .map(|t| (t.topic.as_str(), t.msg_type.as_str(), t.count))
                    .collect::<Vec<_>>(),
                [
                    ("/imu0", "sensor_msgs/Imu", Some(200)),
                    (
                        "/cam0/image_raw",
                        if matches!(codec, ImageCodec::Png | ImageCodec::Jpeg(_)) {
                            "sensor_msgs/CompressedImage"
                        } else {
                            "sensor_msgs/Image"
                        },
                        Some(10)
                    ),
                    ("/gt", "geometry_msgs/PoseStamped", Some(10)),
                ]
            );
            check_drive(&read(&rec).unwrap(), exact, ch);
        }
    }
}

#[test]
fn topic_selection_names_what_the_bag_holds() {
    let d = tmp("select").join("bag");
    let mut w = Box::new(McapWriter::create_dir(&d, McapCompression::None).unwrap());
    w.write_image("/left", T0, &frame(0, 1), ImageCodec::Rgb8, "l")
        .unwrap();
    w.write_image("/right", T0, &frame(0, 1), ImageCodec::Png, "r")
        .unwrap();
    w.write_imu("/imu0", &imu(0), "imu").unwrap();
    w.write_pose("/gt_a", T0, &pose(0), "w").unwrap();
    w.write_pose("/gt_b", T0, &pose(0), "w").unwrap();
    w.finish().unwrap();
    let rec = Recording::open(&d).unwrap();
    let e = rec.select(None, None, None).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, BagError::Topics { .. }));
    assert!(msg.contains("2 image"), "{msg}");
    for t in [
        "/left",
        "/right",
        "/imu0",
        "sensor_msgs/msg/CompressedImage",
        "1 messages",
    ] {
        assert!(msg.contains(t), "{msg}");
    }
    // Named: found; two pose topics and none named: no ground truth, not an error.
    let sel = rec.select(Some("/right"), None, None).unwrap();
    assert_eq!(sel.image.as_deref(), Some("/right"));
    assert_eq!(sel.pose, None);
    let e = rec
        .select(Some("/nope"), None, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no topic /nope"), "{e}");
    let e = rec
        .select(Some("/imu0"), None, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/imu0 is a sensor_msgs/msg/Imu, not image"),
        "{e}"
    );
    let sel = rec.select(Some("/left"), None, Some("/gt_b")).unwrap();
    let r: Vec<Event> = rec.events(&sel).unwrap().map(|e| e.unwrap()).collect();
    assert_eq!(r.len(), 3);
    // IMU, then pose, then frame at the same stamp.
    assert!(matches!(r[0], Event::Imu(_)));
    assert!(matches!(r[1], Event::Pose { .. }));
    assert!(matches!(r[2], Event::Frame { .. }));
}

fn find(hay: &[u8], needle: &[u8]) -> usize {
    hay.windows(needle.len())
        .position(|w| w == needle)
        .expect("pattern in the file")
}

#[test]
fn truncated_bags_read_to_the_cut_at_every_length() {
    let m = mcap_dir("cut-mcap", McapCompression::Zstd, ImageCodec::Png, 3);
    let r1 = ros1_bag("cut-ros1", Ros1Compression::None, ImageCodec::Bgr8, 3);
    for (format, file) in [
        (BagFormat::Mcap, m.join("bag_0.mcap")),
        (BagFormat::Ros1, r1.clone()),
    ] {
        let bytes = std::fs::read(&file).unwrap();
        let mut last_frames = 0;
        let step = (bytes.len() / 97).max(1);
        for cut in (0..bytes.len()).step_by(step) {
            let rec = match Recording::from_bytes(
                format,
                "cut",
                bytes[..cut].to_vec(),
                ReadOptions::default(),
            ) {
                Ok(r) => r,
                Err(e) => {
                    // Only a cut inside the magic leaves nothing to tell the format by.
                    assert!(cut < 16, "{format:?} cut at {cut}: {e}");
                    continue;
                }
            };
            assert!(rec.truncation().is_some(), "{format:?} cut at {cut}");
            let sel = datasets::bag::Selection {
                image: Some("/cam0/image_raw".into()),
                imu: Some("/imu0".into()),
                pose: Some("/gt".into()),
            };
            let Ok(ev) = rec.events(&sel) else {
                continue; // a topic not declared before the cut
            };
            let mut frames = 0;
            let mut ev = ev;
            for e in &mut ev {
                match e {
                    Ok(Event::Frame { .. }) => frames += 1,
                    Ok(_) => {}
                    Err(BagError::EmptyTopic { truncated, .. }) => assert!(truncated),
                    Err(e) => panic!("{format:?} cut at {cut}: {e}"),
                }
            }
            assert!(ev.summary().truncation.is_some());
            assert!(frames >= last_frames, "{format:?} cut at {cut}");
            last_frames = frames;
        }
        assert!(last_frames >= 8, "{format:?}: {last_frames}");
    }
}

/// Flips `old` to `new` (same length) at its first place in the bag.
fn patched(file: &Path, old: &[u8], new: &[u8]) -> Vec<u8> {
    let mut b = std::fs::read(file).unwrap();
    let at = find(&b, old);
    b[at..at + new.len()].copy_from_slice(new);
    b
}

fn first_error(rec: Result<Recording, BagError>) -> BagError {
    let rec = match rec {
        Ok(r) => r,
        Err(e) => return e,
    };
    let sel = rec.select(None, None, None).unwrap();
    for e in rec.events(&sel).unwrap() {
        if let Err(e) = e {
            return e;
        }
    }
    panic!("no error");
}

#[test]
fn bad_records_are_typed_errors() {
    let r1 = ros1_bag("bad-ros1", Ros1Compression::None, ImageCodec::Bgr8, 3);
    let opts = ReadOptions::default();
    let open =
        |b: Vec<u8>, o: &ReadOptions| Recording::from_bytes(BagFormat::Ros1, "b.bag", b, o.clone());

    // Unknown compression.
    let b = patched(&r1, b"compression=none", b"compression=zzzz");
    let e = first_error(open(b, &opts));
    assert!(
        matches!(&e, BagError::Compression { compression, .. } if compression == "zzzz"),
        "{e}"
    );

    // A chunk whose length points past the end of an indexed bag.
    let mut b = std::fs::read(&r1).unwrap();
    let at = find(&b, b"compression=none");
    // The first chunk follows the 4096-byte bag header; its data length follows its header.
    let hstart = 13 + 4096;
    let hl = u32::from_le_bytes(b[hstart..hstart + 4].try_into().unwrap()) as usize;
    assert!(at > hstart && at < hstart + 4 + hl);
    let dl_at = hstart + 4 + hl;
    b[dl_at..dl_at + 4].copy_from_slice(&(u32::MAX - 7).to_le_bytes());
    let e = first_error(open(b.clone(), &opts));
    assert!(matches!(e, BagError::Format { .. }), "{e}");
    assert!(e.to_string().contains("past the end of the file"), "{e}");

    // A huge declared length within the file's size limit is refused before allocation: a
    // bz2 chunk claiming 200 MiB uncompressed, over a 1 MiB limit.
    let bz = ros1_bag("bad-bz2", Ros1Compression::Bz2, ImageCodec::Bgr8, 3);
    let mut b = std::fs::read(&bz).unwrap();
    let at = find(&b, b"size=") + 5;
    b[at..at + 4].copy_from_slice(&(200u32 << 20).to_le_bytes());
    let small = ReadOptions::default().with_max_record_bytes(1 << 20);
    let e = first_error(open(b.clone(), &small));
    assert!(
        matches!(e, BagError::TooLarge { len, .. } if len == 200 << 20),
        "{e}"
    );
    // Within the limit, the claim is checked against what the chunk decompresses to.
    let e = first_error(open(b, &opts));
    assert!(e.to_string().contains("its header says"), "{e}");

    // An MCAP message record of a huge length.
    let m = mcap_dir("bad-mcap", McapCompression::None, ImageCodec::Rgb8, 3);
    let mut b = std::fs::read(m.join("bag_0.mcap")).unwrap();
    let first_imu = datasets::bag::msg::encode_imu(
        &datasets::bag::msg::Imu {
            header: datasets::bag::msg::Header {
                stamp: datasets::bag::Stamp::from_secs(imu(0).time),
                frame_id: "imu".into(),
            },
            orientation: [0.0; 4],
            angular_velocity: [0.01, 0.0, -0.03].map(|v: f32| v as f64),
            linear_acceleration: [0.1, -0.2, 9.81].map(|v: f32| v as f64),
        },
        datasets::bag::Wire::Cdr,
    );
    let at = find(&b, &first_imu) - 22 - 8;
    assert_eq!(b[at - 1], 0x05, "a message record");
    b[at..at + 8].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let e = first_error(Recording::from_bytes(
        BagFormat::Mcap,
        "m.mcap",
        b,
        opts.clone(),
    ));
    assert!(matches!(e, BagError::TooLarge { .. }), "{e}");

    // An unknown MCAP chunk compression.
    let m = mcap_dir("bad-mcap-lz4", McapCompression::Lz4, ImageCodec::Rgb8, 3);
    let b = patched(
        &m.join("bag_0.mcap"),
        b"\x03\x00\x00\x00lz4",
        b"\x03\x00\x00\x00xz4",
    );
    let e = first_error(Recording::from_bytes(
        BagFormat::Mcap,
        "m.mcap",
        b,
        opts.clone(),
    ));
    assert!(
        matches!(&e, BagError::Compression { compression, .. } if compression == "xz4"),
        "{e}"
    );
}

#[test]
fn bad_images_name_topic_time_and_encoding() {
    let r1 = ros1_bag("img-ros1", Ros1Compression::None, ImageCodec::Bgr8, 3);
    let open =
        |b: Vec<u8>| Recording::from_bytes(BagFormat::Ros1, "b.bag", b, ReadOptions::default());
    // An encoding that cannot be read.
    let b = patched(&r1, b"\x04\x00\x00\x00bgr8", b"\x04\x00\x00\x00bayr");
    let e = first_error(open(b));
    let BagError::Encoding {
        topic,
        time,
        encoding,
        ..
    } = &e
    else {
        panic!("{e}")
    };
    assert_eq!(
        (topic.as_str(), encoding.as_str()),
        ("/cam0/image_raw", "bayr")
    );
    assert!((time - T0).abs() < 1e-6);
    assert!(
        e.to_string()
            .contains("/cam0/image_raw at 1700000000.000000000"),
        "{e}"
    );

    // Data shorter than height * step: the first frame claims one row more (16 -> 17).
    let mut b = std::fs::read(&r1).unwrap();
    let at = find(&b, b"\x04\x00\x00\x00cam0\x10\x00\x00\x00\x20\x00\x00\x00") + 8;
    b[at] = 17;
    let e = first_error(open(b));
    assert!(matches!(e, BagError::Message { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("needs 1632 bytes, the message holds 1536"),
        "{e}"
    );

    // A corrupt JPEG.
    let m = mcap_dir("img-jpeg", McapCompression::None, ImageCodec::Jpeg(90), 3);
    let mut b = std::fs::read(m.join("bag_0.mcap")).unwrap();
    let at = find(&b, &[0xff, 0xd8]);
    b[at + 2..at + 200].fill(0x55);
    let e = first_error(Recording::from_bytes(
        BagFormat::Mcap,
        "m.mcap",
        b,
        ReadOptions::default(),
    ));
    assert!(
        matches!(&e, BagError::Message { topic, .. } if topic == "/cam0/image_raw"),
        "{e}"
    );
}

#[test]
fn stamps_backwards_nan_samples_and_repeats() {
    for ros1 in [false, true] {
        let d = tmp(&format!("order-{ros1}"));
        let mut w: Box<dyn BagWrite> = if ros1 {
            Box::new(Ros1Writer::create(&d.join("o.bag"), Ros1Compression::None).unwrap())
        } else {
            Box::new(McapWriter::create(&d.join("o.mcap"), McapCompression::None).unwrap())
        };
        for i in 0..20 {
            let mut s = imu(i);
            if i == 5 {
                s.values[3] = f32::NAN;
            }
            w.write_imu("/imu0", &s, "imu").unwrap();
            if i == 8 {
                w.write_imu("/imu0", &s, "imu").unwrap(); // repeated
            }
            if i % 10 == 0 {
                w.write_image("/cam", s.time, &frame(i, 1), ImageCodec::Rgb8, "c")
                    .unwrap();
            }
        }
        w.write_imu("/imu0", &imu(3), "imu").unwrap(); // backwards
        w.write_imu("/imu0", &imu(30), "imu").unwrap();
        w.finish().unwrap();
        let path = d.join(if ros1 { "o.bag" } else { "o.mcap" });
        let rec = Recording::open(&path).unwrap();
        let sel = rec.select(None, None, None).unwrap();
        let mut ev = rec.events(&sel).unwrap();
        let mut n_imu = 0;
        let mut frames = 0;
        let mut err = None;
        for e in &mut ev {
            match e {
                Ok(Event::Imu(s)) => {
                    assert!(s.is_finite());
                    n_imu += 1
                }
                Ok(Event::Frame { .. }) => frames += 1,
                Ok(_) => {}
                Err(e) => err = Some(e),
            }
        }
        // Everything before the backwards stamp came out first.
        assert_eq!((n_imu, frames), (19, 2));
        let e = err.expect("stamps backwards");
        let BagError::StampBackwards {
            topic,
            time,
            previous,
            ..
        } = &e
        else {
            panic!("{e}")
        };
        assert_eq!(topic, "/imu0");
        assert!((time - imu(3).time).abs() < 1e-6 && (previous - imu(19).time).abs() < 1e-6);
        let s = ev.summary();
        assert_eq!((s.nan_imu, s.repeated), (1, 1));
        assert_eq!(ev.next().map(|r| r.is_ok()), None, "ends after an error");
    }
}

#[test]
fn late_frames_are_put_in_order_within_the_window() {
    let d = tmp("late");
    let p = d.join("late.mcap");
    let mut w = Box::new(McapWriter::create(&p, McapCompression::None).unwrap());
    // Frames written 60 ms after their stamps (behind the IMU), and one 0.3 s late.
    for i in 0..400 {
        w.write_imu("/imu0", &imu(i), "imu").unwrap();
        if i % 20 == 12 && i < 300 {
            let t = imu(i - 12).time;
            w.write_image("/cam", t, &frame(i, 1), ImageCodec::Rgb8, "c")
                .unwrap();
        }
    }
    w.write_image("/cam", imu(340).time, &frame(0, 1), ImageCodec::Rgb8, "c")
        .unwrap();
    w.write_image(
        "/cam",
        imu(399).time + 0.001,
        &frame(0, 1),
        ImageCodec::Rgb8,
        "c",
    )
    .unwrap();
    w.finish().unwrap();
    let rec = Recording::open(&p).unwrap();
    let r = read(&rec).unwrap();
    assert_eq!(r.imu.len(), 400);
    assert_eq!(r.frames.len(), 17);
    assert_eq!(r.summary.late, 0);

    // A window shorter than the lag: frames behind released IMU samples are skipped.
    let rec = Recording::open_with(&p, ReadOptions::default().with_reorder_window(0.02)).unwrap();
    let r = read(&rec).unwrap();
    assert!(r.summary.late > 0);
    assert_eq!(r.frames.len() as u64 + r.summary.late, 17);
}

#[test]
fn not_a_bag_says_what_it_is() {
    let d = tmp("notabag");
    let p = d.join("x.bag");
    std::fs::write(&p, b"#ROSBAG V1.2\nold").unwrap();
    let e = Recording::open(&p).unwrap_err().to_string();
    assert!(e.contains("old format"), "{e}");
    std::fs::write(&p, b"SQLite format 3\0....").unwrap();
    let e = Recording::open(&p).unwrap_err().to_string();
    assert!(e.contains("sqlite3"), "{e}");
    std::fs::write(&p, b"hello").unwrap();
    assert!(matches!(Recording::open(&p), Err(BagError::Format { .. })));
    let e = Recording::open(&d).unwrap_err().to_string();
    assert!(e.contains("without MCAP files"), "{e}");
    std::fs::write(
        d.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n",
    )
    .unwrap();
    let e = Recording::open(&d).unwrap_err().to_string();
    assert!(e.contains("sqlite3"), "{e}");
    assert!(matches!(
        Recording::open(d.join("missing.mcap")),
        Err(BagError::Io { .. })
    ));
}
