//! The ddf against PyTorch: the released weights on the golden file's `input.pair` give its
//! `eval.ddf` within 1e-4 (or the fixture at `$ULVIO_GOLDEN`). Needs `../shared`
//! ([`test_support::shared`]).

use tensor::Threads;
use vio_model::weights::{read_safetensors, Value};
use vio_model::{InertialDecoderPolicy, UlVio};
use vio_tta::ddf::{ddf_from_conv1, SourceNorm};
use vio_tta::{Adapter, Optimizer};

#[test]
fn the_ddf_of_the_golden_pair_matches_pytorch() {
    let (Some(g), Some(w)) = (
        test_support::golden(),
        test_support::shared("weights/ulvio_v1.safetensors"),
    ) else {
        return;
    };
    let gold = read_safetensors(&g).unwrap();
    let f32t = |name: &str| match gold.get(name) {
        Some(Value::F32(t)) => t.clone(),
        _ => panic!("no f32 tensor `{name}` in {}", g.display()),
    };
    let (pair, want) = (f32t("input.pair"), f32t("eval.ddf"));
    // The release has no inertial decoder; the ddf does not involve it, the adapter needs one.
    let (mut model, _) = UlVio::from_checkpoint(
        &read_safetensors(&w).unwrap(),
        InertialDecoderPolicy::Fresh(0),
    )
    .unwrap();
    let norm = SourceNorm::from_model(&model).unwrap();
    let mut a = Adapter::new(&mut model, Optimizer::sgd(1e-4)).unwrap();
    let got = Threads::new(2).unwrap().install(|| {
        let o1 = a.conv1(&mut model, pair.data(), pair.shape()).unwrap();
        ddf_from_conv1(o1.values, &norm).unwrap()
    });
    assert_eq!(want.numel(), got.len());
    let diff = got
        .iter()
        .zip(want.data())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    println!("ddf max abs diff against PyTorch: {diff:e}");
    assert!(
        diff <= 1e-4,
        "ddf max abs diff {diff:e}: {got:?} vs {:?}",
        want.data()
    );
}
