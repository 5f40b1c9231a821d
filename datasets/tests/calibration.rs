//! Calibration end to end, against answers made elsewhere: the shared street07-40
//! recording's Kalibr files (read in place), OpenCV's projections and undistortions
//! (`data/make_camera_fixture.py`), the recording's IMU as the Python `rosbags` package reads
//! it (`data/make_street07_imu_fixture.py`) against the KITTI 07 IMU it was made from, and
//! remaps of scenes rendered through distorted cameras.

use datasets::kalibr::{CamChain, KalibrCamera, KalibrImu, MAX_FILE_BYTES};
use datasets::DataError;
use std::path::{Path, PathBuf};
use test_support::shared;
use vio_data::camera::{CameraModel, Distortion, Pinhole, Rectifier};
use vio_data::extrinsics::{Extrinsics, R_BODY_CAM};
use vio_data::pose::{mat_mul, rot_from_euler, Pose};
use vio_data::{Frame, ImuSample};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-calib-it-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

const RECORDING: &str = "data/recordings/street07-40";

// ---------------------------------------------------------------------------------------
// Kalibr files.

#[test]
fn the_shared_camchain_reads_as_written() {
    let Some(dir) = shared(RECORDING) else { return };
    let chain = CamChain::read(&dir.join("camchain-imucam.yaml")).unwrap();
    assert_eq!(chain.cameras.len(), 1);
    let c = chain.camera("cam0").unwrap();
    let k = c.model.intrinsics();
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (296.6, 296.6, 258.7, 125.4));
    assert_eq!((k.width, k.height), (512, 256));
    assert_eq!(
        *c.model.distortion(),
        Distortion::Radtan {
            k1: -0.24,
            k2: 0.055,
            p1: 0.0004,
            p2: -0.0003
        }
    );
    assert_eq!(c.rostopic.as_deref(), Some("/cam0/image_raw"));
    assert!(c.cam_overlaps.is_empty() && c.t_cn_cnm1.is_none());
    let e = c.extrinsics.unwrap();
    assert_eq!(e.timeshift_cam_imu, 0.005);
    assert_eq!(
        e.t_cam_imu.r[0],
        [0.836516303738, 0.482962913145, -0.258819045103]
    );
    assert_eq!(e.t_cam_imu.r[2], [-0.5, 0.866025403784, 0.0]);
    assert_eq!(e.t_cam_imu.t, [0.03, -0.01, -0.05]);

    let imu = KalibrImu::read(&dir.join("imu.yaml")).unwrap();
    assert_eq!(imu.rostopic.as_deref(), Some("/imu0"));
    assert_eq!(imu.update_rate, 200.0);
    assert_eq!(imu.accelerometer_noise_density, Some(0.002));
    assert_eq!(imu.accelerometer_random_walk, Some(0.0003));
    assert_eq!(imu.gyroscope_noise_density, Some(0.00017));
    assert_eq!(imu.gyroscope_random_walk, Some(2.0e-05));
}

#[test]
fn kalibr_files_round_trip() {
    let d = tmp("roundtrip");
    let model = CameraModel::new(
        Pinhole {
            fx: 461.629,
            fy: 460.152,
            cx: 362.680,
            cy: 246.049,
            width: 752,
            height: 480,
        },
        Distortion::Equidistant {
            k1: -0.01316,
            k2: 0.05008,
            k3: -0.04506,
            k4: 0.01241,
        },
    )
    .unwrap();
    let e = Extrinsics::new(
        Pose {
            r: rot_from_euler([0.1, -0.2, 0.3]),
            t: [0.07, -0.018, 0.004],
        },
        -8.121e-05,
    )
    .unwrap();
    let mut chain = CamChain::single(model, Some(e), Some("/cam0/image_raw"));
    chain.cameras[0].cam_overlaps = vec![1];
    chain.cameras.push(KalibrCamera {
        name: "cam1".into(),
        model: CameraModel::undistorted(Pinhole::KITTI_P2).unwrap(),
        extrinsics: None,
        t_cn_cnm1: Some(Pose {
            r: rot_from_euler([0.001, 0.002, -0.003]),
            t: [-0.11, 0.0004, 1e-7],
        }),
        rostopic: Some("cam one: \"left\"".into()),
        cam_overlaps: vec![0],
    });
    let p = d.join("camchain-imucam.yaml");
    chain.write(&p).unwrap();
    assert_eq!(CamChain::read(&p).unwrap(), chain);
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains("timeshift_cam_imu: -8.121e-5\n"), "{text}");
    assert!(text.contains("distortion_model: none\n") && text.contains("distortion_coeffs: []"));

    let mut imu = KalibrImu::new(400.0, Some("/imu0"));
    let ip = d.join("imu.yaml");
    imu.write(&ip).unwrap();
    assert_eq!(KalibrImu::read(&ip).unwrap(), imu);
    imu.gyroscope_random_walk = Some(2e-5);
    imu.accelerometer_noise_density = Some(0.0028);
    imu.write(&ip).unwrap();
    assert_eq!(KalibrImu::read(&ip).unwrap(), imu);
    // The shared files read, written and read again give the same.
    if let Some(dir) = shared(RECORDING) {
        let c = CamChain::read(&dir.join("camchain-imucam.yaml")).unwrap();
        assert_eq!(CamChain::parse(&c.to_yaml().unwrap(), &p).unwrap(), c);
        let i = KalibrImu::read(&dir.join("imu.yaml")).unwrap();
        assert_eq!(KalibrImu::parse(&i.to_yaml().unwrap(), &ip).unwrap(), i);
    }
    // Nothing Kalibr cannot write.
    let mut bad = chain.clone();
    bad.cameras[0].name = "left".into();
    assert!(bad.to_yaml().is_err());
    let mut bad = chain;
    bad.cameras[0].rostopic = Some("a\u{7}b".into());
    assert!(bad.to_yaml().is_err());
}

const GOOD: &str = "cam0:
  camera_model: pinhole
  intrinsics: [300.0, 300.0, 320.0, 240.0]
  distortion_model: radtan
  distortion_coeffs: [-0.1, 0.01, 0.0, 0.0]
  resolution: [640, 480]
";

/// The message of a parse error, which must name the file.
fn parse_err(text: &str) -> String {
    let path = Path::new("/calib/camchain.yaml");
    match CamChain::parse(text, path) {
        Ok(c) => panic!("parsed {c:?} from {text}"),
        Err(e @ DataError::Parse { .. }) => {
            let s = e.to_string();
            assert!(s.starts_with("/calib/camchain.yaml"), "{s}");
            s
        }
        Err(e) => panic!("not a parse error: {e}"),
    }
}

#[test]
fn malformed_camchains_name_the_file_and_key() {
    let p = Path::new("c.yaml");
    let c = CamChain::parse(GOOD, p).unwrap();
    assert!(c.cameras[0].extrinsics.is_none());
    let cases: [(String, &str); 18] = [
        (
            format!("{GOOD}{}", GOOD.replace("cam0", "cam00")),
            "`cam00`: a second camera 0",
        ),
        (
            GOOD.replace("  intrinsics: [300.0, 300.0, 320.0, 240.0]\n", ""),
            "cam0.intrinsics: missing",
        ),
        (
            GOOD.replace("320.0, 240.0]", "320.0]"),
            "cam0.intrinsics: expected 4 numbers, found 3",
        ),
        (
            GOOD.replace("300.0, 320.0", "x, 320.0"),
            "cam0.intrinsics[1]: expected a number",
        ),
        (
            GOOD.replace("300.0, 320.0", ".nan, 320.0"),
            "non-finite float",
        ),
        (
            GOOD.replace("[640, 480]", "[640, 0]"),
            "cam0.resolution[1]: expected an integer in 1..=16384",
        ),
        (
            GOOD.replace("[640, 480]", "[640.5, 480]"),
            "cam0.resolution[0]",
        ),
        (
            GOOD.replace("[640, 480]", "[640]"),
            "cam0.resolution: expected [width, height]",
        ),
        (
            GOOD.replace("pinhole", "omni"),
            "cam0.camera_model: `omni` is not supported",
        ),
        (
            GOOD.replace("model: radtan", "model: fov"),
            "cam0.distortion_model: `fov` is not supported",
        ),
        (
            GOOD.replace(", 0.0, 0.0]", "]"),
            "cam0.distortion_coeffs: `radtan` needs 4 coefficients, found 2",
        ),
        (
            GOOD.replace("300.0, 300.0", "-300.0, 300.0"),
            "cam0: pinhole camera",
        ),
        (
            format!("{GOOD}  timeshift_cam_imu: 0.1\n"),
            "cam0.timeshift_cam_imu: given without T_cam_imu",
        ),
        (
            format!("{GOOD}  T_cam_imu: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]\n"),
            "cam0.T_cam_imu: expected 4 rows, found 3",
        ),
        (
            format!(
                "{GOOD}  T_cam_imu: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]\n"
            ),
            "cam0.T_cam_imu: T_cam_imu's rotation is not a rotation",
        ),
        (
            format!(
                "{GOOD}  T_cam_imu: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]\n"
            ),
            "the last row is",
        ),
        (format!("{GOOD}imu0: {{}}\n"), "unexpected key `imu0`"),
        (
            "cam0: [1, 2]\n".into(),
            "cam0: expected a mapping, found a list",
        ),
    ];
    for (text, want) in cases {
        let msg = parse_err(&text);
        assert!(msg.contains(want), "{msg:?} lacks {want:?}");
    }
    // Broken YAML gives the line.
    let msg = parse_err("cam0:\n  camera_model: pinhole\n  intrinsics: [1, 2\n");
    assert!(msg.contains("not valid YAML"), "{msg}");
    let msg = parse_err(&format!("{GOOD}  camera_model: pinhole\n"));
    assert!(msg.contains("duplicate"), "{msg}");
    assert!(parse_err("").contains("no camera"));
    assert!(parse_err("- 1\n- 2\n").contains("expected a mapping at the top"));
    // An alias bomb is refused by the parser's budget, quickly.
    let mut bomb = String::from("a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n");
    for (i, c) in ('b'..='j').enumerate() {
        let prev = (b'a' + i as u8) as char;
        bomb += &format!("{c}: &{c} [{}]\n", vec![format!("*{prev}"); 10].join(", "));
    }
    let t = std::time::Instant::now();
    parse_err(&bomb);
    assert!(t.elapsed().as_secs() < 5);
    // Deep nesting.
    parse_err(&format!(
        "cam0: {}{}",
        "[".repeat(100_000),
        "]".repeat(100_000)
    ));
}

#[test]
fn bad_files_are_errors_not_panics() {
    let d = tmp("bad");
    let big = d.join("big.yaml");
    std::fs::write(&big, vec![b'#'; MAX_FILE_BYTES as usize + 1]).unwrap();
    assert!(matches!(CamChain::read(&big), Err(DataError::Parse { .. })));
    let bin = d.join("bin.yaml");
    std::fs::write(&bin, [0xff, 0xfe, 0, 1, 2]).unwrap();
    let e = CamChain::read(&bin).unwrap_err().to_string();
    assert!(e.contains("bin.yaml"), "{e}");
    assert!(matches!(
        CamChain::read(&d.join("missing.yaml")),
        Err(DataError::Io { .. })
    ));
    // Every prefix and many byte flips of a good file: an error or a chain, never a panic.
    let text = format!("{GOOD}  T_cam_imu:\n  - [1, 0, 0, 0.1]\n  - [0, 1, 0, 0]\n  - [0, 0, 1, 0]\n  - [0, 0, 0, 1]\n  timeshift_cam_imu: 0.005\n");
    let p = Path::new("x.yaml");
    for n in 0..text.len() {
        let _ = CamChain::parse(&text[..n], p);
    }
    let bytes = text.as_bytes();
    for i in 0..bytes.len() {
        for b in [
            b'[', b']', b':', b'-', b'&', b'*', b'\n', b' ', b'9', b'"', b'!',
        ] {
            let mut m = bytes.to_vec();
            m[i] = b;
            if let Ok(s) = std::str::from_utf8(&m) {
                let _ = CamChain::parse(s, p);
                let _ = KalibrImu::parse(s, p);
            }
        }
    }
}

#[test]
fn imu_files() {
    let p = Path::new("imu.yaml");
    let flat = "rostopic: /imu0\nupdate_rate: 200.0\naccelerometer_noise_density: 0.01\n";
    let i = KalibrImu::parse(flat, p).unwrap();
    assert_eq!(i.update_rate, 200.0);
    assert_eq!(i.accelerometer_noise_density, Some(0.01));
    assert_eq!(i.gyroscope_noise_density, None);
    let keyed = "imu1:\n  update_rate: 100\nimu0:\n  update_rate: 400\n  rostopic: /x\n";
    assert_eq!(KalibrImu::parse(keyed, p).unwrap().update_rate, 400.0);
    for (text, want) in [
        ("rostopic: /imu0\n", "update_rate: missing"),
        ("update_rate: -5\n", "update_rate: -5 Hz is outside"),
        ("update_rate: 1e9\n", "is outside"),
        (
            "update_rate: 100\ngyroscope_noise_density: -1\n",
            "gyroscope_noise_density: -1 is negative",
        ),
        (
            "imu0:\n  update_rate: fast\n",
            "imu0.update_rate: expected a number, found a string",
        ),
        ("imu0: 3\n", "imu0: expected a mapping"),
        ("foo: 1\n", "no update_rate"),
    ] {
        let e = KalibrImu::parse(text, p).unwrap_err().to_string();
        assert!(
            e.starts_with("imu.yaml") && e.contains(want),
            "{e:?} lacks {want:?}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// The camera model against OpenCV.

struct Fixture {
    models: Vec<(String, CameraModel)>,
    project: Vec<(String, [f64; 3], [f64; 2])>,
    unproject: Vec<(String, [f64; 2], [f64; 2])>,
    unseen: Vec<(String, [f64; 2])>,
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(data("camera_fixture.txt")).unwrap();
    let mut f = Fixture {
        models: Vec::new(),
        project: Vec::new(),
        unproject: Vec::new(),
        unseen: Vec::new(),
    };
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let w: Vec<&str> = line.split_whitespace().collect();
        let n = |i: usize| -> f64 { w[i].parse().unwrap() };
        let name = w[1].to_owned();
        match w[0] {
            "model" => {
                let k = Pinhole {
                    fx: n(2),
                    fy: n(3),
                    cx: n(4),
                    cy: n(5),
                    width: w[6].parse().unwrap(),
                    height: w[7].parse().unwrap(),
                };
                let d = match w[8] {
                    "radtan" => Distortion::Radtan {
                        k1: n(9),
                        k2: n(10),
                        p1: n(11),
                        p2: n(12),
                    },
                    "equidistant" => Distortion::Equidistant {
                        k1: n(9),
                        k2: n(10),
                        k3: n(11),
                        k4: n(12),
                    },
                    other => panic!("model {other}"),
                };
                f.models.push((name, CameraModel::new(k, d).unwrap()));
            }
            "project" => f.project.push((name, [n(2), n(3), n(4)], [n(5), n(6)])),
            "unproject" => f.unproject.push((name, [n(2), n(3)], [n(4), n(5)])),
            "unseen" => f.unseen.push((name, [n(2), n(3)])),
            other => panic!("line {other}"),
        }
    }
    f
}

#[test]
fn projection_and_undistortion_match_opencv() {
    let f = fixture();
    assert_eq!(f.models.len(), 4);
    let model = |name: &str| f.models.iter().find(|(n, _)| n == name).unwrap().1;
    let (mut worst_p, mut worst_u) = (0.0f64, 0.0f64);
    for (name, p, want) in &f.project {
        let uv = model(name).project(p).unwrap();
        worst_p = worst_p.max((uv[0] - want[0]).abs().max((uv[1] - want[1]).abs()));
    }
    for (name, uv, want) in &f.unproject {
        let m = model(name);
        let r = m.unproject(*uv).unwrap_or_else(|| panic!("{name} {uv:?}"));
        // In pixels: normalised coordinates times the focal length.
        let k = m.intrinsics();
        let e = ((r[0] - want[0]) * k.fx)
            .abs()
            .max(((r[1] - want[1]) * k.fy).abs());
        worst_u = worst_u.max(e);
        // And back.
        let back = m.project(&r).unwrap();
        assert!((back[0] - uv[0]).abs() < 1e-9 && (back[1] - uv[1]).abs() < 1e-9);
    }
    println!("against OpenCV: projection {worst_p:.2e} px, undistortion {worst_u:.2e} px");
    assert!(worst_p < 1e-6 && worst_u < 1e-6, "{worst_p} {worst_u}");
    assert!(f.project.len() >= 120 && f.unproject.len() >= 150);
    // A fisheye's corners beyond 90 degrees see nothing in front of the camera.
    assert!(!f.unseen.is_empty());
    for (name, uv) in &f.unseen {
        assert!(model(name).unproject(*uv).is_none(), "{name} {uv:?}");
    }
}

// ---------------------------------------------------------------------------------------
// The remap.

/// A checkerboard of 0.05 in normalised coordinates (about 3 degrees a square), a function
/// of the viewing direction only, so any camera renders it exactly: 40 or 220.
fn board(ray: [f64; 3]) -> u8 {
    let (a, b) = (ray[0] / ray[2], ray[1] / ray[2]);
    if ((a / 0.05).floor() as i64 + (b / 0.05).floor() as i64).rem_euclid(2) == 0 {
        40
    } else {
        220
    }
}

/// Renders the board through `m` (0 where the camera sees nothing), grey.
fn render(m: &CameraModel) -> Vec<u8> {
    let mut out = Vec::with_capacity(m.width() * m.height());
    for j in 0..m.height() {
        for i in 0..m.width() {
            out.push(m.unproject([i as f64, j as f64]).map_or(0, board));
        }
    }
    out
}

/// The fraction of the pixels of `got` that differ by more than 2 grey levels from the board
/// rendered by `net`, over all pixels and over those at least `margin` pixels from an edge
/// of the board (looking past the image's border too), where interpolation cannot blend two
/// squares.
fn mismatch(got: &[u8], net: &CameraModel, margin: i64) -> (f64, f64) {
    let want = render(net);
    let w = net.width();
    let at = |i: i64, j: i64| board(net.unproject([i as f64, j as f64]).unwrap());
    let (mut all, mut inner, mut n_inner) = (0, 0, 0);
    for (k, (g, v)) in got.iter().zip(&want).enumerate() {
        let (i, j) = ((k % w) as i64, (k / w) as i64);
        let bad = (*g as i32 - *v as i32).abs() > 2;
        all += bad as usize;
        let interior =
            (-margin..=margin).all(|dy| (-margin..=margin).all(|dx| at(i + dx, j + dy) == *v));
        if interior {
            n_inner += 1;
            inner += bad as usize;
        }
    }
    (
        all as f64 / want.len() as f64,
        inner as f64 / n_inner.max(1) as f64,
    )
}

#[test]
fn a_distorted_board_rectifies_to_the_board_seen_by_the_network() {
    let Some(dir) = shared(RECORDING) else { return };
    let chain = CamChain::read(&dir.join("camchain-imucam.yaml")).unwrap();
    let src = chain.cameras[0].model;
    let net = CameraModel::network(512, 256).unwrap();
    let r = Rectifier::new(&src, &net).unwrap();
    let img = render(&src);
    let f = Frame::grey8(512, 256, &img).unwrap();
    let mut buf = Vec::new();
    let out = r.rectify(&f, &mut buf).unwrap();
    // Away from the squares' edges (3 network pixels: up to 2.7 of them make one source
    // pixel in the distorted corners, vertically) every pixel is right; on the edges the
    // bilinear blend of two squares differs, some 15 % of the image.
    let (all, inner) = mismatch(out.data(), &net, 3);
    println!(
        "coverage {:.4}, mismatch {all:.4}, away from edges {inner:.5}",
        r.coverage()
    );
    assert_eq!(inner, 0.0);
    assert!(all < 0.2, "{all}");
    // Ignoring the lens gives a clearly different picture: the test sees the distortion.
    let no_lens = CameraModel::undistorted(*src.intrinsics()).unwrap();
    let wrong = Rectifier::new(&no_lens, &net).unwrap();
    let out = wrong.rectify(&f, &mut buf).unwrap();
    let (_, wrong_inner) = mismatch(out.data(), &net, 3);
    assert!(wrong_inner > 0.2, "{wrong_inner}");
}

#[test]
fn coverage_of_narrower_and_wider_cameras() {
    let net = CameraModel::network(512, 256).unwrap();
    let k = *net.intrinsics();
    // A 640 x 480 camera with a longer lens sees only the middle of the network's view.
    let narrow = CameraModel::new(
        Pinhole {
            fx: 700.0,
            fy: 700.0,
            cx: 319.5,
            cy: 239.5,
            width: 640,
            height: 480,
        },
        Distortion::Radtan {
            k1: -0.1,
            k2: 0.01,
            p1: 0.0,
            p2: 0.0,
        },
    )
    .unwrap();
    let r = Rectifier::new(&narrow, &net).unwrap();
    // Undistorted it would cover (640 / 700 * k.fx / 512) across, 1 down: distortion
    // widens it a little.
    let pinhole_share =
        (640.0 / 700.0 * k.fx / 512.0).min(1.0) * (480.0 / 700.0 * k.fy / 256.0).min(1.0);
    assert!(
        r.coverage() < 1.0 && r.coverage() > 0.5 * pinhole_share,
        "{}",
        r.coverage()
    );
    assert!(!r.sees(0, 128) && r.sees(256, 128));
    // A fisheye sees all of it.
    let wide = CameraModel::new(
        Pinhole {
            fx: 190.0,
            fy: 190.0,
            cx: 255.5,
            cy: 255.5,
            width: 512,
            height: 512,
        },
        Distortion::Equidistant {
            k1: 0.0035,
            k2: 0.0007,
            k3: -0.002,
            k4: 0.0002,
        },
    )
    .unwrap();
    assert_eq!(Rectifier::new(&wide, &net).unwrap().coverage(), 1.0);
    // And the rectified fisheye frame is the board the network would see, RGB too.
    let g = render(&wide);
    let rgb: Vec<u8> = g.iter().flat_map(|&v| [v, v / 2, 255 - v]).collect();
    let f = Frame::rgb8(512, 512, &rgb).unwrap();
    let r = Rectifier::new(&wide, &net).unwrap();
    let mut buf = Vec::new();
    let out = r.rectify(&f, &mut buf).unwrap();
    let red: Vec<u8> = out.data().chunks(3).map(|p| p[0]).collect();
    let blue_ok = out
        .data()
        .chunks(3)
        .all(|p| (p[0] as i32 + p[2] as i32 - 255).abs() <= 1);
    assert!(blue_ok);
    // The fisheye has far less resolution than the network's camera (190 px a radian at
    // the centre against 297, and 520 at the view's sides, where the pinhole stretches), so
    // its edges blur over more network pixels.
    let (_, inner) = mismatch(&red, &net, 6);
    assert_eq!(inner, 0.0);
}

// ---------------------------------------------------------------------------------------
// IMU samples into the body frame.

/// A `T_cam_imu` by hand: IMU axes x = camera z (forward), y = -camera x (left),
/// z = -camera y (up), then the IMU yawed by 90 degrees on the vehicle (its x along the
/// body's y).
#[test]
fn a_hand_computed_mounting() {
    // Body vectors of the IMU axes: x_I = y_B, y_I = -x_B, z_I = z_B.
    let r_body_imu = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    // C_R_I = B_R_C^T B_R_I; its columns are the IMU axes in camera coordinates:
    // x_I = y_B = -x_C, y_I = -x_B = -z_C, z_I = z_B = -y_C.
    let c_r_i = [[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]];
    let e = Extrinsics::new(
        Pose {
            r: c_r_i,
            t: [0.1, 0.2, 0.3],
        },
        0.002,
    )
    .unwrap();
    assert_eq!(e.r_body_imu(), r_body_imu);
    assert_eq!(mat_mul(&R_BODY_CAM, &c_r_i), r_body_imu);
    // Turning left at 0.5 rad/s while braking at 3 m/s^2 on level ground: the IMU reads
    // the yaw on its z, the braking (-3 along body x = -3 x (-y_I)) as +3 on its y.
    let s = ImuSample::new(100.002, [0.0, 3.0, 9.81, 0.0, 0.0, 0.5]);
    let b = e.to_body(&s);
    assert_eq!(b.values, [-3.0, 0.0, 9.81, 0.0, 0.0, 0.5]);
    assert!((b.time - 100.0).abs() < 1e-12);
}

/// Stamp seconds and nanoseconds as seconds.
fn stamp(sec: &str, nsec: &str) -> f64 {
    sec.parse::<f64>().unwrap() + nsec.parse::<f64>().unwrap() * 1e-9
}

#[test]
fn the_recordings_imu_rotates_back_to_the_kitti_imu_it_was_made_from() {
    let (Some(dir), Some(kitti)) = (shared(RECORDING), shared("data/kitti/imus/07.mat")) else {
        return;
    };
    let chain = CamChain::read(&dir.join("camchain-imucam.yaml")).unwrap();
    let e = chain.cameras[0].extrinsics.unwrap();
    let text = std::fs::read_to_string(data("street07_imu_head.txt")).unwrap();
    let (mut images, mut imu) = (Vec::new(), Vec::new());
    for l in text.lines().filter(|l| !l.starts_with('#')) {
        let w: Vec<&str> = l.split_whitespace().collect();
        let t = stamp(w[1], w[2]);
        match w[0] {
            "image" => images.push(t),
            "imu" => {
                let v: Vec<f32> = w[3..9].iter().map(|x| x.parse().unwrap()).collect();
                imu.push(ImuSample::new(t, v.try_into().unwrap()));
            }
            _ => panic!("{l}"),
        }
    }
    assert_eq!((images.len(), imu.len()), (3, 41));
    // The IMU was KITTI 07's in the body frame (10 samples a frame interval) resampled to
    // twice the rate: sample 2k is KITTI's row k.
    let rows = datasets::kitti::read_imu_mat(&kitti).unwrap();
    let mut worst = 0.0f64;
    for (k, row) in rows.iter().take(21).enumerate() {
        let b = e.to_body(&imu[2 * k]);
        for (g, w) in b.values.iter().zip(row) {
            worst = worst.max((*g as f64 - w).abs());
        }
    }
    println!("body-frame samples against KITTI 07: {worst:.2e}");
    assert!(worst < 2e-5, "{worst}");
    // Without the mounting (the samples as if already in the body frame) they are far off.
    let raw = (imu[0].values[0] as f64 - rows[0][0]).abs();
    assert!(raw > 1.0, "{raw}");
    // The 5 ms shift puts sample 0 on frame 0 and sample 20 on frame 1 of the camera clock.
    for (i, s) in [(0, 0), (1, 20), (2, 40)] {
        let t = e.to_body(&imu[s]).time;
        assert!(
            (t - images[i]).abs() < 1e-6,
            "frame {i}: {t} vs {}",
            images[i]
        );
    }
    // Rotating back gives the recorded samples.
    for s in &imu {
        let back = e.from_body(&e.to_body(s));
        assert!((back.time - s.time).abs() < 1e-6);
        for (g, w) in back.values.iter().zip(s.values) {
            assert!((g - w).abs() < 1e-5);
        }
    }
}
