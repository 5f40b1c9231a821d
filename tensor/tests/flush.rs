//! The workers of a `Threads` pool flush subnormal numbers to zero; the caller's mode is left
//! as it was.

use std::hint::black_box;
use tensor::{flushed, FloatMode, Threads};

/// Half the smallest normal f32 (a subnormal), times 1: exact without flushing, 0 with DAZ.
fn subnormal_times_one() -> f32 {
    black_box(f32::MIN_POSITIVE * 0.5) * black_box(1.0f32)
}

/// The smallest normal f32 halved: a subnormal result, 0 with FTZ.
fn halved_min_positive() -> f32 {
    black_box(f32::MIN_POSITIVE) * black_box(0.5f32)
}

#[test]
fn workers_flush_and_the_caller_does_not() {
    let before = FloatMode::current();
    // Rust starts threads in the IEEE default mode: subnormals are exact here.
    assert!(!before.flushes_subnormals());
    assert_eq!(halved_min_positive(), f32::MIN_POSITIVE / 2.0);
    assert!(subnormal_times_one().is_subnormal());
    let pool = Threads::new(2).unwrap();
    let on_worker = pool.install(|| {
        (
            halved_min_positive(),
            subnormal_times_one(),
            FloatMode::current().flushes_subnormals(),
        )
    });
    assert_eq!(on_worker, (0.0, 0.0, true));
    // Every worker, not only the one `install` ran on.
    let all = pool.install(|| {
        let mut v = vec![1.0f32; 64];
        rayon_fill(&mut v);
        v
    });
    assert!(all.iter().all(|&x| x == 0.0), "{all:?}");
    // `flushed` from a thread outside any pool runs on a flushing worker.
    assert_eq!(flushed(halved_min_positive), 0.0);
    assert_eq!(FloatMode::current(), before);
    assert!(halved_min_positive().is_subnormal());
}

/// Each element computed by a separate rayon task, so every worker of the pool takes part.
fn rayon_fill(v: &mut [f32]) {
    fn go(v: &mut [f32]) {
        if v.len() == 1 {
            std::thread::sleep(std::time::Duration::from_micros(200));
            v[0] = halved_min_positive();
            return;
        }
        let (a, b) = v.split_at_mut(v.len() / 2);
        rayon::join(|| go(a), || go(b));
    }
    go(v)
}

#[test]
fn flushed_inside_a_pool_stays_on_that_pool() {
    let pool = Threads::new(3).unwrap();
    let n = pool.install(|| flushed(tensor::current_threads));
    assert_eq!(n, 3);
}
