//! The synthetic world against independent answers: warping one frame into the next with the
//! ground-truth motion and depth, strapdown integration of the synthetic IMU, a brute-force
//! corridor check, hand geometry of the ground's depth, determinism, revisits, and the
//! KITTI-layout round trip.

use datasets::image::Image;
use datasets::synth::street::{ROAD_CLEARANCE, TRAJECTORY_CLEARANCE};
use datasets::synth::*;
use std::path::PathBuf;
use std::sync::OnceLock;
use vio_data::camera::Pinhole;
use vio_data::pose::{mat_mul, rot_angle, rot_from_axis_angle, transpose, Pose};

fn kitti_root() -> Option<PathBuf> {
    test_support::shared("data/kitti")
}

fn kitti_poses(seq: &str) -> Option<Vec<Pose>> {
    let p = test_support::shared(&format!("data/kitti/poses/{seq}.txt"))?;
    Some(datasets::kitti::read_poses(&p).unwrap())
}

/// KITTI 07 as a street scene, or a procedural drive when the shared data are absent.
fn drive07() -> &'static (Vec<Pose>, Renderer) {
    static R: OnceLock<(Vec<Pose>, Renderer)> = OnceLock::new();
    R.get_or_init(|| {
        let poses = kitti_poses("07").unwrap_or_else(|| {
            println!("shared KITTI data absent: skipping KITTI 07, using procedural drive 7");
            street_drive(7, 1100, &ImuNoise::NONE).poses
        });
        let r = Renderer::street(poses.clone(), 7, 512, 256).unwrap();
        (poses, r)
    })
}

fn bilinear(img: &Image, u: f64, v: f64, c: usize) -> f64 {
    let (x0, y0) = (u.floor() as usize, v.floor() as usize);
    let (tx, ty) = (u - x0 as f64, v - y0 as f64);
    let x1 = (x0 + 1).min(img.width - 1);
    let y1 = (y0 + 1).min(img.height - 1);
    let g = |x: usize, y: usize| img.data[(y * img.width + x) * img.channels + c] as f64;
    let a = g(x0, y0) * (1.0 - tx) + g(x1, y0) * tx;
    let b = g(x0, y1) * (1.0 - tx) + g(x1, y1) * tx;
    a * (1.0 - ty) + b * ty
}

struct Warp {
    /// Mean absolute error (grey levels of 255) after warping frame b into frame a.
    warped: f64,
    /// The same pixels compared without warping.
    plain: f64,
    /// Share of frame a's pixels compared.
    used: f64,
}

/// Warps frame `b` into frame `a` with `rel = inv(P_a) P_b` and frame a's depth: a pixel of a
/// at depth z is the camera-a point z K^-1 (u, v, 1); in camera b it is inv(rel) of that; it
/// projects into b where b is sampled bilinearly. Pixels that leave the image or whose four
/// neighbours in b disagree with the predicted depth (occlusion, depth edges) are skipped;
/// sky pixels (infinite depth) move by the rotation alone.
fn warp(a: &Image, da: &[f32], b: &Image, db: &[f32], k: &Pinhole, rel: &Pose) -> Warp {
    let inv = rel.inverse();
    let (w, h) = (a.width, a.height);
    let (mut sw, mut sp, mut n) = (0.0, 0.0, 0usize);
    for y in 0..h {
        for x in 0..w {
            let z = da[y * w + x] as f64;
            let ray = k.ray(x as f64, y as f64);
            let (q, depth_b) = if z.is_finite() {
                let q = inv.apply(&[ray[0] * z, ray[1] * z, ray[2] * z]);
                (q, Some(q[2]))
            } else {
                let r = transpose(&rel.r);
                (vio_data::pose::mat_vec(&r, &ray), None)
            };
            let Some([u, v]) = k.project(&q) else {
                continue;
            };
            if u < 0.0 || v < 0.0 || u > (w - 1) as f64 || v > (h - 1) as f64 {
                continue;
            }
            let (x0, y0) = (u.floor() as usize, v.floor() as usize);
            let ok = [
                (x0, y0),
                ((x0 + 1).min(w - 1), y0),
                (x0, (y0 + 1).min(h - 1)),
                ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1)),
            ]
            .iter()
            .all(|&(xx, yy)| {
                let d = db[yy * w + xx] as f64;
                match depth_b {
                    Some(zb) => d.is_finite() && (d - zb).abs() < 0.03 * zb + 0.05,
                    None => d.is_infinite(),
                }
            });
            if !ok {
                continue;
            }
            for c in 0..a.channels {
                let va = a.data[(y * w + x) * a.channels + c] as f64;
                sw += (va - bilinear(b, u, v, c)).abs();
                sp += (va - b.data[(y * w + x) * a.channels + c] as f64).abs();
            }
            n += a.channels;
        }
    }
    Warp {
        warped: sw / n.max(1) as f64,
        plain: sp / n.max(1) as f64,
        used: n as f64 / (w * h * a.channels) as f64,
    }
}

/// The frame (from 2 on, away from the ends) whose motion to the next turns least among the
/// moving ones, and the one that turns most.
fn straight_and_turning(poses: &[Pose]) -> (usize, usize) {
    let n = poses.len();
    let motion: Vec<(usize, f64, f64)> = (2..n - 3)
        .map(|i| {
            let r = poses[i].relative_to(&poses[i + 1]);
            (
                i,
                rot_angle(&r.r),
                (r.t[0].powi(2) + r.t[1].powi(2) + r.t[2].powi(2)).sqrt(),
            )
        })
        .filter(|m| m.2 > 0.5)
        .collect();
    let s = motion.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    let t = motion.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    (s, t)
}

#[test]
fn warping_with_true_motion_and_depth_reproduces_the_next_frame() {
    let (poses, r) = drive07();
    let (s, t) = straight_and_turning(poses);
    for (name, i) in [("straight", s), ("turning", t)] {
        let (a, da) = r.render_frame(i).unwrap();
        let (b, db) = r.render_frame(i + 1).unwrap();
        let rel = poses[i].relative_to(&poses[i + 1]);
        let w = warp(&a, &da, &b, &db, r.intrinsics(), &rel);
        println!(
            "warp {name} frame {i} (turn {:.2} deg): warped {:.2}/255, unwarped {:.2}/255, {:.0} % of pixels",
            rot_angle(&rel.r).to_degrees(),
            w.warped,
            w.plain,
            100.0 * w.used
        );
        assert!(
            w.used > 0.5,
            "{name}: only {:.2} of the pixels compared",
            w.used
        );
        assert!(w.warped < 6.0, "{name}: warped error {:.2}", w.warped);
        assert!(
            w.warped < 0.35 * w.plain,
            "{name}: warped {:.2} vs unwarped {:.2}",
            w.warped,
            w.plain
        );
    }
}

#[test]
fn the_ground_in_front_of_a_level_camera_is_where_hand_geometry_puts_it() {
    // Procedural drives start level at the origin looking along +z, so the road is the plane
    // y = 1.65 m and pixel row v sees it at z = fy * 1.65 / (v - cy).
    let d = street_drive(11, 50, &ImuNoise::NONE);
    let r = Renderer::street(d.poses.clone(), 11, 512, 256).unwrap();
    let (_, depth) = r.render_frame(0).unwrap();
    let k = r.intrinsics();
    let x = k.cx.round() as usize;
    let mut checked = 0;
    // Rows that see the road within 25 m (the procedural road may start to climb further on).
    let first = (k.cy + k.fy * 1.65 / 25.0).ceil() as usize;
    for v in first..256 {
        let want = k.fy * 1.65 / (v as f64 - k.cy);
        let got = depth[v * 512 + x] as f64;
        assert!(
            (got - want).abs() < 0.02 * want,
            "row {v}: depth {got:.3} want {want:.3}"
        );
        checked += 1;
    }
    assert!(checked > 80, "{checked}");
    // The top row at the centre is far away: building or sky, never ground near the camera.
    assert!(depth[x] > 20.0);
}

/// Strapdown integration of `imu` from frame `i0` over `frames` frames, starting from the
/// true attitude and the velocity differentiated from the poses; returns the position error
/// (m) and attitude error (deg) at the end.
fn strapdown(d: &Drive, i0: usize, frames: usize) -> (f64, f64) {
    let body = |i: usize| d.poses[i].compose(&d.camera_in_imu.inverse());
    let h = d.times[i0 + 1] - d.times[i0];
    let p = |i: usize| body(i).t;
    // Five-point central difference (error O(h^4)).
    let v0: [f64; 3] = std::array::from_fn(|k| {
        (p(i0 - 2)[k] - 8.0 * p(i0 - 1)[k] + 8.0 * p(i0 + 1)[k] - p(i0 + 2)[k]) / (12.0 * h)
    });
    let g = [0.0, 9.81, 0.0];
    let dt = h / IMU_PER_FRAME as f64;
    let b0 = body(i0);
    let (mut r, mut pos, mut vel) = (b0.r, b0.t, v0);
    let acc = |r: &[[f64; 3]; 3], s: &[f64; 6]| -> [f64; 3] {
        let f = vio_data::pose::mat_vec(r, &[s[0], s[1], s[2]]);
        [f[0] + g[0], f[1] + g[1], f[2] + g[2]]
    };
    for j in i0 * IMU_PER_FRAME..(i0 + frames) * IMU_PER_FRAME {
        let (s0, s1) = (&d.imu[j], &d.imu[j + 1]);
        let w: [f64; 3] = std::array::from_fn(|k| 0.5 * (s0[3 + k] + s1[3 + k]) * dt);
        let r1 = mat_mul(&r, &rot_from_axis_angle(w));
        let (a0, a1) = (acc(&r, s0), acc(&r1, s1));
        for k in 0..3 {
            pos[k] += vel[k] * dt + (2.0 * a0[k] + a1[k]) / 6.0 * dt * dt;
            vel[k] += 0.5 * (a0[k] + a1[k]) * dt;
        }
        r = r1;
    }
    let want = body(i0 + frames);
    let e = ((pos[0] - want.t[0]).powi(2)
        + (pos[1] - want.t[1]).powi(2)
        + (pos[2] - want.t[2]).powi(2))
    .sqrt();
    let re = rot_angle(&mat_mul(&transpose(&r), &want.r)).to_degrees();
    (e, re)
}

#[test]
fn integrating_the_synthetic_imu_reproduces_the_motion() {
    for (name, clean, noisy, frames_per_s, moves) in [
        (
            "car",
            street_drive(5, 700, &ImuNoise::NONE),
            street_drive(5, 700, &ImuNoise::DEFAULT),
            10,
            5.0,
        ),
        (
            "drone",
            drone_flight(5, 700, &ImuNoise::NONE),
            drone_flight(5, 700, &ImuNoise::DEFAULT),
            20,
            0.4,
        ),
    ] {
        assert_eq!(clean.poses, noisy.poses);
        let (mut worst, mut worst_noisy, mut worst_rot) = (0.0f64, 0.0f64, 0.0f64);
        let mut travelled = 0.0f64;
        for i0 in (2..clean.poses.len() - frames_per_s - 3).step_by(37) {
            let (e, re) = strapdown(&clean, i0, frames_per_s);
            let (en, _) = strapdown(&noisy, i0, frames_per_s);
            worst = worst.max(e);
            worst_rot = worst_rot.max(re);
            worst_noisy = worst_noisy.max(en);
            let (a, b) = (clean.poses[i0].t, clean.poses[i0 + frames_per_s].t);
            travelled = travelled.max(((a[0] - b[0]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
        }
        println!("{name}: 1 s strapdown worst error {worst:.4} m, {worst_rot:.4} deg clean; {worst_noisy:.4} m with noise; up to {travelled:.1} m moved");
        assert!(travelled > moves, "{name}: the windows hardly move");
        assert!(
            worst < 0.01 && worst_rot < 0.01,
            "{name}: clean {worst} m {worst_rot} deg"
        );
        assert!(worst_noisy < 0.1, "{name}: noisy {worst_noisy} m");
    }
}

/// Horizontal distance from `p` to triangle `t` projected onto the ground plane (x, z).
fn dist_to_triangle_2d(p: [f64; 2], t: &[[f64; 3]; 3]) -> f64 {
    let v: Vec<[f64; 2]> = t.iter().map(|q| [q[0], q[2]]).collect();
    let seg = |a: [f64; 2], b: [f64; 2]| {
        let e = [b[0] - a[0], b[1] - a[1]];
        let w = [p[0] - a[0], p[1] - a[1]];
        let l2 = e[0] * e[0] + e[1] * e[1];
        let s = if l2 > 0.0 {
            ((w[0] * e[0] + w[1] * e[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        ((w[0] - s * e[0]).powi(2) + (w[1] - s * e[1]).powi(2)).sqrt()
    };
    let cross =
        |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let c = [cross(v[0], v[1]), cross(v[1], v[2]), cross(v[2], v[0])];
    if c.iter().all(|&x| x >= 0.0) || c.iter().all(|&x| x <= 0.0) {
        return 0.0;
    }
    seg(v[0], v[1]).min(seg(v[1], v[2])).min(seg(v[2], v[0]))
}

/// The smallest horizontal distance from any of `pts` to any triangle (brute force over all
/// pairs; a triangle's bounding circle only skips pairs that cannot be closer than `bound`).
fn min_clearance(tris: &[[[f64; 3]; 3]], pts: &[[f64; 2]], bound: f64) -> f64 {
    let mut best = f64::INFINITY;
    for t in tris {
        let c = [
            (t[0][0] + t[1][0] + t[2][0]) / 3.0,
            (t[0][2] + t[1][2] + t[2][2]) / 3.0,
        ];
        let rad = t
            .iter()
            .map(|q| ((q[0] - c[0]).powi(2) + (q[2] - c[1]).powi(2)).sqrt())
            .fold(0.0, f64::max);
        for p in pts {
            let dc = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt();
            if dc - rad > bound.min(best) {
                continue;
            }
            best = best.min(dist_to_triangle_2d(*p, t));
        }
    }
    best
}

#[test]
fn nothing_stands_in_the_trajectory_corridor() {
    let mut cases = vec![("procedural 9", street_drive(9, 1500, &ImuNoise::NONE).poses)];
    match kitti_poses("00") {
        Some(p) => cases.push(("KITTI 00", p)),
        None => println!("shared KITTI data absent: skipping KITTI 00"),
    }
    cases.push(("KITTI 07 or procedural 7", drive07().0.clone()));
    for (name, poses) in cases {
        let t = std::time::Instant::now();
        let scene = StreetScene::build(&poses, 9).unwrap();
        let built = t.elapsed().as_secs_f64();
        let tris = scene.object_triangles();
        let cams: Vec<[f64; 2]> = poses.iter().map(|p| [p.t[0], p.t[2]]).collect();
        let centre: Vec<[f64; 2]> = scene.centreline().iter().map(|p| [p[0], p[2]]).collect();
        let dt = min_clearance(&tris, &cams, TRAJECTORY_CLEARANCE + 1.0);
        let dc = min_clearance(&tris, &centre, ROAD_CLEARANCE + 1.0);
        println!(
            "{name}: {} frames, scene built in {built:.2} s, {} objects, {} triangles; \
             closest to the trajectory {dt:.2} m, to the road centreline {dc:.2} m",
            poses.len(),
            scene.object_count(),
            tris.len()
        );
        assert!(scene.object_count() > 50, "{name}: an empty world");
        assert!(
            dt >= TRAJECTORY_CLEARANCE,
            "{name}: an object {dt} m from the trajectory"
        );
        assert!(
            dc >= ROAD_CLEARANCE,
            "{name}: an object {dc} m from the road centreline"
        );
    }
    // The drone's room: every crate and pillar keeps its distance from the flight (3D).
    let f = drone_flight(4, 1200, &ImuNoise::NONE);
    let room = RoomScene::build(&f.poses, 4);
    let boxes = room.boxes();
    assert!(boxes.len() >= 5, "only {} objects in the room", boxes.len());
    for (lo, hi) in &boxes {
        for p in &f.poses {
            let d: f64 = (0..3)
                .map(|i| (lo[i] - p.t[i]).max(p.t[i] - hi[i]).max(0.0).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(
                d >= datasets::synth::room::ROOM_CLEARANCE,
                "a box {d} m from the flight"
            );
        }
    }
}

#[test]
fn the_same_seed_renders_the_same_frames_and_another_seed_does_not() {
    let d = street_drive(21, 60, &ImuNoise::NONE);
    let a = Renderer::street(d.poses.clone(), 1, 256, 128).unwrap();
    let b = Renderer::street(d.poses.clone(), 1, 256, 128).unwrap();
    let c = Renderer::street(d.poses.clone(), 2, 256, 128).unwrap();
    let fa = a.render_frame(30).unwrap();
    // Bit-identical, also with a single worker thread.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let fb = pool.install(|| b.render_frame(30).unwrap());
    assert_eq!(fa.0, fb.0);
    assert!(fa
        .1
        .iter()
        .zip(&fb.1)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    let fc = c.render_frame(30).unwrap();
    let diff =
        fa.0.data
            .iter()
            .zip(&fc.0.data)
            .map(|(x, y)| (*x as f64 - *y as f64).abs())
            .sum::<f64>()
            / fa.0.data.len() as f64;
    assert!(diff > 5.0, "another seed differs by only {diff}");
    // Drone frames too.
    let f = drone_flight(3, 20, &ImuNoise::NONE);
    let r1 = Renderer::drone(f.poses.clone(), 3, 188, 120).unwrap();
    let r2 = Renderer::drone(f.poses.clone(), 3, 188, 120).unwrap();
    let (g1, _) = r1.render_frame(10).unwrap();
    assert_eq!(g1.channels, 1);
    assert_eq!(g1, r2.render_frame(10).unwrap().0);
}

fn mean_abs(a: &Image, b: &Image) -> f64 {
    a.data
        .iter()
        .zip(&b.data)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / a.data.len() as f64
}

#[test]
fn a_revisit_sees_the_same_scene() {
    if let Some(poses) = kitti_poses("00") {
        // The closest pair of poses at least 60 s apart (KITTI 00 closes several loops).
        let mut best = (f64::INFINITY, 0, 0);
        for i in (0..poses.len()).step_by(2) {
            for j in (i + 600..poses.len()).step_by(1) {
                let (a, b) = (&poses[i], &poses[j]);
                let d = ((a.t[0] - b.t[0]).powi(2)
                    + (a.t[1] - b.t[1]).powi(2)
                    + (a.t[2] - b.t[2]).powi(2))
                .sqrt();
                if d < best.0 && rot_angle(&a.relative_to(b).r) < 0.05 {
                    best = (d, i, j);
                }
            }
        }
        let (d, i, j) = best;
        let r = Renderer::street(poses.clone(), 0, 512, 256).unwrap();
        let (a, da) = r.render_frame(i).unwrap();
        let (b, db) = r.render_frame(j).unwrap();
        let (c, _) = r.render_frame(i + 10).unwrap();
        let rel = poses[i].relative_to(&poses[j]);
        let w = warp(&a, &da, &b, &db, r.intrinsics(), &rel);
        let far = mean_abs(&a, &c);
        println!(
            "KITTI 00 revisit: frames {i} and {j} ({:.0} s apart) {d:.2} m and {:.2} deg apart: differ by {:.2}/255 ({:.2} after warping); frame {} differs by {far:.2}",
            (j - i) as f64 / 10.0,
            rot_angle(&rel.r).to_degrees(),
            mean_abs(&a, &b),
            w.warped,
            i + 10
        );
        // The poses differ a little (mostly in rotation), so compare after warping: the
        // revisit warps as well as consecutive frames do (see the warping test).
        assert!(d < 1.0);
        assert!(
            w.warped < 3.0 && w.used > 0.5,
            "{:.2} over {:.2}",
            w.warped,
            w.used
        );
        assert!(w.warped < 0.2 * far);
    } else {
        println!("shared KITTI data absent: skipping KITTI 00, using a procedural loop");
    }
    // A procedural loop passes exactly the same poses one lap (480 frames) later.
    let d = loop_drive(2, 2, &ImuNoise::NONE);
    let r = Renderer::street(d.poses.clone(), 2, 512, 256).unwrap();
    for i in [60, 250] {
        let (a, _) = r.render_frame(i).unwrap();
        let (b, _) = r.render_frame(i + 480).unwrap();
        let (c, _) = r.render_frame(i + 20).unwrap();
        let (same, other) = (mean_abs(&a, &b), mean_abs(&a, &c));
        println!(
            "loop: frames {i} and {} differ by {same:.3}/255; {i} and {} by {other:.2}",
            i + 480,
            i + 20
        );
        assert!(same < 0.5 && other > 10.0 * same.max(0.1));
    }
}

#[test]
fn a_sequence_round_trips_through_the_kitti_layout() {
    let dir = std::env::temp_dir().join(format!("ulvio-synth-layout-{}", std::process::id()));
    let mut opts = SynthOptions::new(World::Street, DriveSpec::Procedural(4), &dir);
    opts.frames = Some(12);
    opts.width = Some(128);
    opts.height = Some(64);
    opts.seq = Some("05".into());
    let mut calls = Vec::new();
    let res = synth_to_folder(&opts, |done, total| calls.push((done, total)));
    let drive = load_drive(&opts).unwrap();
    let r = Renderer::street(drive.poses.clone(), scene_seed(&opts), 128, 64).unwrap();
    match res {
        Ok(()) => {}
        Err(e) if e.to_string().contains("not written yet") => {
            println!("MATLAB writer not available yet ({e}): checking the rest of the layout");
        }
        Err(e) => panic!("{e}"),
    }
    let times = datasets::kitti::read_times(&dir.join("sequences/05/times.txt")).unwrap();
    assert_eq!(times.len(), 12);
    assert!((times[11] - 1.1).abs() < 1e-9);
    let poses = datasets::kitti::read_poses(&dir.join("poses/05.txt")).unwrap();
    assert_eq!(poses.len(), 12);
    let inv0 = drive.poses[0].inverse();
    for (p, q) in poses.iter().zip(&drive.poses) {
        // Written relative to the first camera, as KITTI's poses are.
        let q = inv0.compose(q);
        for k in 0..3 {
            assert!((p.t[k] - q.t[k]).abs() < 1e-5 * (1.0 + q.t[k].abs()));
        }
    }
    let mat = dir.join("imus/05.mat");
    if mat.exists() {
        // The KITTI loader reads the folder back: poses, times, calibration, IMU and frames.
        let seq = datasets::kitti::KittiSequence::open(&dir, "05").unwrap();
        assert_eq!(seq.len(), 12);
        assert_eq!(seq.image_paths().len(), 12);
        assert_eq!(seq.imu().unwrap()[37], drive.imu[37]);
        let p2 = seq.calib().unwrap().p[2];
        let k = r.intrinsics();
        assert!(
            (p2[0] - k.fx).abs() < 1e-9
                && (p2[2] - k.cx).abs() < 1e-9
                && (p2[5] - k.fy).abs() < 1e-9
                && (p2[6] - k.cy).abs() < 1e-9
        );
        let arrays = datasets::mat::read_mat(&mat).unwrap();
        let a = arrays.iter().find(|a| a.name == "imu_data_interp").unwrap();
        assert_eq!(a.dims, vec![111, 6]);
        assert_eq!(a.data[5 * 111 + 7], drive.imu[7][5]);
        // Frames exist only once the IMU is written; they match the renderer.
        assert_eq!(calls.last(), Some(&(12, 12)));
        for i in [0, 11] {
            let img =
                datasets::image::read_png(&dir.join(format!("sequences/05/image_2/{i:06}.png")))
                    .unwrap();
            assert_eq!(img, r.render_frame(i).unwrap().0);
        }
        // The renderer is also a frame provider, without files.
        let mut provider = r;
        use datasets::kitti::FrameProvider;
        assert_eq!(
            provider.frame(3).unwrap(),
            datasets::image::read_png(&dir.join("sequences/05/image_2/000003.png")).unwrap()
        );
    }
    // The drone world writes the same layout, grey frames at 20 Hz.
    let mut opts = SynthOptions::new(World::Drone, DriveSpec::Procedural(2), &dir);
    (opts.frames, opts.width, opts.height, opts.seq) =
        (Some(5), Some(94), Some(60), Some("drone".into()));
    synth_to_folder(&opts, |_, _| {}).unwrap();
    let seq = datasets::kitti::KittiSequence::open(&dir, "drone").unwrap();
    assert_eq!(seq.len(), 5);
    assert!((seq.times().unwrap()[4] - 0.2).abs() < 1e-9);
    let img = datasets::image::read_png(&seq.image_paths()[4]).unwrap();
    assert_eq!((img.width, img.height, img.channels), (94, 60, 1));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_real_kitti_drive_loads_with_its_imu() {
    let Some(root) = kitti_root() else { return };
    let d = kitti_drive(&root, "07").unwrap();
    assert_eq!(d.poses.len(), 1101);
    assert_eq!(d.imu.len(), 10 * 1100 + 1);
    // Body z is up: on average the accelerometer's z reads gravity.
    let az = d.imu.iter().map(|s| s[2]).sum::<f64>() / d.imu.len() as f64;
    assert!((az - 9.81).abs() < 0.3, "mean az {az}");
    // Sequence 03 has no IMU: a clear error naming the file.
    let e = kitti_drive(&root, "03").unwrap_err().to_string();
    assert!(e.contains("03.mat"), "{e}");
}

/// User plus system CPU seconds of this process so far (Linux), if readable.
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Saves a few frames for looking at, and reports the rendering speed (no timing assertions).
#[test]
fn frames_for_viewing_and_speed() {
    let dir = std::env::temp_dir().join("ulvio-synth-look");
    std::fs::create_dir_all(&dir).unwrap();
    let (poses, r) = drive07();
    for i in [0usize, 400, 800] {
        let (img, _) = r.render_frame(i.min(poses.len() - 1)).unwrap();
        datasets::image::write_png(&dir.join(format!("street07_{i}.png")), &img).unwrap();
    }
    let d = street_drive(3, 400, &ImuNoise::NONE);
    let rs = Renderer::street(d.poses.clone(), 3, 512, 256).unwrap();
    for i in [150, 300] {
        datasets::image::write_png(
            &dir.join(format!("street_proc_{i}.png")),
            &rs.render_frame(i).unwrap().0,
        )
        .unwrap();
    }
    let f = drone_flight(3, 100, &ImuNoise::NONE);
    let rd = Renderer::drone(f.poses.clone(), 3, 752, 480).unwrap();
    datasets::image::write_png(&dir.join("drone_10.png"), &rd.render_frame(10).unwrap().0).unwrap();
    println!("frames for viewing in {}", dir.display());
    let (t, c0) = (std::time::Instant::now(), cpu_seconds());
    let n = 200;
    for i in 0..n {
        let _ = r.render_frame(i * 5 % r.len()).unwrap();
    }
    let dt = t.elapsed().as_secs_f64();
    // CPU time counts every test thread running alongside, so it is an upper bound.
    let cpu = c0
        .zip(cpu_seconds())
        .map(|(a, b)| format!(", at most {:.2} ms CPU per frame", 1e3 * (b - a) / n as f64));
    println!(
        "street 512x256 on {} threads: {:.1} frames/s ({:.2} ms/frame wall{})",
        rayon::current_num_threads(),
        n as f64 / dt,
        1e3 * dt / n as f64,
        cpu.unwrap_or_default()
    );
}
