//! KITTI loading: the real shared poses, times and released IMU, malformed files, and the
//! data source end to end on a tiny KITTI-layout folder written here.

use datasets::image::{write_png, Image};
use datasets::kitti::{
    imu_len, read_calib, write_poses, write_times, FrameProvider, KittiSequence, KittiSource,
    TEST_SEQS, TRAIN_SEQS,
};
use datasets::mat::{parse_mat, write_mat, MatArray};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use vio_data::pose::{rot_z, Pose};
use vio_data::DataSource;

/// The shared KITTI folder, or `None` when it is absent ([`test_support::shared`]).
fn shared() -> Option<PathBuf> {
    test_support::shared("data/kitti")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-kitti-it-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn seq07_counts_agree_and_imu_matches_an_independent_decode() {
    let Some(root) = shared() else { return };
    let s = KittiSequence::open(&root, "07").unwrap();
    // `wc -l poses/07.txt sequences/07/times.txt` gives 1101 each.
    assert_eq!(s.len(), 1101);
    assert_eq!(s.times().unwrap().len(), 1101);
    assert_eq!(s.pairs(), 1100);
    assert_eq!(s.targets().len(), 1100);
    let imu = s.imu().unwrap();
    assert_eq!(imu.len(), 10 * 1100 + 1);
    // Rows 0, 10 and 11000 as decoded by Python (zlib + struct + numpy, column-major).
    assert_eq!(
        imu[0],
        [
            0.1211138437188242,
            0.25578416020187983,
            9.850870495575279,
            -0.0069774269558453336,
            0.000549776492834135,
            0.05196350656830779
        ]
    );
    assert_eq!(
        imu[10],
        [
            0.13918854375166073,
            0.23116266184144907,
            9.806974717121273,
            -0.00466430728044373,
            0.0032687722690824947,
            0.06007723940885835
        ]
    );
    assert_eq!(
        imu[11000],
        [
            -0.1737517858867056,
            -0.03697546215649346,
            9.767607602706512,
            -0.0007762394651697298,
            0.00011206708673071987,
            -0.000118460760479685
        ]
    );
    // The shared folder has no images: opening works, asking for frames says why not.
    assert!(s.image_paths().is_empty() && s.calib().is_none());
    let e = s.png_frames().unwrap_err().to_string();
    assert!(e.contains("image_2") && e.contains("07"), "{e}");
    // Times start at 0 and step by about 0.1 s (10 Hz).
    let t = s.times().unwrap();
    assert_eq!(t[0], 0.0);
    assert!((t[1100] / 1100.0 - 0.1036).abs() < 0.001, "{}", t[1100]);
}

/// Euler angles of the spec: `rx = atan2(R21, R22)`, `ry = atan2(-R20, sqrt(R00^2 + R10^2))`,
/// `rz = atan2(R10, R00)`.
fn spec_euler(r: &[[f64; 3]; 3]) -> [f64; 3] {
    [
        r[2][1].atan2(r[2][2]),
        (-r[2][0]).atan2((r[0][0] * r[0][0] + r[1][0] * r[1][0]).sqrt()),
        r[1][0].atan2(r[0][0]),
    ]
}

#[test]
fn target_of_pair_0_is_inv_p0_p1_worked_out_by_hand() {
    let Some(root) = shared() else { return };
    let text = std::fs::read_to_string(root.join("poses/07.txt")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .take(2)
        .map(|l| l.split_whitespace().map(|t| t.parse().unwrap()).collect())
        .collect();
    let (a, b) = (&rows[0], &rows[1]);
    // P = [R | t] with R[i][j] = v[4i + j], t[i] = v[4i + 3]. inv(P0) P1 = [R0^T R1 | R0^T
    // (t1 - t0)], so R[i][j] = sum_k R0[k][i] R1[k][j].
    let mut r = [[0.0; 3]; 3];
    let mut t = [0.0; 3];
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                r[i][j] += a[4 * k + i] * b[4 * k + j];
            }
        }
        for k in 0..3 {
            t[i] += a[4 * k + i] * (b[4 * k + 3] - a[4 * k + 3]);
        }
    }
    let e = spec_euler(&r);
    let want = [e[0], e[1], e[2], t[0], t[1], t[2]];
    let s = KittiSequence::open(&root, "07").unwrap();
    for (g, w) in s.targets()[0].iter().zip(&want) {
        assert!((g - w).abs() < 1e-12, "{:?} vs {want:?}", s.targets()[0]);
    }
    // The car drives forward: about 9 cm along z in the first 0.1 s, little else.
    assert!(
        (want[5] - 0.0915).abs() < 0.001 && want[3].abs() < 0.01,
        "{want:?}"
    );
}

#[test]
fn imu_windows_share_endpoints_with_neighbours() {
    let Some(root) = shared() else { return };
    let s = KittiSequence::open(&root, "07").unwrap();
    let imu = s.imu().unwrap();
    for i in [0, 1, 517, 1098] {
        let (w, next) = (s.imu_window(i).unwrap(), s.imu_window(i + 1).unwrap());
        assert_eq!(w[10], next[0], "pair {i}");
        assert_eq!(w[0], imu[10 * i]);
        assert_eq!(w[10], imu[10 * i + 10]);
    }
    assert_eq!(s.imu_window(1099).unwrap()[10], imu[11000]);
    let e = s.imu_window(1100).unwrap_err().to_string();
    assert!(e.contains("1100 pairs"), "{e}");
}

#[test]
fn gravity_reads_about_9_8_upwards() {
    let Some(root) = shared() else { return };
    let s = KittiSequence::open(&root, "07").unwrap();
    // The first second: frames 0..=10 at about 10 Hz, samples 0..=100.
    let first = &s.imu().unwrap()[..=100];
    let az = first.iter().map(|r| r[2]).sum::<f64>() / first.len() as f64;
    assert!((az - 9.8).abs() < 0.15, "{az}");
    // Over whole sequences the specific force averages about g (the car does not take off),
    // and az carries most of it (z is up).
    for seq in TEST_SEQS {
        let s = KittiSequence::open(&root, seq).unwrap();
        let imu = s.imu().unwrap();
        let n = imu.len() as f64;
        let norm = imu
            .iter()
            .map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt())
            .sum::<f64>()
            / n;
        let az = imu.iter().map(|r| r[2]).sum::<f64>() / n;
        assert!(
            (norm - 9.81).abs() < 0.2 && az > 9.5,
            "{seq}: |a| {norm} az {az}"
        );
    }
}

#[test]
fn every_sequence_has_10_imu_samples_per_frame_interval() {
    let Some(root) = shared() else { return };
    for seq in TRAIN_SEQS.iter().chain(&TEST_SEQS) {
        let s = KittiSequence::open(&root, seq).unwrap();
        let lines = std::fs::read_to_string(root.join(format!("poses/{seq}.txt")))
            .unwrap()
            .lines()
            .count();
        assert_eq!(s.len(), lines, "{seq}");
        assert_eq!(s.imu().unwrap().len(), 10 * (lines - 1) + 1, "{seq}");
    }
    // 03 has no IMU: it opens, but neither windows nor a data source can be made of it.
    let s = KittiSequence::open(&root, "03").unwrap();
    assert!(s.imu().is_none());
    assert!(s.imu_window(0).unwrap_err().to_string().contains("03.mat"));
    let frames: Box<dyn FrameProvider + Send> = Box::new(|_| Ok(Image::new(4, 2, 3)));
    let e = KittiSource::new(vec![(s, frames)], 2, 4).err().unwrap();
    assert!(e.to_string().contains("no IMU"), "{e}");
}

#[test]
fn truncated_and_corrupted_real_mat_files_give_errors_not_panics() {
    let Some(root) = shared() else { return };
    let path = root.join("imus/04.mat");
    let bytes = std::fs::read(&path).unwrap();
    let lengths = (0..700)
        .chain((700..bytes.len()).step_by(997))
        .chain([bytes.len() - 2, bytes.len() - 1]);
    for n in lengths {
        match parse_mat(&bytes[..n], &path) {
            Err(e) => assert!(e.to_string().contains("04.mat"), "{n}: {e}"),
            // Cut right after the header, the file is a valid one without variables.
            Ok(v) => assert!(n == 128 && v.is_empty(), "{n}"),
        }
    }
    let whole = parse_mat(&bytes, &path).unwrap();
    assert_eq!(whole[0].dims, vec![2701, 6]);
    // Flipped bytes: the endian indicator, the version, the element type and size, and
    // inside the zlib stream (caught by its checksum or its structure).
    for at in [
        126,
        124,
        128,
        131,
        134,
        137,
        140,
        1000,
        60_000,
        bytes.len() - 3,
    ] {
        let mut b = bytes.clone();
        b[at] ^= 0x5a;
        let e = parse_mat(&b, &path)
            .err()
            .unwrap_or_else(|| panic!("the file with byte {at} flipped reads"))
            .to_string();
        assert!(e.contains("04.mat"), "{at}: {e}");
    }
    // Random corruption anywhere must never panic.
    let mut rng = tensor::dropout::SplitMix64(7);
    for _ in 0..200 {
        let mut b = bytes.clone();
        let at = (rng.next_u64() % b.len() as u64) as usize;
        b[at] = rng.next_u64() as u8;
        let _ = parse_mat(&b, &path);
    }
}

/// Writes a KITTI-layout folder for sequence "00" with these poses (times 0.1 s apart, IMU
/// row r = [r, 2r, 9.8, 0.01 r, -0.5, 0.25]) and frames (omitted when empty).
fn write_layout(root: &Path, poses: &[Pose], frames: &[Image]) {
    let seq = root.join("sequences/00");
    std::fs::create_dir_all(root.join("poses")).unwrap();
    std::fs::create_dir_all(root.join("imus")).unwrap();
    std::fs::create_dir_all(&seq).unwrap();
    write_poses(&root.join("poses/00.txt"), poses).unwrap();
    let times: Vec<f64> = (0..poses.len()).map(|i| i as f64 * 0.1).collect();
    write_times(&seq.join("times.txt"), &times).unwrap();
    let rows: Vec<[f64; 6]> = (0..imu_len(poses.len()))
        .map(|r| {
            let r = r as f64;
            [r, 2.0 * r, 9.8, 0.01 * r, -0.5, 0.25]
        })
        .collect();
    write_mat(
        &root.join("imus/00.mat"),
        &[MatArray::from_rows("imu_data_interp", &rows)],
    )
    .unwrap();
    if !frames.is_empty() {
        std::fs::create_dir_all(seq.join("image_2")).unwrap();
        for (i, f) in frames.iter().enumerate() {
            write_png(&seq.join(format!("image_2/{i:06}.png")), f).unwrap();
        }
    }
}

/// P0 = I; P1 moves 1 m along z; P2 also turns 0.2 rad about z; P3 moves 0.5 m along its
/// own x. Targets by hand: [0, 0, 0, 0, 0, 1], [0, 0, 0.2, 0, 0, 1], [0, 0, 0, 0.5, 0, 0].
fn four_poses() -> Vec<Pose> {
    let rz = rot_z(0.2);
    vec![
        Pose::IDENTITY,
        Pose {
            t: [0.0, 0.0, 1.0],
            ..Pose::IDENTITY
        },
        Pose {
            r: rz,
            t: [0.0, 0.0, 2.0],
        },
        Pose {
            r: rz,
            t: [0.5 * rz[0][0], 0.5 * rz[1][0], 2.0],
        },
    ]
}

/// Frame i is 8 x 6 of one colour, (10 i + 5, 100 + i, 250 - 3 i); frame 2 is grey 77.
fn four_frames() -> Vec<Image> {
    (0..4)
        .map(|i| {
            if i == 2 {
                return Image {
                    width: 8,
                    height: 6,
                    channels: 1,
                    data: vec![77; 48],
                };
            }
            Image {
                width: 8,
                height: 6,
                channels: 3,
                data: [10 * i as u8 + 5, 100 + i as u8, 250 - 3 * i as u8].repeat(48),
            }
        })
        .collect()
}

fn colour(i: usize) -> [u8; 3] {
    if i == 2 {
        [77; 3]
    } else {
        [10 * i as u8 + 5, 100 + i as u8, 250 - 3 * i as u8]
    }
}

#[test]
fn source_end_to_end_on_a_tiny_kitti_folder() {
    let root = tmp("e2e");
    write_layout(&root, &four_poses(), &four_frames());
    let seq = KittiSequence::open(&root, "00").unwrap();
    assert_eq!(seq.image_paths().len(), 4);
    let loads = Arc::new(AtomicUsize::new(0));
    let mut png = seq.png_frames().unwrap();
    let counter = loads.clone();
    let frames: Box<dyn FrameProvider + Send> = Box::new(move |i| {
        counter.fetch_add(1, Ordering::SeqCst);
        png.frame(i)
    });
    let (h, w) = (2, 4);
    let mut src = KittiSource::new(vec![(seq, frames)], h, w).unwrap();
    assert_eq!(src.len(), 3);
    assert_eq!(src.frame_size(), (2, 4));
    let (mut pair, mut imu, mut target) = (vec![0.0; 6 * h * w], vec![0.0; 66], vec![0.0; 6]);
    let want_targets = [
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.2, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0, 0.5, 0.0, 0.0],
    ];
    for (i, want) in want_targets.iter().enumerate() {
        src.fill(i, &mut pair, &mut imu, &mut target).unwrap();
        for (g, w) in target.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "pair {i}: {target:?}");
        }
        // IMU rows 10 i ..= 10 i + 10, row r = [r, 2r, 9.8, 0.01 r, -0.5, 0.25].
        for (k, row) in imu.chunks_exact(6).enumerate() {
            let r = (10 * i + k) as f64;
            let want = [r, 2.0 * r, 9.8, 0.01 * r, -0.5, 0.25].map(|v| v as f32);
            assert_eq!(row, want, "pair {i} sample {k}");
        }
        // A constant frame stays constant when resized: exactly v/255 - 0.5 per channel.
        for (f, frame) in [i, i + 1].into_iter().enumerate() {
            for c in 0..3 {
                let v = colour(frame)[c] as f32 / 255.0 - 0.5;
                let plane = &pair[(3 * f + c) * h * w..(3 * f + c + 1) * h * w];
                assert!(
                    plane.iter().all(|&x| x == v),
                    "pair {i} frame {frame} c {c}"
                );
            }
        }
    }
    // In order, each of the 4 frames was decoded once; going back decodes again.
    assert_eq!(loads.load(Ordering::SeqCst), 4);
    src.fill(0, &mut pair, &mut imu, &mut target).unwrap();
    assert_eq!(loads.load(Ordering::SeqCst), 6);
    assert!(src.fill(3, &mut pair, &mut imu, &mut target).is_err());
    assert!(src.fill(0, &mut pair[1..], &mut imu, &mut target).is_err());

    // The same through the PNG-reading constructor, over two copies of the sequence.
    let mut two = KittiSource::open(&root, &["00", "00"], h, w).unwrap();
    assert_eq!(two.len(), 6);
    assert_eq!(two.sample(4), Some((1, 1)));
    two.fill(4, &mut pair, &mut imu, &mut target).unwrap();
    assert!((target[2] - 0.2).abs() < 1e-6 && imu[0] == 10.0);
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn frames_already_at_size_and_bad_frames() {
    let root = tmp("sizes");
    write_layout(&root, &four_poses(), &[]);
    let seq = KittiSequence::open(&root, "00").unwrap();
    // A renderer supplying frames at the network size: copied without resizing. Pixel
    // (x, y) of frame i is 60 i + 10 x + y in every channel.
    let frames: Box<dyn FrameProvider + Send> = Box::new(|i: usize| {
        let mut img = Image::new(3, 2, 1);
        for y in 0..2 {
            for x in 0..3 {
                img.data[y * 3 + x] = (60 * i + 10 * x + y) as u8;
            }
        }
        Ok(img)
    });
    let mut src = KittiSource::new(vec![(seq.clone(), frames)], 2, 3).unwrap();
    let (mut pair, mut imu, mut target) = (vec![0.0; 36], vec![0.0; 66], vec![0.0; 6]);
    src.fill(1, &mut pair, &mut imu, &mut target).unwrap();
    // Frame 1, channel 0, y 1, x 2: 60 + 20 + 1 = 81. Frame 2, channel 2, y 0, x 1: 130.
    assert_eq!(pair[5], 81.0 / 255.0 - 0.5);
    assert_eq!(pair[18 + 12 + 1], 130.0 / 255.0 - 0.5);
    // A two-channel frame is refused with the sequence and frame named.
    let bad: Box<dyn FrameProvider + Send> = Box::new(|_| {
        Ok(Image {
            width: 3,
            height: 2,
            channels: 2,
            data: vec![0; 12],
        })
    });
    let mut src = KittiSource::new(vec![(seq, bad)], 2, 3).unwrap();
    let e = src.fill(0, &mut pair, &mut imu, &mut target).unwrap_err();
    assert!(e.to_string().contains("frame 0 of sequence 00"), "{e}");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn malformed_files_name_file_and_line() {
    let root = tmp("bad");
    let poses = four_poses();
    write_layout(&root, &poses, &four_frames());
    let open_err = || KittiSequence::open(&root, "00").unwrap_err().to_string();

    let pose_path = root.join("poses/00.txt");
    let good = std::fs::read_to_string(&pose_path).unwrap();
    let mut lines: Vec<&str> = good.lines().collect();
    let cut = lines[2].rsplit_once(' ').unwrap().0.to_string();
    lines[2] = &cut;
    std::fs::write(&pose_path, lines.join("\n")).unwrap();
    let e = open_err();
    assert!(
        e.contains("poses/00.txt:3") && e.contains("11 values"),
        "{e}"
    );
    std::fs::write(&pose_path, &good).unwrap();

    let times = root.join("sequences/00/times.txt");
    std::fs::write(&times, "0\n0.1\nnoon\n0.3\n").unwrap();
    let e = open_err();
    assert!(e.contains("times.txt:3") && e.contains("noon"), "{e}");
    std::fs::write(&times, "0\n0.1\n0.2\n").unwrap();
    let e = open_err();
    assert!(
        e.contains("times.txt") && e.contains("3 times") && e.contains("4 poses"),
        "{e}"
    );
    std::fs::write(&times, "0\n0.1\n0.2\n0.3\n").unwrap();

    std::fs::remove_file(root.join("sequences/00/image_2/000003.png")).unwrap();
    let e = open_err();
    assert!(e.contains("image_2") && e.contains("3 PNG frames"), "{e}");
    write_png(
        &root.join("sequences/00/image_2/000003.png"),
        &four_frames()[3],
    )
    .unwrap();

    let rows = vec![[0.0; 6]; 30];
    let imu = root.join("imus/00.mat");
    write_mat(&imu, &[MatArray::from_rows("imu_data_interp", &rows)]).unwrap();
    let e = open_err();
    assert!(
        e.contains("00.mat") && e.contains("30 IMU rows") && e.contains("31"),
        "{e}"
    );
    write_mat(&imu, &[MatArray::from_rows("imu", &rows)]).unwrap();
    let e = open_err();
    assert!(e.contains("00.mat") && e.contains("imu_data_interp"), "{e}");
    std::fs::write(&imu, &std::fs::read(&imu).unwrap()[..300]).unwrap();
    assert!(open_err().contains("00.mat"));
    std::fs::remove_file(&imu).unwrap();
    // Without the IMU file the sequence opens (like 03).
    assert!(KittiSequence::open(&root, "00").unwrap().imu().is_none());

    let calib = root.join("sequences/00/calib.txt");
    std::fs::write(&calib, format!("{CALIB_00}P4 1 2 3\n")).unwrap();
    let e = open_err();
    assert!(e.contains("calib.txt:6"), "{e}");
    std::fs::write(&calib, CALIB_00.replace("-3.861448000000e+02 ", "")).unwrap();
    let e = open_err();
    assert!(e.contains("calib.txt:2") && e.contains("11 values"), "{e}");
    std::fs::write(&calib, CALIB_00.replace("Tr:", "Tx:")).unwrap();
    let e = open_err();
    assert!(e.contains("calib.txt") && e.contains("no `Tr:`"), "{e}");
    std::fs::write(&calib, CALIB_00).unwrap();
    assert!(KittiSequence::open(&root, "00").unwrap().calib().is_some());
    std::fs::remove_dir_all(&root).ok();
}

/// KITTI odometry sequence 00's `calib.txt`.
const CALIB_00: &str = "\
P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P2: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03
P3: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.372877000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 2.369057000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.915215000000e-03
Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 -7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01
";

#[test]
fn calib_reads_kitti_values() {
    let d = tmp("calib");
    let p = d.join("calib.txt");
    std::fs::write(&p, CALIB_00).unwrap();
    let c = read_calib(&p).unwrap();
    assert_eq!(c.p[2][3], 45.38225);
    assert_eq!(c.p[0][0], 718.856);
    // KITTI's stereo rig: the grey pair is 0.54 m apart; the colour camera 2 sits about 6 cm
    // left of camera 0 (P2[0][3] = +45.4 px, b = -0.063 m).
    assert!((c.baseline(1) - 0.537).abs() < 0.001, "{}", c.baseline(1));
    assert!((c.baseline(2) + 0.0631).abs() < 0.001, "{}", c.baseline(2));
    // Tr is a rotation (orthonormal rows) plus a translation; velodyne x (forward) maps to
    // camera z: Tr[2][0] is about 1.
    let r = c.tr.r;
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
            assert!((dot - f64::from(i == j)).abs() < 1e-6);
        }
    }
    assert!((r[2][0] - 1.0).abs() < 1e-3);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn kept_frames_are_decoded_once_and_give_the_same_samples() {
    let root = tmp("keep");
    write_layout(&root, &four_poses(), &four_frames());
    let (h, w) = (2, 4);
    // A source counting its decodes, keeping up to `budget` bytes of frames.
    let source = |budget: Option<usize>| {
        let seq = KittiSequence::open(&root, "00").unwrap();
        let mut png = seq.png_frames().unwrap();
        let loads = Arc::new(AtomicUsize::new(0));
        let counter = loads.clone();
        let frames: Box<dyn FrameProvider + Send> = Box::new(move |i| {
            counter.fetch_add(1, Ordering::SeqCst);
            png.frame(i)
        });
        let src = KittiSource::new(vec![(seq, frames)], h, w).unwrap();
        let src = match budget {
            Some(b) => src.keep_frames(b),
            None => src,
        };
        (src, loads)
    };
    let sample = |src: &mut KittiSource, i: usize| {
        let (mut p, mut u, mut t) = (vec![0.0; 6 * h * w], vec![0.0; 66], vec![0.0; 6]);
        src.fill(i, &mut p, &mut u, &mut t).unwrap();
        (p, u, t)
    };
    let (mut plain, _) = source(None);
    let (mut kept, loads) = source(Some(1 << 20));
    // Out of order, twice over: every frame decoded once, samples as without keeping.
    for i in [2, 0, 1, 2, 1, 0] {
        assert_eq!(sample(&mut kept, i), sample(&mut plain, i), "sample {i}");
    }
    assert_eq!(loads.load(Ordering::SeqCst), 4);
    // A budget of one frame (3 h w bytes) keeps one; the others are decoded each time.
    let (mut small, loads) = source(Some(3 * h * w));
    for i in [0, 2, 0, 2] {
        assert_eq!(sample(&mut small, i), sample(&mut plain, i), "sample {i}");
    }
    assert_eq!(loads.load(Ordering::SeqCst), 1 + 3 + 3);
    // Stage 2's samples: the same IMU and target, no frame decoded.
    let (mut motion, loads) = source(None);
    let (mut u, mut t) = (vec![0.0; 66], vec![0.0; 6]);
    motion.fill_motion(1, &mut u, &mut t).unwrap();
    let (_, want_u, want_t) = sample(&mut plain, 1);
    assert_eq!((u, t), (want_u, want_t));
    assert_eq!(loads.load(Ordering::SeqCst), 0);
    assert!(motion
        .fill_motion(3, &mut [0.0; 66], &mut [0.0; 6])
        .is_err());
    std::fs::remove_dir_all(&root).ok();
}
