//! The UL-VIO network (spec section 1) on the `tensor` engine and the `autograd-lite` tape.
//!
//! - [`UlVio`]: the parameters under PyTorch's names, built fresh ([`UlVio::new`]) or from a
//!   checkpoint ([`UlVio::from_checkpoint`], [`weights`]), and the forward on a tape, stage by
//!   stage, so that the adaptation can read conv1's output and swap BatchNorm rows mid-way.
//! - [`infer::Session`]: the per-frame inference path, no tape, no allocation once warm.
//! - `pth` (feature `pth`, default): reading PyTorch `.pth` checkpoints (zip + pickle) without
//!   Python.
//! - `train` (feature `training`, default): the loss, stage 1 and 2, checkpoints and
//!   resumption, over a `DataSource`.
//! - [`weights`]: safetensors (f32 or f16) load and save.
//! - `embedded` (feature `embedded-weights`, default): the default weights compiled in,
//!   `UlVio::embedded`.

#![warn(missing_docs)]

#[cfg(feature = "embedded-weights")]
pub mod embedded;
mod error;
pub mod infer;
pub mod net;
#[cfg(feature = "pth")]
pub mod pth;
#[cfg(feature = "training")]
pub mod train;
pub mod weights;

pub use error::ModelError;
pub use net::{
    Conv1dBn, ConvBn, ForwardOpts, InertialDecoderPolicy, InertialEncoder, LoadReport, Mlp,
    Outputs, UlVio, VisualEncoder,
};
