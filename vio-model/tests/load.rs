//! `UlVio::load` and `UlVio::from_bytes`: one call for either weights format, told apart by
//! content, checked against the released checkpoint's two files (PyTorch's own `.pth` and its
//! safetensors twin, written by a different program).

use test_support::shared;
use vio_model::{ModelError, UlVio};

#[test]
fn either_format_from_a_path_or_bytes_gives_the_same_model() {
    let (Some(pth), Some(st)) = (
        shared("weights/model_ulvio_v1.pth"),
        shared("weights/ulvio_v1.safetensors"),
    ) else {
        return;
    };
    let a = UlVio::load(&pth).unwrap();
    let b = UlVio::load(&st).unwrap();
    let c = UlVio::from_bytes(&std::fs::read(&pth).unwrap()).unwrap();
    // A .pth under another name is still read as one: the format comes from the bytes.
    let renamed = std::env::temp_dir().join(format!("ulvio-load-{}.weights", std::process::id()));
    std::fs::copy(&pth, &renamed).unwrap();
    let d = UlVio::load(&renamed).unwrap();
    std::fs::remove_file(&renamed).ok();
    let values = |m: &UlVio| -> Vec<(String, Vec<f32>)> {
        m.params()
            .iter()
            .map(|(_, p)| (p.name.clone(), p.value.data().to_vec()))
            .collect()
    };
    let want = values(&b);
    // The released checkpoint: 893,976 parameters without the inertial decoder (the paper's
    // 0.944 M less D_i's 50,310), besides the BatchNorms' running statistics.
    assert!(want
        .iter()
        .all(|(n, _)| !n.starts_with("inertial_decoder.")));
    let learnt = want.iter().filter(|(n, _)| !n.contains(".running_"));
    assert_eq!(learnt.map(|(_, v)| v.len()).sum::<usize>(), 893_976);
    assert_eq!(
        (b.parameter_count(), b.has_inertial_decoder()),
        (893_976, false)
    );
    #[cfg(feature = "embedded-weights")]
    {
        let embedded = UlVio::embedded().unwrap();
        assert_eq!(embedded.parameter_count(), 944_286);
        assert!(embedded.has_inertial_decoder());
    }
    for m in [&a, &c, &d] {
        assert!(
            values(m) == want,
            "a loaded model differs from the safetensors one"
        );
    }
}

#[test]
fn bad_bytes_are_an_error_naming_what_was_read() {
    let e = UlVio::from_bytes(b"not weights at all").unwrap_err();
    assert!(e.to_string().contains("<weights bytes>"), "{e}");
    // A zip header and nothing behind it.
    let e = UlVio::from_bytes(b"PK\x03\x04\0\0").unwrap_err();
    assert!(matches!(e, ModelError::Format { .. }), "{e:?}");
    let missing = std::env::temp_dir().join("ulvio-load-no-such-file.safetensors");
    let e = UlVio::load(&missing).unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("ulvio-load-no-such-file"), "{e}");
}
