//! `ulvio run` on the recording written by other tools (`../shared/data/recordings/street07-40`:
//! a ROS 2 MCAP bag and a ROS 1 bag made with the Python `rosbags` package, a Kalibr
//! calibration with radtan distortion, a tilted IMU at 200 Hz running 5 ms late, TUM ground
//! truth): the calibration is used, both bags give the same answer, the TUM output carries the
//! image stamps, and the MCAP output holds Foxglove's schemas.

mod common;
use common::*;
use std::path::Path;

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
    let gt_stamps: Vec<f64> = std::fs::read_to_string(gt)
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

/// The shared ROS 1 bag rewritten as an EuRoC ASL folder (PNG frames, `imu0/data.csv` on the
/// camera's clock, cam0's `sensor.yaml` from the Kalibr file, `T_BS = inv(T_cam_imu)`):
/// `ulvio run` reads its calibration from the folder and gives the bag's answer.
#[test]
fn an_euroc_folder_carries_its_own_calibration() {
    use datasets::bag::{Event, Recording};
    use datasets::kalibr::CamChain;
    use std::fmt::Write as _;
    let Some(dir) = test_support::shared("data/recordings/street07-40") else {
        return;
    };
    let chain = CamChain::read(&dir.join("camchain-imucam.yaml")).unwrap();
    let cam = &chain.cameras[0];
    let ext = cam.extrinsics.unwrap();
    let mav0 = tmp("euroc").join("mav0");
    for sub in ["cam0/data", "imu0", "state_groundtruth_estimate0"] {
        std::fs::create_dir_all(mav0.join(sub)).unwrap();
    }
    let rec = Recording::open(dir.join("ros1.bag")).unwrap();
    let sel = rec.select(None, None, None).unwrap();
    let (mut cams, mut imu) = (String::from("#timestamp [ns],filename\n"), String::new());
    imu.push_str("#timestamp [ns],w_x,w_y,w_z,a_x,a_y,a_z\n");
    let ns = |t: f64| (t * 1e9).round() as i64;
    for ev in rec.events(&sel).unwrap() {
        match ev.unwrap() {
            Event::Frame { time, frame } => {
                let name = format!("{}.png", ns(time));
                datasets::image::write_png(&mav0.join("cam0/data").join(&name), &frame).unwrap();
                writeln!(cams, "{},{name}", ns(time)).unwrap();
            }
            Event::Imu(s) => {
                let (a, g) = (s.accel(), s.gyro());
                let t = ns(ext.imu_time_to_camera(s.time));
                writeln!(
                    imu,
                    "{t},{},{},{},{},{},{}",
                    g[0], g[1], g[2], a[0], a[1], a[2]
                )
                .unwrap();
            }
            Event::Pose { .. } => {}
        }
    }
    std::fs::write(mav0.join("cam0/data.csv"), cams).unwrap();
    std::fs::write(mav0.join("imu0/data.csv"), imu).unwrap();
    let p = cam.model.intrinsics();
    let t_bs = ext.t_cam_imu.inverse().to_matrix();
    let flat: Vec<String> = t_bs.iter().flatten().map(|v| format!("{v:.12}")).collect();
    let coeffs: Vec<String> = cam
        .model
        .distortion()
        .coeffs()
        .iter()
        .map(|v| v.to_string())
        .collect();
    let yaml = format!(
        "sensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n  data: [{}]\nrate_hz: 10\n\
         resolution: [{}, {}]\ncamera_model: pinhole\nintrinsics: [{}, {}, {}, {}] #fu, fv, cu, cv\n\
         distortion_model: radial-tangential\ndistortion_coefficients: [{}]\n",
        flat.join(", "),
        p.width,
        p.height,
        p.fx,
        p.fy,
        p.cx,
        p.cy,
        coeffs.join(", ")
    );
    std::fs::write(mav0.join("cam0/sensor.yaml"), yaml).unwrap();
    let gt = dir.join("gt.tum");
    let gt = gt.to_str().unwrap();
    let (euroc, _) = run(&mav0, &["--gt", gt], "euroc.tum");
    let calib = dir.join("camchain-imucam.yaml");
    let (bag, _) = run(
        &dir.join("ros1.bag"),
        &["--gt", gt, "--calib", calib.to_str().unwrap()],
        "bag.tum",
    );
    let (a, b) = (t_rmse(&euroc), t_rmse(&bag));
    // PNG frames are the bag's raw ones: the same pixels; the stamps are rounded to ns.
    assert!(
        (a - b).abs() < 0.05 * b,
        "EuRoC folder {a} m against the bag's {b} m"
    );
    assert!(euroc["pairs"].as_u64().unwrap() >= 38, "{euroc}");
}
