//! A generic folder format for data sets without a pinned-down layout (e.g. Marulan): convert
//! a recording into it and every tool of this project reads it like a KITTI sequence.
//!
//! One sequence per folder:
//!
//! ```text
//! <dir>/
//!   frames/000000.png 000001.png ...  N frames, 8-bit grey or RGB (grey is copied to R, G, B);
//!                                     any size, resized to the network's W x H on reading;
//!                                     read in file-name order
//!   poses.txt                         N lines of 12 numbers: the 3 x 4 camera-to-world pose
//!                                     [R | t] row-major, as KITTI's poses/NN.txt, in the
//!                                     camera frame (x right, y down, z forward), metres
//!   imu.csv                           header line `ax,ay,az,wx,wy,wz`, then 10 (N-1) + 1 rows
//!                                     of 6 comma-separated numbers: 10 sub-samples per frame
//!                                     interval, row 10 i taken at frame i; body-frame specific
//!                                     force with gravity in m/s^2 (x forward, y left, z up:
//!                                     az is about +9.8 at rest) and angular rate in rad/s
//!   times.txt                         optional: N lines, frame times in seconds
//! ```
//!
//! Pair i (frames i and i+1) has the IMU window of rows `10 i ..= 10 i + 10` and the target
//! `inv(P_i) P_(i+1)` as `[rx, ry, rz, tx, ty, tz]`. Blank lines are ignored everywhere.

use crate::error::{DataError, Result};
use crate::image::{write_png, Image};
use crate::kitti::{
    imu_len, list_pngs, parse_numbers, read_poses, read_times, write_poses, write_times,
    KittiSequence, KittiSource, SequenceFiles, SequenceParts,
};
use std::path::{Path, PathBuf};
use vio_data::pose::Pose;

/// The header line of `imu.csv`.
pub const IMU_HEADER: &str = "ax,ay,az,wx,wy,wz";

/// A sequence in the folder format, checked like a KITTI sequence (counts agree).
#[derive(Clone, Debug)]
pub struct FolderSequence {
    dir: PathBuf,
    seq: KittiSequence,
}

impl FolderSequence {
    /// Reads the folder `dir` (see the module docs); its name is the sequence's name.
    pub fn open(dir: &Path) -> Result<Self> {
        let files = SequenceFiles {
            poses: dir.join("poses.txt"),
            times: dir.join("times.txt"),
            images: dir.join("frames"),
            imu: dir.join("imu.csv"),
        };
        let images = list_pngs(&files.images)?;
        if images.is_empty() {
            return Err(DataError::parse(&files.images, None, "no PNG frames"));
        }
        let seq = KittiSequence::from_parts(SequenceParts {
            name: dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            poses: read_poses(&files.poses)?,
            times: match files.times.is_file() {
                true => Some(read_times(&files.times)?),
                false => None,
            },
            calib: None,
            imu: Some(read_imu_csv(&files.imu)?),
            images,
            files,
        })?;
        Ok(FolderSequence {
            dir: dir.to_path_buf(),
            seq,
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The sequence (poses, IMU, times, frame files, targets, IMU windows).
    pub fn sequence(&self) -> &KittiSequence {
        &self.seq
    }

    /// The sequence, for a [`KittiSource`].
    pub fn into_sequence(self) -> KittiSequence {
        self.seq
    }
}

/// Reads `imu.csv`: the header [`IMU_HEADER`], then rows of 6 numbers.
pub fn read_imu_csv(path: &Path) -> Result<Vec<[f64; 6]>> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, l)) if l.split(',').map(str::trim).eq(IMU_HEADER.split(',')) => {}
        Some((i, l)) => {
            return Err(DataError::parse(
                path,
                Some(i + 1),
                format!("header `{}`, expected `{IMU_HEADER}`", l.trim()),
            ))
        }
        None => return Err(DataError::parse(path, None, "empty, no header")),
    }
    lines
        .map(|(i, l)| parse_numbers::<6>(l.split(','), path, i + 1, "an IMU row has 6"))
        .collect()
}

/// Writes `imu.csv` (the inverse of [`read_imu_csv`]; values round-trip exactly).
pub fn write_imu_csv(path: &Path, imu: &[[f64; 6]]) -> Result<()> {
    let mut s = format!("{IMU_HEADER}\n");
    for r in imu {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r[0], r[1], r[2], r[3], r[4], r[5]
        ));
    }
    std::fs::write(path, s).map_err(|e| DataError::io(path, e))
}

/// Writes a sequence in the folder format into `dir` (created if needed; its `frames/` must
/// not hold PNG files yet). Checks first that the counts agree: one pose (and time) per
/// frame, `10 (N-1) + 1` IMU rows.
pub fn write_folder(
    dir: &Path,
    frames: &[Image],
    poses: &[Pose],
    imu: &[[f64; 6]],
    times: Option<&[f64]>,
) -> Result<()> {
    let n = frames.len();
    let times_ok = !matches!(times, Some(t) if t.len() != n);
    if n == 0 || poses.len() != n || imu.len() != imu_len(n) || !times_ok {
        return Err(DataError::Invalid(format!(
            "{}: {n} frames, {} poses, {} IMU rows (want {}), {} times",
            dir.display(),
            poses.len(),
            imu.len(),
            imu_len(n),
            times.map_or("no".to_string(), |t| t.len().to_string())
        )));
    }
    let fdir = dir.join("frames");
    std::fs::create_dir_all(&fdir).map_err(|e| DataError::io(&fdir, e))?;
    if !list_pngs(&fdir)?.is_empty() {
        return Err(DataError::Invalid(format!(
            "{}: already holds frames",
            fdir.display()
        )));
    }
    for (i, f) in frames.iter().enumerate() {
        write_png(&fdir.join(format!("{i:06}.png")), f)?;
    }
    write_poses(&dir.join("poses.txt"), poses)?;
    write_imu_csv(&dir.join("imu.csv"), imu)?;
    if let Some(t) = times {
        write_times(&dir.join("times.txt"), t)?;
    }
    Ok(())
}

/// A [`KittiSource`] over folder sequences `dirs` at `h x w`, frames read from their PNGs.
pub fn folder_source(dirs: &[&Path], h: usize, w: usize) -> Result<KittiSource> {
    let seqs = dirs
        .iter()
        .map(|d| Ok(FolderSequence::open(d)?.into_sequence()))
        .collect::<Result<Vec<_>>>()?;
    KittiSource::from_png_sequences(seqs, h, w)
}
