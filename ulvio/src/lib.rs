//! **UL-VIO**: ultra-lightweight visual-inertial odometry (944 k parameters) that adapts on the
//! device when its camera's view degrades (blur, rain, snow, low contrast), using its own
//! inertial-only pose as the teacher. Pure Rust, no Python, no network.
//!
//! This crate is the one to add: it re-exports what an application needs from the crates
//! underneath (`ulvio-model`, the network; `ulvio-tta`, the adaptation; `ulvio-data`, the
//! typed inputs). Start with [`prelude`].
//!
//! # Quickstart
//!
//! Load weights, tell the odometry what its clean frames (and a degraded domain) look like,
//! then feed it frames and IMU samples as they arrive; read poses back.
//!
//! ```
//! use ulvio::prelude::*;
//!
//! // The default weights, compiled in (or `UlVio::load("weights.safetensors")?`, or `.pth`).
//! let model = UlVio::embedded()?;
//! // The network's input size; camera frames of any size are resized to it inside.
//! let mut odo = Odometry::new(model, Config::new(256, 128))?;
//!
//! // A camera: 8-bit RGB frames of 320 x 160 at 10 Hz (here a scene drifting to the left).
//! const W: usize = 320;
//! const H: usize = 160;
//! let scene = |i: usize| -> Vec<u8> {
//!     (0..W * H * 3)
//!         .map(|j| {
//!             let (x, y, c) = ((j / 3) % W + 4 * i, j / 3 / W, j % 3);
//!             ((x * 7 + y * 3) % 200 + 20 * c) as u8
//!         })
//!         .collect()
//! };
//! let night = |px: Vec<u8>| -> Vec<u8> { px.into_iter().map(|v| v / 4).collect() };
//! fn frames(pixels: &[Vec<u8>]) -> Result<Vec<Frame<'_>>, FrameError> {
//!     pixels.iter().map(|p| Frame::rgb8(W, H, p)).collect()
//! }
//!
//! // Before driving: a few clean frames (the source domain) and a few of a known degraded
//! // domain, whose BatchNorm row will adapt when frames like them come.
//! let clean: Vec<Vec<u8>> = (0..9).map(scene).collect();
//! let dark: Vec<Vec<u8>> = (0..9).map(|i| night(scene(i))).collect();
//! odo.calibrate_source_frames(&frames(&clean)?)?;
//! odo.add_domain_frames(&frames(&dark)?)?;
//!
//! // Driving: IMU samples as they arrive, at any rate (here 100 Hz, standing still: gravity
//! // only; m/s^2 and rad/s, body frame x forward, y left, z up), and each frame with its
//! // time (s) once the samples up to it are in.
//! let centi = |c: usize| c as f64 * 0.01;
//! for c in 0..=70 {
//!     odo.push_imu(ImuSample::from_parts(centi(c), [0.0, 0.0, 9.81], [0.0; 3]))?;
//!     if c % 10 != 0 {
//!         continue;
//!     }
//!     let i = c / 10;
//!     let px = if i < 4 { scene(i) } else { night(scene(i)) };
//!     if let Some(e) = odo.push_frame(&Frame::rgb8(W, H, &px)?, centi(c))? {
//!         // e.fused: this pair's motion (named fields, metres and radians, camera frame);
//!         // e.pose: where the camera is relative to the first frame (a `Pose`: r, t).
//!         println!("{:.3} m forward, domain {}, {:?}", e.fused.tz, e.domain.k, e.update);
//!         if i != 4 {
//!             // Pairs of clean frames match the source row (frozen), night pairs row 1.
//!             assert_eq!(e.domain.k, usize::from(i > 4));
//!         }
//!     }
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Threads and floating point
//!
//! The kernels run on the calling thread and a team of worker threads (by default one per
//! core; [`Threads`] installs a pool of a chosen size). Subnormal numbers are flushed to
//! zero on those threads while they compute (a trained model's tiny weights would otherwise be
//! many times slower); the calling thread's floating-point mode is restored before a call
//! returns.
//!
//! # Cargo features
//!
//! - `embedded-weights` (default): the default weights compiled in ([`UlVio::embedded`],
//!   about 1.9 MB of the binary).
//! - `pth` (default): reading PyTorch `.pth` checkpoints.
//! - `datasets` (default): `ulvio::datasets`, the loaders (KITTI, EuRoC, the folder format,
//!   PNG), the synthetic world, the corruptions and the KITTI / evo metrics.
//! - `training`: training the network (`ulvio::model::train`).
//!
//! A robot that takes frames from its camera driver and weights from a file needs none:
//! `ulvio = { version = "0.1", default-features = false }`.

#![warn(missing_docs)]

#[cfg(feature = "datasets")]
pub use datasets;
#[cfg(feature = "datasets")]
pub mod replay;
pub use tensor::Threads;
pub use vio_data as data;
pub use vio_data::{Frame, FrameError, ImuSample, PixelFormat, Pose, RelativePose};
pub use vio_model as model;
pub use vio_model::{infer::Session, ModelError, UlVio};
pub use vio_tta as tta;
pub use vio_tta::{
    Config, Estimate, Match, Odometry, Optimizer, SpeedTeacher, Standstill, TtaError, Update,
};

/// The types an application uses: `use ulvio::prelude::*;`.
pub mod prelude {
    pub use crate::{
        Config, Estimate, Frame, FrameError, ImuSample, ModelError, Odometry, PixelFormat, Pose,
        RelativePose, TtaError, UlVio, Update,
    };
}
