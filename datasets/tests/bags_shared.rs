//! The bag readers against a recording written by other tools (the Python `rosbags` package
//! and OpenCV): `../shared/data/recordings/street07-40/`, 40 frames of the street world with a
//! 200 Hz IMU, as a ROS 2 bag (MCAP, JPEG frames) and a ROS 1 bag (raw bgr8 frames), with the
//! camera's ground truth in TUM format. Skipped when `../shared` is absent; a failure under CI.

use datasets::bag::{BagFormat, Event, MessageKind, ReadOptions, Recording};
use datasets::image::Image;
use std::path::PathBuf;

fn recording() -> Option<PathBuf> {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/recordings/street07-40");
    if p.join("ros1.bag").is_file() && p.join("ros2/ros2.mcap").is_file() {
        return Some(p);
    }
    if std::env::var_os("CI").is_some() {
        panic!("CI: the shared recording is missing at {}", p.display());
    }
    println!("shared recording absent at {}: skipping", p.display());
    None
}

struct Read {
    frames: Vec<(f64, Image)>,
    imu: Vec<datasets::bag::Event>,
    times: Vec<f64>,
}

fn read_all(rec: &Recording) -> Read {
    let sel = rec.select(None, None, None).unwrap();
    let mut events = rec.events(&sel).unwrap();
    let mut r = Read {
        frames: Vec::new(),
        imu: Vec::new(),
        times: Vec::new(),
    };
    for ev in &mut events {
        let ev = ev.unwrap();
        r.times.push(ev.time());
        match ev {
            Event::Frame { time, frame } => r.frames.push((time, frame)),
            e @ Event::Imu(_) => r.imu.push(e),
            Event::Pose { .. } => panic!("no pose topic in this recording"),
        }
    }
    let s = events.summary();
    assert_eq!(s.truncation, None);
    assert_eq!((s.nan_imu, s.repeated, s.late, s.bad_poses), (0, 0, 0, 0));
    assert_eq!(s.frames as usize, r.frames.len());
    let p = events.progress();
    assert_eq!(p.read, p.total);
    r
}

fn gt_stamps(dir: &std::path::Path) -> Vec<f64> {
    std::fs::read_to_string(dir.join("gt.tum"))
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn topics_and_counts_of_both_bags() {
    let Some(dir) = recording() else { return };
    for path in [
        dir.join("ros2"),
        dir.join("ros2/metadata.yaml"),
        dir.join("ros2/ros2.mcap"),
    ] {
        let rec = Recording::open(&path).unwrap();
        let want = if path.ends_with("ros2.mcap") {
            BagFormat::Mcap
        } else {
            BagFormat::Ros2Dir
        };
        assert_eq!(rec.format(), want, "{}", path.display());
        let t = rec.topics();
        assert_eq!(t.len(), 2, "{t:?}");
        let cam = t
            .iter()
            .find(|t| t.topic == "/cam0/image_raw/compressed")
            .unwrap();
        assert_eq!(cam.kind, MessageKind::CompressedImage);
        assert_eq!(cam.msg_type, "sensor_msgs/msg/CompressedImage");
        assert_eq!(cam.encoding, "cdr");
        assert_eq!(cam.count, Some(40));
        let imu = t.iter().find(|t| t.topic == "/imu0").unwrap();
        assert_eq!((imu.kind, imu.count), (MessageKind::Imu, Some(781)));
        assert!(rec.truncation().is_none());
    }
    let rec = Recording::open(dir.join("ros1.bag")).unwrap();
    assert_eq!(rec.format(), BagFormat::Ros1);
    let t = rec.topics();
    assert_eq!(t.len(), 2, "{t:?}");
    let cam = t.iter().find(|t| t.topic == "/cam0/image_raw").unwrap();
    assert_eq!((cam.kind, cam.count), (MessageKind::Image, Some(40)));
    assert_eq!(cam.msg_type, "sensor_msgs/Image");
    let imu = t.iter().find(|t| t.topic == "/imu0").unwrap();
    assert_eq!((imu.kind, imu.count), (MessageKind::Imu, Some(781)));
    let sel = rec.select(None, None, None).unwrap();
    assert_eq!(sel.image.as_deref(), Some("/cam0/image_raw"));
    assert_eq!(sel.imu.as_deref(), Some("/imu0"));
    assert_eq!(sel.pose, None);
}

#[test]
fn both_bags_give_the_same_stamps_and_samples() {
    let Some(dir) = recording() else { return };
    let r2 = read_all(&Recording::open(dir.join("ros2")).unwrap());
    let r1 = read_all(&Recording::open(dir.join("ros1.bag")).unwrap());
    let gt = gt_stamps(&dir);
    assert_eq!(gt.len(), 40);
    for r in [&r1, &r2] {
        assert_eq!(r.frames.len(), 40);
        assert_eq!(r.imu.len(), 781);
        // Stamp order across the two topics.
        assert!(r.times.windows(2).all(|w| w[0] <= w[1]));
        for ((t, f), g) in r.frames.iter().zip(&gt) {
            assert!((t - g).abs() < 1e-6, "frame at {t}, ground truth at {g}");
            assert_eq!((f.width, f.height, f.channels), (512, 256, 3));
        }
        // The IMU runs 5 ms late (timeshift_cam_imu), at about 200 Hz.
        let Event::Imu(first) = r.imu[0] else {
            unreachable!()
        };
        assert!(
            (first.time - (gt[0] + 0.005)).abs() < 1e-6,
            "{}",
            first.time
        );
        let Event::Imu(last) = r.imu[780] else {
            unreachable!()
        };
        let rate = 780.0 / (last.time - first.time);
        assert!((180.0..=210.0).contains(&rate), "IMU at {rate} Hz");
        // At rest-ish in a car: gravity along some axis of the tilted IMU.
        let g: f32 = first.accel().iter().map(|a| a * a).sum::<f32>().sqrt();
        assert!((g - 9.81).abs() < 1.5, "|a| = {g}");
    }
    for (a, b) in r1.imu.iter().zip(&r2.imu) {
        let (Event::Imu(a), Event::Imu(b)) = (a, b) else {
            unreachable!()
        };
        assert!((a.time - b.time).abs() < 1e-9);
        assert_eq!(a.values, b.values);
    }
    for ((ta, _), (tb, _)) in r1.frames.iter().zip(&r2.frames) {
        assert!((ta - tb).abs() < 1e-9);
    }
}

#[test]
fn jpeg_frames_are_close_to_the_raw_frames() {
    let Some(dir) = recording() else { return };
    let r2 = read_all(&Recording::open(dir.join("ros2/ros2.mcap")).unwrap());
    let r1 = read_all(&Recording::open(dir.join("ros1.bag")).unwrap());
    let mut worst: f64 = 0.0;
    for ((_, jpeg), (_, raw)) in r2.frames.iter().zip(&r1.frames) {
        let mad = jpeg
            .data
            .iter()
            .zip(&raw.data)
            .map(|(&a, &b)| a.abs_diff(b) as f64)
            .sum::<f64>()
            / raw.data.len() as f64;
        worst = worst.max(mad);
    }
    println!("largest mean absolute difference, JPEG against raw: {worst:.3} levels");
    assert!(worst < 3.0, "{worst}");
    // The raw bgr8 frame comes out as RGB: a colour frame is not a channel swap of itself.
    let f = &r1.frames[0].1;
    assert!(f.data.chunks_exact(3).any(|p| p[0] != p[2]));
}

#[test]
fn the_shared_bags_cut_short_read_to_the_cut() {
    let Some(dir) = recording() else { return };
    for (format, file) in [
        (BagFormat::Ros1, dir.join("ros1.bag")),
        (BagFormat::Mcap, dir.join("ros2/ros2.mcap")),
    ] {
        let bytes = std::fs::read(&file).unwrap();
        let cut = bytes[..bytes.len() / 2].to_vec();
        let rec = Recording::from_bytes(format, "half", cut, ReadOptions::default()).unwrap();
        let trunc = rec.truncation().cloned().expect("a cut bag says so");
        assert!(trunc.offset > 0 && trunc.offset <= bytes.len() as u64 / 2);
        let sel = rec.select(None, None, None).unwrap();
        let mut events = rec.events(&sel).unwrap();
        let n = (&mut events).map(|e| e.unwrap()).count();
        let s = events.summary();
        assert!(s.truncation.is_some());
        assert!(
            s.frames > 5 && s.frames < 40,
            "{format:?}: {} frames",
            s.frames
        );
        assert!(n as u64 == s.frames + s.imu);
    }
}
