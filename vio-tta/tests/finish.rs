//! The step's two halves on their own: a frozen finish (k = 0) changes no bit; a step whose
//! loss or update is not finite is skipped with every value put back; finish needs conv1.

use tensor::dropout::SplitMix64;
use tensor::{Shape, Threads};
use vio_model::UlVio;
use vio_tta::{Adapter, Optimizer, Update};

const H: usize = 64;
const W: usize = 128;

fn bits(m: &UlVio) -> Vec<Vec<u32>> {
    m.params()
        .iter()
        .map(|(_, p)| p.value.data().iter().map(|v| v.to_bits()).collect())
        .collect()
}

fn inputs() -> (Vec<f32>, Vec<f32>) {
    let mut rng = SplitMix64(8);
    let pair = (0..6 * H * W).map(|_| rng.uniform() - 0.5).collect();
    let imu = (0..66).map(|_| rng.normal()).collect();
    (pair, imu)
}

#[test]
fn frozen_and_non_finite_steps_change_no_bit() {
    let (pair, imu) = inputs();
    let shape = Shape::from([1, 6, H, W]);
    Threads::new(2).unwrap().install(|| {
        let mut m = UlVio::new(4, true);
        let mut a = Adapter::new(&mut m, Optimizer::sgd(0.1)).unwrap();
        let before = bits(&m);
        // Without the update: the same loss as a step, no parameter touched.
        a.conv1(&mut m, &pair, shape).unwrap();
        let frozen = a.finish(&mut m, &imu, false).unwrap();
        assert_eq!(frozen.update, Update::Frozen);
        assert_eq!(bits(&m), before);
        // Finite but huge IMU values overflow the pseudo-label: an infinite loss, skipped.
        a.conv1(&mut m, &pair, shape).unwrap();
        let r = a.finish(&mut m, &[3e37; 66], true).unwrap();
        assert!(!r.loss.is_finite(), "loss {}", r.loss);
        assert_eq!(r.update, Update::Skipped);
        assert_eq!(bits(&m), before);
        // An infinite learning rate: the loss and gradients are finite, the updated values are
        // not, so the step is skipped and the values put back.
        a.opt = Optimizer::sgd(f32::INFINITY);
        a.conv1(&mut m, &pair, shape).unwrap();
        let r = a.finish(&mut m, &imu, true).unwrap();
        assert!(r.loss.is_finite());
        assert_eq!(r.update, Update::Skipped);
        assert_eq!(bits(&m), before, "the skipped step's values were put back");
        // A real step: the frozen finish's numbers, then the values move.
        a.opt = Optimizer::sgd(0.1);
        let r = a.step(&mut m, &pair, shape, &imu).unwrap();
        assert_eq!(r.update, Update::Applied);
        assert_eq!(
            (r.pose_fused, r.pose_inertial, r.loss),
            (frozen.pose_fused, frozen.pose_inertial, frozen.loss)
        );
        assert_ne!(bits(&m), before);
        // finish needs a conv1 of its own.
        assert!(a.finish(&mut m, &imu, true).is_err());
        assert!(a.conv1(&mut m, &pair[1..], shape).is_err());
    });
}
