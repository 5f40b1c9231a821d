//! Test-time adaptation of UL-VIO (spec section 4): the part a robot links.
//!
//! Only the visual encoder's BatchNorm gamma/beta adapt (1,700 floats a domain); every other
//! weight and every running statistic stays frozen, BatchNorm normalising with the source
//! statistics. The inertial-only pose is the pseudo-label; by default its translation length
//! comes from a speed filter over the IMU and the in-distribution fused distances ([`speed`]),
//! because one IMU window cannot tell the speed (`docs/adaptation.md` says what this project
//! adds to the paper's method, and why).
//!
//! - [`odometry`]: [`Odometry`], the streaming type an application holds: IMU samples in as
//!   they arrive ([`Odometry::push_imu`]), camera frames in ([`Odometry::push_frame`]), poses
//!   out.
//! - [`adapter`]: the online step, [`Adapter`]: conv1, then (after the caller picks the row)
//!   the rest of the forward and one SGD (or Adam) step on `L_TTA`; non-finite steps skipped.
//! - [`ddf`]: the 32-value domain distinctive feature from conv1's output.
//! - [`dictionary`]: [`BnDictionary`], rows of BatchNorm gamma/beta, row 0 the source.
//! - [`matching`]: ddf proxies, nearest-proxy matching and open-set domain creation.
//! - [`imu`]: IMU samples at any rate resampled onto the network's 11-sample window.
//! - [`speed`]: the speed filter that gives the pseudo-label its translation length.
//! - [`store`]: the dictionary and proxies in one safetensors file, written atomically.
//! - [`experimental`]: knobs for studying the method, outside the stable API.
//!
//! ```no_run
//! use vio_tta::{Config, ImuSample, Odometry};
//! # fn imu() -> Vec<ImuSample> { vec![] }
//! # fn frames() -> Vec<(Vec<f32>, f64)> { vec![] }
//! # fn clean_pairs() -> Vec<Vec<f32>> { vec![] }
//! let model = vio_model::UlVio::new(0, true); // or trained weights with an inertial decoder
//! let mut odo = Odometry::new(model, Config::new(512, 256))?;
//! odo.calibrate_source(&clean_pairs())?; // 16 clean 6 x 256 x 512 frame pairs
//! odo.push_imu_many(&imu())?; // as samples arrive
//! for (frame, time) in frames() {
//!     if let Some(e) = odo.push(&frame, time)? {
//!         println!("{:?} domain {} pose {:?}", e.fused, e.domain.k, e.pose);
//!     }
//! }
//! # Ok::<(), vio_tta::TtaError>(())
//! ```

#![warn(missing_docs)]

pub mod adapter;
pub mod ddf;
pub mod dictionary;
mod error;
pub mod experimental;
pub mod imu;
pub mod matching;
pub mod odometry;
pub mod speed;
pub mod store;

pub use adapter::{Adapter, Conv1Out, Optimizer, StepResult, Update};
pub use ddf::{Ddf, DDF_LEN};
pub use dictionary::BnDictionary;
pub use error::{DictionaryProblem, TtaError};
pub use imu::ImuWindow;
pub use matching::{Domains, Match, Metric, OpenSet, Origin, Proxy, CALIBRATION_FRAMES, RIDGE};
pub use odometry::{
    Config, Estimate, LossGuard, Odometry, DEFAULT_BETA, DEFAULT_LR, MAX_IMU_KEPT, MIN_SPREAD,
};
pub use speed::{SpeedFilter, SpeedTeacher, Standstill};
pub use vio_data::pose::{self, Pose, RelativePose};
pub use vio_data::ImuSample;
pub use vio_data::{Frame, FrameError, PixelFormat};
