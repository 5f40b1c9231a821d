//! Where training reads its samples.

use crate::{IMU_VALUES, POSE_VALUES};

/// The error a [`DataSource`] gives: any error, kept whole so that its `source()` chain (the
/// file, the line) reaches the caller.
pub type SourceError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Where training and adaptation read frame pairs, IMU windows and relative-pose targets.
/// `ulvio-datasets` implements it for KITTI, EuRoC, the generic folder and the synthetic
/// world.
pub trait DataSource {
    /// Number of samples.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `(H, W)` of every sample's frames.
    fn frame_size(&self) -> (usize, usize);
    /// Writes sample `i`: `pair` (`6 x H x W`, pixels `value/255 - 0.5`, frame t first), `imu`
    /// (`11 x 6`, see [`crate::IMU_LEN`]) and `target` (`[rx, ry, rz, tx, ty, tz]`).
    fn fill(
        &mut self,
        i: usize,
        pair: &mut [f32],
        imu: &mut [f32],
        target: &mut [f32],
    ) -> Result<(), SourceError>;

    /// Writes sample `i`'s IMU window and target only (stage 2 needs no frames). The default
    /// fills a whole sample into a buffer of its own; sources that can skip the frames should.
    fn fill_motion(
        &mut self,
        i: usize,
        imu: &mut [f32],
        target: &mut [f32],
    ) -> Result<(), SourceError> {
        let (h, w) = self.frame_size();
        self.fill(i, &mut vec![0.0; 6 * h * w], imu, target)
    }
}

/// A sample request a source cannot serve.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SampleError {
    /// The buffers handed to [`DataSource::fill`] have the wrong lengths.
    #[error("buffers of {pair}, {imu} and {target} values, want {want_pair}, {IMU_VALUES} and {POSE_VALUES}")]
    Buffers {
        /// Values in the pair buffer.
        pair: usize,
        /// Values in the IMU buffer.
        imu: usize,
        /// Values in the target buffer.
        target: usize,
        /// `6 * H * W`.
        want_pair: usize,
    },
    /// A sample index past the end.
    #[error("sample {index} of {len}")]
    Index {
        /// The index asked for.
        index: usize,
        /// Samples in the source.
        len: usize,
    },
    /// A stored sample whose frames are not of the source's size.
    #[error("sample {index} has {got} pixel values, want {want}")]
    Pixels {
        /// The sample.
        index: usize,
        /// Values stored.
        got: usize,
        /// `6 * H * W`.
        want: usize,
    },
}

/// Checks the buffers a [`DataSource::fill`] writes for frames of `(h, w)`: `6 x H x W` pixel
/// values, the IMU window and the pose.
pub fn check_sample_buffers(
    (h, w): (usize, usize),
    pair: &[f32],
    imu: &[f32],
    target: &[f32],
) -> Result<(), SampleError> {
    if pair.len() != 6 * h * w || imu.len() != IMU_VALUES || target.len() != POSE_VALUES {
        return Err(SampleError::Buffers {
            pair: pair.len(),
            imu: imu.len(),
            target: target.len(),
            want_pair: 6 * h * w,
        });
    }
    Ok(())
}

/// A source held in memory, for tests and small experiments.
#[derive(Clone, Debug, Default)]
pub struct InMemorySource {
    /// Frame height (pixels).
    pub h: usize,
    /// Frame width (pixels).
    pub w: usize,
    /// Each sample's frame pair, `6 x h x w` network values (see [`DataSource::fill`]).
    pub pairs: Vec<Vec<f32>>,
    /// Each sample's IMU window, `11 x 6` sample-major.
    pub imus: Vec<[f32; IMU_VALUES]>,
    /// Each sample's relative pose `[rx, ry, rz, tx, ty, tz]`.
    pub targets: Vec<[f32; POSE_VALUES]>,
}

impl DataSource for InMemorySource {
    fn len(&self) -> usize {
        self.pairs.len()
    }
    fn frame_size(&self) -> (usize, usize) {
        (self.h, self.w)
    }
    fn fill(
        &mut self,
        i: usize,
        pair: &mut [f32],
        imu: &mut [f32],
        target: &mut [f32],
    ) -> Result<(), SourceError> {
        check_sample_buffers((self.h, self.w), pair, imu, target)?;
        let len = self
            .pairs
            .len()
            .min(self.imus.len())
            .min(self.targets.len());
        if i >= len {
            return Err(SampleError::Index { index: i, len }.into());
        }
        let p = &self.pairs[i];
        if p.len() != pair.len() {
            return Err(SampleError::Pixels {
                index: i,
                got: p.len(),
                want: pair.len(),
            }
            .into());
        }
        pair.copy_from_slice(p);
        imu.copy_from_slice(&self.imus[i]);
        target.copy_from_slice(&self.targets[i]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_memory_source_checks_what_it_is_asked() {
        let mut s = InMemorySource {
            h: 1,
            w: 2,
            pairs: vec![(0..12).map(|v| v as f32).collect()],
            imus: vec![[0.5; IMU_VALUES]],
            targets: vec![[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]],
        };
        let (mut p, mut i, mut t) = (vec![0.0; 12], vec![0.0; IMU_VALUES], vec![0.0; 6]);
        s.fill(0, &mut p, &mut i, &mut t).unwrap();
        assert_eq!((p[11], i[65], t[5]), (11.0, 0.5, 6.0));
        let e = s.fill(1, &mut p, &mut i, &mut t).unwrap_err();
        assert_eq!(
            e.downcast_ref(),
            Some(&SampleError::Index { index: 1, len: 1 })
        );
        let e = s.fill(0, &mut p[..11], &mut i, &mut t).unwrap_err();
        assert!(matches!(
            e.downcast_ref(),
            Some(SampleError::Buffers { pair: 11, .. })
        ));
        // The default fill_motion goes through fill.
        let (mut i2, mut t2) = (vec![0.0; IMU_VALUES], vec![0.0; 6]);
        s.fill_motion(0, &mut i2, &mut t2).unwrap();
        assert_eq!((i2, t2), (i, t));
    }
}
