//! Property tests of the text parsers (KITTI poses, times and calib; EuRoC CSVs and
//! `sensor.yaml`): random text never panics, only returns a value or an error naming the file;
//! valid files written from random values read back to the same bits.

use datasets::euroc::{parse_cam_csv, parse_groundtruth_csv, parse_imu_csv, parse_t_bs};
use datasets::kitti::{parse_calib, parse_poses, parse_times};
use proptest::prelude::*;
use std::path::Path;

/// Text made of what these files are made of, so random lines get past the first checks.
fn texty() -> impl Strategy<Value = String> {
    prop_oneof![
        "[0-9eE+\\-. ,:#\\[\\]\n\tPTrdatBS_xnaif]{0,300}",
        any::<String>(),
        prop::collection::vec(
            prop_oneof![
                Just("P0:".to_string()),
                Just("Tr:".to_string()),
                Just("T_BS:".to_string()),
                Just("data: [".to_string()),
                Just("]".to_string()),
                Just("#".to_string()),
                Just(",".to_string()),
                Just("\n".to_string()),
                Just(" ".to_string()),
                Just("1403715273262142976".to_string()),
                Just("-9223372036854775808".to_string()),
                Just("inf".to_string()),
                Just("NaN".to_string()),
                Just("1e308".to_string()),
                Just("1e999".to_string()),
                any::<f64>().prop_map(|v| v.to_string()),
                any::<i64>().prop_map(|v| v.to_string()),
            ],
            0..80
        )
        .prop_map(|v| v.concat()),
    ]
}

/// A finite f64 of any magnitude.
fn finite() -> impl Strategy<Value = f64> {
    any::<f64>().prop_filter("finite", |v| v.is_finite())
}

fn check_named<T>(r: Result<T, datasets::DataError>, file: &str) {
    if let Err(e) = r {
        let m = e.to_string();
        assert!(m.contains(file), "`{m}` does not name {file}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_text_never_panics(text in texty()) {
        check_named(parse_poses(&text, Path::new("p.txt")), "p.txt");
        check_named(parse_times(&text, Path::new("t.txt")), "t.txt");
        check_named(parse_calib(&text, Path::new("c.txt")), "c.txt");
        check_named(parse_cam_csv(&text, Path::new("cam.csv")), "cam.csv");
        check_named(parse_imu_csv(&text, Path::new("imu.csv")), "imu.csv");
        check_named(parse_groundtruth_csv(&text, Path::new("gt.csv")), "gt.csv");
        check_named(parse_t_bs(Path::new("s.yaml"), &text), "s.yaml");
    }

    #[test]
    fn poses_round_trip(poses in prop::collection::vec(prop::array::uniform12(finite()), 0..20)) {
        let text: String = poses
            .iter()
            .map(|p| p.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(" ") + "\n")
            .collect();
        let got = parse_poses(&text, Path::new("p.txt")).unwrap();
        let got: Vec<[f64; 12]> = got.iter().map(|p| p.to_kitti()).collect();
        prop_assert_eq!(got, poses);
    }

    #[test]
    fn times_round_trip(times in prop::collection::vec(finite(), 0..50)) {
        let text: String = times.iter().map(|t| format!("{t}\n")).collect();
        prop_assert_eq!(parse_times(&text, Path::new("t.txt")).unwrap(), times);
    }

    #[test]
    fn non_finite_numbers_are_errors_naming_the_line(
        good in 0usize..5,
        bad in prop_oneof![Just("inf"), Just("-inf"), Just("NaN"), Just("1e999")],
    ) {
        let mut text = "0.1\n".repeat(good);
        text.push_str(bad);
        let e = parse_times(&text, Path::new("t.txt")).unwrap_err().to_string();
        prop_assert!(e.starts_with(&format!("t.txt:{}:", good + 1)), "{}", e);
        let mut text = "1 0 0 0 0 1 0 0 0 0 1 0\n".repeat(good);
        text.push_str(&format!("1 0 0 {bad} 0 1 0 0 0 0 1 0\n"));
        let e = parse_poses(&text, Path::new("p.txt")).unwrap_err().to_string();
        prop_assert!(e.starts_with(&format!("p.txt:{}:", good + 1)), "{}", e);
    }

    #[test]
    fn calib_round_trips_in_any_key_order(
        rows in prop::array::uniform5(prop::array::uniform12(finite())),
        order in Just([0usize, 1, 2, 3, 4]).prop_shuffle(),
    ) {
        const KEYS: [&str; 5] = ["P0", "P1", "P2", "P3", "Tr"];
        let mut text = String::from("S_00: 1.392000e+03 5.120000e+02\n");
        for k in order {
            let vals: Vec<String> = rows[k].iter().map(|x| format!("{x:e}")).collect();
            text.push_str(&format!("{}: {}\n", KEYS[k], vals.join(" ")));
        }
        let c = parse_calib(&text, Path::new("c.txt")).unwrap();
        prop_assert_eq!(c.p.to_vec(), rows[..4].to_vec());
        prop_assert_eq!(c.tr.to_kitti(), rows[4]);
    }

    #[test]
    fn imu_csv_round_trips(
        start in any::<i64>().prop_map(|s| s / 4),
        steps in prop::collection::vec(1i64..1_000_000_000, 0..30),
        vals in prop::collection::vec(prop::array::uniform6(finite()), 30),
    ) {
        let mut text = String::from("#timestamp [ns],w_x,w_y,w_z,a_x,a_y,a_z\n");
        let mut stamps = Vec::new();
        let mut s = start;
        for (step, v) in steps.iter().zip(&vals) {
            s += step;
            stamps.push(s);
            let v: Vec<String> = v.iter().map(|x| x.to_string()).collect();
            text.push_str(&format!("{s},{}\n", v.join(",")));
        }
        let got = parse_imu_csv(&text, Path::new("imu.csv")).unwrap();
        prop_assert_eq!(got.len(), stamps.len());
        for ((g, s), v) in got.iter().zip(&stamps).zip(&vals) {
            prop_assert_eq!(g.0, *s);
            let w: Vec<f32> = v.iter().map(|&x| x as f32).collect();
            prop_assert_eq!([g.1.gyro(), g.1.accel()].concat(), w);
        }
        // The same file with one stamp repeated is an error naming that line.
        if stamps.len() >= 2 {
            let mut lines: Vec<&str> = text.lines().collect();
            let repeated = lines[1].to_string();
            lines[2] = &repeated;
            let e = parse_imu_csv(&lines.join("\n"), Path::new("imu.csv")).unwrap_err();
            prop_assert!(e.to_string().starts_with("imu.csv:3:"), "{}", e);
        }
    }
}
