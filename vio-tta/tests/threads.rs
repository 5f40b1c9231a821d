//! Several odometries on separate threads, each over its own copy of one model, share no
//! state: each gives, bit for bit, what it gives running alone.

use vio_tta::{Config, Odometry};

mod common;
use common::*;

fn assert_send<T: Send>() {}

/// Six frames alternating clean and dark looks (adapting frames among source ones): the
/// fused poses and the final state's bits.
fn drive(o: &mut Odometry, look: u64) -> (Vec<[u32; 6]>, Snapshot) {
    let mut poses = Vec::new();
    for f in 0..6usize {
        let frame = if (f as u64 + look).is_multiple_of(2) {
            clean(300 + f as u64)
        } else {
            dark(400 + f as u64)
        };
        if let Some(e) = o.feed(&frame, f as f64 * DT, &imu_for_frame(f)).unwrap() {
            poses.push(e.fused.to_array().map(f32::to_bits));
        }
    }
    (poses, snapshot(o))
}

#[test]
fn odometries_on_separate_threads_share_no_state() {
    assert_send::<Odometry>();
    assert_send::<vio_model::UlVio>();
    assert_send::<vio_tta::Adapter>();
    assert_send::<vio_model::infer::Session>();
    let cfg = Config::new(W, H);
    // Alone, one after the other.
    let alone: Vec<_> = (0..3)
        .map(|k| drive(&mut calibrated(7, cfg.clone()), k))
        .collect();
    // Three at once, each on its own thread (and its own copy of the model).
    let together: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..3)
            .map(|k| {
                let cfg = cfg.clone();
                s.spawn(move || drive(&mut calibrated(7, cfg), k))
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(together, alone);
    // And the runs differ from each other: the test would see a leak between them.
    assert_ne!(alone[0].0, alone[1].0);
}

#[test]
fn odometries_over_copies_of_one_shared_model_share_no_state() {
    let cfg = Config::new(W, H);
    let shared = std::sync::Arc::new(model(7));
    // A copy holds the same bits as the model.
    assert_eq!(params_bits(&shared.clone_weights()), params_bits(&shared));
    // Alone: each odometry over a fresh copy, one after the other.
    let alone: Vec<_> = (0..3)
        .map(|k| drive(&mut calibrated_on(shared.clone_weights(), cfg.clone()), k))
        .collect();
    // And the same as an odometry over a model of its own (what the test above runs).
    assert_eq!(alone[0], drive(&mut calibrated(7, cfg.clone()), 0));
    // Three threads, each copying the one shared model.
    let together: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..3)
            .map(|k| {
                let (cfg, shared) = (cfg.clone(), shared.clone());
                s.spawn(move || drive(&mut calibrated_on(shared.clone_weights(), cfg), k))
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(together, alone);
    // A model that ran (its tape full) copies to the same bits too.
    let o = calibrated_on(shared.clone_weights(), cfg.clone());
    assert_eq!(
        params_bits(&o.model().clone_weights()),
        params_bits(o.model())
    );
    // The shared model itself is untouched by the adaptation its copies ran.
    assert_eq!(params_bits(&shared), params_bits(&model(7)));
    assert_ne!(alone[0].0, alone[1].0);
}
