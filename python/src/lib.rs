//! `ulvio._ulvio`, the extension module of the `ulvio` Python package: the Rust odometry
//! with numpy arrays in and out. The package's `__init__.py` re-exports everything here;
//! `_ulvio.pyi` holds the types.
//!
//! Every call that computes releases the GIL (`Python::detach`) and runs on a worker pool of
//! its own (an [`ulvio::Threads`]), so that odometries on different Python threads run in
//! parallel; errors become `ulvio.Error` subclasses ([`errors`]).

mod arrays;
mod errors;
mod funcs;
mod model;
mod odometry;
mod replay;
mod sources;

use pyo3::prelude::*;

/// The address of the bytes a frame made from `image` reads, and whether they were copied:
/// for tests that check that a C-contiguous array is read in place.
#[pyfunction]
fn _frame_buffer(image: &Bound<'_, PyAny>) -> PyResult<(usize, bool)> {
    let img = arrays::ImageArg::one(image, "image")?;
    let frame = img.frame(0)?;
    Ok((frame.data().as_ptr() as usize, img.copied()))
}

#[pymodule]
#[pyo3(name = "_ulvio")]
fn ulvio_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<errors::Error>())?;
    let c = errors::classes(py)?;
    m.add("InputError", c.input.bind(py))?;
    m.add("ImuCoverageError", c.imu_coverage.bind(py))?;
    m.add("NotCalibratedError", c.not_calibrated.bind(py))?;
    m.add("FileError", c.file.bind(py))?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<odometry::PyOdometry>()?;
    m.add_class::<odometry::PyEstimate>()?;
    m.add_class::<sources::PySource>()?;
    m.add_class::<sources::EventIter>()?;
    m.add_class::<sources::ImuEvent>()?;
    m.add_class::<sources::FrameEvent>()?;
    m.add_function(wrap_pyfunction!(funcs::open, m)?)?;
    m.add_function(wrap_pyfunction!(funcs::run, m)?)?;
    m.add_function(wrap_pyfunction!(funcs::eval, m)?)?;
    m.add_function(wrap_pyfunction!(funcs::corrupt, m)?)?;
    m.add_function(wrap_pyfunction!(funcs::synth, m)?)?;
    m.add_function(wrap_pyfunction!(_frame_buffer, m)?)?;
    m.add(
        "CORRUPTIONS",
        pyo3::types::PyTuple::new(py, funcs::kind_names())?,
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
