//! IMU resampling against linear interpolation worked out by hand, on irregular sample times;
//! and the stream's IMU bookkeeping across frames.

use tensor::Threads;
use vio_tta::imu::resample;
use vio_tta::{Config, ImuSample, ImuWindow, Odometry, TtaError};

mod common;
use common::*;

#[test]
fn resampling_interpolates_linearly_between_the_samples_around_each_time() {
    // Channel c of a sample is c + its value; the values: 0 at t = 0.95, 10 at 1.02, 4 at 1.1,
    // 4 at 1.2 (exactly window time 10 of [1.0, 1.2]), 100 at 1.3.
    let s = |t: f64, v: f32| ImuSample::new(t, [v, v + 1.0, v + 2.0, v + 3.0, v + 4.0, v + 5.0]);
    let samples = [
        s(0.95, 0.0),
        s(1.02, 10.0),
        s(1.1, 4.0),
        s(1.2, 4.0),
        s(1.3, 100.0),
    ];
    let mut w: ImuWindow = [[0.0; 6]; 11];
    resample(&samples, 1.0, 1.2, &mut w).unwrap();
    // Window times 1.00, 1.02, ..., 1.20.
    // 1.00: between 0.95 (0) and 1.02 (10): 10 x 0.05 / 0.07 = 7.142857.
    // 1.02: exactly the sample: 10.
    // 1.04 .. 1.10: between 1.02 (10) and 1.1 (4): 10 - 6 x (t - 1.02) / 0.08 = 8.5, 7, 5.5, 4.
    // 1.12 .. 1.20: between 1.1 (4) and 1.2 (4): 4.
    let want = [
        50.0 / 7.0,
        10.0,
        8.5,
        7.0,
        5.5,
        4.0,
        4.0,
        4.0,
        4.0,
        4.0,
        4.0,
    ];
    for (j, (row, &v)) in w.iter().zip(&want).enumerate() {
        for (c, &x) in row.iter().enumerate() {
            assert!(
                (x - (v + c as f32)).abs() < 1e-5,
                "sample {j} channel {c}: {x} vs {}",
                v + c as f32
            );
        }
    }
    // Coverage: the samples must reach back to t0 and on to t1.
    assert!(matches!(
        resample(&samples[1..], 1.0, 1.2, &mut w),
        Err(TtaError::ImuCoverage { first: Some(f), .. }) if f == 1.02
    ));
    assert!(matches!(
        resample(&samples[..3], 1.0, 1.2, &mut w),
        Err(TtaError::ImuCoverage { last: Some(l), .. }) if l == 1.1
    ));
    assert!(resample(&samples, 1.2, 1.2, &mut w).is_err());
    let mut unordered = samples;
    unordered.swap(1, 2);
    assert!(matches!(
        resample(&unordered, 1.0, 1.2, &mut w),
        Err(TtaError::ImuOrder { index: 2, .. })
    ));
}

#[test]
fn the_stream_interpolates_across_calls_and_keeps_only_what_the_next_interval_needs() {
    Threads::new(2).unwrap().install(|| {
        let mut o = calibrated(1, Config::new(W, H));
        // 30 Hz IMU, frames at 0, 0.1, 0.25: samples are pushed before the first frame after them.
        let s = |t: f64| ImuSample::new(t, [t as f32, 2.0 * t as f32, 9.8, 0.0, 0.0, -(t as f32)]);
        let imu: Vec<ImuSample> = (0..10).map(|i| s(-0.02 + i as f64 / 30.0)).collect();
        let at_or_before = |t: f64| imu.iter().filter(|x| x.time <= t).count();
        let n0 = at_or_before(0.0);
        o.feed(&clean(1), 0.0, &imu[..n0]).unwrap();
        assert_eq!(
            o.imu_kept(),
            &imu[n0 - 1..n0],
            "the last sample at or before 0 s"
        );
        // The second frame's call brings the samples up to the first one after 0.1 s.
        let n1 = at_or_before(0.1) + 1;
        let e = o.feed(&clean(2), 0.1, &imu[n0..n1]).unwrap().unwrap();
        assert!(e.elapsed.as_nanos() > 0);
        assert_eq!(o.imu_kept(), &imu[n1 - 2..n1]);
        // A frame at 0.25 s needs a sample at or after it: the rest arrive, the last at 0.28 s.
        let r = o.feed(&clean(3), 0.25, &imu[n1..n1 + 2]);
        assert!(matches!(r, Err(TtaError::ImuCoverage { .. })));
        o.feed(&clean(3), 0.25, &imu[n1 + 2..]).unwrap().unwrap();
        // The window of [0.1, 0.25] itself: each channel is linear in time (ax = t, ay = 2t,
        // wz = -t), so linear interpolation gives those values exactly at the window's times.
        let mut w: ImuWindow = [[0.0; 6]; 11];
        resample(&imu, 0.1, 0.25, &mut w).unwrap();
        for (j, row) in w.iter().enumerate() {
            let t = (0.1 + 0.015 * j as f64) as f32;
            assert!((row[0] - t).abs() < 1e-6 && (row[1] - 2.0 * t).abs() < 1e-6);
            assert!((row[5] + t).abs() < 1e-6 && row[2] == 9.8);
        }
        // The same frames with the samples handed over in one go at the start give the same
        // estimate: the split over calls changes nothing.
        let mut p = calibrated(1, Config::new(W, H));
        let mut q = calibrated(1, Config::new(W, H));
        p.feed(&clean(1), 0.0, &imu[..n0]).unwrap();
        p.feed(&clean(2), 0.1, &imu[n0..n1]).unwrap();
        let a = p.feed(&clean(3), 0.25, &imu[n1..]).unwrap().unwrap();
        q.feed(&clean(1), 0.0, &imu[..n0]).unwrap();
        q.feed(&clean(2), 0.1, &imu[n0..]).unwrap();
        let b = q.feed(&clean(3), 0.25, &[]).unwrap().unwrap();
        assert_eq!((a.fused, a.inertial, a.pose), (b.fused, b.inertial, b.pose));
        let _: &Odometry = &q;
    });
}

#[test]
fn the_imu_buffer_is_bounded_and_drops_the_oldest() {
    Threads::new(1).unwrap().install(|| {
        let mut o = calibrated(1, Config::new(W, H));
        let n = vio_tta::MAX_IMU_KEPT + 100;
        let samples: Vec<ImuSample> = (0..n)
            .map(|i| ImuSample::new(i as f64 * 1e-3, [0.0, 0.0, 9.8, 0.0, 0.0, 0.0]))
            .collect();
        for s in &samples {
            o.push_imu(*s).unwrap();
        }
        assert_eq!(o.imu_kept().len(), vio_tta::MAX_IMU_KEPT);
        assert_eq!(o.imu_kept()[0], samples[100]);
        // A frame before the oldest kept sample cannot be placed; one inside the span can.
        assert!(matches!(
            o.push(&clean(1), 0.05),
            Err(TtaError::ImuCoverage { .. })
        ));
        assert!(o.push(&clean(1), 1.0).unwrap().is_none());
        assert_eq!(o.imu_kept()[0].time, 1.0);
    });
}
