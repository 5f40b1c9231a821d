//! The online step: only the visual BatchNorm gamma/beta move, by exactly the SGD update of
//! their gradient; the loss is the pseudo-label loss; a warm step allocates nothing.

use autograd_lite::Sgd;
use tensor::dropout::SplitMix64;
use tensor::{Shape, Threads};
use vio_model::infer::Session;
use vio_model::UlVio;
use vio_tta::{Adapter, Optimizer};

/// The allocation count is process-wide: the tests of this file take turns, so that another
/// test's allocations never land inside the counted steps.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[global_allocator]
static A: tensor::alloc::CountingAlloc = tensor::alloc::CountingAlloc;

#[test]
fn step_updates_only_visual_bn_by_sgd_and_is_allocation_free_when_warm() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut rng = SplitMix64(2);
    let (h, w) = (64, 128);
    let pair: Vec<f32> = (0..6 * h * w).map(|_| rng.uniform() - 0.5).collect();
    let imu: Vec<f32> = (0..66).map(|_| rng.normal()).collect();
    let shape = Shape::from([1, 6, h, w]);
    let mut m = UlVio::new(11, true);
    let before = m.params().clone();
    let lr = 0.5;
    let mut a = Adapter::new(&mut m, Optimizer::Sgd(Sgd::new(lr))).unwrap();
    // The step's pose and pseudo-label are the eval-mode outputs of the unadapted model.
    let (f0, i0) = {
        let mut s = Session::new();
        let p = s.run(&m, &pair, shape, &imu).unwrap();
        (p.fused.to_vec(), p.inertial.unwrap().to_vec())
    };
    let pool = Threads::new(2).unwrap();
    pool.install(|| {
        let r = a.step(&mut m, &pair, shape, &imu).unwrap();
        for (x, y) in r
            .pose_fused
            .iter()
            .zip(&f0)
            .chain(r.pose_inertial.iter().zip(&i0))
        {
            assert!((x - y).abs() < 1e-5);
        }
        // L_TTA by hand from the two poses.
        let want: f32 = (0..6)
            .map(|c| if c < 3 { 100.0 } else { 1.0 } * (f0[c] - i0[c]).powi(2))
            .sum();
        assert!(
            (r.loss - want).abs() <= 1e-4 * want.max(1.0),
            "{} vs {want}",
            r.loss
        );
        let bn = m.visual_bn_params();
        for ((id, p), (_, q)) in before.iter().zip(m.params().iter()) {
            if bn.contains(&id) {
                // p_new = p_old - lr * grad, exactly SGD.
                let moved = p
                    .value
                    .data()
                    .iter()
                    .zip(q.value.data())
                    .zip(q.grad.data())
                    .all(|((&old, &new), &g)| {
                        (old - lr * g - new).abs() <= 1e-6 * (1.0 + old.abs())
                    });
                assert!(moved, "{} is not old - lr * grad", p.name);
                assert!(q.grad.max_abs() > 0.0, "{} got no gradient", p.name);
            } else {
                assert_eq!(p.value, q.value, "{} must stay frozen", p.name);
            }
        }
        a.step(&mut m, &pair, shape, &imu).unwrap();
        // The fewest allocations of three warm steps: a per-frame allocation shows in every
        // step, while a stray one of the test harness's own threads cannot hide it.
        let mut fewest = usize::MAX;
        let mut r3 = r;
        for _ in 0..3 {
            let n0 = tensor::alloc::allocations();
            r3 = a.step(&mut m, &pair, shape, &imu).unwrap();
            fewest = fewest.min(tensor::alloc::allocations() - n0);
        }
        assert_eq!(fewest, 0, "a warm adaptation step allocated {fewest} times");
        assert!(
            r3.loss < r.loss,
            "three steps on the same pair reduce its loss: {} -> {}",
            r.loss,
            r3.loss
        );
    });
    assert!(Adapter::new(&mut UlVio::new(1, false), Optimizer::Sgd(Sgd::new(0.1))).is_err());
}

#[test]
fn a_step_from_outside_any_pool_leaves_the_caller_float_mode_alone() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (h, w) = (64, 64);
    let pair: Vec<f32> = (0..6 * h * w).map(|i| (i % 17) as f32 / 34.0).collect();
    let mut m = UlVio::new(5, true);
    let mut a = Adapter::new(&mut m, Optimizer::Sgd(Sgd::new(1e-3))).unwrap();
    let mode = tensor::FloatMode::current();
    a.step(&mut m, &pair, Shape::from([1, 6, h, w]), &[0.2; 66])
        .unwrap();
    assert_eq!(tensor::FloatMode::current(), mode);
    assert!(std::hint::black_box(f32::MIN_POSITIVE * 0.5).is_subnormal());
}

/// `beta` (ours) weights the translation term: the loss is `beta ||dv||^2 + alpha ||dphi||^2`
/// by hand from the two poses, and with both weights 0 the step moves nothing.
#[test]
fn beta_weights_the_translation_term() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut rng = SplitMix64(5);
    let (h, w) = (64, 128);
    let pair: Vec<f32> = (0..6 * h * w).map(|_| rng.uniform() - 0.5).collect();
    let imu: Vec<f32> = (0..66).map(|_| rng.normal()).collect();
    let shape = Shape::from([1, 6, h, w]);
    for (alpha, beta) in [(100.0, 0.25), (100.0, 0.0), (3.0, 7.0)] {
        let mut m = UlVio::new(11, true);
        let mut a = Adapter::new(&mut m, Optimizer::sgd(1e-3)).unwrap();
        (a.alpha, a.beta) = (alpha, beta);
        let r = a.step(&mut m, &pair, shape, &imu).unwrap();
        let (f, i) = (r.pose_fused, r.pose_inertial);
        let want: f32 = (0..6)
            .map(|c| if c < 3 { alpha } else { beta } * (f[c] - i[c]).powi(2))
            .sum();
        assert!(
            (r.loss - want).abs() <= 1e-5 * want.max(1e-3),
            "alpha {alpha} beta {beta}: {} vs {want}",
            r.loss
        );
    }
    let mut m = UlVio::new(11, true);
    let before = m.params().clone();
    let mut a = Adapter::new(&mut m, Optimizer::sgd(10.0)).unwrap();
    (a.alpha, a.beta) = (0.0, 0.0);
    let r = a.step(&mut m, &pair, shape, &imu).unwrap();
    assert_eq!(r.loss, 0.0);
    for ((_, p), (_, q)) in before.iter().zip(m.params().iter()) {
        assert_eq!(p.value.data(), q.value.data(), "{} moved", p.name);
    }
}
