//! A warm `gemm` allocates nothing, on the calling thread and on a pool's workers. The only
//! test of its binary, so that no other test allocates while it counts.

use tensor::gemm::{gemm, View};
use tensor::Threads;

#[global_allocator]
static A: tensor::alloc::CountingAlloc = tensor::alloc::CountingAlloc;

/// `(m, n, k)`, largest first: more than one block of rows, columns and depth.
const SHAPES: [(usize, usize, usize); 4] =
    [(136, 520, 300), (129, 505, 257), (9, 13, 5), (1, 40, 300)];

/// Every shape every way, into `dst`; returns the allocations it made.
fn products(a: &[f32], b: &[f32], dst: &mut [f32]) -> usize {
    let before = tensor::alloc::allocations();
    for (m, n, k) in SHAPES {
        for w in 0..8 {
            let (ta, tb, acc) = (w & 1 != 0, w & 2 != 0, w & 4 != 0);
            let av = if ta {
                View::new(a, k, m)
            } else {
                View::new(a, m, k)
            };
            let bv = if tb {
                View::new(b, n, k)
            } else {
                View::new(b, k, n)
            };
            gemm(&mut dst[..m * n], n, av, ta, bv, tb, acc);
        }
    }
    tensor::alloc::allocations() - before
}

#[test]
fn warm_gemm_does_not_allocate() {
    let a: Vec<f32> = (0..136 * 300).map(|i| (i % 17) as f32 * 0.01).collect();
    let b: Vec<f32> = (0..300 * 520).map(|i| (i % 13) as f32 * 0.01).collect();
    let mut dst = vec![0.0f32; 136 * 520];
    products(&a, &b, &mut dst);
    // The fewest of three warm rounds: a per-call allocation shows in every round, while a
    // stray one of the test harness's own threads cannot hide it.
    let fewest = (0..3).map(|_| products(&a, &b, &mut dst)).min().unwrap();
    assert_eq!(fewest, 0, "warm products allocated {fewest} times");

    // On a pool: every worker warms its own buffers, then allocates nothing. (The counter is
    // global: the other worker's own `dst` shows in at most one round.)
    let pool = Threads::new(2).unwrap();
    let most = pool.install(|| {
        let warm = || vec![0.0f32; 136 * 520];
        rayon::broadcast(|_| products(&a, &b, &mut warm()));
        let fewest = rayon::broadcast(|_| {
            let mut d = warm();
            (0..3).map(|_| products(&a, &b, &mut d)).min().unwrap()
        });
        fewest.into_iter().max().unwrap()
    });
    assert_eq!(most, 0, "warm products on a worker allocated {most} times");
}
