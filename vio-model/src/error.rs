//! The model crate's errors: each names the file or the tensor it is about.

use std::path::PathBuf;

/// What went wrong loading, saving or running the model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A tensor op failed (shapes that do not fit).
    #[error(transparent)]
    Tensor(#[from] tensor::TensorError),
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A weights file that is not what it claims to be.
    #[error("{}: {msg}", path.display())]
    Format {
        /// The file (or a label such as `<weights bytes>` for bytes in memory).
        path: PathBuf,
        /// What is wrong with it, e.g. `not a safetensors file: ...`.
        msg: String,
    },
    /// A tensor the model needs is not in the checkpoint.
    #[error("missing tensor `{name}` (shape {shape:?})")]
    Missing {
        /// The state_dict name, e.g. `visual_encoder.conv1.conv.weight`.
        name: String,
        /// The shape the model expects for it.
        shape: Vec<usize>,
    },
    /// The checkpoint holds a tensor the model does not have.
    #[error("unexpected tensor `{0}` in the checkpoint")]
    Unexpected(String),
    /// A tensor of the wrong shape or type.
    #[error("tensor `{name}`: {msg}")]
    BadTensor {
        /// The state_dict name of the tensor.
        name: String,
        /// What is wrong: its shape against the model's, or integers where floats are due.
        msg: String,
    },
    /// An argument out of range (input smaller than 64 x 64, ...).
    #[error("{0}")]
    Arg(String),
    /// A data source could not give a sample (its error kept whole).
    #[error("reading a sample: {0}")]
    Data(#[source] vio_data::SourceError),
    /// A camera frame or its output buffer is not what the model needs.
    #[error(transparent)]
    Frame(#[from] vio_data::FrameError),
}

impl ModelError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        ModelError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
