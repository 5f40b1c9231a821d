//! The embedded default weights: they load with the inertial decoder, and reproduce the check
//! numbers their metadata records (written by `examples/window_metrics.rs` when they were made).

use datasets::synth::{street_samples, DriveSpec};
use vio_model::embedded::embedded_metadata;
use vio_model::train::{evaluate, Stage};
use vio_model::UlVio;

#[test]
fn embedded_weights_reproduce_their_recorded_check_numbers() {
    let m = UlVio::embedded().expect("the embedded weights load");
    assert!(m.inertial_decoder.is_some(), "the default model has D_i");
    let params: usize = vio_model::net::MODULES
        .iter()
        .map(|n| m.module_count(n))
        .sum();
    assert_eq!(params, 944_286);
    let meta = embedded_metadata().unwrap();
    for k in ["command", "commit", "epochs"] {
        assert!(meta.contains_key(k), "metadata has no `{k}`: {meta:?}");
    }
    let Some(kitti) = test_support::shared("data/kitti") else {
        return;
    };
    let checks: Vec<(&String, f32)> = meta
        .iter()
        .filter(|(k, _)| k.starts_with("check.kitti_07.64."))
        .map(|(k, v)| (k, v.parse().expect("a number")))
        .collect();
    assert_eq!(checks.len(), 4, "{meta:?}");
    let mut data =
        street_samples(DriveSpec::Kitti("07".into()), Some(&kitti), (256, 512), 64).unwrap();
    let mut m = m;
    let fused = evaluate(&mut m, &mut data, Stage::One).unwrap();
    let inertial = evaluate(&mut m, &mut data, Stage::Two).unwrap();
    for (k, want) in checks {
        let got = match k.rsplit('.').next().unwrap() {
            "fused_t_rmse" => fused.0,
            "fused_r_rmse" => fused.1,
            "inertial_t_rmse" => inertial.0,
            "inertial_r_rmse" => inertial.1,
            other => panic!("unknown check {other}"),
        };
        assert!(
            (got - want).abs() <= 1e-4 * want.abs().max(1e-3),
            "{k}: {got} against the recorded {want}"
        );
    }
}
