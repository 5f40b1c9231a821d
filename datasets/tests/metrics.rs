//! The metrics of spec section 6 on cases whose answers are worked out by hand.

use datasets::metrics::{
    ape_translation, ddf_accuracy, kitti_rel_errors, r_rel, r_rmse, t_rel, t_rmse, umeyama, Align,
};
use vio_data::pose::{chain, rot_from_euler, rot_z, Pose};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn at(t: [f64; 3]) -> Pose {
    Pose {
        t,
        ..Pose::IDENTITY
    }
}

/// Frames every metre along x for 1 km: 1001 frames.
fn straight_km() -> Vec<Pose> {
    (0..=1000).map(|k| at([k as f64, 0.0, 0.0])).collect()
}

/// A 3-D curve that is not a straight line, so alignments are fully determined.
fn helix(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|k| {
            let a = 0.1 * k as f64;
            Pose {
                r: rot_z(a),
                t: [5.0 * a.cos(), 5.0 * a.sin(), 0.05 * k as f64],
            }
        })
        .collect()
}

// On `straight_km` with 1 m steps the end frame of a segment of length L from frame a is
// b = a + L + 1 (the first frame *beyond* L), so every segment is L + 1 m long. Starts are
// a = 0, 10, ..., and a segment fits when a + L + 1 <= 1000, i.e. a <= 999 - L: 90 starts for
// L = 100, 80 for 200, ..., 20 for 800; 440 segments in all. An error proportional to the
// segment length, e * (L + 1), averages to e * (1 + K / 440) per metre with
// K = sum_L n_L / L = 90/100 + 80/200 + 70/300 + 60/400 + 50/500 + 40/600 + 30/700 + 20/800.
const SEGMENTS: usize = 440;
fn overshoot_factor() -> f64 {
    let k = 0.9 + 0.4 + 70.0 / 300.0 + 0.15 + 0.1 + 40.0 / 600.0 + 30.0 / 700.0 + 0.025;
    1.0 + k / 440.0
}

#[test]
fn rmse_of_three_hand_made_pairs() {
    let est = [
        [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        [0.01, 0.0, 0.0, 0.0, 2.0, 0.0],
        [0.0, 0.0, -0.02, 0.0, 0.0, 0.0],
    ];
    let gt = [[0.0; 6], [0.0; 6], [0.0, 0.0, 0.0, 0.0, 0.0, 3.0]];
    // Squared translation errors 1, 4, 9: sqrt(14 / 3) = 2.1602 m.
    assert!(close(t_rmse(&est, &gt), (14.0f64 / 3.0).sqrt(), 1e-12));
    // Squared rotation errors 0, 1e-4, 4e-4 rad^2: sqrt(5e-4 / 3) rad = 0.73969 deg.
    let r = r_rmse(&est, &gt);
    assert!(close(r, 0.739_689, 1e-5), "{r}");
    assert!(close(
        r,
        (5e-4f64 / 3.0).sqrt() * 180.0 / std::f64::consts::PI,
        1e-12
    ));
    assert_eq!(t_rmse(&est, &est), 0.0);
    assert!(t_rmse(&est[..2], &gt).is_nan() && r_rmse(&[], &[]).is_nan());
}

#[test]
fn a_perfect_estimate_scores_zero_everywhere() {
    let gt: Vec<Pose> = (0..1200)
        .map(|k| {
            let a = 0.003 * k as f64;
            Pose {
                r: rot_from_euler([0.01 * a.sin(), 0.02 * a, a]),
                t: [60.0 * a.sin(), 60.0 * (1.0 - a.cos()), 0.5 * a],
            }
        })
        .collect();
    let e = kitti_rel_errors(&gt, &gt).expect("a 1.2 km path fits segments");
    assert!(e.segments > 0);
    assert!(e.t_rel.abs() < 1e-9 && e.r_rel.abs() < 1e-6, "{e:?}");
    for align in [Align::None, Align::Se3, Align::Sim3] {
        assert!(ape_translation(&gt, &gt, align) < 1e-9, "{align:?}");
    }
}

#[test]
fn one_percent_scale_error_on_a_straight_km() {
    let gt = straight_km();
    let est: Vec<Pose> = gt.iter().map(|p| at([1.01 * p.t[0], 0.0, 0.0])).collect();
    let e = kitti_rel_errors(&est, &gt).unwrap();
    assert_eq!(e.segments, SEGMENTS);
    // E = inv(de) dg has t_E = d - 1.01 d over a segment of d = L + 1 m: 1 % of its length,
    // so t_rel is 1 % times the overshoot factor (1.004359 %), and no rotation.
    assert!(close(e.t_rel, overshoot_factor(), 1e-9), "{e:?}");
    assert!(close(e.t_rel, 1.004_359, 1e-6), "{e:?}");
    assert_eq!(e.r_rel, 0.0);
}

#[test]
fn constant_yaw_drift_per_frame() {
    let gt = straight_km();
    // Every estimated step goes 1 m forward and turns by d about z, so over a segment of
    // L + 1 frames R_E = Rz(-(L + 1) d): angle (L + 1) d, error d (L + 1) / L per metre.
    let d = 1e-4;
    let steps = vec![[0.0, 0.0, d, 1.0, 0.0, 0.0]; 1000];
    let est = chain(&steps);
    let want = d * overshoot_factor() * 180.0 / std::f64::consts::PI * 100.0;
    let got = r_rel(&est, &gt).unwrap();
    assert!(close(got, want, 1e-9), "{got} vs {want}");
    assert!(close(got, 0.575_455, 1e-6), "{got}");
}

#[test]
fn no_segment_fits_or_lengths_differ() {
    let short: Vec<Pose> = (0..60).map(|k| at([k as f64, 0.0, 0.0])).collect();
    assert_eq!(kitti_rel_errors(&short, &short), None);
    // 101 m from frame 0 is the first frame past 100 m: exactly one segment fits.
    let just: Vec<Pose> = (0..=101).map(|k| at([k as f64, 0.0, 0.0])).collect();
    assert_eq!(kitti_rel_errors(&just, &just).unwrap().segments, 1);
    let gt = straight_km();
    assert_eq!(t_rel(&gt[..500], &gt), None);
    let mut holed = gt.clone();
    holed[3].t[1] = f64::NAN;
    assert_eq!(kitti_rel_errors(&holed, &holed), None);
}

#[test]
fn alignment_removes_what_it_should_and_nothing_else() {
    let gt = helix(100);
    // A pure offset of (3, 4, 0): 5 m everywhere without alignment, nothing with it.
    let shifted: Vec<Pose> = gt
        .iter()
        .map(|p| at([p.t[0] + 3.0, p.t[1] + 4.0, p.t[2]]))
        .collect();
    assert!(close(
        ape_translation(&shifted, &gt, Align::None),
        5.0,
        1e-12
    ));
    assert!(ape_translation(&shifted, &gt, Align::Se3) < 1e-9);

    // A rigid motion of the whole estimate.
    let t = Pose {
        r: rot_from_euler([0.3, -0.5, 1.2]),
        t: [10.0, -4.0, 2.0],
    };
    let moved: Vec<Pose> = gt.iter().map(|p| t.compose(p)).collect();
    assert!(ape_translation(&moved, &gt, Align::None) > 1.0);
    assert!(ape_translation(&moved, &gt, Align::Se3) < 1e-9);
    assert!(ape_translation(&moved, &gt, Align::Sim3) < 1e-9);

    // The corners of a square (|p| = sqrt 2, centroid 0), doubled and moved rigidly. SE(3)
    // undoes the motion but not the scale: residual |2p - p| = |p|, RMSE sqrt 2. Sim(3) undoes
    // both with s = 1/2.
    let sq = [
        [1.0, 1.0, 0.0],
        [-1.0, 1.0, 0.0],
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
    ];
    let g: Vec<Pose> = sq.iter().map(|&p| at(p)).collect();
    let big: Vec<Pose> = sq
        .iter()
        .map(|p| at(t.apply(&[2.0 * p[0], 2.0 * p[1], 2.0 * p[2]])))
        .collect();
    assert!(close(
        ape_translation(&big, &g, Align::Se3),
        2f64.sqrt(),
        1e-9
    ));
    assert!(ape_translation(&big, &g, Align::Sim3) < 1e-9);
    assert!(ape_translation(&big, &g, Align::None) > 5.0);
    let src: Vec<[f64; 3]> = big.iter().map(|p| p.t).collect();
    let sim = umeyama(&src, &sq, true).unwrap();
    assert!(close(sim.s, 0.5, 1e-12), "{}", sim.s);

    assert!(ape_translation(&gt[..3], &gt, Align::Se3).is_nan());
}

#[test]
fn ddf_accuracy_counts_matches() {
    assert_eq!(ddf_accuracy(&[0, 1, 1, 2], &[0, 1, 2, 2]), 0.75);
    assert_eq!(ddf_accuracy(&[3; 5], &[3; 5]), 1.0);
    assert!(ddf_accuracy(&[0], &[0, 1]).is_nan() && ddf_accuracy(&[], &[]).is_nan());
}
