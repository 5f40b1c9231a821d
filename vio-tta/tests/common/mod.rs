//! What the odometry tests share: small frames of two looks, IMU samples on the window's own
//! grid, the odometry set up with a source and one known domain, and a snapshot of its state.
#![allow(dead_code)]

use tensor::dropout::SplitMix64;
use vio_model::UlVio;
use vio_tta::{Config, Estimate, ImuSample, Odometry, Proxy, TtaError};

/// Small frames: the tests run in seconds.
pub const H: usize = 64;
pub const W: usize = 128;
/// Frame interval (s).
pub const DT: f64 = 0.1;

/// A clean-looking frame: smooth gradients plus noise, values in [-0.5, 0.5].
pub fn clean(seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64(seed);
    (0..3 * H * W)
        .map(|i| {
            let (c, y, x) = (i / (H * W), (i / W) % H, i % W);
            let base = ((x as f32 / 9.0 + c as f32).sin() * (y as f32 / 7.0).cos()) * 0.3;
            (base + 0.15 * (rng.uniform() - 0.5)).clamp(-0.5, 0.5)
        })
        .collect()
}

/// A "corrupted" frame: the clean one at low contrast and darker.
pub fn dark(seed: u64) -> Vec<f32> {
    clean(seed).iter().map(|v| 0.2 * v - 0.3).collect()
}

/// Frame pair `[a | b]`, 6 x H x W.
pub fn pair(a: &[f32], b: &[f32]) -> Vec<f32> {
    [a, b].concat()
}

/// The window's 11 grid times over `[t0, t1]`, as the resampling computes them.
pub fn grid(t0: f64, t1: f64) -> [f64; 11] {
    let mut g = [0.0; 11];
    for (j, t) in g.iter_mut().enumerate() {
        *t = if j == 10 {
            t1
        } else {
            t0 + (t1 - t0) * j as f64 / 10.0
        };
    }
    g
}

/// IMU values of sample `j` of interval `i` (made up, smooth).
pub fn imu_values(i: usize, j: usize) -> [f32; 6] {
    let s = (i * 10 + j) as f32 * 0.05;
    [
        0.3 * s.sin(),
        0.1 * s.cos(),
        9.81 + 0.05 * s.sin(),
        0.01 * s.cos(),
        -0.02 * s.sin(),
        0.05 * (0.5 * s).sin(),
    ]
}

/// The samples of interval `i` (frame i to frame i+1, times `i DT` to `(i+1) DT`) after its
/// start: grid samples 1..=10, so that the window is these values exactly. Interval "-1" (the
/// first frame's call) is one sample at time 0.
pub fn imu_for_frame(frame: usize) -> Vec<ImuSample> {
    if frame == 0 {
        return vec![ImuSample::new(0.0, imu_values(0, 0))];
    }
    let i = frame - 1;
    let g = grid(i as f64 * DT, frame as f64 * DT);
    (1..=10)
        .map(|j| ImuSample::new(g[j], imu_values(i, j)))
        .collect()
}

/// The window of interval `i`, flat 11 x 6, as the network gets it.
pub fn window(i: usize) -> Vec<f32> {
    (0..=10)
        .flat_map(|j| {
            if j == 0 && i > 0 {
                imu_values(i - 1, 10)
            } else {
                imu_values(i, j)
            }
        })
        .collect()
}

/// Drives `o` through `frames` (frame i at time i DT with its interval's IMU samples) and
/// returns the estimates of frames 1.. (the first only starts the stream).
pub fn drive(o: &mut Odometry, frames: &[Vec<f32>]) -> Vec<Estimate> {
    o.feed(&frames[0], 0.0, &imu_for_frame(0)).unwrap();
    (1..frames.len())
        .map(|i| {
            o.feed(&frames[i], i as f64 * DT, &imu_for_frame(i))
                .unwrap()
                .expect("a frame after the first gives an estimate")
        })
        .collect()
}

/// A fresh model (PyTorch initialisation from `seed`, with an inertial decoder).
pub fn model(seed: u64) -> UlVio {
    UlVio::new(seed, true)
}

/// An odometry on `model(seed)` with `cfg`, its source calibrated on clean pairs (frames
/// 100..104) and domain 1 on dark pairs (frames 200..204).
pub fn calibrated(seed: u64, cfg: Config) -> Odometry {
    calibrated_on(model(seed), cfg)
}

/// [`calibrated`], on a given model.
pub fn calibrated_on(model: UlVio, cfg: Config) -> Odometry {
    let mut o = Odometry::new(model, cfg).unwrap();
    let cp: Vec<Vec<f32>> = (0..4)
        .map(|i| pair(&clean(100 + i), &clean(101 + i)))
        .collect();
    o.calibrate_source(&cp).unwrap();
    let dp: Vec<Vec<f32>> = (0..4)
        .map(|i| pair(&dark(200 + i), &dark(201 + i)))
        .collect();
    assert_eq!(o.add_domain(&dp).unwrap(), 1);
    o
}

/// Everything observable about an odometry, for before/after comparisons: every parameter and
/// buffer bit, the dictionary, the proxies, the stream.
#[derive(Debug, PartialEq)]
pub struct Snapshot {
    pub params: Vec<(String, Vec<u32>)>,
    pub rows: Vec<Vec<u32>>,
    pub proxies: Vec<Proxy>,
    pub pose: vio_tta::Pose,
    pub previous_time: Option<f64>,
    pub previous_frame: Option<Vec<u32>>,
    pub imu_kept: Vec<ImuSample>,
    pub frames: u64,
}

pub fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

pub fn params_bits(m: &UlVio) -> Vec<(String, Vec<u32>)> {
    m.params()
        .iter()
        .map(|(_, p)| (p.name.clone(), bits(p.value.data())))
        .collect()
}

pub fn snapshot(o: &Odometry) -> Snapshot {
    let d = o.dictionary();
    Snapshot {
        params: params_bits(o.model()),
        rows: (0..d.rows()).map(|k| bits(d.row(k))).collect(),
        proxies: o.domains().proxies().to_vec(),
        pose: *o.pose(),
        previous_time: o.previous_time(),
        previous_frame: o.previous_frame().map(bits),
        imu_kept: o.imu_kept().to_vec(),
        frames: o.frames(),
    }
}

/// A frame with the IMU samples since the previous one, as the tests build them: the samples
/// buffered, then the frame pushed.
pub trait Feed {
    fn feed(
        &mut self,
        frame: &[f32],
        t: f64,
        imu: &[ImuSample],
    ) -> Result<Option<Estimate>, TtaError>;
}

impl Feed for Odometry {
    fn feed(
        &mut self,
        frame: &[f32],
        t: f64,
        imu: &[ImuSample],
    ) -> Result<Option<Estimate>, TtaError> {
        self.push_imu_many(imu)?;
        self.push(frame, t)
    }
}
