//! The one error type of the tensor engine.

use crate::Shape;

/// What went wrong in a tensor operation. Every public op returns this instead of panicking
/// when its arguments do not fit together.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TensorError {
    /// The shapes given to `op` do not fit together.
    #[error("{op}: {msg}")]
    Shape {
        /// The operation that failed, as in `"conv2d"`.
        op: &'static str,
        /// Which shapes did not fit, and how.
        msg: String,
    },
    /// A shape with more than [`crate::MAX_RANK`] dimensions, or a data length that does not
    /// match the shape's element count.
    #[error("bad tensor layout: {0}")]
    Layout(String),
    /// A value outside what the op accepts (a probability above 1, a zero stride, ...).
    #[error("{op}: {msg}")]
    Arg {
        /// The operation that failed, as in `"dropout"`.
        op: &'static str,
        /// Which argument was out of range, and its value.
        msg: String,
    },
    /// BatchNorm in training mode saw a channel with a single value: its variance is undefined.
    #[error(
        "batch_norm: training mode needs more than one value per channel, got {0} (shape {1})"
    )]
    SingleValueChannel(usize, Shape),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Threads(String),
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, TensorError>;

pub(crate) fn shape_err<T>(op: &'static str, msg: impl Into<String>) -> Result<T> {
    Err(TensorError::Shape {
        op,
        msg: msg.into(),
    })
}

/// Fails with a shape error unless `cond` holds.
pub(crate) fn ensure(cond: bool, op: &'static str, msg: impl FnOnce() -> String) -> Result<()> {
    if cond {
        Ok(())
    } else {
        shape_err(op, msg())
    }
}
