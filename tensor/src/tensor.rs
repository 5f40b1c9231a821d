//! The owned tensor: a shape and contiguous row-major f32 storage.

use crate::{Result, Shape, TensorError};
use half::f16;

/// A contiguous, row-major f32 tensor.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Tensor {
    shape: Shape,
    data: Vec<f32>,
}

impl Tensor {
    /// A tensor of zeros.
    pub fn zeros(shape: impl Into<Shape>) -> Self {
        let shape = shape.into();
        Tensor {
            shape,
            data: vec![0.0; shape.numel()],
        }
    }

    /// A tensor with every element `v`.
    pub fn full(shape: impl Into<Shape>, v: f32) -> Self {
        let shape = shape.into();
        Tensor {
            shape,
            data: vec![v; shape.numel()],
        }
    }

    /// A tensor over `data`; errors when the length is not the shape's element count.
    pub fn from_vec(shape: impl Into<Shape>, data: Vec<f32>) -> Result<Self> {
        let shape = shape.into();
        if data.len() != shape.numel() {
            return Err(TensorError::Layout(format!(
                "{} values for shape {shape} ({} elements)",
                data.len(),
                shape.numel()
            )));
        }
        Ok(Tensor { shape, data })
    }

    /// A tensor from f16 values (weights stored at half precision), widened exactly to f32.
    pub fn from_f16(shape: impl Into<Shape>, data: &[f16]) -> Result<Self> {
        Self::from_vec(shape, data.iter().map(|h| h.to_f32()).collect())
    }

    /// The values rounded to f16 (round to nearest even).
    pub fn to_f16(&self) -> Vec<f16> {
        self.data.iter().map(|&v| f16::from_f32(v)).collect()
    }

    /// The shape.
    pub fn shape(&self) -> Shape {
        self.shape
    }

    /// The dimensions.
    pub fn dims(&self) -> &[usize] {
        self.shape.dims()
    }

    /// The number of elements.
    pub fn numel(&self) -> usize {
        self.data.len()
    }

    /// The values, row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The values, row-major, for writing.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// The storage.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }

    /// Gives the same values another shape of the same element count.
    pub fn reshape(&mut self, shape: impl Into<Shape>) -> Result<()> {
        let shape = shape.into();
        if shape.numel() != self.data.len() {
            return Err(TensorError::Layout(format!(
                "cannot reshape {} to {shape}",
                self.shape
            )));
        }
        self.shape = shape;
        Ok(())
    }

    /// Makes this tensor `shape`, filled with zeros, reusing the storage: once the capacity
    /// suffices this never allocates, which is what lets a graph re-run without allocating.
    pub fn reset_zeroed(&mut self, shape: Shape) {
        self.shape = shape;
        let n = shape.numel();
        self.data.truncate(n);
        crate::elementwise::zero(&mut self.data);
        self.data.resize(n, 0.0);
    }

    /// Makes this tensor `shape` without clearing what the storage held; for outputs that the
    /// caller overwrites in full. Never allocates once the capacity suffices.
    pub fn reset_for_overwrite(&mut self, shape: Shape) {
        self.shape = shape;
        self.data.resize(shape.numel(), 0.0);
    }

    /// Copies `other`'s shape and values in, reusing storage.
    pub fn copy_from(&mut self, other: &Tensor) {
        self.shape = other.shape;
        self.data.clear();
        self.data.extend_from_slice(&other.data);
    }

    /// The largest absolute difference to `other` (infinite when the shapes differ).
    pub fn max_abs_diff(&self, other: &Tensor) -> f32 {
        if self.shape != other.shape {
            return f32::INFINITY;
        }
        self.data
            .iter()
            .zip(&other.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max)
    }

    /// The largest absolute value (0 for an empty tensor).
    pub fn max_abs(&self) -> f32 {
        self.data.iter().fold(0.0f32, |m, v| m.max(v.abs()))
    }
}
