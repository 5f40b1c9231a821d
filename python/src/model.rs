//! `ulvio.Model`: network weights, from which each odometry or run builds its own network.

use crate::errors::{Fail, Res};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use ulvio::model::embedded::{EMBEDDED_NAME, EMBEDDED_WEIGHTS};
use ulvio::model::weights::{parse_safetensors, read_checkpoint, Checkpoint};
use ulvio::model::InertialDecoderPolicy;
use ulvio::UlVio;

/// UL-VIO weights: the embedded default ones (``Model.embedded()``) or a file
/// (``Model.load(path)``, ``.safetensors`` or PyTorch ``.pth``).
///
/// A model is immutable and can be shared: every :class:`Odometry` (and every :func:`run`)
/// given it builds its own network from it, whose BatchNorm rows then adapt on their own.
#[pyclass(module = "ulvio", name = "Model", frozen)]
pub struct PyModel {
    ck: Arc<Checkpoint>,
    name: String,
    parameters: usize,
    inertial_decoder: bool,
}

impl PyModel {
    fn from_checkpoint(ck: Checkpoint, name: String) -> Res<Self> {
        let net = UlVio::from_checkpoint(&ck, InertialDecoderPolicy::Absent)?.0;
        Ok(PyModel {
            parameters: net.parameter_count(),
            inertial_decoder: net.has_inertial_decoder(),
            ck: Arc::new(ck),
            name,
        })
    }

    pub fn embedded_model() -> Res<Self> {
        let ck = parse_safetensors(EMBEDDED_WEIGHTS, Path::new(EMBEDDED_NAME))?;
        Self::from_checkpoint(ck, "embedded".into())
    }

    pub fn name_str(&self) -> &str {
        &self.name
    }

    /// A fresh network with these weights.
    pub fn build(&self) -> Res<UlVio> {
        Ok(UlVio::from_checkpoint(&self.ck, InertialDecoderPolicy::Absent)?.0)
    }

    /// The network of `model`, or of the embedded weights for `None`.
    pub fn build_or_embedded(model: Option<&PyModel>) -> Res<UlVio> {
        match model {
            Some(m) => m.build(),
            None => Ok(UlVio::embedded()?),
        }
    }
}

#[pymethods]
impl PyModel {
    /// The default weights compiled into the package (trained on synthetic street drives,
    /// inertial decoder included, so that the odometry can adapt).
    #[staticmethod]
    fn embedded(py: Python<'_>) -> PyResult<Self> {
        Ok(py.detach(Self::embedded_model)?)
    }

    /// The weights in ``path``: ``.safetensors`` (f32, f16 or bf16) or a PyTorch ``.pth``
    /// checkpoint, told apart by their first bytes. Raises :class:`FileError` (an OSError)
    /// when the file cannot be read or is not a UL-VIO checkpoint.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(py.detach(|| -> Res<Self> {
            let ck = read_checkpoint(&path)?;
            Self::from_checkpoint(ck, path.display().to_string())
        })?)
    }

    /// Where the weights came from: ``"embedded"`` or the file's path.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// Learnt parameters (944,286 with the inertial decoder, 893,976 without).
    #[getter]
    fn parameters(&self) -> usize {
        self.parameters
    }

    /// Whether the weights hold the inertial decoder, whose pose is the teacher of the
    /// adaptation (an :class:`Odometry` needs one; :func:`run` does not).
    #[getter]
    fn has_inertial_decoder(&self) -> bool {
        self.inertial_decoder
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({:?}, parameters={}, inertial_decoder={})",
            self.name,
            self.parameters,
            if self.inertial_decoder {
                "True"
            } else {
                "False"
            }
        )
    }
}

/// For messages about a model that cannot adapt.
pub fn need_decoder(m: &UlVio) -> Res<()> {
    if m.has_inertial_decoder() {
        Ok(())
    } else {
        Err(Fail::input(
            "these weights have no inertial decoder, whose pose the adaptation learns from \
             (the released checkpoint has none): use Model.embedded() or weights trained with \
             stage 2",
        ))
    }
}
