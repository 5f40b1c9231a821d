//! KITTI odometry: ground-truth poses, frame times, calibration, images and the released IMU.

use crate::error::{DataError, Result};
use crate::geometry::Pose;
use std::path::Path;

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))
}

/// `poses/NN.txt`: one pose a line, 12 floats (3 x 4, row-major), camera to world.
pub fn read_poses(path: &Path) -> Result<Vec<Pose>> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let vals: Vec<f64> = line
            .split_whitespace()
            .map(|t| {
                t.parse::<f64>().map_err(|_| {
                    DataError::parse(path, Some(i + 1), format!("`{t}` is not a number"))
                })
            })
            .collect::<Result<_>>()?;
        let v: [f64; 12] = vals.try_into().map_err(|v: Vec<f64>| {
            DataError::parse(
                path,
                Some(i + 1),
                format!("{} values, a pose has 12", v.len()),
            )
        })?;
        out.push(Pose::from_kitti(&v));
    }
    Ok(out)
}

/// `sequences/NN/times.txt`: one time in seconds a line.
pub fn read_times(path: &Path) -> Result<Vec<f64>> {
    let text = read_text(path)?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            l.trim().parse::<f64>().map_err(|_| {
                DataError::parse(path, Some(i + 1), format!("`{}` is not a time", l.trim()))
            })
        })
        .collect()
}

/// Writes poses in `poses/NN.txt` format (the inverse of [`read_poses`]).
pub fn write_poses(path: &Path, poses: &[Pose]) -> Result<()> {
    let mut s = String::new();
    for p in poses {
        let v = p.to_kitti();
        let line: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
        s.push_str(&line.join(" "));
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_and_times_round_trip_and_errors_name_the_line() {
        let dir = std::env::temp_dir().join(format!("ulvio-kitti-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("00.txt");
        let poses = vec![
            Pose::IDENTITY,
            Pose {
                t: [1.5, -2.0, 0.25],
                ..Pose::IDENTITY
            },
        ];
        write_poses(&p, &poses).unwrap();
        assert_eq!(read_poses(&p).unwrap(), poses);
        std::fs::write(&p, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
        let e = read_poses(&p).unwrap_err().to_string();
        assert!(e.contains("00.txt:2") && e.contains("11 values"), "{e}");
        let t = dir.join("times.txt");
        std::fs::write(&t, "0.0\n1.036e-01\nx\n").unwrap();
        let e = read_times(&t).unwrap_err().to_string();
        assert!(e.contains("times.txt:3"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
