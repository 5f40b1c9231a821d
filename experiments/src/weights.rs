//! Which weights a command runs: `--weights FILE` (`.safetensors` or `.pth`), `fresh` (a fresh
//! initialisation, for comparisons), or by default the weights compiled into the binary.

use std::path::PathBuf;
use vio_model::weights::read_checkpoint;
use vio_model::{InertialDecoderPolicy, ModelError, UlVio};

/// The weights a command was given.
#[derive(Clone, Debug)]
pub enum Weights {
    /// The embedded default weights (`UlVio::embedded`).
    Embedded,
    /// A weights file, `.safetensors` or `.pth`.
    File(PathBuf),
    /// A fresh initialisation, seed 0.
    Fresh,
}

impl Weights {
    /// From `--weights`: absent means the embedded ones, `fresh` a fresh initialisation.
    pub fn from_arg(arg: Option<PathBuf>) -> Self {
        match arg {
            None => Weights::Embedded,
            Some(p) if p.as_os_str() == "fresh" => Weights::Fresh,
            Some(p) => Weights::File(p),
        }
    }

    /// The model; a file without an inertial decoder gets one as `policy` says (the embedded
    /// weights have one).
    pub fn load(&self, policy: InertialDecoderPolicy) -> Result<UlVio, ModelError> {
        match self {
            Weights::Embedded => UlVio::embedded(),
            Weights::File(p) => Ok(UlVio::from_checkpoint(&read_checkpoint(p)?, policy)?.0),
            Weights::Fresh => Ok(UlVio::new(0, policy != InertialDecoderPolicy::Absent)),
        }
    }

    /// How reports name them.
    pub fn name(&self) -> String {
        match self {
            Weights::Embedded => "embedded".into(),
            Weights::File(p) => p.display().to_string(),
            Weights::Fresh => "fresh".into(),
        }
    }
}
