//! The tape-free inference path gives PyTorch's numbers and allocates nothing once warm. The
//! only test of its binary, so that no other test allocates while it counts.

use tensor::Threads;
use vio_model::infer::Session;

mod common;
use common::{f32t, release};

#[global_allocator]
static A: tensor::alloc::CountingAlloc = tensor::alloc::CountingAlloc;

#[test]
fn session_matches_pytorch_and_does_not_allocate_when_warm() {
    let Some((m, gold)) = release() else { return };
    let (pair, imu) = (f32t(&gold, "input.pair"), f32t(&gold, "input.imu"));
    let want = f32t(&gold, "eval.pose_fused");
    let pool = Threads::new(2).unwrap();
    pool.install(|| {
        let mut s = Session::new();
        let first = s
            .run(&m, pair.data(), pair.shape(), imu.data())
            .unwrap()
            .fused
            .to_vec();
        for (a, b) in first.iter().zip(want.data()) {
            assert!((a - b).abs() < 1e-4, "{first:?} vs {:?}", want.data());
        }
        s.run(&m, pair.data(), pair.shape(), imu.data()).unwrap();
        // The fewest of three warm runs: a per-frame allocation shows in every run, while a
        // stray one of the test harness's own threads cannot hide it.
        let (mut fewest, mut again) = (usize::MAX, 0.0);
        for _ in 0..3 {
            let before = tensor::alloc::allocations();
            again = s
                .run(&m, pair.data(), pair.shape(), imu.data())
                .unwrap()
                .fused[0];
            fewest = fewest.min(tensor::alloc::allocations() - before);
        }
        assert_eq!(fewest, 0, "a warm inference allocated {fewest} times");
        assert_eq!(again, first[0]);
    });
}
