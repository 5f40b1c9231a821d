//! A minimal f32 tensor engine for UL-VIO.
//!
//! Contiguous row-major tensors ([`Tensor`], [`Shape`]) and the kernels the network needs, each
//! a small function over slices that writes into a buffer the caller owns:
//! - [`conv`]: 2-D and 1-D convolution as im2col + faer GEMM, tiled over bands of output rows
//!   with rayon across bands, and its input- and weight-gradients as GEMMs over the same columns;
//! - [`linear`], [`batchnorm`] (PyTorch's train and eval semantics), [`elementwise`]
//!   (LeakyReLU, add, mul, bias), [`reduce`] (global average pool, per-channel mean/std),
//!   [`layout`] (concat, transpose), [`dropout`] (seeded masks).
//!
//! Parallel kernels run on the rayon pool they are called in: all cores by default, or a
//! [`Threads`] pool of the caller's size, whose workers flush subnormal numbers to zero
//! ([`flushed`] runs work there without touching the caller's floating-point mode). Buffers that outlive a call live in a [`Scratch`],
//! so a warm caller does not allocate.

#![warn(missing_docs)]

pub mod alloc;
pub mod batchnorm;
pub mod conv;
mod derived;
pub mod dropout;
pub mod elementwise;
mod error;
pub mod gemm;
#[cfg(target_arch = "aarch64")]
mod gemm_neon;
pub mod layout;
pub mod linear;
pub mod reduce;
pub mod scratch;
mod shape;
pub mod simd;
mod team;
#[allow(clippy::module_inception)]
mod tensor;
mod thin;
mod threads;

pub use error::{Result, TensorError};
pub use scratch::{Scratch, WeightKey};
pub use shape::{Shape, MAX_RANK};
pub use team::{join, with_team};
pub use tensor::Tensor;
pub use threads::{current_threads, flushed, FloatMode, Threads};
