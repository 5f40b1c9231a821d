//! EuRoC loading on a synthetic ASL folder with a known motion, written by the tests.
//!
//! The body turns at a constant rate W about its z axis and moves at a constant world velocity
//! V: `T_W_B(tau) = [Rz(W tau) | P0 + V tau]` (tau in seconds from `T0`). Ground truth at 200 Hz
//! samples exactly that, so linear position and slerp interpolation reproduce it exactly at
//! any time. The IMU file holds channels that are linear in time (distinct per channel, so a
//! swapped column shows), which linear interpolation also reproduces exactly: the loader's
//! sub-samples must equal the formulas. IMU, ground-truth and camera stamps are all offset from
//! each other, and camera intervals are uneven.

use datasets::euroc::{
    sequence_dir, EurocSequence, EurocSource, EUROC_CAM0_T_BS, EUROC_TEST, EUROC_TRAIN,
};
use datasets::image::{write_png, Image};
use std::path::{Path, PathBuf};
use vio_data::pose::rot_z;
use vio_data::DataSource;

/// An odd stamp above 2^53: it has no exact f64.
const T0: i64 = 1_403_636_579_763_555_583;
const W: f64 = 0.4;
const P0: [f64; 3] = [1.0, 2.0, 0.5];
const V: [f64; 3] = [1.5, -0.3, 0.2];
/// `T_B_C`: camera z forward = body x, camera x right = body -y, camera y down = body -z.
const T_BS: [f64; 16] = [
    0.0, 0.0, 1.0, 0.1, -1.0, 0.0, 0.0, 0.02, 0.0, -1.0, 0.0, -0.05, 0.0, 0.0, 0.0, 1.0,
];
const FRAMES: i64 = 30;
/// The folder the synthetic sequence is written as.
const SEQ: &str = "MH_04_difficult";
const IMG_W: usize = 47;
const IMG_H: usize = 30;

/// Frame k's stamp: 50 ms apart, plus 0, 1 or 2 us so that intervals are uneven.
fn cam_stamp(k: i64) -> i64 {
    T0 + 50_000_000 * k + 1_000 * (k % 3)
}

/// Seconds from T0, from an exact integer difference.
fn tau(stamp: i64) -> f64 {
    (stamp - T0) as f64 * 1e-9
}

/// The IMU channels in file order `w_x, w_y, w_z, a_x, a_y, a_z`, linear in tau.
fn gyro(t: f64) -> [f64; 3] {
    [0.01 + 0.2 * t, -0.02 + 0.1 * t, 0.4 + 0.03 * t]
}
fn accel(t: f64) -> [f64; 3] {
    [9.81 - 0.5 * t, 0.3 + 0.7 * t, -0.1 + 0.05 * t]
}

fn grey_value(k: i64) -> u8 {
    (7 * k + 3) as u8
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-euroc-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// Writes the synthetic `mav0/` under `root` and returns it. IMU from 152.7 ms (after frame 3
/// at 150 ms: frames 0-3 are dropped) to 1.6 s; ground truth from 121.3 ms to 1.2313 s (frame
/// 24 at 1.2 s is the last inside: frames 25-29 are dropped). Kept: frames 4..=24.
fn write_mav0(root: &Path, with_yaml: bool, with_images: bool) -> PathBuf {
    let mav0 = sequence_dir(root, SEQ);
    let mut cam = String::from("#timestamp [ns],filename\r\n");
    for k in 0..FRAMES {
        cam.push_str(&format!("{},{}.png\r\n", cam_stamp(k), cam_stamp(k)));
        if with_images {
            let mut img = Image::new(IMG_W, IMG_H, 1);
            img.data.fill(grey_value(k));
            let p = mav0.join(format!("cam0/data/{}.png", cam_stamp(k)));
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            write_png(&p, &img).unwrap();
        }
    }
    write(&mav0.join("cam0/data.csv"), &cam);
    if with_yaml {
        let d: Vec<String> = T_BS.iter().map(|v| format!("{v:?}")).collect();
        let yaml = format!(
            "# General sensor definitions.\nsensor_type: camera\ncomment: test cam0\n\n\
             # Sensor extrinsics wrt. the body-frame.\nT_BS:\n  cols: 4\n  rows: 4\n  \
             data: [{},\n         {},\n         {},\n         {}]\n\nrate_hz: 20\n\
             resolution: [752, 480]\n",
            d[0..4].join(", "),
            d[4..8].join(", "),
            d[8..12].join(", "),
            d[12..16].join(", ")
        );
        write(&mav0.join("cam0/sensor.yaml"), &yaml);
    }
    let mut imu = String::from(
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],\
         a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n",
    );
    let mut s = T0 + 152_700_000;
    while s <= T0 + 1_600_000_000 {
        let (g, a) = (gyro(tau(s)), accel(tau(s)));
        imu.push_str(&format!(
            "{s},{},{},{},{},{},{}\n",
            g[0], g[1], g[2], a[0], a[1], a[2]
        ));
        s += 5_000_000;
    }
    write(&mav0.join("imu0/data.csv"), &imu);
    let mut gt = String::from(
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], \
         q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x, \
         b_w_RS_S_y, b_w_RS_S_z, b_a_RS_S_x, b_a_RS_S_y, b_a_RS_S_z\n",
    );
    let mut s = T0 + 121_300_000;
    let mut m = 0;
    while s <= T0 + 1_231_300_000 {
        let t = tau(s);
        let p: Vec<f64> = (0..3).map(|k| P0[k] + V[k] * t).collect();
        // q and -q are one rotation; every other row is flipped to exercise the short arc.
        let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
        let (c, sn) = ((W * t / 2.0).cos() * sign, (W * t / 2.0).sin() * sign);
        gt.push_str(&format!(
            "{s},{},{},{},{c},0,0,{sn},{},{},{},0,0,0,0,0,0\n",
            p[0], p[1], p[2], V[0], V[1], V[2]
        ));
        s += 5_000_000;
        m += 1;
    }
    write(&mav0.join("state_groundtruth_estimate0/data.csv"), &gt);
    mav0
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

const FIRST_KEPT: i64 = 4;
const KEPT: usize = 21;

#[test]
fn frames_outside_the_imu_and_ground_truth_span_are_dropped_and_stamps_stay_exact() {
    let root = tmp("span");
    let mav0 = write_mav0(&root, true, false);
    let seq = EurocSequence::open(&mav0).unwrap();
    assert_eq!(seq.name(), SEQ);
    assert_eq!(seq.dropped(), (4, 5));
    assert_eq!(seq.len(), KEPT);
    let want: Vec<i64> = (FIRST_KEPT..FIRST_KEPT + KEPT as i64)
        .map(cam_stamp)
        .collect();
    assert_eq!(seq.stamps(), &want[..]);
    // The first kept stamp has no f64: a parse through f64 would not give it back.
    let s = seq.stamps()[0];
    assert_eq!(s, 1_403_636_579_963_556_583);
    assert_ne!((s as f64) as i64, s);
    assert!(seq.extrinsic_from_file());
    assert_eq!(
        seq.frame_path(0).unwrap(),
        mav0.join(format!("cam0/data/{s}.png"))
    );
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn imu_sub_samples_equal_the_analytic_values() {
    let root = tmp("imu");
    let seq = EurocSequence::open(&write_mav0(&root, true, false)).unwrap();
    let imu = seq.imu();
    assert_eq!(imu.len(), 10 * (KEPT - 1) + 1);
    let st = seq.stamps();
    for (n, row) in imu.iter().enumerate() {
        // Sample 10 i + j sits j/10 of the way from frame i to frame i + 1.
        let (i, j) = (n / 10, n % 10);
        let t = if i + 1 < st.len() {
            tau(st[i]) + (tau(st[i + 1]) - tau(st[i])) * j as f64 / 10.0
        } else {
            tau(st[i])
        };
        let (a, g) = (accel(t), gyro(t));
        let want = [a[0], a[1], a[2], g[0], g[1], g[2]];
        // The samples are read as f32, the network's precision: within its rounding.
        assert!(close(row, &want, 1e-6), "row {n}: {row:?} vs {want:?}");
    }
    // Pair i's window is rows 10 i ..= 10 i + 10, its ends shared with the neighbours.
    let w3 = seq.imu_window(3).unwrap();
    assert_eq!((w3.len(), w3[0], w3[10]), (11, imu[30], imu[40]));
    assert!(seq.imu_window(KEPT - 1).is_none());
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn body_poses_and_camera_targets_equal_the_motion_worked_by_hand() {
    let root = tmp("poses");
    let seq = EurocSequence::open(&write_mav0(&root, true, false)).unwrap();
    let st = seq.stamps();
    for (p, &s) in seq.body_poses().iter().zip(st) {
        let t = tau(s);
        let want_t: Vec<f64> = (0..3).map(|k| P0[k] + V[k] * t).collect();
        assert!(close(&p.t, &want_t, 1e-9));
        assert!(close(p.r.as_flattened(), rot_z(W * t).as_flattened(), 1e-9));
    }
    // Between frames i and i + 1 (dt = their gap, phi = W tau_i, th = W dt) the body moves by
    // inv(T_W_B(i)) T_W_B(i + 1) = [Rz(th) | Rz(-phi) V dt]. In the camera,
    // inv(T_B_C) [.] T_B_C has rotation R_BC^T Rz(th) R_BC: a turn about body z, which is
    // camera -y, so Ry(-th) and Euler (0, -th, 0); and translation R_BC^T b with
    // b = (Rz(th) - I) t_BC + Rz(-phi) V dt, where R_BC^T b = (-b_y, -b_z, b_x):
    //   b_x = tx (cos th - 1) - ty sin th + dt (cos phi Vx + sin phi Vy)
    //   b_y = tx sin th + ty (cos th - 1) + dt (-sin phi Vx + cos phi Vy)
    //   b_z = dt Vz                        (a turn about z leaves t_BC's z alone)
    let (tx, ty) = (T_BS[3], T_BS[7]);
    let targets = seq.targets();
    assert_eq!(targets.len(), KEPT - 1);
    for (i, got) in targets.iter().enumerate() {
        let dt = tau(st[i + 1]) - tau(st[i]);
        let (phi, th) = (W * tau(st[i]), W * dt);
        let bx = tx * (th.cos() - 1.0) - ty * th.sin() + dt * (phi.cos() * V[0] + phi.sin() * V[1]);
        let by =
            tx * th.sin() + ty * (th.cos() - 1.0) + dt * (-phi.sin() * V[0] + phi.cos() * V[1]);
        let bz = dt * V[2];
        let want = [0.0, -th, 0.0, -by, -bz, bx];
        assert!(close(got, &want, 1e-9), "pair {i}: {got:?} vs {want:?}");
    }
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn without_sensor_yaml_the_standard_cam0_extrinsic_is_used() {
    let root = tmp("noyaml");
    let seq = EurocSequence::open(&write_mav0(&root, false, false)).unwrap();
    assert!(!seq.extrinsic_from_file());
    let e = EUROC_CAM0_T_BS;
    assert_eq!(seq.t_b_c().t, [e[3], e[7], e[11]]);
    assert_eq!(seq.t_b_c().r[1], [e[4], e[5], e[6]]);
    // Camera pose = body pose * T_B_C: the camera's origin is the lever arm from the body's.
    let (b, c) = (seq.body_poses()[5], seq.camera_poses()[5]);
    let want = b.apply(&[e[3], e[7], e[11]]);
    assert!(close(&c.t, &want, 1e-12));
    std::fs::remove_dir_all(&root).ok();
}

/// Replaces 1-based `line` of `path` with `text`.
fn replace_line(path: &Path, line: usize, text: &str) {
    let s = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<&str> = s.lines().collect();
    lines[line - 1] = text;
    std::fs::write(path, lines.join("\n")).unwrap();
}

#[test]
fn malformed_files_name_file_and_line() {
    let root = tmp("bad");
    let mav0 = write_mav0(&root, true, false);
    let err = || EurocSequence::open(&mav0).unwrap_err().to_string();

    let imu = mav0.join("imu0/data.csv");
    let good = std::fs::read_to_string(&imu).unwrap();
    replace_line(&imu, 5, "1403636579900000000,0.1,0.2,0.3,0.4,0.5");
    let e = err();
    assert!(
        e.contains("imu0/data.csv:5") && e.contains("6 fields, want 7"),
        "{e}"
    );
    std::fs::write(&imu, &good).unwrap();
    // A stamp written as a float is not a nanosecond stamp.
    replace_line(&imu, 2, "1.4036365799e18,0,0,0,0,0,0");
    let e = err();
    assert!(
        e.contains("imu0/data.csv:2") && e.contains("integer"),
        "{e}"
    );
    std::fs::write(&imu, &good).unwrap();
    // Line 4 repeats line 3's stamp.
    let l3 = good.lines().nth(2).unwrap().to_string();
    replace_line(&imu, 4, &l3);
    let e = err();
    assert!(
        e.contains("imu0/data.csv:4") && e.contains("does not follow"),
        "{e}"
    );
    std::fs::write(&imu, &good).unwrap();

    let gt = mav0.join("state_groundtruth_estimate0/data.csv");
    let good = std::fs::read_to_string(&gt).unwrap();
    let l3 = good.lines().nth(2).unwrap().replacen(",1", ",x1", 1);
    replace_line(&gt, 3, &l3);
    let e = err();
    assert!(
        e.contains("state_groundtruth_estimate0/data.csv:3") && e.contains("not a finite number"),
        "{e}"
    );
    std::fs::write(&gt, &good).unwrap();

    let cam = mav0.join("cam0/data.csv");
    replace_line(&cam, 7, "1403636579999999999");
    let e = err();
    assert!(
        e.contains("cam0/data.csv:7") && e.contains("1 fields"),
        "{e}"
    );

    let e = EurocSequence::open(&root.join("nothing"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nothing/cam0/data.csv"), "{e}");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn the_data_source_gives_resized_frame_pairs_imu_and_targets() {
    let root = tmp("source");
    let mav0 = write_mav0(&root, true, true);
    let (h, w) = (16, 32);
    // The same sequence twice: samples run through the first, then the second.
    let mut src = EurocSource::open(&root, &[SEQ, SEQ], h, w).unwrap();
    let pairs = KEPT - 1;
    assert_eq!((src.len(), src.frame_size()), (2 * pairs, (h, w)));
    assert_eq!(src.sample(pairs + 3), Some((1, 3)));
    let n = 3 * h * w;
    let (mut pair, mut imu, mut target) = (vec![0f32; 2 * n], vec![0f32; 66], vec![0f32; 6]);
    let seq = EurocSequence::open(&mav0).unwrap();
    let targets = seq.targets();
    // In order (cached frames are reused), then out of order.
    let order: Vec<usize> = (0..2 * pairs).chain([7, 2, 19, 0, 25]).collect();
    for s in order {
        let i = s % pairs;
        src.fill(s, &mut pair, &mut imu, &mut target).unwrap();
        // A constant frame resizes to itself; kept frame i is file frame i + 4.
        let v = |k: usize| grey_value(FIRST_KEPT + k as i64) as f32 / 255.0 - 0.5;
        assert!(pair[..n].iter().all(|&x| x == v(i)), "sample {s} frame t");
        assert!(
            pair[n..].iter().all(|&x| x == v(i + 1)),
            "sample {s} frame t+1"
        );
        let win: Vec<f32> = seq
            .imu_window(i)
            .unwrap()
            .iter()
            .flatten()
            .map(|&x| x as f32)
            .collect();
        assert_eq!(imu, win);
        let tg: Vec<f32> = targets[i].iter().map(|&x| x as f32).collect();
        assert_eq!(target, tg);
    }
    assert!(src
        .fill(2 * pairs, &mut pair, &mut imu, &mut target)
        .is_err());
    assert!(src.fill(0, &mut pair[..n], &mut imu, &mut target).is_err());
    // A missing frame is an error naming its file.
    let gone = seq.frame_path(11).unwrap().to_path_buf();
    std::fs::remove_file(&gone).unwrap();
    let e = src
        .fill(11, &mut pair, &mut imu, &mut target)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(gone.file_name().unwrap().to_str().unwrap()),
        "{e}"
    );
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn frames_can_come_from_a_renderer() {
    let root = tmp("render");
    let seq = EurocSequence::open(&write_mav0(&root, true, false)).unwrap();
    // A "renderer" drawing kept frame i as a 3 x 2 RGB image of value i.
    let render = |i: usize| -> datasets::Result<Image> {
        let mut img = Image::new(3, 2, 3);
        img.data.fill(i as u8);
        Ok(img)
    };
    let mut src = EurocSource::new(vec![(seq, Box::new(render))], 2, 3).unwrap();
    let (mut pair, mut imu, mut target) = (vec![0f32; 36], vec![0f32; 66], vec![0f32; 6]);
    src.fill(5, &mut pair, &mut imu, &mut target).unwrap();
    assert!(pair[..18].iter().all(|&x| x == 5.0 / 255.0 - 0.5));
    assert!(pair[18..].iter().all(|&x| x == 6.0 / 255.0 - 0.5));
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn the_split_is_ten_train_sequences_and_mh_04() {
    assert_eq!(EUROC_TEST, "MH_04_difficult");
    assert_eq!(EUROC_TRAIN.len(), 10);
    assert!(!EUROC_TRAIN.contains(&EUROC_TEST));
    let mut all: Vec<&str> = EUROC_TRAIN.to_vec();
    all.push(EUROC_TEST);
    all.sort();
    all.dedup();
    assert_eq!(all.len(), 11);
    assert_eq!(
        sequence_dir(Path::new("/data/euroc"), "MH_01_easy"),
        Path::new("/data/euroc/MH_01_easy/mav0")
    );
}
