//! UL-VIO data (spec sections 2, 5, 6): loaders for KITTI, EuRoC and a generic folder format,
//! the synthetic camera world that renders street scenes along real trajectories, the image
//! corruptions and their schedules, pose files (KITTI, TUM), Kalibr calibration files and the
//! odometry metrics.

#![warn(missing_docs)]

pub mod bag;
pub mod corrupt;
pub mod error;
pub mod euroc;
pub mod euroc_recording;
pub mod folder;
pub mod foxglove;
pub mod image;
pub mod kalibr;
pub mod kitti;
pub mod mat;
pub mod metrics;
pub mod resize;
pub mod schedule;
pub mod synth;
pub mod trajectory;
pub mod tum;

pub use error::{DataError, Result};
