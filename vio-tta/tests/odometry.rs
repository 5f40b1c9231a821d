//! The streaming odometry against independent answers: a source-domain frame changes no bit; a
//! known-domain frame moves only its row, by exactly the SGD update of the gradient the tape
//! gives on a separate copy of the model; rejected inputs leave every field as it was; open-set
//! rows are created and followed; non-finite steps are skipped.

use tensor::{Shape, Threads};
use vio_model::net::{pose_loss, ALPHA};
use vio_model::{ForwardOpts, UlVio};
use vio_tta::experimental::{DistanceMap, DistanceMaps};
use vio_tta::{
    Config, ImuSample, ImuWindow, OpenSet, Optimizer, Origin, SpeedFilter, TtaError, Update,
};

mod common;
use common::*;

/// Runs `f` on two threads that flush subnormals, as an application would.
fn pooled<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    Threads::new(2).unwrap().install(f)
}

/// The tape's own gradient of `L_TTA` w.r.t. the visual BatchNorm gamma/beta, on a fresh copy
/// of model `seed` whose gamma/beta are `row`: returns (fused pose, inertial pose, loss, the
/// gradient as one row).
fn tape_gradient(
    seed: u64,
    row: &[f32],
    pair: &[f32],
    imu: &[f32],
) -> ([f32; 6], [f32; 6], f32, Vec<f32>) {
    let mut m = model(seed);
    let bn = m.visual_bn_params();
    let mut rest = row;
    for &id in &bn {
        let v = m.params_mut().get_mut(id).value.data_mut();
        let (head, tail) = rest.split_at(v.len());
        v.copy_from_slice(head);
        rest = tail;
    }
    m.params_mut().set_requires_grad_where(false, |_| true);
    for &id in &bn {
        m.params_mut().set_requires_grad(id, true);
    }
    m.graph.reset();
    let p = m
        .graph
        .input_with(Shape::from([1, 6, H, W]), false, |d| {
            d.copy_from_slice(pair)
        })
        .unwrap();
    let i = m
        .graph
        .input_with(Shape::from([1, 11, 6]), false, |d| d.copy_from_slice(imu))
        .unwrap();
    let out = m.forward(p, i, ForwardOpts::eval()).unwrap();
    let yi = m.graph.value(out.pose_inertial.unwrap()).clone();
    let label = m.graph.input(&yi, false).unwrap();
    let loss = pose_loss(&mut m.graph, out.pose_fused, label, ALPHA).unwrap();
    let lv = m.graph.value(loss).data()[0];
    let mut f = [0.0; 6];
    f.copy_from_slice(m.graph.value(out.pose_fused).data());
    let mut yi6 = [0.0; 6];
    yi6.copy_from_slice(yi.data());
    m.graph.backward(loss).unwrap();
    let g = bn
        .iter()
        .flat_map(|&id| m.params().get(id).grad.data().to_vec())
        .collect();
    (f, yi6, lv, g)
}

#[test]
fn a_source_frame_changes_no_bit_and_a_domain_frame_takes_exactly_one_sgd_step() {
    let seed = 3;
    let lr = 0.05;
    let mut cfg = Config::new(W, H);
    cfg.optimizer = Optimizer::sgd(lr);
    // The tape's gradient below is of the spec's loss (beta = 1), the distance by hand the
    // spec's Euclidean one (the whitened one is checked in tests/matching.rs).
    cfg.beta = 1.0;
    cfg.matching = vio_tta::Metric::Euclidean;
    pooled(|| {
        let mut o = calibrated(seed, cfg);
        let untouched = params_bits(&model(seed));
        // Source frames: pairs of clean frames match row 0; nothing moves.
        let before = snapshot(&o);
        assert_eq!(before.params, untouched, "calibration changes no parameter");
        assert!(o
            .feed(&clean(100), 0.0, &imu_for_frame(0))
            .unwrap()
            .is_none());
        let e = o.feed(&clean(101), DT, &imu_for_frame(1)).unwrap().unwrap();
        assert_eq!(e.domain.k, 0);
        assert_eq!(e.update, Update::Frozen);
        let after = snapshot(&o);
        assert_eq!(after.params, untouched, "a k = 0 frame changed a parameter");
        assert_eq!(after.rows, before.rows);
        assert_eq!(after.proxies, before.proxies);

        // A second domain, so that "only row k" is checked against another adapted row too.
        let other: Vec<Vec<f32>> = (0..2)
            .map(|i| {
                pair(
                    &clean(300 + i).iter().map(|v| -v).collect::<Vec<_>>(),
                    &clean(301),
                )
            })
            .collect();
        assert_eq!(o.add_domain(&other).unwrap(), 2);
        let rows0 = snapshot(&o).rows;

        // A dark pair, the calibration's own first pair: nearest to proxy 1.
        o.reset();
        o.feed(&dark(200), 0.0, &imu_for_frame(0)).unwrap();
        let row1 = o.dictionary().row(1).to_vec();
        let e = o.feed(&dark(201), DT, &imu_for_frame(1)).unwrap().unwrap();
        assert_eq!(e.domain.k, 1);
        let d1 = o.domains().proxies()[1].ddf;
        let by_hand = e
            .ddf
            .iter()
            .zip(&d1)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f32>()
            .sqrt();
        assert!(
            (e.domain.distance - by_hand).abs() <= 1e-5 * by_hand,
            "{} vs {by_hand}",
            e.domain.distance
        );
        assert_eq!(e.update, Update::Applied);
        let (f, yi, loss, g) =
            tape_gradient(seed, &row1, &pair(&dark(200), &dark(201)), &window(0));
        for (a, b) in e
            .fused
            .to_array()
            .iter()
            .zip(&f)
            .chain(e.inertial.to_array().iter().zip(&yi))
        {
            assert!(
                (a - b).abs() < 1e-5,
                "{:?} {:?} vs the tape's {f:?} {yi:?}",
                e.fused,
                e.inertial
            );
        }
        assert!(
            (e.loss - loss).abs() <= 1e-4 * loss.max(1.0),
            "{} vs {loss}",
            e.loss
        );
        let new = o.dictionary().row(1);
        let largest = g.iter().fold(0.0f32, |m, x| m.max((lr * x).abs()));
        assert!(
            largest > 1e-4,
            "the update ({largest}) must dwarf the tolerance"
        );
        for (i, ((&old, &n), &gi)) in row1.iter().zip(new).zip(&g).enumerate() {
            assert!(
                (old - lr * gi - n).abs() <= 1e-6 * (1.0 + old.abs()),
                "row 1 value {i}: {old} - {lr} x {gi} != {n}"
            );
        }
        let after = snapshot(&o);
        assert_eq!(after.rows[0], rows0[0], "the source row was written");
        assert_eq!(after.rows[2], rows0[2], "another domain's row moved");
        // The model holds row 1 now, and no other parameter moved.
        let bn: Vec<String> = o
            .model()
            .visual_bn_params()
            .iter()
            .map(|&id| o.model().params().get(id).name.clone())
            .collect();
        let mut at = 0;
        for ((name, now), (_, was)) in after.params.iter().zip(&untouched) {
            if bn.contains(name) {
                assert_eq!(now, &bits(&new[at..at + now.len()]), "{name} is not row 1");
                at += now.len();
            } else {
                assert_eq!(now, was, "{name} must stay frozen");
            }
        }
        // Back to the source: the model holds row 0 again, bit for bit the original weights.
        let rows1 = snapshot(&o).rows;
        o.reset();
        o.feed(&clean(102), 0.0, &imu_for_frame(0)).unwrap();
        let e = o.feed(&clean(103), DT, &imu_for_frame(1)).unwrap().unwrap();
        assert_eq!((e.domain.k, e.update), (0, Update::Frozen));
        assert_eq!(snapshot(&o).params, untouched);
        assert_eq!(snapshot(&o).rows, rows1);
    });
}

#[test]
fn a_source_frame_gives_the_poses_of_a_fresh_full_forward_to_the_bit() {
    // Frames matched to row 0 are not stepped: their poses must be those of a full forward of
    // a fresh copy of the model on the tape, to the bit, and the loss its loss.
    let seed = 5;
    let mut cfg = Config::new(W, H);
    // The tape's loss below is the spec's: beta 1, the decoder's pose as the label.
    (cfg.beta, cfg.speed) = (1.0, None);
    pooled(|| {
        let mut o = calibrated(seed, cfg);
        let row0 = o.dictionary().row(0).to_vec();
        for (f, j) in [(110, 0), (111, 1), (112, 2)] {
            let e = o.feed(&clean(f), DT * j as f64, &imu_for_frame(j)).unwrap();
            let Some(e) = e else { continue };
            assert_eq!((e.domain.k, e.update), (0, Update::Frozen));
            let (fused, inertial, loss, _) =
                tape_gradient(seed, &row0, &pair(&clean(f - 1), &clean(f)), &window(j - 1));
            assert_eq!(bits(&e.fused.to_array()), bits(&fused), "fused, frame {f}");
            assert_eq!(
                bits(&e.inertial.to_array()),
                bits(&inertial),
                "inertial, frame {f}"
            );
            assert!(
                (e.loss - loss).abs() <= 1e-6 * loss.max(1e-6),
                "{} vs {loss}",
                e.loss
            );
        }
    });
}

#[test]
fn rejected_inputs_leave_every_field_unchanged() {
    let cfg = Config::new(W, H);
    pooled(|| {
        let mut o = calibrated(5, cfg.clone());
        let mut twin = calibrated(5, cfg);
        // Start not calibrated: a push is refused.
        let mut bare = Odometry::new(model(5), Config::new(W, H)).unwrap();
        assert!(matches!(
            bare.feed(&clean(1), 0.0, &imu_for_frame(0)),
            Err(TtaError::NotCalibrated)
        ));
        assert_eq!(snapshot(&bare).frames, 0);

        // First frame: an IMU stream that starts after it cannot cover the next interval.
        let late = [ImuSample::new(0.05, imu_values(0, 5))];
        let mut late_o = calibrated(5, Config::new(W, H));
        late_o.push_imu_many(&late).unwrap();
        let s0 = snapshot(&late_o);
        assert!(matches!(
            late_o.push(&dark(1), 0.0),
            Err(TtaError::ImuCoverage { .. })
        ));
        assert_eq!(snapshot(&late_o), s0);
        // Two good frames (one adapting step), mirrored on the twin.
        for odo in [&mut o, &mut twin] {
            odo.feed(&dark(1), 0.0, &imu_for_frame(0)).unwrap();
            let e = odo.feed(&dark(2), DT, &imu_for_frame(1)).unwrap().unwrap();
            assert_eq!(e.update, Update::Applied);
        }
        let good = imu_for_frame(2);
        let mut nan_imu = good.clone();
        nan_imu[4].values[2] = f32::NAN;
        let mut inf_time = good.clone();
        inf_time[3].time = f64::INFINITY;
        let mut unordered = good.clone();
        unordered.swap(2, 3);
        let repeated_kept = [ImuSample::new(DT, imu_values(1, 0))]; // the kept sample's time
        let short = good[..9].to_vec(); // ends before the frame's time
        let t = 2.0 * DT;
        // Bad IMU samples are refused whole, before any is buffered.
        let s = snapshot(&o);
        let imu_cases: Vec<(&str, Result<(), TtaError>)> = vec![
            ("NaN IMU value", o.push_imu_many(&nan_imu)),
            ("infinite IMU time", o.push_imu_many(&inf_time)),
            ("IMU out of order", o.push_imu_many(&unordered)),
            ("IMU time repeated", o.push_imu_many(&repeated_kept)),
            ("NaN IMU value, alone", o.push_imu(nan_imu[4])),
        ];
        for (what, r) in imu_cases {
            let e = r.expect_err(what);
            let ok = match what {
                "NaN IMU value" => matches!(e, TtaError::NonFiniteImu { index: 4 }),
                "infinite IMU time" => matches!(e, TtaError::NonFiniteImu { index: 3 }),
                "IMU out of order" => matches!(e, TtaError::ImuOrder { index: 3, .. }),
                "IMU time repeated" => matches!(e, TtaError::ImuOrder { index: 0, .. }),
                _ => matches!(e, TtaError::NonFiniteImu { index: 0 }),
            };
            assert!(ok, "{what}: {e:?}");
            assert_eq!(snapshot(&o), s, "{what} changed the odometry");
        }
        // Too few samples for the interval: none, then all but the last.
        for (what, samples) in [
            ("no IMU samples", &[][..]),
            ("too few IMU samples", &short[..]),
        ] {
            o.push_imu_many(samples).unwrap();
            let s = snapshot(&o);
            let e = o.push(&dark(3), t).expect_err(what);
            assert!(
                matches!(e, TtaError::ImuCoverage { to, .. } if to == t),
                "{what}: {e:?}"
            );
            assert_eq!(snapshot(&o), s, "{what} changed the odometry");
        }
        o.push_imu_many(&good[9..]).unwrap();
        let s = snapshot(&o);
        let mut nan_frame = dark(3);
        nan_frame[77] = f32::NAN;
        let mut inf_frame = dark(3);
        inf_frame[5] = f32::INFINITY;
        let cases: Vec<(&str, Result<_, TtaError>)> = vec![
            ("short frame", o.push(&dark(3)[1..], t)),
            ("long frame", o.push(&[dark(3), vec![0.0]].concat(), t)),
            ("a pair", o.push(&pair(&dark(3), &dark(3)), t)),
            ("NaN pixel", o.push(&nan_frame, t)),
            ("infinite pixel", o.push(&inf_frame, t)),
            ("time repeated", o.push(&dark(3), DT)),
            ("time backwards", o.push(&dark(3), 0.5 * DT)),
            ("NaN time", o.push(&dark(3), f64::NAN)),
            ("infinite time", o.push(&dark(3), f64::INFINITY)),
        ];
        for (what, r) in cases {
            let e = r.expect_err(what);
            let ok = match what {
                "short frame" | "long frame" | "a pair" => {
                    matches!(e, TtaError::FrameSize { want, .. } if want == 3 * H * W)
                }
                "NaN pixel" => matches!(e, TtaError::NonFinitePixel { index: 77 }),
                "infinite pixel" => matches!(e, TtaError::NonFinitePixel { index: 5 }),
                _ => matches!(e, TtaError::Timestamp { previous: Some(p), .. } if p == DT),
            };
            assert!(ok, "{what}: {e:?}");
            assert_eq!(snapshot(&o), s, "{what} changed the odometry");
        }
        // The hidden state too (kept pair, optimizer): the next good frame gives the twin's
        // answer to the bit.
        let a = o.push(&dark(3), t).unwrap().unwrap();
        let b = twin.feed(&dark(3), t, &good).unwrap().unwrap();
        assert_eq!(
            (a.fused, a.inertial, a.pose, a.loss),
            (b.fused, b.inertial, b.pose, b.loss)
        );
        assert_eq!(snapshot(&o), snapshot(&twin));
    });
}

#[test]
fn the_pose_chains_the_fused_relative_poses_from_the_identity() {
    pooled(|| {
        let mut o = calibrated(7, Config::new(W, H));
        o.feed(&clean(10), 0.0, &imu_for_frame(0)).unwrap();
        let mut p = vio_tta::Pose::IDENTITY.to_matrix();
        for i in 1..4 {
            let e = o
                .feed(&clean(10 + i as u64), i as f64 * DT, &imu_for_frame(i))
                .unwrap()
                .unwrap();
            // P_(i+1) = P_i [R | t] with R = Rz Ry Rx, multiplied out by hand.
            let [rx, ry, rz, tx, ty, tz] = e.fused.to_array().map(|v| v as f64);
            let rxm = [
                [1.0, 0.0, 0.0],
                [0.0, rx.cos(), -rx.sin()],
                [0.0, rx.sin(), rx.cos()],
            ];
            let rym = [
                [ry.cos(), 0.0, ry.sin()],
                [0.0, 1.0, 0.0],
                [-ry.sin(), 0.0, ry.cos()],
            ];
            let rzm = [
                [rz.cos(), -rz.sin(), 0.0],
                [rz.sin(), rz.cos(), 0.0],
                [0.0, 0.0, 1.0],
            ];
            let mul = |a: [[f64; 3]; 3], b: [[f64; 3]; 3]| {
                let mut c = [[0.0; 3]; 3];
                for r in 0..3 {
                    for k in 0..3 {
                        c[r][k] = (0..3).map(|j| a[r][j] * b[j][k]).sum();
                    }
                }
                c
            };
            let r = mul(mul(rzm, rym), rxm);
            let t = [tx, ty, tz];
            let mut q = [[0.0; 4]; 3];
            for row in 0..3 {
                for col in 0..3 {
                    q[row][col] = (0..3).map(|j| p[row][j] * r[j][col]).sum();
                }
                q[row][3] = (0..3).map(|j| p[row][j] * t[j]).sum::<f64>() + p[row][3];
            }
            p = [q[0], q[1], q[2], [0.0, 0.0, 0.0, 1.0]];
            for (a, b) in e.pose.to_matrix().iter().flatten().zip(p.iter().flatten()) {
                assert!((a - b).abs() < 1e-12, "{:?} vs {p:?}", e.pose);
            }
            assert_eq!(o.pose(), &e.pose);
        }
    });
}

#[test]
fn open_set_rows_are_created_followed_and_capped() {
    let mut cfg = Config::new(W, H);
    cfg.optimizer = Optimizer::sgd(1e-3);
    cfg.open_set = Some(OpenSet::new(3.0, 1));
    pooled(|| {
        let mut o = calibrated(9, cfg);
        let calibrated_proxies = o.domains().proxies().to_vec();
        // Inverted, bright frames: far from the clean and the dark proxies.
        let bright = |s: u64| {
            clean(s)
                .iter()
                .map(|v| (0.5 - v * 0.5).min(0.5))
                .collect::<Vec<_>>()
        };
        let ddf1 = o.pair_ddf(&pair(&bright(1), &bright(2))).unwrap();
        assert!(o.domains().is_novel(&ddf1, 3.0));
        o.feed(&bright(1), 0.0, &imu_for_frame(0)).unwrap();
        let e = o.feed(&bright(2), DT, &imu_for_frame(1)).unwrap().unwrap();
        assert!(e.domain.created);
        assert_eq!(e.domain.k, 2);
        assert_eq!(e.ddf, ddf1);
        assert_eq!(e.update, Update::Applied);
        assert_eq!(o.dictionary().rows(), 3);
        let p = o.domains().proxies()[2];
        assert_eq!((p.origin, p.frames, p.ddf), (Origin::Created, 1, ddf1));
        // Its radius: the mean of the calibrated radii.
        let want = (calibrated_proxies[0].radius + calibrated_proxies[1].radius) / 2.0;
        assert!((p.radius - want).abs() <= 1e-6 * want);
        // Its row started as the source's and took one step.
        assert_ne!(o.dictionary().row(2), o.dictionary().row(0));
        // The next bright pair matches it, and the proxy moves to the mean of the two ddfs.
        let ddf2 = o.pair_ddf(&pair(&bright(2), &bright(3))).unwrap();
        let e = o
            .feed(&bright(3), 2.0 * DT, &imu_for_frame(2))
            .unwrap()
            .unwrap();
        assert_eq!((e.domain.k, e.domain.created), (2, false));
        let p = o.domains().proxies()[2];
        assert_eq!(p.frames, 2);
        for i in 0..32 {
            let mean = (ddf1[i] + ddf2[i]) / 2.0;
            assert!((p.ddf[i] - mean).abs() <= 1e-6 * (1.0 + mean.abs()));
        }
        // Calibrated proxies never moved, though frames matched near them.
        o.feed(&dark(201), 3.0 * DT, &imu_for_frame(3)).unwrap();
        let e = o
            .feed(&dark(202), 4.0 * DT, &imu_for_frame(4))
            .unwrap()
            .unwrap();
        assert_eq!(e.domain.k, 1);
        assert_eq!(&o.domains().proxies()[..2], &calibrated_proxies[..]);
        // The cap: a further novel domain (noise) takes its nearest row instead of a new one.
        let noise = |s: u64| {
            let mut r = tensor::dropout::SplitMix64(s);
            (0..3 * H * W)
                .map(|_| r.uniform() - 0.5)
                .collect::<Vec<_>>()
        };
        let dn = o.pair_ddf(&pair(&noise(1), &noise(2))).unwrap();
        assert!(
            o.domains().is_novel(&dn, 3.0),
            "the noise pair should be novel"
        );
        o.reset();
        o.feed(&noise(1), 0.0, &imu_for_frame(0)).unwrap();
        let e = o.feed(&noise(2), DT, &imu_for_frame(1)).unwrap().unwrap();
        assert!(!e.domain.created);
        assert_eq!(e.domain.k, o.domains().nearest(&dn).unwrap().0);
        assert_eq!(o.dictionary().rows(), 3);
    });
}

#[test]
fn the_ddf_ignores_the_adapted_row() {
    // The ddf's i2 uses the source conv1 BatchNorm: adapting a row (with a large rate, so conv1's
    // gamma/beta in it move) leaves a pair's ddf bit for bit as it was, and the ddf equals the
    // tape's own (mean_std of o1 and of the source i2).
    let mut cfg = Config::new(W, H);
    cfg.optimizer = Optimizer::sgd(10.0);
    pooled(|| {
        let mut o = calibrated(11, cfg);
        let probe = pair(&dark(5), &clean(6));
        let before = o.pair_ddf(&probe).unwrap();
        o.feed(&dark(200), 0.0, &imu_for_frame(0)).unwrap();
        let e = o.feed(&dark(201), DT, &imu_for_frame(1)).unwrap().unwrap();
        assert_eq!((e.domain.k, e.update), (1, Update::Applied));
        let l1 = o.model().visual.layers[0].bn.gamma;
        assert_ne!(
            o.model().params().get(l1).value.data(),
            &[1.0f32; 8][..],
            "conv1's gamma in row 1 moved"
        );
        assert_eq!(o.pair_ddf(&probe).unwrap(), before);
        let mut m = model(11);
        m.graph.reset();
        let p = m
            .graph
            .input_with(Shape::from([1, 6, H, W]), false, |d| {
                d.copy_from_slice(&probe)
            })
            .unwrap();
        let i = m
            .graph
            .input_with(Shape::from([1, 11, 6]), false, |d| d.fill(0.0))
            .unwrap();
        let out = m
            .forward(
                p,
                i,
                ForwardOpts {
                    ddf: true,
                    ..ForwardOpts::eval()
                },
            )
            .unwrap();
        let want = m.graph.value(out.ddf.unwrap()).data();
        for (a, b) in before.iter().zip(want) {
            assert!(
                (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                "{before:?} vs {want:?}"
            );
        }
    });
}

#[test]
fn a_non_finite_step_is_skipped_and_the_row_keeps_its_values() {
    pooled(|| {
        // Finite but huge IMU values overflow the pseudo-label: the loss is infinite.
        let mut o = calibrated(13, Config::new(W, H));
        let huge = |f: usize| {
            imu_for_frame(f)
                .into_iter()
                .map(|mut s| {
                    s.values = [3e37; 6];
                    s
                })
                .collect::<Vec<_>>()
        };
        let rows = snapshot(&o).rows;
        o.feed(&dark(200), 0.0, &huge(0)).unwrap();
        let e = o.feed(&dark(201), DT, &huge(1)).unwrap().unwrap();
        assert_eq!(e.domain.k, 1);
        assert!(!e.loss.is_finite(), "loss {}", e.loss);
        assert_eq!(e.update, Update::Skipped);
        assert_eq!(snapshot(&o).rows, rows);
    });
}

#[test]
fn adam_steps_each_row_with_its_own_moments() {
    // With Adam, the first step of a row moves each value by about lr (bias-corrected m / sqrt v
    // is sign(g)), whatever another row did before: its moments are its own.
    let lr = 1e-3;
    let mut cfg = Config::new(W, H);
    cfg.optimizer = Optimizer::adam(lr);
    pooled(|| {
        let mut o = calibrated(17, cfg);
        let other: Vec<Vec<f32>> = vec![pair(
            &clean(300).iter().map(|v| -v).collect::<Vec<_>>(),
            &clean(301),
        )];
        assert_eq!(o.add_domain(&other).unwrap(), 2);
        for (k, frames) in [
            (1, [dark(200), dark(201)]),
            (2, [clean(300).iter().map(|v| -v).collect(), clean(301)]),
        ] {
            o.reset();
            let before = o.dictionary().row(k).to_vec();
            o.feed(&frames[0], 0.0, &imu_for_frame(0)).unwrap();
            let e = o.feed(&frames[1], DT, &imu_for_frame(1)).unwrap().unwrap();
            assert_eq!((e.domain.k, e.update), (k, Update::Applied));
            let moved: Vec<f32> = o
                .dictionary()
                .row(k)
                .iter()
                .zip(&before)
                .map(|(a, b)| (a - b).abs())
                .collect();
            let full = moved.iter().filter(|&&d| (d - lr).abs() < 1e-5).count();
            assert!(
                full > moved.len() / 2,
                "row {k}: {full} of {} values moved by lr",
                moved.len()
            );
            assert!(moved.iter().all(|&d| d <= lr * 1.01));
        }
    });
}

#[test]
fn construction_checks_its_arguments() {
    assert!(matches!(
        Odometry::new(UlVio::new(1, false), Config::new(W, H)),
        Err(TtaError::Model(_))
    ));
    assert!(Odometry::new(model(1), Config::new(W, 0)).is_err());
    assert!(Odometry::new(model(1), Config::new(W, 32)).is_ok());
    let mut c = Config::new(W, H);
    c.optimizer = Optimizer::sgd(f32::NAN);
    assert!(matches!(Odometry::new(model(1), c), Err(TtaError::Arg(_))));
    for beta in [-0.1, f32::NAN, f32::INFINITY] {
        let mut c = Config::new(W, H);
        c.beta = beta;
        assert!(
            matches!(Odometry::new(model(1), c), Err(TtaError::Arg(_))),
            "beta {beta}"
        );
    }
    let mut c = Config::new(W, H);
    c.beta = 0.0;
    assert!(Odometry::new(model(1), c).is_ok());
    let mut c = Config::new(W, H);
    c.open_set = Some(OpenSet::new(0.0, 2));
    assert!(matches!(Odometry::new(model(1), c), Err(TtaError::Arg(_))));
    let mut o = Odometry::new(model(1), Config::new(W, H)).unwrap();
    assert!(matches!(
        o.add_domain([pair(&dark(1), &dark(2))]),
        Err(TtaError::NotCalibrated)
    ));
    assert!(matches!(
        o.calibrate_source(Vec::<Vec<f32>>::new()),
        Err(TtaError::Arg(_))
    ));
    assert!(matches!(
        o.pair_ddf(&clean(1)),
        Err(TtaError::FrameSize { .. })
    ));
}

use vio_tta::Odometry;

#[test]
fn a_loss_far_above_the_rows_level_is_skipped_unless_the_guard_is_off() {
    // A row warmed up on ordinary frames, then one pair whose IMU is 300 times too strong
    // (finite, but its pseudo-label is far off): the guard skips that step and keeps the row;
    // the next ordinary pair steps again. Without the guard the same pair is applied.
    let imu = |f: usize, scale: f32| {
        imu_for_frame(f)
            .into_iter()
            .map(|mut s| {
                s.values = s.values.map(|v| v * scale);
                s
            })
            .collect::<Vec<_>>()
    };
    for guard in [Some(vio_tta::LossGuard::default()), None] {
        pooled(|| {
            let mut cfg = Config::new(W, H);
            cfg.loss_guard = guard;
            let mut o = calibrated(13, cfg);
            o.feed(&dark(300), 0.0, &imu(0, 1.0)).unwrap();
            let mut losses = Vec::new();
            for f in 1..=10 {
                let e = o.feed(&dark(300 + f as u64), f as f64 * DT, &imu(f, 1.0));
                let e = e.unwrap().unwrap();
                assert_eq!((e.domain.k, e.update), (1, Update::Applied), "frame {f}");
                losses.push(e.loss);
            }
            let rows = snapshot(&o).rows;
            let e = o
                .feed(&dark(311), 11.0 * DT, &imu(11, 300.0))
                .unwrap()
                .unwrap();
            let level = losses.iter().sum::<f32>() / losses.len() as f32;
            assert!(
                e.loss.is_finite() && e.loss > 20.0 * level,
                "{} vs {level}",
                e.loss
            );
            if guard.is_some() {
                assert_eq!(e.update, Update::Skipped);
                assert_eq!(snapshot(&o).rows, rows, "a skipped step keeps the row");
            } else {
                assert_eq!(e.update, Update::Applied);
                assert_ne!(snapshot(&o).rows, rows);
            }
            // The next pair's window still starts on the glitch's last sample; the one after
            // is ordinary again, and steps.
            o.feed(&dark(312), 12.0 * DT, &imu(12, 1.0)).unwrap();
            let e = o
                .feed(&dark(313), 13.0 * DT, &imu(13, 1.0))
                .unwrap()
                .unwrap();
            assert_eq!(e.update, Update::Applied);
        });
    }
}

/// `clean(seed)` as the 8-bit interleaved RGB image it could have come from, and those bytes'
/// network values (`v / 255 - 0.5`, channel-major), computed here by hand.
fn clean_rgb8(seed: u64) -> (Vec<u8>, Vec<f32>) {
    let f = clean(seed);
    let bytes: Vec<u8> = (0..H * W)
        .flat_map(|p| (0..3).map(move |c| (c, p)))
        .map(|(c, p)| ((f[c * H * W + p] + 0.5) * 255.0).round() as u8)
        .collect();
    let values = (0..3 * H * W)
        .map(|i| bytes[(i % (H * W)) * 3 + i / (H * W)] as f32 / 255.0 - 0.5)
        .collect();
    (bytes, values)
}

#[test]
fn an_8_bit_frame_is_normalised_and_resized_inside() {
    pooled(|| {
        let mut a = calibrated(9, Config::new(W, H));
        let mut b = calibrated(9, Config::new(W, H));
        for i in 0..4 {
            let (bytes, values) = clean_rgb8(40 + i as u64);
            let frame = vio_tta::Frame::rgb8(W, H, &bytes).unwrap();
            let t = i as f64 * DT;
            a.push_imu_many(&imu_for_frame(i)).unwrap();
            let x = a.push_frame(&frame, t).unwrap();
            let y = b.feed(&values, t, &imu_for_frame(i)).unwrap();
            assert_eq!(x.map(|e| e.fused), y.map(|e| e.fused), "frame {i}");
        }
        // A grey frame twice the size each way: resized and spread over R, G and B inside. A
        // flat frame resizes to the same flat value (the filter's weights sum to one), so
        // the answer is known without the resize.
        let grey = vec![77u8; 4 * H * W];
        let big = vio_tta::Frame::grey8(2 * W, 2 * H, &grey).unwrap();
        let flat = vec![77.0 / 255.0 - 0.5; 3 * H * W];
        let t = 4.0 * DT;
        a.push_imu_many(&imu_for_frame(4)).unwrap();
        let x = a.push_frame(&big, t).unwrap().unwrap();
        let y = b.feed(&flat, t, &imu_for_frame(4)).unwrap().unwrap();
        assert_eq!(x.fused, y.fused);
        assert_eq!(x.pose, y.pose);
    });
}

#[test]
fn the_label_carries_the_speed_filters_distance_and_the_loss_uses_it() {
    // The label of a shifted pair: the inertial pose, its translation rescaled to the distance
    // a separate speed filter predicts from the same IMU windows and the earlier pairs' fused
    // distances (clean ones trusted). The loss is that label's, computed here by hand.
    let mut cfg = Config::new(W, H);
    cfg.beta = 0.5;
    let teacher = cfg.speed.expect("the speed teacher is on by default");
    let frames = [clean(10), clean(11), clean(12), dark(201), dark(202)];
    // The estimates of frames 1.. (frame i at time i DT) from a fresh calibrated odometry.
    let estimates = |cfg: Config| drive(&mut calibrated(5, cfg), &frames);
    pooled(|| {
        let mut f = SpeedFilter::new(teacher);
        for (i, e) in (1..).zip(estimates(cfg.clone())) {
            let w: ImuWindow =
                std::array::from_fn(|j| std::array::from_fn(|c| window(i - 1)[6 * j + c]));
            let [l, y] = [e.label.to_array(), e.inertial.to_array()];
            assert_eq!(l[..3], y[..3], "the rotation is the inertial decoder's");
            let norm = |t: &[f32]| t.iter().map(|v| v * v).sum::<f32>().sqrt();
            match f.predict(&w, DT) {
                None => assert_eq!(l, y, "no distance seen yet: the decoder's label"),
                Some(d) => {
                    assert!((norm(&l[3..]) as f64 - d).abs() < 1e-5 * d.max(1.0));
                    for (a, b) in l[3..].iter().zip(&y[3..]) {
                        let (a, b) = (a / norm(&l[3..]), b / norm(&y[3..]));
                        assert!((a - b).abs() < 1e-5, "{l:?} is not along {y:?}");
                    }
                }
            }
            let fused = e.fused.to_array();
            let by_hand: f32 = (0..6)
                .map(|j| {
                    let w = if j < 3 { ALPHA } else { 0.5 };
                    w * (fused[j] - l[j]).powi(2)
                })
                .sum();
            assert!(
                (e.loss - by_hand).abs() <= 1e-4 * by_hand.max(1e-3),
                "{} vs {by_hand}",
                e.loss
            );
            assert_eq!(e.domain.k, usize::from(i >= 3));
            f.update(&w, DT, norm(&fused[3..]) as f64, e.domain.k);
        }
        // Off, the label is the decoder's pose on every pair.
        let mut spec = cfg.clone();
        spec.speed = None;
        for e in estimates(spec) {
            assert_eq!(e.label, e.inertial);
        }
    });
}

#[test]
fn with_source_distances_the_labels_do_not_follow_the_adaptation() {
    // Three clean pairs, then shifted ones adapted with two very different pulls. With the
    // speed filter corrected by the source row's distances, the labels are the same to the
    // bit whatever the adapted row learnt; corrected by the adapted row's own, they are not.
    let frames = [clean(10), clean(11), clean(12), clean(13)]
        .into_iter()
        .chain((201..207).map(dark))
        .collect::<Vec<_>>();
    let labels = |source_every: u32, lr: f32| {
        let mut cfg = Config::new(W, H);
        cfg.beta = 1.0;
        cfg.optimizer = vio_tta::Optimizer::sgd(lr);
        cfg.loss_guard = None;
        cfg.speed.as_mut().unwrap().source_every = source_every;
        let estimates = drive(&mut calibrated(5, cfg), &frames);
        (1..)
            .zip(estimates)
            .map(|(i, e)| {
                assert_eq!(e.domain.k, usize::from(i >= 4));
                bits(&e.label.to_array())
            })
            .collect::<Vec<_>>()
    };
    pooled(|| {
        assert_eq!(labels(1, 1e-4), labels(1, 5e-2));
        let (weak, strong) = (labels(0, 1e-4), labels(0, 5e-2));
        // The first shifted pair's label is predicted from clean distances only.
        assert_eq!(weak[..4], strong[..4]);
        assert_ne!(weak[5..], strong[5..]);
    });
}

#[test]
fn a_distance_from_another_sensor_sets_the_next_label_only() {
    pooled(|| {
        let mut o = calibrated(5, Config::new(W, H));
        o.feed(&clean(10), 0.0, &imu_for_frame(0)).unwrap();
        o.feed(&clean(11), DT, &imu_for_frame(1)).unwrap();
        o.set_label_distance(2.5);
        // A rejected push keeps it for the next.
        o.push_imu_many(&imu_for_frame(2)).unwrap();
        assert!(o.push(&clean(12), DT).is_err());
        let e = o.push(&clean(12), 2.0 * DT).unwrap().unwrap();
        let norm = |p: vio_tta::RelativePose| {
            let a = p.to_array();
            (a[3] * a[3] + a[4] * a[4] + a[5] * a[5]).sqrt()
        };
        assert!((norm(e.label) - 2.5).abs() < 1e-5, "{:?}", e.label);
        let e = o
            .feed(&clean(13), 3.0 * DT, &imu_for_frame(3))
            .unwrap()
            .unwrap();
        assert!((norm(e.label) - 2.5).abs() > 1e-3, "used once only");
        o.set_label_distance(f32::NAN);
        let e = o
            .feed(&clean(14), 4.0 * DT, &imu_for_frame(4))
            .unwrap()
            .unwrap();
        assert!(norm(e.label).is_finite());
    });
}

/// The pairs `[f(j) | f(j + 1)]` for `j` in `from..from + n`.
fn pairs_of(f: fn(u64) -> Vec<f32>, from: u64, n: u64) -> Vec<Vec<f32>> {
    (from..from + n).map(|j| pair(&f(j), &f(j + 1))).collect()
}

#[test]
fn a_domains_distance_map_is_the_line_through_the_source_rows_distances() {
    // Fitted with the source row on dark pairs against the same pairs clean; checked against a
    // least-squares line through the inference path's own distances (another implementation).
    let (dark_pairs, clean_pairs) = (pairs_of(dark, 300, 4), pairs_of(clean, 300, 4));
    // Windows of four speeds, so that the clean distances spread.
    let windows: Vec<Vec<f32>> = (0..4)
        .map(|i| {
            window(i)
                .iter()
                .enumerate()
                .map(|(j, v)| if j % 6 == 0 { v + 2.0 * i as f32 } else { *v })
                .collect()
        })
        .collect();
    let triples = |a: &[Vec<f32>], b: &[Vec<f32>]| {
        let (a, b) = (a.to_vec(), b.to_vec());
        a.into_iter()
            .zip(b)
            .zip(windows.clone())
            .map(|((a, b), w)| (a, b, w))
    };
    pooled(|| {
        // Trained weights: a fresh initialisation hardly tells dark pairs from clean ones.
        let mut o = calibrated_on(UlVio::embedded().unwrap(), Config::new(W, H));
        assert_eq!(o.distance_map(1), DistanceMap::IDENTITY);
        let m = UlVio::embedded().unwrap();
        let mut session = vio_model::infer::Session::new();
        let mut lengths = |pairs: &[Vec<f32>]| -> Vec<f64> {
            pairs
                .iter()
                .zip(&windows)
                .map(|(p, w)| {
                    let y = session
                        .run(&m, p, tensor::Shape::from([1, 6, H, W]), w)
                        .unwrap();
                    y.fused[3..]
                        .iter()
                        .map(|v| f64::from(v * v))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect()
        };
        let (y, x) = (lengths(&dark_pairs), lengths(&clean_pairs));
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (mx, my) = (mean(&x), mean(&y));
        let spread = (x.iter().map(|v| (v - mx).powi(2)).sum::<f64>() / 4.0).sqrt();
        assert!(
            spread > vio_tta::MIN_SPREAD,
            "the windows spread the speeds: {spread}"
        );
        let slope = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - mx) * (b - my))
            .sum::<f64>()
            / x.iter().map(|a| (a - mx).powi(2)).sum::<f64>();
        let want = (slope, my - slope * mx);
        let got = o
            .calibrate_distances(1, triples(&dark_pairs, &clean_pairs))
            .unwrap();
        assert_eq!(o.distance_map(1), got);
        assert!(
            (got.slope - want.0).abs() < 1e-4 && (got.offset - want.1).abs() < 1e-4,
            "{got:?} vs {want:?}"
        );
        assert!(
            (got.slope - 1.0).abs() > 1e-2,
            "dark pairs move the model: {got:?}"
        );
        // A domain's pairs that are their clean twins map to themselves.
        let same = o
            .calibrate_distances(1, triples(&clean_pairs, &clean_pairs))
            .unwrap();
        assert!(
            (same.slope - 1.0).abs() < 1e-6 && same.offset.abs() < 1e-6,
            "{same:?}"
        );
        // One speed: a ratio.
        let one = vec![windows[1].clone(); 4];
        let ratio = o
            .calibrate_distances(
                1,
                dark_pairs
                    .iter()
                    .zip(&clean_pairs)
                    .zip(&one)
                    .map(|((a, b), w)| (a, b, w)),
            )
            .unwrap();
        assert_eq!(ratio.offset, 0.0);
    });
}

#[test]
fn a_distance_map_changes_the_labels_after_the_first_shifted_pair() {
    // Clean pairs teach the speed, dark ones follow. Told that domain 1's distances are half
    // the true ones, the filter doubles them; the labels up to the first shifted pair's,
    // predicted before any shifted distance, are the same.
    let frames: Vec<Vec<f32>> = (10..14).map(clean).chain((201..206).map(dark)).collect();
    let labels = |slope: Option<f64>| {
        let mut o = calibrated(5, Config::new(W, H));
        if let Some(slope) = slope {
            let offset = 0.0;
            o.set_distance_map(1, DistanceMap { slope, offset })
                .unwrap();
        }
        drive(&mut o, &frames)
            .iter()
            .map(|e| e.label.to_array())
            .collect::<Vec<_>>()
    };
    pooled(|| {
        let (plain, one, half) = (labels(None), labels(Some(1.0)), labels(Some(0.5)));
        assert_eq!(plain, one);
        assert_eq!(plain[..4], half[..4]);
        let len = |l: &[f32; 6]| l[3..].iter().map(|v| v * v).sum::<f32>().sqrt();
        let ratio = len(&half[7]) / len(&plain[7]);
        assert!(ratio > 1.05, "{:?} vs {:?}", half[7], plain[7]);
    });
}

#[test]
fn a_distance_map_checks_its_arguments_and_changes_nothing_on_error() {
    let p = pairs_of(dark, 300, 2);
    let w: Vec<Vec<f32>> = (0..2).map(window).collect();
    pooled(|| {
        let mut o = calibrated(5, Config::new(W, H));
        let before = snapshot(&o);
        let t = |p: &[Vec<f32>], w: &[Vec<f32>]| {
            p.iter()
                .zip(w)
                .map(|(a, w)| (a.clone(), a.clone(), w.clone()))
                .collect::<Vec<_>>()
        };
        let moved = t(&p, &w);
        let mut short_pair = moved.clone();
        short_pair[1].0.truncate(10);
        let mut short_clean = moved.clone();
        short_clean[1].1.truncate(10);
        for e in [
            o.calibrate_distances(0, moved.clone()),
            o.calibrate_distances(2, moved.clone()),
            o.calibrate_distances(1, Vec::<(Vec<f32>, Vec<f32>, Vec<f32>)>::new()),
            o.calibrate_distances(1, t(&p, &[vec![0.0f32; 65], window(1)])),
            o.calibrate_distances(1, t(&p, &[window(0), vec![f32::NAN; 66]])),
            o.calibrate_distances(1, short_pair),
            o.calibrate_distances(1, short_clean),
        ] {
            assert!(
                matches!(e, Err(TtaError::Arg(_) | TtaError::FrameSize { .. })),
                "{e:?}"
            );
        }
        for (slope, offset) in [
            (0.1, 0.0),
            (-1.0, 0.0),
            (f64::NAN, 0.0),
            (1.0, f64::INFINITY),
        ] {
            let e = o.set_distance_map(1, DistanceMap { slope, offset });
            assert!(matches!(e, Err(TtaError::Arg(_))), "{e:?}");
        }
        let e = o.set_distance_map(0, DistanceMap::IDENTITY);
        assert!(matches!(e, Err(TtaError::Arg(_))));
        assert_eq!(o.distance_map(1), DistanceMap::IDENTITY);
        assert_eq!(snapshot(&o), before);
    });
}
