//! MATLAB v5 `.mat` files (being written): enough for the released KITTI IMU.

use crate::error::Result;
use std::path::Path;

/// A numeric MATLAB array as f64, column-major as MATLAB stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct MatArray {
    pub name: String,
    pub dims: Vec<usize>,
    pub data: Vec<f64>,
}

/// Reads every numeric array of a MATLAB v5 file.
pub fn read_mat(path: &Path) -> Result<Vec<MatArray>> {
    Err(crate::DataError::Invalid(format!(
        "{}: MATLAB reader not written yet",
        path.display()
    )))
}

/// Writes `arrays` as an uncompressed MATLAB v5 file of double matrices.
pub fn write_mat(path: &Path, arrays: &[MatArray]) -> Result<()> {
    let _ = arrays;
    Err(crate::DataError::Invalid(format!(
        "{}: MATLAB writer not written yet",
        path.display()
    )))
}
