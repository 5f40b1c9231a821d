//! A warm odometry allocates nothing per frame, source and adapting frames alike. The only test
//! of its binary, so that no other test allocates while it counts.

use tensor::Threads;
use vio_tta::{Config, Update};

mod common;
use common::*;

#[global_allocator]
static A: tensor::alloc::CountingAlloc = tensor::alloc::CountingAlloc;

#[test]
fn warm_frames_allocate_nothing() {
    // Frames alternate two clean, two dark: pairs of the source, of domain 1, and mixed.
    let frames: Vec<Vec<f32>> = (0..24)
        .map(|i| if (i / 2) % 2 == 0 { clean(i) } else { dark(i) })
        .collect();
    let imus: Vec<_> = (0..frames.len()).map(imu_for_frame).collect();
    Threads::new(2).unwrap().install(|| {
        let mut o = calibrated(21, Config::new(W, H));
        let mut seen = Vec::with_capacity(frames.len());
        for (i, (f, imu)) in frames.iter().zip(&imus).enumerate().take(12) {
            if let Some(e) = o.feed(f, i as f64 * DT, imu).unwrap() {
                seen.push((e.domain.k, e.update));
            }
        }
        assert!(seen.contains(&(0, Update::Frozen)) && seen.contains(&(1, Update::Applied)));
        // The fewest allocations of three rounds of four frames (each round has source and
        // adapting frames): a per-frame allocation shows in every round, while a stray one of
        // the test harness's own threads cannot hide it.
        let mut fewest = usize::MAX;
        for round in 0..3 {
            let n0 = tensor::alloc::allocations();
            let mut kinds = [false; 2];
            for i in 12 + 4 * round..16 + 4 * round {
                let e = o
                    .feed(&frames[i], i as f64 * DT, &imus[i])
                    .unwrap()
                    .unwrap();
                kinds[usize::from(e.update == Update::Applied)] = true;
            }
            fewest = fewest.min(tensor::alloc::allocations() - n0);
            assert_eq!(kinds, [true, true], "round {round} has both kinds of frame");
        }
        // 8-bit RGB camera frames twice the network's size, resized inside: once the resizer
        // has seen the size, no more allocation either.
        let bytes: Vec<Vec<u8>> = (0..8u8)
            .map(|k| {
                (0..12 * H * W)
                    .map(|i| (i as u8).wrapping_mul(31) ^ k)
                    .collect()
            })
            .collect();
        let frame = |k: usize| vio_tta::Frame::rgb8(2 * W, 2 * H, &bytes[k]).unwrap();
        let t = |k: usize| (24 + k) as f64 * DT;
        let imus: Vec<_> = (24..32).map(imu_for_frame).collect();
        for (k, imu) in imus.iter().enumerate().take(2) {
            o.push_imu_many(imu).unwrap();
            o.push_frame(&frame(k), t(k)).unwrap();
        }
        let n0 = tensor::alloc::allocations();
        for (k, imu) in imus.iter().enumerate().skip(2) {
            o.push_imu_many(imu).unwrap();
            o.push_frame(&frame(k), t(k)).unwrap();
        }
        let resized = tensor::alloc::allocations() - n0;
        assert_eq!(fewest, 0, "four warm frames allocated {fewest} times");
        assert_eq!(resized, 0, "six resized frames allocated {resized} times");
    });
}
