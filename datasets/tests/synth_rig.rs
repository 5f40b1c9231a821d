//! The synthetic world through any sensor rig (`datasets::synth::rig`) against independent
//! answers: the shared recording `../shared/data/recordings/street07-40/` (made by other
//! tools, the Python `rosbags` and OpenCV packages: its IMU samples, ground truth and
//! distorted frames), the camera model's forward projection (for the lens resampling), the
//! drive's own IMU and poses, and the training camera's render (for bags written and read
//! back).

use datasets::bag::{Event, ImageCodec, Recording};
use datasets::image::Image;
use datasets::kalibr::CamChain;
use datasets::synth::rig::{
    parse_camera, parse_distortion, parse_image_codec, parse_rotation, pose_at,
    rotation_from_degrees, ImuTrack, IMU_MARGIN,
};
use datasets::synth::*;
use std::path::{Path, PathBuf};
use vio_data::camera::{CameraModel, Distortion, Pinhole, Rectifier};
use vio_data::extrinsics::Extrinsics;
use vio_data::pose::{mat_mul, mat_vec, rot_angle, transpose, Pose};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ulvio-rig-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn shared_recording() -> Option<PathBuf> {
    test_support::shared("data/recordings/street07-40")
}

fn kitti_root() -> Option<PathBuf> {
    test_support::shared("data/kitti")
}

/// The rig the shared recording's calibration describes: its camera, its IMU mounting and
/// time shift, 200 Hz.
fn shared_rig(dir: &Path) -> (SensorRig, Extrinsics) {
    let chain = CamChain::read(&dir.join("camchain-imucam.yaml")).unwrap();
    let cam = &chain.cameras[0];
    let ext = cam.extrinsics.unwrap();
    let mut rig = SensorRig::training(512, 256).unwrap();
    rig.camera = cam.model;
    rig.imu_rotation = ext.r_body_imu();
    rig.time_offset = ext.timeshift_cam_imu;
    rig.imu_rate = Some(200.0);
    (rig, ext)
}

/// A recording's frames, IMU samples and poses, each with its stamp.
type Events = (
    Vec<(f64, Image)>,
    Vec<vio_data::ImuSample>,
    Vec<(f64, Pose)>,
);

fn read_events(path: &Path) -> Events {
    let rec = Recording::open(path).unwrap();
    let sel = rec.select(None, None, None).unwrap();
    let (mut frames, mut imu, mut poses) = (Vec::new(), Vec::new(), Vec::new());
    for ev in rec.events(&sel).unwrap() {
        match ev.unwrap() {
            Event::Frame { time, frame } => frames.push((time, frame)),
            Event::Imu(s) => imu.push(s),
            Event::Pose { time, pose } => poses.push((time, pose)),
        }
    }
    (frames, imu, poses)
}

/// The largest entry of `a - b`.
fn mat_diff(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> f64 {
    max_abs(a.as_flattened(), b.as_flattened())
}

fn max_abs(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The shared recording's IMU (written by numpy and rosbags: KITTI 07's IMU interpolated
/// linearly to 20 samples per frame interval, rotated into a tilted mount, stamped 5 ms late)
/// is what the rig's IMU model gives at the same times, through its calibration: the mount's
/// rotation the right way round and the time shift of the right sign. Either the other way
/// misses by far more than the rounding.
#[test]
fn the_rig_imu_is_the_shared_recordings_imu() {
    let (Some(dir), Some(root)) = (shared_recording(), kitti_root()) else {
        return;
    };
    let (rig, ext) = shared_rig(&dir);
    let drive = kitti_drive(&root, "07").unwrap().truncated(40);
    let track = ImuTrack::of_drive(&drive).unwrap();
    let (_, imu, _) = read_events(&dir.join("ros1.bag"));
    assert_eq!(imu.len(), 781);
    let t0 = drive.times[0];
    // The IMU sample the rig's model predicts at an IMU stamp, for a mount and a shift.
    let predict = |stamp: f64, r_bi: &[[f64; 3]; 3], shift: f64| -> Vec<f64> {
        let t = (stamp - shift - rig.start_time + t0).clamp(t0, drive.times[39]);
        let v = track.at(t).unwrap();
        let r_ib = transpose(r_bi);
        let a = mat_vec(&r_ib, &[v[0], v[1], v[2]]);
        let w = mat_vec(&r_ib, &[v[3], v[4], v[5]]);
        [a, w].concat()
    };
    let err = |r_bi: &[[f64; 3]; 3], shift: f64| -> f64 {
        imu.iter()
            // The last sample sits at the last frame: a wrong shift would read past it.
            .take(770)
            .map(|s| {
                let got: Vec<f64> = s.values.iter().map(|&v| f64::from(v)).collect();
                max_abs(&got, &predict(s.time, r_bi, shift))
            })
            .fold(0.0, f64::max)
    };
    let right = err(&rig.imu_rotation, rig.time_offset);
    assert!(right < 1e-4, "{right}");
    assert!(err(&rig.imu_rotation, -rig.time_offset) > 20.0 * right.max(1e-5));
    assert!(err(&transpose(&rig.imu_rotation), rig.time_offset) > 0.1);
    // The rig's own plan of that IMU, read back through the same calibration, is the drive's.
    let plan = RigRecording::plan(&drive, &rig).unwrap();
    for s in &plan.imu {
        let body = ext.to_body(s);
        let t = (body.time - rig.start_time + t0).clamp(t0, drive.times[39]);
        let want = track.at(t).unwrap();
        let got: Vec<f64> = body.values.iter().map(|&v| f64::from(v)).collect();
        assert!(max_abs(&got, &want) < 1e-4, "{got:?} {want:?}");
    }
}

/// The rig's ground truth and frame stamps at the drive's own frame times are the shared
/// recording's `gt.tum` (stamps from 1.7e9 s, the first pose the identity).
#[test]
fn the_rig_ground_truth_is_the_shared_recordings() {
    let (Some(dir), Some(root)) = (shared_recording(), kitti_root()) else {
        return;
    };
    let (rig, _) = shared_rig(&dir);
    let drive = kitti_drive(&root, "07").unwrap().truncated(40);
    let plan = RigRecording::plan(&drive, &rig).unwrap();
    let gt = datasets::tum::read_tum(&dir.join("gt.tum")).unwrap();
    assert_eq!(gt.times.len(), plan.frame_times.len());
    assert!(max_abs(&gt.times, &plan.frame_times) < 1e-6);
    for (a, b) in gt.poses.iter().zip(plan.ground_truth()) {
        assert!(max_abs(&a.t, &b.t) < 1e-6, "{a:?} {b:?}");
        let e = mat_diff(&a.r, &b.r);
        assert!(e < 1e-6, "{e}");
    }
}

/// Mean absolute difference (grey levels) over the pixels `mask` keeps, and how many.
fn mad(a: &Image, b: &Image, mask: impl Fn(usize, usize) -> bool) -> (f64, usize) {
    assert_eq!(
        (a.width, a.height, a.channels),
        (b.width, b.height, b.channels)
    );
    let (mut s, mut n) = (0.0, 0);
    for j in 0..a.height {
        for i in 0..a.width {
            if !mask(i, j) {
                continue;
            }
            for c in 0..a.channels {
                let k = (j * a.width + i) * a.channels + c;
                s += (f64::from(a.data[k]) - f64::from(b.data[k])).abs();
            }
            n += 1;
        }
    }
    (s / (n * a.channels) as f64, n)
}

/// The shared recording's frames were rendered in the training camera (the first 40 frames
/// of the whole of KITTI 07, so the scene built along the whole drive) and distorted with
/// OpenCV through its radtan lens. The rig renders the same view through the same lens its
/// own way (a wider pinhole render resampled through the camera model): over the pixels the
/// training camera saw, the two agree to a few grey levels, far closer than the undistorted
/// view or the lens applied the wrong way round.
#[test]
fn the_rig_lens_matches_the_shared_recordings_distorted_frames() {
    let (Some(dir), Some(root)) = (shared_recording(), kitti_root()) else {
        return;
    };
    let (rig, _) = shared_rig(&dir);
    let (frames, _, _) = read_events(&dir.join("ros1.bag"));
    let mut opts = SynthOptions::new(World::Street, DriveSpec::Kitti("07".into()), "");
    opts.kitti_root = Some(root.clone());
    let drive = load_drive(&opts).unwrap();
    let r = Renderer::street(drive.poses.clone(), scene_seed(&opts), 512, 256).unwrap();
    let net = CameraModel::network(512, 256).unwrap();
    // The pixels of the recorded camera whose direction the training camera saw (a pixel
    // in from its border, where OpenCV's remap and ours treat the edge differently).
    let seen = Rectifier::new(&net, &rig.camera).unwrap();
    let inner = |i: usize, j: usize| {
        (0..3).all(|dj| {
            (0..3).all(|di| seen.sees((i + di).saturating_sub(1), (j + dj).saturating_sub(1)))
        })
    };
    let view = LensView::new(&rig.camera, 2).unwrap();
    // The lens the wrong way: the distortion undone instead of applied.
    let inverse = Rectifier::new(&rig.camera, &net).unwrap();
    for k in [0usize, 20, 39] {
        let shared = &frames[k].1;
        let ours = view.render(&r, &drive.poses[k]).unwrap();
        let (close, n) = mad(&ours, shared, inner);
        // The training camera sees about half the rows of the recorded one.
        assert!(n > 50_000, "{n} pixels compared");
        let plain = r.render_frame(k).unwrap().0;
        let (undistorted, _) = mad(&plain, shared, inner);
        let f = datasets::resize::as_frame(&plain).unwrap();
        let mut buf = Vec::new();
        let wrong = inverse.rectify(&f, &mut buf).unwrap();
        let wrong = Image {
            width: 512,
            height: 256,
            channels: 3,
            data: wrong.data().to_vec(),
        };
        let (backwards, _) = mad(&wrong, shared, inner);
        println!("frame {k}: {close:.2} through the lens, {undistorted:.2} without, {backwards:.2} backwards");
        assert!(close < 6.0, "frame {k}: {close}");
        assert!(
            undistorted > 2.0 * close && backwards > 2.0 * close,
            "frame {k}"
        );
    }
}

/// Blobs placed in the pinhole render where world points project land in the resampled
/// frame where the camera model's forward projection (OpenCV's formula, tested against
/// OpenCV in the camera model's tests) puts them, to a fraction of a pixel; and the render
/// covers every pixel of a mildly distorted camera.
#[test]
fn the_lens_resampling_agrees_with_the_forward_projection() {
    for (name, d) in [
        (
            "radtan",
            Distortion::Radtan {
                k1: -0.28,
                k2: 0.07,
                p1: 2e-4,
                p2: -1e-4,
            },
        ),
        (
            "equidistant",
            Distortion::Equidistant {
                k1: 0.05,
                k2: -0.01,
                k3: 0.002,
                k4: -0.0005,
            },
        ),
    ] {
        let k = Pinhole {
            fx: 220.0,
            fy: 215.0,
            cx: 161.3,
            cy: 118.7,
            width: 320,
            height: 240,
        };
        let cam = CameraModel::new(k, d).unwrap();
        let view = LensView::new(&cam, 2).unwrap();
        assert_eq!(view.coverage(), 1.0, "{name}");
        let rp = *view.render_pinhole();
        let mut src = Image::new(rp.width, rp.height, 1);
        let points: Vec<[f64; 3]> = (0..7)
            .flat_map(|a| (0..5).map(move |b| [-0.9 + 0.3 * a as f64, -0.6 + 0.3 * b as f64, 1.0]))
            .collect();
        let mut want = Vec::new();
        for p in &points {
            let [u, v] = rp.project(p).unwrap();
            let uv = cam.project(p).unwrap();
            if !(8.0..k.width as f64 - 8.0).contains(&uv[0])
                || !(8.0..k.height as f64 - 8.0).contains(&uv[1])
            {
                continue;
            }
            want.push(uv);
            // A Gaussian blob of sigma 1.5 render pixels.
            for y in (v as usize).saturating_sub(6)..(v as usize + 7).min(rp.height) {
                for x in (u as usize).saturating_sub(6)..(u as usize + 7).min(rp.width) {
                    let d2 = (x as f64 - u).powi(2) + (y as f64 - v).powi(2);
                    let g = (200.0 * (-d2 / (2.0 * 1.5 * 1.5)).exp()).round() as u8;
                    let px = &mut src.data[y * rp.width + x];
                    *px = (*px).max(g);
                }
            }
        }
        assert!(want.len() >= 15, "{name}: {} points", want.len());
        let out = view.resample(&src);
        for uv in &want {
            let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for y in (uv[1] as usize - 6)..(uv[1] as usize + 7) {
                for x in (uv[0] as usize - 6)..(uv[0] as usize + 7) {
                    let g = f64::from(out.data[y * k.width + x]);
                    (s, sx, sy) = (s + g, sx + g * x as f64, sy + g * y as f64);
                }
            }
            let c = [sx / s, sy / s];
            let e = ((c[0] - uv[0]).powi(2) + (c[1] - uv[1]).powi(2)).sqrt();
            assert!(e < 0.25, "{name}: blob at {c:?}, projection {uv:?}");
        }
        let white = Image {
            width: rp.width,
            height: rp.height,
            channels: 1,
            data: vec![255; rp.width * rp.height],
        };
        assert!(
            view.resample(&white).data.iter().all(|&v| v == 255),
            "{name}"
        );
    }
}

/// A drive rendered through a rig and written by this project's bag writers reads back as
/// planned: stamps, sizes, the ground-truth topic; the IMU, rotated back through the Kalibr
/// file written beside the bag, is the drive's own body-frame IMU; and each frame, rectified
/// into the training camera through that file, looks like the training camera's own render
/// of the same pose (and the frame merely resized does not).
#[test]
fn our_bags_of_a_rig_read_back_as_the_drive() {
    let rot = rotation_from_degrees([20.0, -35.0, 60.0]);
    let mut rig = SensorRig::training(512, 256).unwrap();
    rig.camera = CameraModel::new(
        Pinhole {
            fx: 170.0,
            fy: 170.0,
            cx: 128.0,
            cy: 96.0,
            width: 256,
            height: 192,
        },
        Distortion::Radtan {
            k1: -0.28,
            k2: 0.07,
            p1: 2e-4,
            p2: -1e-4,
        },
    )
    .unwrap();
    rig.imu_rate = Some(200.0);
    rig.imu_rotation = rot;
    rig.time_offset = 0.005;
    rig.frame_rate = Some(30.0);
    assert_eq!(rig.network_coverage(512, 256).unwrap(), 1.0);
    let out = tmp("bags");
    let mut opts = SynthOptions::new(World::Street, DriveSpec::Procedural(5), &out);
    opts.frames = Some(6);
    let drive = load_drive(&opts).unwrap();
    let plan = RigRecording::plan(&drive, &rig).unwrap();
    // 0.5 s at 30 Hz, 200 Hz with 50 ms before and after.
    assert_eq!(plan.frame_times.len(), 16);
    assert_eq!(plan.imu.len(), 101 + 2 * 10);
    let track = ImuTrack::of_drive(&drive).unwrap();
    let r = Renderer::street(drive.poses.clone(), scene_seed(&opts), 512, 256).unwrap();
    let net = CameraModel::network(512, 256).unwrap();
    for (format, codec) in [
        (RigFormat::Mcap, ImageCodec::Bgr8),
        (RigFormat::Rosbag, ImageCodec::Png),
    ] {
        let s = synth_rig(&opts, &rig, format, codec, |_, _| {}).unwrap();
        assert_eq!((s.frames, s.imu), (16, 121));
        let chain = CamChain::read(&out.join("camchain-imucam.yaml")).unwrap();
        let cam = &chain.cameras[0];
        assert_eq!(cam.model, rig.camera);
        let ext = cam.extrinsics.unwrap();
        assert!(rot_angle(&mat_mul(&transpose(&ext.r_body_imu()), &rot)) < 1e-12);
        let (frames, imu, poses) = read_events(&s.recording);
        assert_eq!(frames.len(), 16, "{format:?}");
        assert_eq!(imu.len(), 121);
        assert_eq!(poses.len(), 16);
        let t0 = drive.times[0];
        for s in &imu {
            let b = ext.to_body(s);
            let t = b.time - rig.start_time + t0;
            let want = track.at(t.clamp(t0, drive.times[5])).unwrap();
            let got: Vec<f64> = b.values.iter().map(|&v| f64::from(v)).collect();
            assert!(
                max_abs(&got, &want) < 1e-4,
                "{format:?} at {t}: {got:?} {want:?}"
            );
        }
        let first = imu[0].time - rig.time_offset;
        assert!(
            (first - (rig.start_time - IMU_MARGIN)).abs() < 1e-6,
            "{first}"
        );
        let rect = Rectifier::new(&cam.model, &net).unwrap();
        let gt = plan.ground_truth();
        for (k, ((t, f), (tp, p))) in frames.iter().zip(&poses).enumerate() {
            assert!((t - plan.frame_times[k]).abs() < 1e-6 && (tp - t).abs() < 1e-9);
            assert!(max_abs(&p.t, &gt[k].t) < 1e-9);
            assert_eq!((f.width, f.height, f.channels), (256, 192, 3));
            if k % 5 != 0 {
                continue;
            }
            let train = r.render_pose(&plan.poses[k]).unwrap().0;
            let mut buf = Vec::new();
            let fr = datasets::resize::as_frame(f).unwrap();
            let rf = rect.rectify(&fr, &mut buf).unwrap();
            let rect_img = Image {
                width: 512,
                height: 256,
                channels: 3,
                data: rf.data().to_vec(),
            };
            let (close, _) = mad(&rect_img, &train, |_, _| true);
            let mut resized = vec![0.0f32; 3 * 512 * 256];
            vio_data::Resizer::new()
                .to_network(&fr, (256, 512), &mut resized)
                .unwrap();
            let resized = Image {
                width: 512,
                height: 256,
                channels: 3,
                data: (0..512 * 256)
                    .flat_map(|p| {
                        let resized = &resized;
                        (0..3).map(move |c| {
                            ((resized[c * 512 * 256 + p] + 0.5) * 255.0).round() as u8
                        })
                    })
                    .collect(),
            };
            let (plain, _) = mad(&resized, &train, |_, _| true);
            println!("{format:?} frame {k}: rectified {close:.2}, resized {plain:.2}");
            assert!(close < 8.0 && plain > 2.0 * close, "{format:?} frame {k}");
        }
    }
}

/// The frame and IMU grids: at 30 Hz the frames are 1/30 s apart and, at the drive's own
/// frame times, the drive's poses; between them the pose is between its neighbours'; the
/// drive's own rates keep its times and samples exactly.
#[test]
fn grids_and_interpolation() {
    let drive = street_drive(2, 11, &ImuNoise::NONE);
    let mut rig = SensorRig::training(512, 256).unwrap();
    let same = RigRecording::plan(&drive, &rig).unwrap();
    assert_eq!(same.poses, drive.poses);
    assert_eq!(same.imu.len(), drive.imu.len());
    for (s, row) in same.imu.iter().zip(&drive.imu) {
        let v: Vec<f64> = s.values.iter().map(|&x| f64::from(x)).collect();
        assert!(max_abs(&v, row) < 1e-5);
    }
    rig.frame_rate = Some(30.0);
    rig.imu_rate = Some(400.0);
    rig.start_time = 1000.0;
    let p = RigRecording::plan(&drive, &rig).unwrap();
    assert_eq!(p.frame_times.len(), 31);
    assert!(p
        .frame_times
        .windows(2)
        .all(|w| ((w[1] - w[0]) - 1.0 / 30.0).abs() < 1e-9));
    assert_eq!(p.frame_times[0], 1000.0);
    assert_eq!(p.imu.len(), 401 + 2 * 20);
    for k in (0..31).step_by(3) {
        let d = &drive.poses[k / 3];
        assert!(max_abs(&p.poses[k].t, &d.t) < 1e-9);
        assert!(mat_diff(&p.poses[k].r, &d.r) < 1e-12);
    }
    let (a, b, m) = (&drive.poses[4], &drive.poses[5], &p.poses[13]);
    let ang = |x: &Pose, y: &Pose| rot_angle(&mat_mul(&transpose(&x.r), &y.r));
    assert!((ang(a, m) + ang(m, b) - ang(a, b)).abs() < 1e-9);
    assert!((ang(a, m) - ang(a, b) / 3.0).abs() < 1e-6);
    assert!(pose_at(&drive.times, &drive.poses, -1.0).is_none());
    assert!(pose_at(&drive.times, &drive.poses, 1.01).is_none());
    // A rate that fits fewer than two frames into the drive is an error.
    rig.frame_rate = Some(0.5);
    assert!(RigRecording::plan(&drive, &rig).is_err());
}

#[test]
fn flags_parse_and_reject() {
    let k = parse_camera("pinhole:640,480,460,455.5,320,240.25").unwrap();
    assert_eq!(
        (k.width, k.height, k.fx, k.fy, k.cx, k.cy),
        (640, 480, 460.0, 455.5, 320.0, 240.25)
    );
    for bad in [
        "pinhole:640,480,460,460,320",
        "pinhole:640.5,480,460,460,320,240",
        "pinhole:640,480,-1,460,320,240",
        "pinhole:640,480,nan,460,320,240",
        "fisheye:640,480,460,460,320,240",
        "pinhole:1,480,460,460,320,240",
    ] {
        assert!(parse_camera(bad).is_err(), "{bad}");
    }
    assert_eq!(
        parse_distortion("radtan:-0.28,0.07,2e-4,-1e-4").unwrap(),
        Distortion::Radtan {
            k1: -0.28,
            k2: 0.07,
            p1: 2e-4,
            p2: -1e-4
        }
    );
    assert!(matches!(
        parse_distortion("equidistant:0.1,0,0,0").unwrap(),
        Distortion::Equidistant { k1, .. } if k1 == 0.1
    ));
    assert_eq!(parse_distortion("none").unwrap(), Distortion::None);
    for bad in ["radtan:1,2,3", "fov:0.5", "equidistant:1,2,3,x", "radtan"] {
        assert!(parse_distortion(bad).is_err(), "{bad}");
    }
    let r = parse_rotation("20,-35,60").unwrap();
    assert_eq!(r, rotation_from_degrees([20.0, -35.0, 60.0]));
    // Rz(60) Ry(-35) Rx(20): the body x axis goes to the IMU's first column.
    let x = mat_vec(&r, &[1.0, 0.0, 0.0]);
    let (c35, s35) = (35f64.to_radians().cos(), 35f64.to_radians().sin());
    let want = [
        60f64.to_radians().cos() * c35,
        60f64.to_radians().sin() * c35,
        s35,
    ];
    assert!(max_abs(&x, &want) < 1e-12, "{x:?}");
    assert!(parse_rotation("20,-35").is_err() && parse_rotation("a,b,c").is_err());
    assert_eq!(parse_image_codec("jpeg:80").unwrap(), ImageCodec::Jpeg(80));
    assert_eq!(parse_image_codec("raw").unwrap(), ImageCodec::Bgr8);
    assert!(parse_image_codec("jpeg:0").is_err() && parse_image_codec("webp").is_err());
    assert_eq!(RigFormat::parse("rosbag").unwrap(), RigFormat::Rosbag);
    assert!(RigFormat::parse("euroc").is_err());
    let mut rig = SensorRig::training(512, 256).unwrap();
    rig.validate().unwrap();
    let bads: [fn(&mut SensorRig); 6] = [
        |r: &mut SensorRig| r.imu_rate = Some(0.0),
        |r: &mut SensorRig| r.frame_rate = Some(f64::NAN),
        |r: &mut SensorRig| r.time_offset = 2.0,
        |r: &mut SensorRig| r.start_time = -1.0,
        |r: &mut SensorRig| r.supersample = 0,
        |r: &mut SensorRig| r.imu_rotation = [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ];
    for bad in bads {
        let mut r = rig.clone();
        bad(&mut r);
        assert!(r.validate().is_err(), "{r:?}");
    }
    // A fisheye seeing past what a pinhole render can cover is an error, not a huge image.
    rig.camera = CameraModel::new(
        Pinhole {
            fx: 100.0,
            fy: 100.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        },
        Distortion::Equidistant {
            k1: 0.0,
            k2: 0.0,
            k3: 0.0,
            k4: 0.0,
        },
    )
    .unwrap();
    let e = LensView::new(&rig.camera, 2).unwrap_err().to_string();
    assert!(e.contains("degrees"), "{e}");
    // A narrow camera sees less than the network's view.
    rig.camera = CameraModel::undistorted(Pinhole::KITTI_P2.scaled(512, 256)).unwrap();
    rig.camera = CameraModel::undistorted(Pinhole {
        fx: 600.0,
        ..*rig.camera.intrinsics()
    })
    .unwrap();
    let c = rig.network_coverage(512, 256).unwrap();
    assert!(c < 0.6 && c > 0.4, "{c}");
}

/// The folder format: the KITTI loader reads it (poses, times, the body-frame IMU at 10
/// samples per frame interval), and its stream files hold the rig's stamps and samples.
#[test]
fn the_rig_folder_is_a_kitti_root_with_the_rig_stream() {
    let out = tmp("folder");
    let mut opts = SynthOptions::new(World::Street, DriveSpec::Procedural(4), &out);
    opts.frames = Some(4);
    let mut rig = SensorRig::training(512, 256).unwrap();
    rig.camera =
        CameraModel::undistorted(parse_camera("pinhole:96,64,70,70,48,32").unwrap()).unwrap();
    rig.imu_rate = Some(150.0);
    rig.imu_rotation = rotation_from_degrees([0.0, 90.0, 0.0]);
    rig.time_offset = -0.002;
    let s = synth_rig(&opts, &rig, RigFormat::Kitti, ImageCodec::Bgr8, |_, _| {}).unwrap();
    assert_eq!(s.recording, out);
    let seq = datasets::kitti::KittiSequence::open(&out, "00").unwrap();
    assert_eq!(seq.len(), 4);
    let drive = load_drive(&opts).unwrap();
    let imu = seq.imu().unwrap();
    assert_eq!(imu.len(), 31);
    for (a, b) in imu.iter().zip(&drive.imu) {
        assert!(max_abs(a, b) < 1e-12);
    }
    let img = datasets::image::read_png(&seq.image_paths()[3]).unwrap();
    assert_eq!((img.width, img.height), (96, 64));
    let csv = std::fs::read_to_string(out.join("imu0.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let plan = RigRecording::plan(&drive, &rig).unwrap();
    assert_eq!(rows.len(), plan.imu.len());
    for (row, s) in rows.iter().zip(&plan.imu) {
        assert!((row[0] * 1e-9 - s.time).abs() < 1e-6);
        let [ax, ay, az, wx, wy, wz] = s.values.map(f64::from);
        assert!(max_abs(&row[1..], &[wx, wy, wz, ax, ay, az]) < 1e-6);
    }
    let frames = std::fs::read_to_string(out.join("frames.csv")).unwrap();
    assert_eq!(frames.lines().count(), 5);
    assert!(frames
        .lines()
        .nth(4)
        .unwrap()
        .ends_with(",sequences/00/image_2/000003.png"));
    let chain = CamChain::read(&out.join("camchain-imucam.yaml")).unwrap();
    assert_eq!(
        chain.cameras[0].extrinsics.unwrap().timeshift_cam_imu,
        -0.002
    );
    let k = datasets::kalibr::KalibrImu::read(&out.join("imu.yaml")).unwrap();
    assert_eq!(k.update_rate, 150.0);
}
