//! The dictionary file: a round trip restores every row and proxy (open-set bookkeeping
//! included) to the bit; a corrupted, truncated, foreign or missing file gives a typed error
//! naming it and leaves the odometry as it was.

use std::path::PathBuf;
use tensor::Threads;
use vio_model::weights::{read_safetensors, write_safetensors, StoreAs, Value};
use vio_tta::experimental::DistanceMaps;
use vio_tta::{Config, DictionaryProblem, OpenSet, Optimizer, Origin, TtaError};

mod common;
use common::*;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vio-tta-store-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An odometry with adapted rows: calibrated source and domain 1, an open-set row 2.
fn adapted(seed: u64) -> vio_tta::Odometry {
    let mut cfg = Config::new(W, H);
    cfg.optimizer = Optimizer::sgd(1e-2);
    cfg.open_set = Some(OpenSet::default());
    let mut o = calibrated(seed, cfg);
    let bright = |s: u64| clean(s).iter().map(|v| 0.5 - 0.5 * v).collect::<Vec<_>>();
    for (i, f) in [dark(200), dark(201)].iter().enumerate() {
        o.feed(f, i as f64 * DT, &imu_for_frame(i)).unwrap();
    }
    o.reset();
    for (i, f) in [bright(1), bright(2), bright(3)].iter().enumerate() {
        o.feed(f, i as f64 * DT, &imu_for_frame(i)).unwrap();
    }
    let map = vio_tta::experimental::DistanceMap {
        slope: 0.8,
        offset: 0.1,
    };
    o.set_distance_map(1, map).unwrap();
    let p = o.domains().proxies();
    assert_eq!(p.len(), 3);
    assert_eq!((p[2].origin, p[2].frames), (Origin::Created, 2));
    o
}

fn problem(e: TtaError, file: &std::path::Path) -> DictionaryProblem {
    let msg = e.to_string();
    match e {
        TtaError::Dictionary { path, problem } => {
            assert_eq!(path, file);
            assert!(msg.contains(&file.display().to_string()), "{msg}");
            problem
        }
        e => panic!("not a dictionary error: {e:?}"),
    }
}

#[test]
fn a_saved_dictionary_restores_every_row_and_proxy() {
    let d = dir("roundtrip");
    let file = d.join("dict.safetensors");
    Threads::new(2).unwrap().install(|| {
        let o = adapted(4);
        o.save_dictionary(&file).unwrap();
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(
            left,
            ["dict.safetensors"],
            "no temporary file left beside it"
        );
        let mut fresh = vio_tta::Odometry::new(model(4), Config::new(W, H)).unwrap();
        fresh.load_dictionary(&file).unwrap();
        assert_eq!(fresh.dictionary(), o.dictionary());
        assert_eq!(fresh.domains(), o.domains());
        // The distance maps travel too (in f32); the open-set row's is the identity.
        let f32_map = vio_tta::experimental::DistanceMap {
            slope: f64::from(0.8f32),
            offset: f64::from(0.1f32),
        };
        assert_eq!(
            (0..3).map(|k| fresh.distance_map(k)).collect::<Vec<_>>(),
            [
                vio_tta::experimental::DistanceMap::IDENTITY,
                f32_map,
                vio_tta::experimental::DistanceMap::IDENTITY
            ]
        );
        // The whitened matching travels with the file (a fresh odometry's is only the default).
        assert_eq!(fresh.domains().metric(), vio_tta::Metric::Whitened);
        let (p, q) = (o.domains().proxies()[0].ddf, o.domains().proxies()[1].ddf);
        assert_eq!(
            fresh.domains().distance(&p, &q),
            o.domains().distance(&p, &q)
        );
        assert!(o.domains().distance(&p, &q) != vio_tta::ddf::distance(&p, &q));
        let (a, b) = (snapshot(&fresh), snapshot(&o));
        assert_eq!((a.rows, a.proxies), (b.rows, b.proxies));
        // The restored dictionary runs: a dark pair matches its row 1 and adapts it.
        fresh.feed(&dark(200), 0.0, &imu_for_frame(0)).unwrap();
        let e = fresh
            .feed(&dark(201), DT, &imu_for_frame(1))
            .unwrap()
            .unwrap();
        assert_eq!((e.domain.k, e.update), (1, vio_tta::Update::Applied));
        // A file from before the maps (no `speed.*` tensors) loads with every map the identity.
        let mut ck = read_safetensors(&file).unwrap();
        ck.tensors.retain(|(n, _)| !n.starts_with("speed."));
        let old = d.join("before-maps.safetensors");
        write_safetensors(&ck, StoreAs::F32, &old).unwrap();
        let mut before = vio_tta::Odometry::new(model(4), Config::new(W, H)).unwrap();
        before.load_dictionary(&old).unwrap();
        assert_eq!(before.dictionary(), o.dictionary());
        assert_eq!(
            before.distance_map(1),
            vio_tta::experimental::DistanceMap::IDENTITY
        );
        std::fs::remove_file(&old).unwrap();
        // Saving over an existing file replaces it.
        fresh.save_dictionary(&file).unwrap();
        let mut again = vio_tta::Odometry::new(model(4), Config::new(W, H)).unwrap();
        again.load_dictionary(&file).unwrap();
        assert_eq!(again.dictionary(), fresh.dictionary());
    });
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_files_give_typed_errors_naming_the_file_and_change_nothing() {
    let d = dir("bad");
    let good = d.join("good.safetensors");
    Threads::new(2).unwrap().install(|| {
        let o = adapted(6);
        o.save_dictionary(&good).unwrap();
        let mut target = calibrated(6, Config::new(W, H));
        let before = snapshot(&target);
        let bytes = std::fs::read(&good).unwrap();
        let mut check = |name: &str, contents: Option<Vec<u8>>, mismatch: bool| {
            let f = d.join(name);
            if let Some(c) = contents {
                std::fs::write(&f, c).unwrap();
            }
            let e = target.load_dictionary(&f).expect_err(name);
            match problem(e, &f) {
                DictionaryProblem::Mismatch(_) => assert!(mismatch, "{name}"),
                DictionaryProblem::Format(_) => assert!(!mismatch && f.exists(), "{name}"),
                DictionaryProblem::Io(_) => assert!(!f.exists(), "{name}"),
            }
            assert_eq!(snapshot(&target), before, "{name} changed the odometry");
        };
        check("missing.safetensors", None, false);
        check(
            "truncated.safetensors",
            Some(bytes[..bytes.len() - 100].to_vec()),
            false,
        );
        check(
            "garbage.safetensors",
            Some(b"not a safetensors file at all".to_vec()),
            false,
        );
        let mut flipped = bytes.clone();
        flipped[3] ^= 0x55; // the header length
        check("flipped.safetensors", Some(flipped), false);
        // Well-formed files with the wrong contents.
        let edit = |f: &dyn Fn(&mut vio_model::weights::Checkpoint)| {
            let mut ck = read_safetensors(&good).unwrap();
            f(&mut ck);
            let p = d.join("edited.tmp");
            write_safetensors(&ck, StoreAs::F32, &p).unwrap();
            std::fs::read(&p).unwrap()
        };
        check(
            "weights.safetensors",
            Some(std::fs::read(model_checkpoint(&d)).unwrap()),
            false,
        );
        check(
            "no_format.safetensors",
            Some(edit(&|ck| {
                ck.metadata.remove("format");
            })),
            false,
        );
        check(
            "no_radius.safetensors",
            Some(edit(&|ck| ck.tensors.retain(|(n, _)| n != "ddf.radius"))),
            false,
        );
        for (name, tensor, at, v) in [
            ("flat_map.safetensors", "speed.slope", 1, 0.05),
            ("source_map.safetensors", "speed.offset", 0, 0.1),
        ] {
            check(
                name,
                Some(edit(&|ck| {
                    if let Some((_, Value::F32(t))) =
                        ck.tensors.iter_mut().find(|(n, _)| n == tensor)
                    {
                        t.data_mut()[at] = v;
                    }
                })),
                false,
            );
        }
        check(
            "half_map.safetensors",
            Some(edit(&|ck| ck.tensors.retain(|(n, _)| n != "speed.offset"))),
            false,
        );
        check(
            "nan_row.safetensors",
            Some(edit(&|ck| {
                if let Some((_, Value::F32(t))) =
                    ck.tensors.iter_mut().find(|(n, _)| n == "bn.rows")
                {
                    t.data_mut()[2000] = f32::NAN;
                }
            })),
            false,
        );
        check(
            "layout.safetensors",
            Some(edit(&|ck| {
                ck.metadata.insert("bn_layout".into(), "conv1:8".into());
            })),
            true,
        );
        // A dictionary adapted for other weights: another seed's convolutions (the same fresh
        // BatchNorm), and the same convolutions with another source BatchNorm.
        adapted(7)
            .save_dictionary(&d.join("other_seed.safetensors"))
            .unwrap();
        check("other_seed.safetensors", None, true);
        let mut m = model(6);
        let g3 = m.visual.layers[2].bn.gamma;
        m.params_mut().get_mut(g3).value.data_mut()[5] = 0.75;
        let mut other = vio_tta::Odometry::new(m, Config::new(W, H)).unwrap();
        other
            .calibrate_source([pair(&clean(1), &clean(2))])
            .unwrap();
        other
            .save_dictionary(&d.join("other_source.safetensors"))
            .unwrap();
        check("other_source.safetensors", None, true);
        // The good file loads into it after all that.
        target.load_dictionary(&good).unwrap();
        assert_eq!(target.dictionary(), o.dictionary());
    });
    std::fs::remove_dir_all(&d).unwrap();
}

/// A safetensors file that is a model checkpoint, not a dictionary.
fn model_checkpoint(d: &std::path::Path) -> PathBuf {
    let p = d.join("model.tmp");
    write_safetensors(&model(1).to_checkpoint(), StoreAs::F32, &p).unwrap();
    p
}

#[test]
fn saving_needs_the_source_proxy_and_a_writable_folder() {
    let o = vio_tta::Odometry::new(model(2), Config::new(W, H)).unwrap();
    let f = std::env::temp_dir().join("vio-tta-never-written.safetensors");
    assert!(matches!(
        o.save_dictionary(&f),
        Err(TtaError::NotCalibrated)
    ));
    let o = calibrated(2, Config::new(W, H));
    let f = PathBuf::from("/nonexistent-folder/dict.safetensors");
    let e = o.save_dictionary(&f).unwrap_err();
    assert!(matches!(problem(e, &f), DictionaryProblem::Io(_)));
}
