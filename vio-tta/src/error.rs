//! The crate's one error type: every rejection is typed, and a file error names its file.

use std::fmt;
use std::path::PathBuf;
use vio_model::ModelError;

/// What went wrong feeding the odometry, calibrating it, or saving and loading its dictionary.
///
/// The input rejections ([`TtaError::FrameSize`] to [`TtaError::Timestamp`]) are found before
/// anything changes: an [`crate::Odometry`] that returns one is exactly as it was before the call.
#[derive(Debug)]
#[non_exhaustive]
pub enum TtaError {
    /// A frame (or frame pair) buffer with the wrong number of values.
    FrameSize {
        /// Values given.
        got: usize,
        /// Values wanted (`3 x H x W` for a frame, `6 x H x W` for a pair).
        want: usize,
    },
    /// A NaN or infinite pixel, at this index of the buffer.
    NonFinitePixel {
        /// Index into the frame buffer.
        index: usize,
    },
    /// An IMU sample whose time or one of whose six values is NaN or infinite.
    NonFiniteImu {
        /// Index into the call's IMU slice.
        index: usize,
    },
    /// IMU sample times that do not increase (within the call, or after the samples of the
    /// calls before).
    ImuOrder {
        /// Index into the call's IMU slice.
        index: usize,
        /// The time of the sample before it (s).
        previous: f64,
        /// Its time (s).
        time: f64,
    },
    /// The IMU samples do not cover the frame interval `[from, to]` (s): the first must be at
    /// or before `from` and the last at or after `to`. On the first frame `from == to`, the
    /// frame's time, and only a sample at or before it is needed.
    ImuCoverage {
        /// Start of the interval (the previous frame's time), s.
        from: f64,
        /// End of the interval (this frame's time), s.
        to: f64,
        /// Time of the earliest sample available, if any.
        first: Option<f64>,
        /// Time of the latest sample available, if any.
        last: Option<f64>,
    },
    /// A frame time that is NaN, infinite, or not after the previous frame's.
    Timestamp {
        /// The previous frame's time (s), if there was one.
        previous: Option<f64>,
        /// The rejected time (s).
        time: f64,
    },
    /// The source domain's ddf proxy has not been recorded (see
    /// [`crate::Odometry::calibrate_source`]).
    NotCalibrated,
    /// An argument out of range (a configuration value, a row index, an empty calibration).
    Arg(String),
    /// A dictionary file could not be written or read, or is not one for this model.
    Dictionary {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: DictionaryProblem,
    },
    /// The model failed (shapes that do not fit: an internal error once inputs are checked).
    Model(ModelError),
}

/// What is wrong with a dictionary file.
#[derive(Debug)]
pub enum DictionaryProblem {
    /// Reading or writing failed.
    Io(std::io::Error),
    /// Not a safetensors dictionary file of this crate's layout (truncated, corrupted, a
    /// tensor missing or of the wrong shape, a non-finite value).
    Format(String),
    /// A well-formed dictionary, but for another model: a different BatchNorm layout, or a
    /// source row that is not this model's weights.
    Mismatch(String),
}

impl fmt::Display for TtaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TtaError::FrameSize { got, want } => {
                write!(f, "frame buffer of {got} values, expected {want}")
            }
            TtaError::NonFinitePixel { index } => write!(f, "pixel {index} is NaN or infinite"),
            TtaError::NonFiniteImu { index } => {
                write!(f, "IMU sample {index} has a NaN or infinite time or value")
            }
            TtaError::ImuOrder {
                index,
                previous,
                time,
            } => write!(
                f,
                "IMU sample {index} at {time} s does not come after the previous sample at {previous} s"
            ),
            TtaError::ImuCoverage {
                from,
                to,
                first,
                last,
            } => write!(
                f,
                "IMU samples from {first:?} s to {last:?} s do not cover the frame interval {from} s ..= {to} s"
            ),
            TtaError::Timestamp { previous, time } => match previous {
                Some(p) => write!(f, "frame time {time} s is not after the previous frame's {p} s"),
                None => write!(f, "frame time {time} s is not finite"),
            },
            TtaError::NotCalibrated => write!(
                f,
                "the source domain's ddf proxy is not recorded: call calibrate_source with clean frame pairs first"
            ),
            TtaError::Arg(m) => f.write_str(m),
            TtaError::Dictionary { path, problem } => write!(f, "{}: {problem}", path.display()),
            TtaError::Model(e) => write!(f, "{e}"),
        }
    }
}

impl fmt::Display for DictionaryProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DictionaryProblem::Io(e) => write!(f, "{e}"),
            DictionaryProblem::Format(m) => write!(f, "not a BN dictionary file: {m}"),
            DictionaryProblem::Mismatch(m) => write!(f, "a BN dictionary for another model: {m}"),
        }
    }
}

impl std::error::Error for TtaError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TtaError::Model(e) => Some(e),
            TtaError::Dictionary {
                problem: DictionaryProblem::Io(e),
                ..
            } => Some(e),
            _ => None,
        }
    }
}

impl From<ModelError> for TtaError {
    fn from(e: ModelError) -> Self {
        TtaError::Model(e)
    }
}

impl From<tensor::TensorError> for TtaError {
    fn from(e: tensor::TensorError) -> Self {
        TtaError::Model(ModelError::Tensor(e))
    }
}
