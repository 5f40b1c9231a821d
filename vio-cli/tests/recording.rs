//! `ulvio run` on the recording written by other tools (`../shared/data/recordings/street07-40`:
//! a ROS 2 MCAP bag and a ROS 1 bag made with the Python `rosbags` package, a Kalibr
//! calibration with radtan distortion, a tilted IMU at 200 Hz running 5 ms late, TUM ground
//! truth): the calibration is used, both bags give the same answer, the TUM output carries the
//! image stamps, and the MCAP output holds Foxglove's schemas.

use std::path::{Path, PathBuf};
use std::process::Command;

fn ulvio(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ulvio"))
        .args(args)
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-rec-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `ulvio run --json` on `rec`, its JSON and the written TUM file's stamps.
fn run(rec: &Path, extra: &[&str], name: &str) -> (serde_json::Value, Vec<f64>) {
    let out = tmp(name);
    let mut args = vec![
        "--threads",
        "2",
        "run",
        "--data",
        rec.to_str().unwrap(),
        "--format",
        "tum",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    let (code, stdout, stderr) = ulvio(&args);
    assert_eq!(code, 0, "{stderr}");
    let json: serde_json::Value = serde_json::from_str(stdout.trim()).expect(&stdout);
    let stamps = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
        .collect();
    (json, stamps)
}

fn t_rmse(j: &serde_json::Value) -> f64 {
    j["fused"]["t_rmse"]
        .as_f64()
        .expect("errors against the ground truth")
}

#[test]
fn the_shared_recording_runs_with_its_calibration_and_is_worse_without() {
    let Some(dir) = test_support::shared("data/recordings/street07-40") else {
        return;
    };
    let (calib, gt) = (dir.join("camchain-imucam.yaml"), dir.join("gt.tum"));
    let (calib, gt) = (calib.to_str().unwrap(), gt.to_str().unwrap());
    let mcap = tmp("out.mcap");
    let with = [
        "--calib",
        calib,
        "--gt",
        gt,
        "--mcap",
        mcap.to_str().unwrap(),
    ];
    let (ros2, stamps) = run(&dir.join("ros2"), &with, "ros2.tum");
    let (ros1, _) = run(&dir.join("ros1.bag"), &with[..4], "ros1.tum");
    let (bare, _) = run(&dir.join("ros2"), &["--gt", gt], "bare.tum");
    // 40 frames at 10 Hz; the first lies before the IMU reaches it on the camera's clock
    // at most.
    let pairs = ros2["pairs"].as_u64().unwrap();
    assert!((38..=39).contains(&pairs), "{ros2}");
    assert!(ros2["paired_with_gt"].as_u64().unwrap() >= 38, "{ros2}");
    // The written stamps are the recording's image stamps (gt.tum's, to its printed digits).
    let gt_stamps: Vec<f64> = std::fs::read_to_string(&gt)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
        .collect();
    for s in &stamps {
        let d = gt_stamps
            .iter()
            .map(|g| (g - s).abs())
            .fold(f64::INFINITY, f64::min);
        assert!(d < 1e-6, "stamp {s} is no image stamp ({d} s off)");
    }
    // The calibration is used: without it the frames stay distorted and the IMU tilted.
    let (a, b, c) = (t_rmse(&ros2), t_rmse(&ros1), t_rmse(&bare));
    assert!(a < 0.08, "with the calibration: t_rmse {a} m");
    assert!(c > 2.0 * a, "without: {c} m against {a} m with it");
    // JPEG (ROS 2) and raw (ROS 1) frames of the same renders agree closely.
    assert!((a - b).abs() < 0.2 * a, "ros2 {a} against ros1 {b}");
    // The MCAP output: Foxglove's schemas, one pose a frame and the path once.
    let bytes = std::fs::read(&mcap).unwrap();
    let mut counts = std::collections::BTreeMap::<String, (String, usize)>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap().name.clone();
        counts
            .entry(m.channel.topic.clone())
            .or_insert((schema, 0))
            .1 += 1;
    }
    assert_eq!(
        counts["/ulvio/pose"],
        ("foxglove.PoseInFrame".into(), stamps.len())
    );
    assert_eq!(
        counts["/ulvio/trajectory"],
        ("foxglove.PosesInFrame".into(), 1)
    );
}

#[test]
fn a_recording_that_is_not_there_or_not_a_recording_is_an_error_naming_it() {
    let (code, _, err) = ulvio(&["run", "--data", "/nonexistent/x.mcap", "--out", "/tmp/x"]);
    assert_eq!(code, 1);
    assert!(err.contains("/nonexistent/x.mcap"), "{err}");
    let (code, _, err) = ulvio(&["run", "--data", "/tmp", "--out", "/tmp/x"]);
    assert_eq!(code, 1);
    assert!(err.contains("--seq"), "{err}");
}
