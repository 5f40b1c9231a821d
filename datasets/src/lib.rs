//! UL-VIO data (spec sections 2, 5, 6): loaders for KITTI, EuRoC and a generic folder format,
//! the synthetic camera world that renders street scenes along real trajectories, the image
//! corruptions and their schedules, and the odometry metrics.

pub mod error;
pub mod geometry;
pub mod image;

pub use error::{DataError, Result};
