//! The default weights, compiled into the crate (cargo feature `embedded-weights`, on by
//! default): the source model trained on the project's synthetic KITTI world, inertial decoder
//! included, stored as f16 safetensors (`vio-model/weights/ulvio-source.safetensors`, under
//! 2 MB). Its metadata records how it was made: the command, the commit, the epochs and the
//! validation numbers (see [`embedded_metadata`]).

use crate::weights::{parse_safetensors, Checkpoint};
use crate::{InertialDecoderPolicy, ModelError, UlVio};
use std::collections::HashMap;
use std::path::Path;

/// The bytes of the embedded safetensors file.
pub const EMBEDDED_WEIGHTS: &[u8] = include_bytes!("../weights/ulvio-source.safetensors");

/// The name the embedded weights go by in errors and reports.
pub const EMBEDDED_NAME: &str = "<embedded ulvio-source.safetensors>";

fn checkpoint() -> Result<Checkpoint, ModelError> {
    parse_safetensors(EMBEDDED_WEIGHTS, Path::new(EMBEDDED_NAME))
}

/// The metadata record of the embedded weights (keys such as `command`, `commit`, `epochs`,
/// and the validation numbers).
pub fn embedded_metadata() -> Result<HashMap<String, String>, ModelError> {
    Ok(checkpoint()?.metadata)
}

impl UlVio {
    /// The default model: the embedded weights, inertial decoder included.
    pub fn embedded() -> Result<UlVio, ModelError> {
        Ok(UlVio::from_checkpoint(&checkpoint()?, InertialDecoderPolicy::Absent)?.0)
    }
}
