//! The whole chain as a user runs it: `ulvio synth` renders a drive through another camera
//! (640 x 480, radtan lens), an IMU mounted at an angle at 200 Hz with its stamps 5 ms
//! late, as a ROS 2 and a ROS 1 bag with its Kalibr calibration; `ulvio run --calib` on the
//! bag lands close to the same drive run in the training camera (an independent path: the
//! world rendered straight into the network's camera, the IMU straight in its body frame),
//! and without the calibration, or with the IMU's rotation left out of it, far from it. And
//! the same through bags written by the Python `rosbags` package
//! (`scripts/bag_from_folder.py`), where a Python with rosbags and OpenCV is found.

mod common;

use datasets::tum::read_tum;
use std::path::{Path, PathBuf};
use std::process::Command;

fn project() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `ulvio` run from the project's root.
fn ulvio(args: &[&str]) -> (i32, String, String) {
    common::ulvio_in(&project(), args)
}

fn ok(args: &[&str]) -> String {
    let (code, out, err) = ulvio(args);
    assert_eq!(code, 0, "ulvio {}: {err}", args.join(" "));
    out
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-cli-rig-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const FRAMES: &str = "40";

/// The rig: the acceptance camera (640 x 480, fx 440, radtan) and IMU.
fn rig_args<'a>(root: &'a Path, out: &'a Path, format: &'a str) -> Vec<&'a str> {
    vec![
        "--threads",
        "2",
        "synth",
        "--drive",
        "kitti:07",
        "--kitti-root",
        s(root),
        "--frames",
        FRAMES,
        "--camera",
        "pinhole:640,480,440,440,320,240",
        "--distortion",
        "radtan:-0.28,0.07,2e-4,-1e-4",
        "--imu-rate",
        "200",
        "--imu-rotation",
        "20,-35,60",
        "--time-offset",
        "0.005",
        "--format",
        format,
        "--out",
        s(out),
    ]
}

/// `ulvio run --json` on a recording; the printed line.
fn run_bag(bag: &Path, calib: Option<&Path>, gt: Option<&Path>, est: &Path) -> String {
    let mut a = vec!["--threads", "2", "run", "--data", s(bag)];
    if let Some(c) = calib {
        a.extend(["--calib", s(c)]);
    }
    if let Some(g) = gt {
        a.extend(["--gt", s(g)]);
    }
    a.extend(["--format", "tum", "--out", s(est), "--json"]);
    ok(&a)
}

/// The largest distance between the positions of two trajectories of as many poses, each
/// re-based on its first.
fn apart(a: &Path, b: &Path) -> f64 {
    let (a, b) = (read_tum(a).unwrap().poses, read_tum(b).unwrap().poses);
    assert_eq!(a.len(), b.len());
    let (a0, b0) = (a[0].inverse(), b[0].inverse());
    a.iter()
        .zip(&b)
        .map(|(p, q)| {
            let (p, q) = (a0.compose(p).t, b0.compose(q).t);
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

/// The length of the path of a TUM file, metres.
fn path_length(p: &Path) -> f64 {
    read_tum(p)
        .unwrap()
        .poses
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0].t, w[1].t);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .sum()
}

/// The number after `"key": ` in the `"fused"` part of a run's JSON line.
fn fused(json: &str, key: &str) -> f64 {
    let f = &json[json.find("\"fused\"").expect("fused")..];
    let v = &f[f.find(&format!("\"{key}\": ")).expect(key) + key.len() + 4..];
    v[..v.find([',', '}']).unwrap()].trim().parse().unwrap()
}

/// The calibration with T_cam_imu's rotation the identity (the mounting left out).
fn without_rotation(calib: &Path, out: &Path) {
    let mut chain = datasets::kalibr::CamChain::read(calib).unwrap();
    let ext = chain.cameras[0].extrinsics.as_mut().unwrap();
    ext.t_cam_imu.r = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    chain.write(out).unwrap();
}

#[test]
fn bags_of_another_rig_run_with_their_calibration_like_the_training_camera() {
    let Some(root) = test_support::shared("data/kitti") else {
        return;
    };
    let dir = tmp("chain");
    let train = dir.join("train.tum");
    let line = ok(&[
        "--threads",
        "2",
        "run",
        "--data",
        s(&root),
        "--seq",
        "07",
        "--world",
        "street",
        "--frames",
        &format!("0..{FRAMES}"),
        "--format",
        "tum",
        "--out",
        s(&train),
        "--json",
    ]);
    let train_ate = fused(&line, "ate");
    let gt = read_tum(&train).unwrap();
    assert_eq!(gt.poses.len(), 40);
    for (format, bag) in [("mcap", "ros2"), ("rosbag", "ros1.bag")] {
        let out = dir.join(format);
        let said = ok(&rig_args(&root, &out, format));
        assert!(said.contains("40 frames of 640 x 480"), "{said}");
        let (bag, calib, gt) = (
            out.join(bag),
            out.join("camchain-imucam.yaml"),
            out.join("gt.tum"),
        );
        let est = dir.join(format!("{format}-calib.tum"));
        let with = run_bag(&bag, Some(&calib), Some(&gt), &est);
        assert!(with.contains("\"pairs\": 39"), "{with}");
        let raw = dir.join(format!("{format}-raw.tum"));
        let without = run_bag(&bag, None, Some(&gt), &raw);
        let norot = out.join("camchain-norot.yaml");
        without_rotation(&calib, &norot);
        let nr = dir.join(format!("{format}-norot.tum"));
        let norotation = run_bag(&bag, Some(&norot), Some(&gt), &nr);
        let (d_with, d_without, d_norot) =
            (apart(&est, &train), apart(&raw, &train), apart(&nr, &train));
        println!(
            "{format}: {d_with:.3} m from the training camera's run with --calib, \
             {d_without:.3} m without, {d_norot:.3} m with the rotation left out; ATE {} \
             against {train_ate} in the training camera, {} without, {} rotation left out",
            fused(&with, "ate"),
            fused(&without, "ate"),
            fused(&norotation, "ate")
        );
        // About 9.5 m of driving (KITTI 07 starts slowly): within 5 % of it from the
        // training camera's run (about 2 %: the frames differ by the lens's resampling and
        // the rectification), and a calibration left out puts it ten times further.
        let length = path_length(&gt);
        assert!(length > 9.0, "{length}");
        assert!(d_with < 0.05 * length, "{format}: {d_with}");
        assert!(
            d_without > 10.0 * d_with && d_norot > 10.0 * d_with,
            "{format}"
        );
        assert!(
            (fused(&with, "ate") - train_ate).abs() < 0.2,
            "{format}: {with}"
        );
        assert!(
            fused(&without, "ate") > 3.0 * fused(&with, "ate"),
            "{format}"
        );
        assert!(
            fused(&norotation, "ate") > 3.0 * fused(&with, "ate"),
            "{format}"
        );
    }
}

/// A Python with rosbags and OpenCV: `$ULVIO_ROSBAGS_PYTHON`, or the venv the script's
/// docstring makes (`/tmp/rosbags`).
fn rosbags_python() -> Option<PathBuf> {
    let p = std::env::var_os("ULVIO_ROSBAGS_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/rosbags/bin/python"));
    let works = Command::new(&p)
        .args(["-c", "import rosbags, cv2"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !works {
        println!(
            "skipping: no Python with rosbags and OpenCV at {} (set ULVIO_ROSBAGS_PYTHON)",
            p.display()
        );
    }
    works.then_some(p)
}

/// The rig folder turned into bags by the Python rosbags package (PNG CompressedImage in the
/// ROS 2 bag, raw bgr8 in the ROS 1 bag, the ground truth as a PoseStamped topic) runs to
/// the very same numbers as this project's own MCAP writer's bag of the same rig: the frames
/// and samples are the same, only the writer differs.
#[test]
fn bags_written_by_rosbags_run_as_our_own() {
    let (Some(root), Some(py)) = (test_support::shared("data/kitti"), rosbags_python()) else {
        return;
    };
    let dir = tmp("rosbags");
    let folder = dir.join("folder");
    ok(&rig_args(&root, &folder, "kitti"));
    let ours = dir.join("ours");
    ok(&rig_args(&root, &ours, "mcap"));
    let bags = dir.join("bags");
    let script = project().join("scripts/bag_from_folder.py");
    let o = Command::new(&py)
        .args([s(&script), s(&folder), s(&bags), "--ros2-images", "png"])
        .args(["--gt-topic", "/cam0/pose"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let calib = bags.join("camchain-imucam.yaml");
    let want = run_bag(
        &ours.join("ros2"),
        Some(&calib),
        None,
        &dir.join("ours.tum"),
    );
    for bag in [bags.join("ros2"), bags.join("ros1.bag")] {
        // The ground truth from the bag's own PoseStamped topic.
        let got = run_bag(&bag, Some(&calib), None, &dir.join("theirs.tum"));
        assert!(got.contains("\"paired_with_gt\": 40"), "{got}");
        let part =
            |j: &str| j[j.find("\"fused\"").unwrap()..j.find("\"skipped\"").unwrap()].to_string();
        assert_eq!(part(&got), part(&want), "{}", bag.display());
    }
}

#[test]
fn synth_help_and_bad_rig_flags() {
    let (code, help, _) = ulvio(&["synth", "--help"]);
    assert_eq!(code, 0);
    for flag in [
        "--camera",
        "--distortion",
        "--imu-rate",
        "--imu-rotation",
        "--time-offset",
        "--frame-rate",
        "--format",
        "--image-codec",
        "real 100 Hz KITTI IMU",
        "linear interpolation",
        "timeshift_cam_imu",
    ] {
        assert!(help.contains(flag), "{flag}: {help}");
    }
    let out = tmp("bad");
    let o = s(&out);
    for (args, word) in [
        (
            vec!["--camera", "pinhole:64,48,50,50,32,24", "--size", "64x128"],
            "--size",
        ),
        (vec!["--distortion", "radtan:1,2"], "distortion"),
        (vec!["--camera", "pinhole:64,48"], "camera"),
        (vec!["--imu-rotation", "20,-35"], "IMU rotation"),
        (vec!["--format", "euroc"], "format"),
        (
            vec!["--image-codec", "webp", "--format", "mcap"],
            "image codec",
        ),
        (vec!["--imu-rate", "0"], "IMU rate"),
        (vec!["--time-offset", "-3"], "time offset"),
    ] {
        let mut a = vec![
            "synth",
            "--drive",
            "procedural:1",
            "--frames",
            "3",
            "--out",
            o,
        ];
        a.extend(&args);
        let (code, _, err) = ulvio(&a);
        assert_eq!(code, 1, "{args:?}: {err}");
        assert!(err.contains(word), "{args:?}: {err}");
    }
}
