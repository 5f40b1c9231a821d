//! The metrics against independent reference tools, on the real KITTI 07 ground truth and an
//! estimate made from it by a fixed formula ([`perturbed`]).
//!
//! To remake the reference files: `ULVIO_REFERENCE_OUT=DIR cargo test -p ulvio-datasets --release
//! --test metrics_reference` writes `07_gt.txt`, `07_est.txt` (KITTI) and `07_gt_tum.txt`,
//! `07_est_tum.txt` (TUM) into DIR, byte for byte what the tests read; the commands by each
//! number below then reproduce it.

use datasets::kitti::{read_poses, read_times, write_poses};
use datasets::metrics::{ape_translation, kitti_rel_errors, odometry_errors, Align};
use datasets::trajectory::{pair, read_trajectory, PoseFormat};
use datasets::tum::write_tum;
use std::path::{Path, PathBuf};
use vio_data::pose::{chain, relative_targets, Pose};

/// The shared KITTI folder, or `None` when it is absent ([`test_support::shared`]).
fn shared() -> Option<PathBuf> {
    test_support::shared("data/kitti")
}

/// Where the files go: `$ULVIO_REFERENCE_OUT`, or a fresh temporary folder.
fn out_dir(name: &str) -> PathBuf {
    let d = match std::env::var_os("ULVIO_REFERENCE_OUT") {
        Some(d) => PathBuf::from(d),
        None => {
            std::env::temp_dir().join(format!("ulvio-metrics-ref-{}-{name}", std::process::id()))
        }
    };
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The estimate: every relative pose `[rx, ry, rz, t]` of the ground truth (pair i of n)
/// becomes `[rx + 1e-4 sin(0.05 i), ry + 2e-4, rz, (1 + 0.02 i / n) t]` (a roll wobble, a
/// constant yaw bias of 2e-4 rad a frame about the camera's vertical y axis, and a scale
/// drifting from 1 to 1.02), chained from the identity (spec section 2).
fn perturbed(gt: &[Pose]) -> Vec<Pose> {
    let rel = relative_targets(gt);
    let n = rel.len() as f64;
    let est: Vec<[f64; 6]> = rel
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let (f, s) = (i as f64, 1.0 + 0.02 * i as f64 / n);
            [
                v[0] + 1e-4 * (0.05 * f).sin(),
                v[1] + 2e-4,
                v[2],
                s * v[3],
                s * v[4],
                s * v[5],
            ]
        })
        .collect();
    chain(&est)
}

/// `|got - want| <= tol * |want|`.
fn assert_rel(what: &str, got: f64, want: f64, tol: f64) {
    let err = (got - want).abs() / want.abs();
    assert!(
        err <= tol,
        "{what}: {got} vs reference {want} (relative {err:e})"
    );
}

/// KITTI 07 and its perturbed estimate, written as KITTI files and read back (so the tests see
/// exactly what the reference tools read).
fn kitti_pair(root: &Path, dir: &Path) -> (Vec<Pose>, Vec<Pose>) {
    let gt = read_poses(&root.join("poses/07.txt")).unwrap();
    assert_eq!(gt.len(), 1101);
    let (gp, ep) = (dir.join("07_gt.txt"), dir.join("07_est.txt"));
    write_poses(&gp, &gt).unwrap();
    write_poses(&ep, &perturbed(&gt)).unwrap();
    let est = read_poses(&ep).unwrap();
    assert_eq!(read_poses(&gp).unwrap(), gt);
    (gt, est)
}

// References for the ground truth `../shared/data/kitti/poses/07.txt` (the same numbers as
// `07_gt.txt`) and `07_est.txt`, 1101 poses each.
//
// APE: evo 1.38.1 (pip, Python 3.11.7, numpy 2.4.6), `evo_ape kitti 07.txt 07_est.txt
// --save_results r.zip`, with `-a` (SE(3) Umeyama) and with `-a --correct_scale` (Sim(3)),
// the `rmse` of the zip's stats.json:
const EVO_APE_NONE: f64 = 13.746531730350712;
const EVO_APE_SE3: f64 = 6.40588824626877;
const EVO_APE_SIM3: f64 = 5.01940345322236;
// t_rmse: evo 1.38.1 `evo_rpe kitti 07.txt 07_est.txt --delta 1 --delta_unit f
// --save_results r.zip` (translation part over consecutive frames), `rmse` of stats.json.
// evo's error is the translation of inv(G_rel) P_rel, R_G^T (t_P - t_G), whose norm is the
// spec's |t_P - t_G| only for an orthonormal R_G: KITTI's rotations are printed to 7 digits,
// so the two agree to 1e-8 here (and to 1e-14 on the TUM files below, whose rotations come
// from unit quaternions).
const EVO_RPE_TRANS: f64 = 0.007793999021351663;
// t_rmse and r_rmse exactly as the spec defines them (r_rmse in degrees over Euler vectors, not
// an evo metric): a scratch script outside the repository (`rel_rmse.py kitti 07.txt
// 07_est.txt`) using evo 1.38.1's read_kitti_poses_file, its relative pose
// lie_algebra.relative_se3 (the rigid inverse, as evo_rpe) and
// transformations.euler_from_matrix(R, "sxyz") (Gohlke's transformations.py: R = Rz Ry Rx, the
// spec's convention), numpy float64.
const EVO_SCRIPT_T_RMSE: f64 = 0.007793999096346933;
const EVO_SCRIPT_R_RMSE_DEG: f64 = 0.012153928070050415;
// t_rel (%), r_rel (deg / 100 m): the KITTI odometry devkit's evaluate_odometry.cpp
// (calcSequenceErrors with its helpers, copied unchanged from github.com/YznMur/devkit_odometry
// cpp/evaluate_odometry.cpp, with libviso2's matrix.cpp for its Matrix class), run by a driver
// that reads both files with its loadPoses and averages the segment errors as its saveStats
// does (printing them with %.9e, not %f), all outside the repository, g++ 12.2 -O2. As released
// it keeps distances and errors in float and sums them in float: DEVKIT_FLOAT agrees with ours
// to about 1e-6. With every `float` of it replaced by `double` (the only change: `sed
// 's/float/double/g; s/1\.0f/1.0/g'`), DEVKIT_DOUBLE agrees to 1e-13. Both find 317 segments.
const DEVKIT_FLOAT: (f64, f64) = (2.8052514418959618, 1.695826414413075);
const DEVKIT_DOUBLE: (f64, f64) = (2.805253184663, 1.6958278038938446);
const DEVKIT_SEGMENTS: usize = 317;
// The devkit (double) on the ground truth against itself: t_rel 5.9e-15 %, r_rel 2.4e-8
// deg / 100 m. Its Matrix::inv is an exact (Gauss-Jordan) inverse; with rigid inverses
// (transposes) instead, the same build gives r_rel 0.0058670588846677398 deg / 100 m, the
// rotations' 1e-7 non-orthonormality seen through acos near 1. Ours gives 1.0e-7: rounding
// seen through acos too, so the test asks for below 1e-6.
const DEVKIT_SELF_R_REL_BELOW: f64 = 1e-6;

#[test]
fn kitti07_against_evo_and_the_kitti_devkit() {
    let Some(root) = shared() else { return };
    let dir = out_dir("kitti");
    let (gt, est) = kitti_pair(&root, &dir);
    let none = odometry_errors(&est, &gt, Align::None);
    let se3 = ape_translation(&est, &gt, Align::Se3);
    let sim3 = ape_translation(&est, &gt, Align::Sim3);
    let rel = kitti_rel_errors(&est, &gt).unwrap();
    assert_rel("APE none", none.ate, EVO_APE_NONE, 1e-12);
    assert_rel("APE se3", se3, EVO_APE_SE3, 1e-12);
    assert_rel("APE sim3", sim3, EVO_APE_SIM3, 1e-12);
    assert_rel("t_rmse (evo_rpe)", none.t_rmse, EVO_RPE_TRANS, 1e-7);
    assert_rel("t_rmse", none.t_rmse, EVO_SCRIPT_T_RMSE, 1e-12);
    assert_rel("r_rmse", none.r_rmse, EVO_SCRIPT_R_RMSE_DEG, 1e-12);
    assert_eq!(rel.segments, DEVKIT_SEGMENTS);
    assert_eq!((none.t_rel, none.r_rel), (Some(rel.t_rel), Some(rel.r_rel)));
    assert_rel("t_rel (devkit, double)", rel.t_rel, DEVKIT_DOUBLE.0, 1e-12);
    assert_rel("r_rel (devkit, double)", rel.r_rel, DEVKIT_DOUBLE.1, 1e-12);
    assert_rel(
        "t_rel (devkit as released)",
        rel.t_rel,
        DEVKIT_FLOAT.0,
        2e-6,
    );
    assert_rel(
        "r_rel (devkit as released)",
        rel.r_rel,
        DEVKIT_FLOAT.1,
        2e-6,
    );
    let own = kitti_rel_errors(&gt, &gt).unwrap();
    assert!(
        own.t_rel < 1e-12 && own.r_rel < DEVKIT_SELF_R_REL_BELOW,
        "{own:?}"
    );
}

// References for `07_gt_tum.txt` (the 1101 ground-truth poses at the times of
// sequences/07/times.txt) and `07_est_tum.txt` (the estimate without every third frame,
// i % 3 == 2, stamped 4 ms late: 734 poses), evo 1.38.1 as above, `evo_ape tum 07_gt_tum.txt
// 07_est_tum.txt -a --save_results r.zip` and `evo_rpe tum 07_gt_tum.txt 07_est_tum.txt
// --delta 1 --delta_unit f --save_results r.zip`, `rmse` of stats.json (evo associates within
// 0.01 s by default: 734 pairs), and the scratch script above (`rel_rmse.py tum ...`, which
// associates with evo's sync.associate_trajectories) for r_rmse:
const EVO_TUM_APE_SE3: f64 = 6.408601332288502;
const EVO_TUM_RPE_TRANS: f64 = 0.012326218598827684;
const EVO_TUM_SCRIPT_R_RMSE_DEG: f64 = 0.01920810975654124;

#[test]
fn tum_files_associate_by_time_as_evo_does() {
    let Some(root) = shared() else { return };
    let dir = out_dir("tum");
    let gt = read_poses(&root.join("poses/07.txt")).unwrap();
    let times = read_times(&root.join("sequences/07/times.txt")).unwrap();
    let est = perturbed(&gt);
    let keep: Vec<usize> = (0..gt.len()).filter(|i| i % 3 != 2).collect();
    let (gp, ep) = (dir.join("07_gt_tum.txt"), dir.join("07_est_tum.txt"));
    write_tum(&gp, &times, &gt).unwrap();
    let est_times: Vec<f64> = keep.iter().map(|&i| times[i] + 0.004).collect();
    let est_kept: Vec<Pose> = keep.iter().map(|&i| est[i]).collect();
    write_tum(&ep, &est_times, &est_kept).unwrap();
    let g = read_trajectory(&gp, None).unwrap();
    let e = read_trajectory(&ep, None).unwrap();
    assert_eq!((g.format, e.format), (PoseFormat::Tum, PoseFormat::Tum));
    assert_eq!((g.poses.len(), e.poses.len()), (1101, 734));
    let p = pair(&g, &e).unwrap();
    assert_eq!(p.gt.len(), 734);
    let errs = odometry_errors(&p.est, &p.gt, Align::Se3);
    assert_rel("APE se3 (TUM)", errs.ate, EVO_TUM_APE_SE3, 1e-12);
    assert_rel("t_rmse (TUM)", errs.t_rmse, EVO_TUM_RPE_TRANS, 1e-12);
    assert_rel(
        "r_rmse (TUM)",
        errs.r_rmse,
        EVO_TUM_SCRIPT_R_RMSE_DEG,
        1e-12,
    );
}
