//! Pose files in either of the two formats odometry tools exchange, told apart by their
//! column count: KITTI (`poses/NN.txt`: 12 numbers a line, no times) and TUM (8: a time, a
//! position, a quaternion); and the pairing of an estimate with its ground truth, by
//! timestamp (evo's association) when both have times, by line otherwise.

use crate::error::{DataError, Result};
use crate::tum::{associate, read_tum, MAX_TIME_DIFF};
use std::path::{Path, PathBuf};
use vio_data::pose::Pose;

/// The two pose file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseFormat {
    /// 12 numbers a line: the 3 x 4 pose, row-major.
    Kitti,
    /// 8 numbers a line: `timestamp tx ty tz qx qy qz qw`.
    Tum,
}

impl std::str::FromStr for PoseFormat {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "kitti" => Ok(PoseFormat::Kitti),
            "tum" => Ok(PoseFormat::Tum),
            _ => Err(format!("unknown pose format `{s}` (kitti, tum)")),
        }
    }
}

impl std::fmt::Display for PoseFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PoseFormat::Kitti => "kitti",
            PoseFormat::Tum => "tum",
        })
    }
}

impl PoseFormat {
    /// The format of `path` by the column count of its first line that is neither blank nor
    /// a `#` comment: 12 is KITTI, 8 is TUM.
    pub fn detect(path: &Path) -> Result<PoseFormat> {
        let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
        let (i, line) = text
            .lines()
            .enumerate()
            .find(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .ok_or_else(|| DataError::parse(path, None, "no poses"))?;
        match line.split_whitespace().count() {
            12 => Ok(PoseFormat::Kitti),
            8 => Ok(PoseFormat::Tum),
            n => Err(DataError::parse(
                path,
                Some(i + 1),
                format!("{n} columns: neither KITTI (12) nor TUM (8)"),
            )),
        }
    }
}

/// A pose file as read.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// The file the poses were read from.
    pub path: PathBuf,
    /// The format it was read as.
    pub format: PoseFormat,
    /// One per pose for TUM files, `None` for KITTI files.
    pub times: Option<Vec<f64>>,
    /// The poses in file order, each mapping the moving frame to the reference (world) frame.
    pub poses: Vec<Pose>,
}

/// Reads `path` in `format`, or in the format [`PoseFormat::detect`] finds.
pub fn read_trajectory(path: &Path, format: Option<PoseFormat>) -> Result<Trajectory> {
    let format = match format {
        Some(f) => f,
        None => PoseFormat::detect(path)?,
    };
    let (times, poses) = match format {
        PoseFormat::Kitti => (None, crate::kitti::read_poses(path)?),
        PoseFormat::Tum => {
            let s = read_tum(path)?;
            (Some(s.times), s.poses)
        }
    };
    if poses.is_empty() {
        return Err(DataError::parse(path, None, "no poses"));
    }
    Ok(Trajectory {
        path: path.to_path_buf(),
        format,
        times,
        poses,
    })
}

/// The poses of a ground truth and an estimate that belong together, in the same order.
#[derive(Clone, Debug, PartialEq)]
pub struct Paired {
    /// Ground-truth poses.
    pub gt: Vec<Pose>,
    /// Estimated poses, as many as `gt`: `est[i]` goes with `gt[i]`.
    pub est: Vec<Pose>,
}

/// Pairs `est` with `gt`: by [`associate`] within [`MAX_TIME_DIFF`] when both have times
/// (as evo does), else line by line, which needs as many poses in each. An error when fewer
/// than two pairs come out (no relative pose to compare).
pub fn pair(gt: &Trajectory, est: &Trajectory) -> Result<Paired> {
    let paired = match (&gt.times, &est.times) {
        (Some(tg), Some(te)) => {
            let idx = associate(tg, te, MAX_TIME_DIFF);
            Paired {
                gt: idx.iter().map(|&(g, _)| gt.poses[g]).collect(),
                est: idx.iter().map(|&(_, e)| est.poses[e]).collect(),
            }
        }
        _ if gt.poses.len() != est.poses.len() => {
            return Err(DataError::Invalid(format!(
                "{} has {} poses and {} has {}: without times on both sides (KITTI files) \
                 poses pair line by line, so the counts must agree",
                gt.path.display(),
                gt.poses.len(),
                est.path.display(),
                est.poses.len()
            )))
        }
        _ => Paired {
            gt: gt.poses.clone(),
            est: est.poses.clone(),
        },
    };
    if paired.gt.len() < 2 {
        return Err(DataError::Invalid(format!(
            "{} and {}: {} poses pair up (times at most {MAX_TIME_DIFF} s apart), at least 2 needed",
            gt.path.display(),
            est.path.display(),
            paired.gt.len()
        )));
    }
    Ok(paired)
}
