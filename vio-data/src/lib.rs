//! The interface between data and the UL-VIO network, shared by the model (`ulvio-model`) and
//! the loaders (`ulvio-datasets`) so that neither depends on the other.
//!
//! - [`frame`]: [`Frame`], an 8-bit RGB or grey camera image of any size, and how it becomes
//!   the network's input: resized exactly as Pillow's `Image.resize(..., BILINEAR)` (the
//!   reference pipeline's), then each value `v / 255 - 0.5`, channel-major.
//! - [`pose`]: [`Pose`], the one rigid-motion type (rotation matrices, Euler angles,
//!   quaternions, slerp), and [`RelativePose`], the network's output with named fields.
//! - [`imu`]: [`ImuSample`], one timed IMU reading in the network's body frame.
//! - [`camera`]: [`CameraModel`] (a [`Pinhole`] with radtan or equidistant [`Distortion`],
//!   as Kalibr and OpenCV model them) and the [`Rectifier`] that remaps a calibrated
//!   camera's frames into the network's virtual camera.
//! - [`extrinsics`]: [`Extrinsics`], the IMU's mounting and clock offset relative to the
//!   camera (Kalibr's `T_cam_imu`, `timeshift_cam_imu`), which rotate its samples into the
//!   body frame.
//! - [`rate`]: the frame interval the network was trained on and the [`FrameDecimator`]
//!   that brings a faster camera to it.
//! - [`source`]: [`DataSource`], where training reads frame pairs, IMU windows and targets.
//!
//! Layouts (spec section 2): an IMU window is [`IMU_LEN`] samples of [`IMU_CH`] values
//! `[ax, ay, az, wx, wy, wz]` (specific force with gravity in m/s^2, angular rate in rad/s,
//! body frame x forward, y left, z up), sample-major; a relative pose is [`POSE_VALUES`] values
//! `[rx, ry, rz, tx, ty, tz]` (Euler angles in radians, `R = Rz Ry Rx`; metres; camera frame
//! x right, y down, z forward).

#![warn(missing_docs)]

pub mod camera;
pub mod extrinsics;
pub mod frame;
pub mod imu;
pub mod pose;
pub mod rate;
pub mod source;

pub use camera::{CameraError, CameraModel, Distortion, Pinhole, Rectifier};
pub use extrinsics::{Extrinsics, ExtrinsicsError};
pub use rate::{FrameDecimator, StampError};

pub use frame::{Frame, FrameError, PixelFormat, Resizer};
pub use imu::ImuSample;
pub use pose::{Pose, RelativePose};
pub use source::{check_sample_buffers, DataSource, InMemorySource, SampleError, SourceError};

/// IMU samples in the network's window: one frame interval, both ends included.
pub const IMU_LEN: usize = 11;
/// Values per IMU sample: `[ax, ay, az, wx, wy, wz]`.
pub const IMU_CH: usize = 6;
/// Values in one IMU window, `IMU_LEN * IMU_CH`.
pub const IMU_VALUES: usize = IMU_LEN * IMU_CH;
/// Values in one relative pose, `[rx, ry, rz, tx, ty, tz]`.
pub const POSE_VALUES: usize = 6;
