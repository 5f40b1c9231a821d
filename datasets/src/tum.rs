//! TUM RGB-D trajectory files, as evo reads and writes them: one pose a line,
//! `timestamp tx ty tz qx qy qz qw` (seconds, metres, a unit quaternion with w last), lines
//! starting with `#` and blank lines skipped; and evo's association of two trajectories by
//! timestamp.

use crate::error::{DataError, Result};
use crate::kitti::parse_numbers;
use std::path::Path;
use vio_data::pose::{quat_to_rot, rot_to_quat, unit_quat, Pose};

/// evo's default for associating timestamps: at most 0.01 s apart.
pub const MAX_TIME_DIFF: f64 = 0.01;

/// Poses with their times, as a TUM file holds them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stamped {
    /// Seconds, one per pose.
    pub times: Vec<f64>,
    /// The poses, body to world, with translations in metres.
    pub poses: Vec<Pose>,
}

/// Reads a TUM file: 8 numbers a line; the quaternion is normalised (a zero one is an error).
pub fn read_tum(path: &Path) -> Result<Stamped> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    let mut out = Stamped::default();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim_start();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let what = "a TUM pose has 8 (timestamp tx ty tz qx qy qz qw)";
        let [t, x, y, z, qx, qy, qz, qw] =
            parse_numbers::<8>(line.split_whitespace(), path, i + 1, what)?;
        let q = unit_quat([qw, qx, qy, qz])
            .ok_or_else(|| DataError::parse(path, Some(i + 1), "zero quaternion"))?;
        out.times.push(t);
        out.poses.push(Pose {
            r: quat_to_rot(q),
            t: [x, y, z],
        });
    }
    Ok(out)
}

/// Writes `poses` at `times` as a TUM file (the inverse of [`read_tum`], up to the rounding of
/// the rotation through its quaternion); an error when the lengths differ.
pub fn write_tum(path: &Path, times: &[f64], poses: &[Pose]) -> Result<()> {
    if times.len() != poses.len() {
        return Err(DataError::Invalid(format!(
            "{}: {} times for {} poses",
            path.display(),
            times.len(),
            poses.len()
        )));
    }
    let mut s = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (t, p) in times.iter().zip(poses) {
        let [w, x, y, z] = rot_to_quat(&p.r);
        let v = [*t, p.t[0], p.t[1], p.t[2], x, y, z, w];
        let line: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
        s.push_str(&line.join(" "));
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| DataError::io(path, e))
}

/// The index in `stamps` nearest to `t` (the lower one on a tie), within `max_diff`.
fn nearest(stamps: &[f64], t: f64, max_diff: f64, sorted: bool) -> Option<usize> {
    let best = if sorted {
        // The first stamp above t and the one before it are the only candidates.
        let hi = stamps.partition_point(|&s| s <= t).min(stamps.len() - 1);
        match hi.checked_sub(1) {
            Some(lo) if t - stamps[lo] <= stamps[hi] - t => lo,
            _ => hi,
        }
    } else {
        let d = |k: usize| (stamps[k] - t).abs();
        (0..stamps.len()).fold(0, |b, k| if d(k) < d(b) { k } else { b })
    };
    ((stamps[best] - t).abs() <= max_diff).then_some(best)
}

/// evo's association (`evo.core.sync.associate_trajectories`, nearest time): every stamp of
/// the trajectory with fewer poses (`b` when they have as many) is paired with the nearest
/// stamp of the other (the earlier one on a tie), when they are at most `max_diff` apart.
/// Returns the pairs as `(index in a, index in b)`, in the order of the shorter trajectory.
pub fn associate(a: &[f64], b: &[f64], max_diff: f64) -> Vec<(usize, usize)> {
    let a_shorter = a.len() < b.len();
    let (short, long) = if a_shorter { (a, b) } else { (b, a) };
    if long.is_empty() {
        return Vec::new();
    }
    let sorted = long.windows(2).all(|w| w[0] <= w[1]);
    short
        .iter()
        .enumerate()
        .filter_map(|(i, &t)| {
            let j = nearest(long, t, max_diff, sorted)?;
            Some(if a_shorter { (i, j) } else { (j, i) })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn association_takes_the_nearest_within_the_limit_from_the_shorter_side() {
        // The answers are evo 1.38.1's: `evo.core.sync.matching_time_indices(b, a, d)` on
        // these arrays (b is the shorter, so it goes first) gives ([0, 2], [1, 4]) for
        // d = 0.01, ([0, 1, 2], [1, 2, 4]) for 0.05, and ([0, 2], [3, 2]) against `shuffled`.
        let a = [0.0, 0.1, 0.2, 0.3, 0.4];
        // 0.105 is nearer 0.1 than 0.2; 0.25 is a tie between 0.2 and 0.3 (the earlier wins,
        // as in evo) but 0.05 away, beyond the limit; 0.395 pairs with 0.4.
        let b = [0.105, 0.25, 0.395];
        assert_eq!(associate(&a, &b, 0.01), vec![(1, 0), (4, 2)]);
        assert_eq!(associate(&a, &b, 0.05), vec![(1, 0), (2, 1), (4, 2)]);
        assert_eq!(associate(&b, &a, 0.01), vec![(0, 1), (2, 4)]);
        // Unsorted stamps take the linear search, with the same answers.
        let shuffled = [0.3, 0.0, 0.4, 0.1, 0.2];
        assert_eq!(associate(&shuffled, &b, 0.01), vec![(3, 0), (2, 2)]);
        assert!(associate(&a, &[], 0.01).is_empty());
    }
}
