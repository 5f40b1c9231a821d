//! Loading and saving weights: both file formats give the same network, round trips are exact,
//! and a missing, unexpected or mis-shaped tensor is an error that names it.

use std::path::Path;
use tensor::Tensor;
use test_support::shared;
use vio_model::infer::Session;
use vio_model::weights::{
    average, parse_safetensors, read_checkpoint, to_safetensors_bytes, write_safetensors,
    Checkpoint, StoreAs, Value,
};
use vio_model::{InertialDecoderPolicy, ModelError, UlVio};

#[test]
fn pth_and_safetensors_give_bit_identical_outputs() {
    let (Some(pth), Some(st)) = (
        shared("weights/model_ulvio_v1.pth"),
        shared("weights/ulvio_v1.safetensors"),
    ) else {
        return;
    };
    let (a, _) = UlVio::from_checkpoint(
        &read_checkpoint(&pth).unwrap(),
        InertialDecoderPolicy::Absent,
    )
    .unwrap();
    let (b, _) = UlVio::from_checkpoint(
        &read_checkpoint(&st).unwrap(),
        InertialDecoderPolicy::Absent,
    )
    .unwrap();
    let mut rng = tensor::dropout::SplitMix64(4);
    let pair: Vec<f32> = (0..6 * 128 * 256).map(|_| rng.uniform() - 0.5).collect();
    let imu: Vec<f32> = (0..66).map(|_| rng.normal()).collect();
    let shape = tensor::Shape::from([1, 6, 128, 256]);
    let mut s = Session::new();
    let ya = s.run(&a, &pair, shape, &imu).unwrap().fused.to_vec();
    let yb = s.run(&b, &pair, shape, &imu).unwrap().fused.to_vec();
    assert_eq!(
        ya.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        yb.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(a.bn_counters, b.bn_counters);
    assert!(
        a.bn_counters.iter().all(|(_, c)| *c > 0),
        "the release's counters were read"
    );
}

#[test]
fn save_load_round_trip_is_exact_and_counts_the_decoder() {
    let m = UlVio::new(3, true);
    assert_eq!(m.params().count(), 944_286);
    assert_eq!(m.module_count("inertial_decoder"), 50_310);
    let dir = std::env::temp_dir().join(format!("ulvio-weights-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.safetensors");
    write_safetensors(&m.to_checkpoint(), StoreAs::F32, &path).unwrap();
    let (back, report) = UlVio::from_checkpoint(
        &read_checkpoint(&path).unwrap(),
        InertialDecoderPolicy::Absent,
    )
    .unwrap();
    assert!(!report.inertial_decoder_missing);
    for ((_, p), (_, q)) in m.params().iter().zip(back.params().iter()) {
        assert_eq!(p.name, q.name);
        assert_eq!(p.value, q.value, "{}", p.name);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn release_without_decoder_is_reported_and_optionally_initialised() {
    let m = UlVio::new(1, false);
    let ck = m.to_checkpoint();
    let (a, ra) = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent).unwrap();
    assert!(
        ra.inertial_decoder_missing
            && !ra.inertial_decoder_initialised
            && a.inertial_decoder.is_none()
    );
    let (b, rb) = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Fresh(9)).unwrap();
    assert!(
        rb.inertial_decoder_missing
            && rb.inertial_decoder_initialised
            && b.inertial_decoder.is_some()
    );
    assert_eq!(b.params().count(), 944_286);
}

#[test]
fn bad_checkpoints_name_the_tensor() {
    let good = UlVio::new(1, false).to_checkpoint();
    let mut missing = good.clone();
    missing.tensors.retain(|(n, _)| n != "pose_net.mlp.2.bias");
    match UlVio::from_checkpoint(&missing, InertialDecoderPolicy::Absent) {
        Err(ModelError::Missing { name, .. }) => assert_eq!(name, "pose_net.mlp.2.bias"),
        other => panic!("{other:?}"),
    }
    let mut extra = good.clone();
    extra.tensors.push((
        "visual_encoder.conv7.conv.weight".into(),
        Value::F32(Tensor::zeros([1])),
    ));
    let e = UlVio::from_checkpoint(&extra, InertialDecoderPolicy::Absent).unwrap_err();
    assert!(
        e.to_string().contains("visual_encoder.conv7.conv.weight"),
        "{e}"
    );
    let mut shaped = good;
    for (n, v) in shaped.tensors.iter_mut() {
        if n == "visual_encoder.conv1.conv.weight" {
            *v = Value::F32(Tensor::zeros([8, 3, 5, 5]));
        }
    }
    let e = UlVio::from_checkpoint(&shaped, InertialDecoderPolicy::Absent).unwrap_err();
    assert!(
        e.to_string().contains("visual_encoder.conv1.conv.weight")
            && e.to_string().contains("[8, 3, 5, 5]"),
        "{e}"
    );
    // Not a safetensors file at all.
    let e = parse_safetensors(
        b"\x10\x00\x00\x00\x00\x00\x00\x00{not json}",
        Path::new("junk.safetensors"),
    )
    .unwrap_err();
    assert!(e.to_string().starts_with("junk.safetensors"), "{e}");
    // f16 round trip keeps names and shapes.
    let m = UlVio::new(2, false);
    let ck = parse_safetensors(
        &to_safetensors_bytes(&m.to_checkpoint(), StoreAs::F16).unwrap(),
        Path::new("x"),
    )
    .unwrap();
    assert!(UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent).is_ok());
}

#[test]
fn offsets_near_u64_max_are_an_error_not_an_overflow() {
    // Found by fuzzing: safetensors 0.8 adds the end offset to the header length unchecked.
    let header = format!(
        r#"{{"a":{{"dtype":"U8","shape":[2],"data_offsets":[{},{}]}}}}"#,
        u64::MAX - 1,
        u64::MAX
    );
    let mut f = (header.len() as u64).to_le_bytes().to_vec();
    f.extend(header.as_bytes());
    f.extend([0u8; 2]);
    let e = parse_safetensors(&f, Path::new("huge.safetensors")).unwrap_err();
    let e = e.to_string();
    assert!(e.contains("huge.safetensors") && e.contains("`a`"), "{e}");
    // A header length past the file.
    let mut f = 1_000_000u64.to_le_bytes().to_vec();
    f.extend(b"{}");
    let e = parse_safetensors(&f, Path::new("short.safetensors")).unwrap_err();
    assert!(e.to_string().contains("short.safetensors"), "{e}");
}

#[test]
fn average_is_the_elementwise_mean_and_refuses_mismatches() {
    let ck = |vals: [f32; 3], count: i64| Checkpoint {
        tensors: vec![
            (
                "a".into(),
                Value::F32(Tensor::from_vec(tensor::Shape::from([3]), vals.to_vec()).unwrap()),
            ),
            (
                "n".into(),
                Value::I64 {
                    shape: vec![],
                    data: vec![count],
                },
            ),
        ],
        ..Default::default()
    };
    let avg = average(&[
        ck([1.0, 2.0, -4.0], 1),
        ck([2.0, 2.0, 0.5], 7),
        ck([0.0, 5.0, 0.5], 9),
    ])
    .unwrap();
    match (avg.get("a"), avg.get("n")) {
        (Some(Value::F32(t)), Some(Value::I64 { data, .. })) => {
            assert_eq!(t.data(), [1.0, 3.0, -1.0]);
            assert_eq!(data, &[9]);
        }
        other => panic!("{other:?}"),
    }
    let mut other = ck([0.0; 3], 1);
    other.tensors[0].0 = "b".into();
    let e = average(&[ck([0.0; 3], 1), other]).unwrap_err().to_string();
    assert!(e.contains("`a`") || e.contains("`b`"), "{e}");
    assert!(average(&[]).is_err());
}
