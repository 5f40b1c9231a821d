//! Tensor shapes: up to four dimensions, stored inline so that shapes never allocate.

use crate::{Result, TensorError};
use std::fmt;

/// The largest rank a [`Shape`] holds (NCHW).
pub const MAX_RANK: usize = 4;

/// The dimensions of a contiguous, row-major tensor. `Copy`, no heap.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Shape {
    dims: [usize; MAX_RANK],
    rank: usize,
}

impl Shape {
    /// A shape from its dimensions; errors past [`MAX_RANK`] dimensions.
    pub fn new(dims: &[usize]) -> Result<Self> {
        if dims.len() > MAX_RANK {
            return Err(TensorError::Layout(format!(
                "{} dimensions {dims:?}, at most {MAX_RANK} are supported",
                dims.len()
            )));
        }
        let mut d = [0; MAX_RANK];
        d[..dims.len()].copy_from_slice(dims);
        Ok(Shape {
            dims: d,
            rank: dims.len(),
        })
    }

    /// The dimensions.
    pub fn dims(&self) -> &[usize] {
        &self.dims[..self.rank]
    }

    /// Number of dimensions.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// Dimension `i`; panics past the rank (an internal invariant, not user input).
    pub fn dim(&self, i: usize) -> usize {
        self.dims()[i]
    }

    /// The number of elements (1 for a scalar of rank 0).
    pub fn numel(&self) -> usize {
        self.dims().iter().product()
    }

    /// Views the shape as `[n, c, s]`: batch, channels and the product of the rest (1 when
    /// there is no rest). Used by the per-channel ops, which treat any trailing dimensions alike.
    pub fn ncs(&self, op: &'static str) -> Result<(usize, usize, usize)> {
        if self.rank < 2 {
            return crate::error::shape_err(op, format!("needs [N, C, ...], got {self}"));
        }
        Ok((
            self.dims[0],
            self.dims[1],
            self.dims()[2..].iter().product(),
        ))
    }
}

impl<const N: usize> From<[usize; N]> for Shape {
    /// Panics at compile-time-known misuse (more than four dimensions).
    fn from(d: [usize; N]) -> Self {
        Shape::new(&d).expect("at most four dimensions")
    }
}

impl fmt::Debug for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.dims())
    }
}

impl fmt::Display for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.dims())
    }
}
