//! Pose files: the TUM round trip, telling KITTI from TUM, pairing, and malformed files whose
//! errors name the file and the line.

use datasets::kitti::write_poses;
use datasets::trajectory::{pair, read_trajectory, PoseFormat};
use datasets::tum::{read_tum, write_tum};
use std::path::PathBuf;
use vio_data::pose::{rot_from_euler, Pose};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-pose-files-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn poses(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|i| {
            let f = i as f64;
            Pose {
                r: rot_from_euler([0.3 * f, -0.2 * f, 1.3 * f]),
                t: [f, -0.5 * f, 2.0 * f * f],
            }
        })
        .collect()
}

#[test]
fn tum_round_trip_keeps_times_exactly_and_poses_to_rounding() {
    let p = tmp("rt.tum");
    let (times, want) = (vec![0.0, 0.1036, 1e3 + 1.0 / 3.0, 7.5], poses(4));
    write_tum(&p, &times, &want).unwrap();
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(
        text.starts_with("# timestamp tx ty tz qx qy qz qw\n"),
        "{text}"
    );
    let back = read_tum(&p).unwrap();
    assert_eq!(back.times, times);
    for (a, b) in back.poses.iter().zip(&want) {
        assert_eq!(a.t, b.t);
        for i in 0..3 {
            for j in 0..3 {
                assert!((a.r[i][j] - b.r[i][j]).abs() < 1e-15);
            }
        }
    }
    let t = read_trajectory(&p, None).unwrap();
    assert_eq!(
        (t.format, t.times.as_deref()),
        (PoseFormat::Tum, Some(&times[..]))
    );
    assert!(write_tum(&p, &times[..3], &want).is_err());
}

#[test]
fn tum_lines_as_evo_writes_them_read_with_w_last() {
    // A rotation of 90 degrees about z: q = (cos 45, 0, 0, sin 45), w last in the file, and
    // a comment and a blank line to skip.
    let p = tmp("hand.tum");
    let s = "# comment\n\n1.5 1 2 3 0 0 0.7071067811865476 0.7071067811865476\n";
    std::fs::write(&p, s).unwrap();
    let t = read_tum(&p).unwrap();
    assert_eq!(t.times, vec![1.5]);
    let r = t.poses[0].r;
    assert!(
        (r[1][0] - 1.0).abs() < 1e-15 && r[0][0].abs() < 1e-15,
        "{r:?}"
    );
    assert_eq!(t.poses[0].t, [1.0, 2.0, 3.0]);
}

#[test]
fn the_column_count_tells_the_formats_apart() {
    let (k, t) = (tmp("fmt.kitti"), tmp("fmt.tum"));
    write_poses(&k, &poses(3)).unwrap();
    write_tum(&t, &[0.0, 0.1, 0.2], &poses(3)).unwrap();
    assert_eq!(PoseFormat::detect(&k).unwrap(), PoseFormat::Kitti);
    assert_eq!(PoseFormat::detect(&t).unwrap(), PoseFormat::Tum);
    let five = tmp("five.txt");
    std::fs::write(&five, "# c\n1 2 3 4 5\n").unwrap();
    let e = PoseFormat::detect(&five).unwrap_err().to_string();
    assert!(e.contains("five.txt:2") && e.contains("5 columns"), "{e}");
    // A given format overrides detection: read as KITTI (no comments) the TUM file fails on
    // its header, as a KITTI file does on a line of 8 numbers.
    let e = read_trajectory(&t, Some(PoseFormat::Kitti))
        .unwrap_err()
        .to_string();
    assert!(e.contains("fmt.tum:1: `#` is not a number"), "{e}");
    std::fs::write(&five, "0 1 2 3 4 5 6 7\n").unwrap();
    let e = read_trajectory(&five, Some(PoseFormat::Kitti))
        .unwrap_err()
        .to_string();
    assert!(e.contains("five.txt:1: 8 values"), "{e}");
    assert_eq!("tum".parse::<PoseFormat>(), Ok(PoseFormat::Tum));
    assert!("csv".parse::<PoseFormat>().is_err());
}

#[test]
fn malformed_tum_files_name_the_file_and_the_line() {
    let p = tmp("bad.tum");
    let good = "0 0 0 0 0 0 0 1\n";
    for (body, want) in [
        (format!("{good}0.1 1 2 3 0 0 1\n"), "bad.tum:2: 7 values"),
        (
            format!("# h\n{good}0.1 1 2 x 0 0 0 1\n"),
            "bad.tum:3: `x` is not a number",
        ),
        (
            format!("{good}{good}0.2 1 2 3 0 0 0 0\n"),
            "bad.tum:3: zero quaternion",
        ),
    ] {
        std::fs::write(&p, body).unwrap();
        let e = read_tum(&p).unwrap_err().to_string();
        assert!(e.contains(want), "{e} (want {want})");
    }
    let e = read_tum(&tmp("absent.tum")).unwrap_err().to_string();
    assert!(e.contains("absent.tum"), "{e}");
    std::fs::write(&p, "# only a comment\n").unwrap();
    let e = read_trajectory(&p, Some(PoseFormat::Tum))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.tum") && e.contains("no poses"), "{e}");
}

#[test]
fn pairing_by_line_needs_equal_counts_and_by_time_two_matches() {
    let (a, b) = (tmp("a.kitti"), tmp("b.kitti"));
    write_poses(&a, &poses(5)).unwrap();
    write_poses(&b, &poses(4)).unwrap();
    let (ta, tb) = (
        read_trajectory(&a, None).unwrap(),
        read_trajectory(&b, None).unwrap(),
    );
    let e = pair(&ta, &tb).unwrap_err().to_string();
    assert!(
        e.contains("a.kitti has 5") && e.contains("b.kitti has 4"),
        "{e}"
    );
    assert_eq!(pair(&ta, &ta).unwrap().est, poses(5));
    // TUM against TUM goes by time: only the stamps 0.2 and 0.3 are within 0.01 s.
    let (c, d) = (tmp("c.tum"), tmp("d.tum"));
    write_tum(&c, &[0.0, 0.1, 0.2, 0.3], &poses(4)).unwrap();
    write_tum(&d, &[0.05, 0.205, 0.295], &poses(3)).unwrap();
    let (tc, td) = (
        read_trajectory(&c, None).unwrap(),
        read_trajectory(&d, None).unwrap(),
    );
    let p = pair(&tc, &td).unwrap();
    assert_eq!(
        (p.gt.len(), p.gt[0], p.est[0]),
        (2, tc.poses[2], td.poses[1])
    );
    write_tum(&d, &[0.05, 0.205], &poses(2)).unwrap();
    let e = pair(&tc, &read_trajectory(&d, None).unwrap()).unwrap_err();
    assert!(e.to_string().contains("1 poses pair up"), "{e}");
}
