//! The generic folder format: write then read back, malformed files, and the data source.

use datasets::folder::{folder_source, write_folder, FolderSequence};
use datasets::image::{read_png, Image};
use std::path::PathBuf;
use vio_data::pose::{rot_from_euler, rot_y, Pose};
use vio_data::DataSource;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-folder-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

/// Three frames: an RGB gradient, a grey one and a constant RGB one, 5 x 4.
fn frames() -> Vec<Image> {
    let mut a = Image::new(5, 4, 3);
    for (i, v) in a.data.iter_mut().enumerate() {
        *v = (i * 29 % 256) as u8;
    }
    let mut b = Image::new(5, 4, 1);
    for (i, v) in b.data.iter_mut().enumerate() {
        *v = (255 - i * 11) as u8;
    }
    let c = Image {
        width: 5,
        height: 4,
        channels: 3,
        data: [40u8, 120, 230].repeat(20),
    };
    vec![a, b, c]
}

/// P0 = [Rx(0.1) Ry(-0.2) Rz(0.3) | (1/3, -2, 1e-17)], P1 = P0 moved 0.8 m forward (its
/// own z), P2 = P1 turned by Ry(0.05) (yaw in the camera frame, y down).
fn poses() -> Vec<Pose> {
    let p0 = Pose {
        r: rot_from_euler([0.1, -0.2, 0.3]),
        t: [1.0 / 3.0, -2.0, 1e-17],
    };
    let fwd = Pose {
        t: [0.0, 0.0, 0.8],
        ..Pose::IDENTITY
    };
    let p1 = p0.compose(&fwd);
    let p2 = p1.compose(&Pose {
        r: rot_y(0.05),
        t: [0.0; 3],
    });
    vec![p0, p1, p2]
}

/// 21 rows with awkward values: row r = [r / 7, -r * 1e-9, 9.81, 0.1 r, 1e300, -0.0].
fn imu() -> Vec<[f64; 6]> {
    (0..21)
        .map(|r| {
            let r = r as f64;
            [r / 7.0, -r * 1e-9, 9.81, 0.1 * r, 1e300, -0.0]
        })
        .collect()
}

#[test]
fn write_then_read_back() {
    let dir = tmp("rt");
    let times = [0.0, 0.05, 0.1 + 1e-12];
    write_folder(&dir, &frames(), &poses(), &imu(), Some(&times)).unwrap();
    let f = FolderSequence::open(&dir).unwrap();
    let s = f.sequence();
    assert_eq!(s.name(), dir.file_name().unwrap().to_str().unwrap());
    assert_eq!(s.poses(), &poses()[..]);
    assert_eq!(s.imu().unwrap(), &imu()[..]);
    assert_eq!(s.times().unwrap(), &times[..]);
    for (p, want) in s.image_paths().iter().zip(frames()) {
        assert_eq!(read_png(p).unwrap(), want);
    }
    assert_eq!(
        s.image_paths()[2].file_name().unwrap().to_str(),
        Some("000002.png")
    );
    // The targets as built by hand above: 0.8 m forward, then a 0.05 rad turn about y.
    let t = s.targets();
    assert!(t[0][..3].iter().all(|v| v.abs() < 1e-12));
    assert!((t[0][5] - 0.8).abs() < 1e-12 && t[0][3].abs() < 1e-12);
    assert!((t[1][1] - 0.05).abs() < 1e-12 && t[1][3..].iter().all(|v| v.abs() < 1e-12));
    // A second write into the same folder is refused rather than mixing frames.
    assert!(write_folder(&dir, &frames(), &poses(), &imu(), None).is_err());
    std::fs::remove_dir_all(&dir).ok();

    // Without times.
    write_folder(&dir, &frames(), &poses(), &imu(), None).unwrap();
    assert!(FolderSequence::open(&dir)
        .unwrap()
        .sequence()
        .times()
        .is_none());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn mismatched_counts_are_refused_when_writing() {
    let dir = tmp("counts");
    let (f, p, m) = (frames(), poses(), imu());
    assert!(write_folder(&dir, &f[..2], &p, &m, None).is_err());
    assert!(write_folder(&dir, &f, &p, &m[..20], None).is_err());
    assert!(write_folder(&dir, &f, &p, &m, Some(&[0.0, 1.0])).is_err());
    assert!(write_folder(&dir, &[], &[], &[], None).is_err());
    assert!(!dir.exists());
}

#[test]
fn malformed_files_name_file_and_line() {
    let dir = tmp("bad");
    write_folder(&dir, &frames(), &poses(), &imu(), None).unwrap();
    let csv = dir.join("imu.csv");
    let good = std::fs::read_to_string(&csv).unwrap();
    let err = || FolderSequence::open(&dir).unwrap_err().to_string();
    let with_line = |n: usize, text: &str| {
        let mut l: Vec<&str> = good.lines().collect();
        l[n - 1] = text;
        l.join("\n")
    };
    std::fs::write(&csv, with_line(4, "1,2,3,4,5")).unwrap();
    let e = err();
    assert!(e.contains("imu.csv:4") && e.contains("5 values"), "{e}");
    std::fs::write(&csv, with_line(3, "1,2,x,4,5,6")).unwrap();
    let e = err();
    assert!(e.contains("imu.csv:3") && e.contains("`x`"), "{e}");
    std::fs::write(&csv, with_line(1, "wx,wy,wz,ax,ay,az")).unwrap();
    let e = err();
    assert!(e.contains("imu.csv:1") && e.contains("header"), "{e}");
    // One row short: the count check names the file.
    let short: Vec<&str> = good.lines().take(21).collect();
    std::fs::write(&csv, short.join("\n")).unwrap();
    let e = err();
    assert!(e.contains("imu.csv") && e.contains("20 IMU rows"), "{e}");
    std::fs::write(&csv, "").unwrap();
    assert!(err().contains("imu.csv"));
    std::fs::write(&csv, &good).unwrap();
    // Spaces around the values and blank lines are fine.
    std::fs::write(&csv, good.replace(',', " , ").replace('\n', "\n\n")).unwrap();
    assert_eq!(
        FolderSequence::open(&dir)
            .unwrap()
            .sequence()
            .imu()
            .unwrap(),
        &imu()[..]
    );

    std::fs::write(dir.join("times.txt"), "0\n0.1\n").unwrap();
    let e = err();
    assert!(e.contains("times.txt") && e.contains("2 times"), "{e}");
    std::fs::remove_file(dir.join("times.txt")).unwrap();
    std::fs::remove_file(dir.join("frames/000001.png")).unwrap();
    let e = err();
    assert!(e.contains("frames") && e.contains("2 PNG frames"), "{e}");
    std::fs::remove_dir_all(dir.join("frames")).unwrap();
    assert!(err().contains("frames"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn data_source_over_a_folder() {
    let dir = tmp("src");
    write_folder(&dir, &frames(), &poses(), &imu(), None).unwrap();
    let (h, w) = (2, 3);
    let mut src = folder_source(&[&dir], h, w).unwrap();
    assert_eq!(src.len(), 2);
    let (mut pair, mut m, mut t) = (vec![0.0; 6 * h * w], vec![0.0; 66], vec![0.0; 6]);
    src.fill(1, &mut pair, &mut m, &mut t).unwrap();
    // Target of pair 1: Ry(0.05), so ry = 0.05, nothing else.
    let want = [0.0, 0.05, 0.0, 0.0, 0.0, 0.0];
    for (g, w) in t.iter().zip(want) {
        assert!((g - w).abs() < 1e-7, "{t:?}");
    }
    // IMU rows 10..=20, first column r / 7.
    for (k, row) in m.chunks_exact(6).enumerate() {
        assert_eq!(row[0], ((10 + k) as f64 / 7.0) as f32);
        assert_eq!(row[2], 9.81f32);
    }
    // Frame 2 (the second of pair 1) is the constant (40, 120, 230).
    for (c, v) in [40u8, 120, 230].into_iter().enumerate() {
        let plane = &pair[(3 + c) * h * w..(4 + c) * h * w];
        assert!(plane.iter().all(|&x| x == v as f32 / 255.0 - 0.5), "{c}");
    }
    // Frame 1 is grey: the three planes of the first frame agree.
    let hw = h * w;
    assert_eq!(pair[..hw], pair[hw..2 * hw]);
    assert_eq!(pair[..hw], pair[2 * hw..3 * hw]);
    std::fs::remove_dir_all(&dir).ok();
}
