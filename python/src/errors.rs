//! The exceptions: `ulvio.Error` and its subclasses, and how every Rust error becomes one.
//!
//! ```text
//! Error(Exception)
//! ├── InputError(Error, ValueError)       a bad shape, dtype, value or argument
//! │   └── ImuCoverageError(InputError)    a frame before the IMU samples that reach it
//! ├── NotCalibratedError(Error, RuntimeError)
//! └── FileError(Error, OSError)           a file that cannot be read or written, or is not
//!                                         what it should be (errno and filename when known)
//! ```
//!
//! Native work runs without the GIL and returns a [`Fail`], which is `Send`; it becomes a
//! Python exception once the thread holds the GIL again.

use pyo3::exceptions::{PyException, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use std::path::PathBuf;
use ulvio::datasets::DataError;
use ulvio::{FrameError, ModelError, TtaError};

pyo3::create_exception!(
    ulvio,
    Error,
    PyException,
    "The base of every error the ulvio package raises."
);

/// The exception classes with two bases, made with `type()` when the module loads.
pub struct Classes {
    pub input: Py<PyType>,
    pub imu_coverage: Py<PyType>,
    pub not_calibrated: Py<PyType>,
    pub file: Py<PyType>,
}

static CLASSES: PyOnceLock<Classes> = PyOnceLock::new();

fn make_class(
    py: Python<'_>,
    name: &str,
    bases: Vec<Bound<'_, PyType>>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "ulvio")?;
    ns.set_item("__doc__", doc)?;
    let t = py
        .get_type::<pyo3::types::PyType>()
        .call1((name, PyTuple::new(py, bases)?, ns))?;
    Ok(t.cast_into::<PyType>()?.unbind())
}

/// The classes (made on first use).
pub fn classes(py: Python<'_>) -> PyResult<&Classes> {
    CLASSES.get_or_try_init(py, || {
        let base = py.get_type::<Error>();
        let input = make_class(
            py,
            "InputError",
            vec![base.clone(), py.get_type::<PyValueError>()],
            "A bad input: an array of the wrong shape or dtype, a non-finite value, a time out \
             of order, an argument out of range. A ValueError.",
        )?;
        let imu_coverage = make_class(
            py,
            "ImuCoverageError",
            vec![input.bind(py).clone()],
            "The IMU samples pushed so far do not reach the frame's time: push the samples up \
             to it, then the frame again (the odometry is left as it was).",
        )?;
        let not_calibrated = make_class(
            py,
            "NotCalibratedError",
            vec![base.clone(), py.get_type::<PyRuntimeError>()],
            "The odometry has no source-domain proxy yet: call calibrate_source (or \
             load_dictionary) before pushing frames. A RuntimeError.",
        )?;
        let file = make_class(
            py,
            "FileError",
            vec![base, py.get_type::<PyOSError>()],
            "A file could not be read or written, or is not what it should be (a weights, \
             dictionary, pose or image file). An OSError: errno and filename are set when \
             the operating system gave them.",
        )?;
        Ok(Classes {
            input,
            imu_coverage,
            not_calibrated,
            file,
        })
    })
}

/// A failure of native work, turned into a Python exception by [`From<Fail> for PyErr`].
#[derive(Debug)]
pub enum Fail {
    /// `InputError` (a ValueError).
    Input(String),
    /// `ImuCoverageError`.
    ImuCoverage(String),
    /// `NotCalibratedError`.
    NotCalibrated(String),
    /// `FileError` (an OSError).
    File {
        msg: String,
        errno: Option<i32>,
        path: Option<PathBuf>,
    },
    /// `Error`.
    Other(String),
    /// A Python exception as it is (KeyboardInterrupt from a signal check).
    Py(PyErr),
}

pub type Res<T> = Result<T, Fail>;

impl Fail {
    pub fn input(msg: impl Into<String>) -> Fail {
        Fail::Input(msg.into())
    }

    pub fn other(msg: impl Into<String>) -> Fail {
        Fail::Other(msg.into())
    }

    /// A file error with the operating system's errno, when `e` has one.
    pub fn io(path: &std::path::Path, e: &std::io::Error) -> Fail {
        Fail::File {
            msg: e.to_string(),
            errno: e.raw_os_error(),
            path: Some(path.to_path_buf()),
        }
    }

    /// A file error without an errno: the file is there but not what it should be.
    pub fn file(msg: impl Into<String>) -> Fail {
        Fail::File {
            msg: msg.into(),
            errno: None,
            path: None,
        }
    }
}

impl From<PyErr> for Fail {
    fn from(e: PyErr) -> Self {
        Fail::Py(e)
    }
}

impl From<DataError> for Fail {
    fn from(e: DataError) -> Self {
        match &e {
            DataError::Io { path, source } => Fail::io(path, source),
            DataError::Parse { .. } => Fail::file(e.to_string()),
            DataError::Invalid(m) => Fail::Input(m.clone()),
        }
    }
}

impl From<FrameError> for Fail {
    fn from(e: FrameError) -> Self {
        Fail::Input(e.to_string())
    }
}

impl From<tensor::TensorError> for Fail {
    fn from(e: tensor::TensorError) -> Self {
        Fail::Other(e.to_string())
    }
}

impl From<ModelError> for Fail {
    fn from(e: ModelError) -> Self {
        match &e {
            ModelError::Io { path, source } => Fail::io(path, source),
            ModelError::Format { .. }
            | ModelError::Missing { .. }
            | ModelError::Unexpected(_)
            | ModelError::BadTensor { .. } => Fail::file(e.to_string()),
            ModelError::Arg(m) => Fail::Input(m.clone()),
            ModelError::Frame(f) => Fail::Input(f.to_string()),
            ModelError::Data(d) => Fail::from_source(d.as_ref()),
            _ => Fail::Other(e.to_string()),
        }
    }
}

impl From<TtaError> for Fail {
    fn from(e: TtaError) -> Self {
        use ulvio::tta::DictionaryProblem;
        match e {
            TtaError::ImuCoverage { .. } => Fail::ImuCoverage(e.to_string()),
            TtaError::NotCalibrated => Fail::NotCalibrated(e.to_string()),
            TtaError::Dictionary {
                ref path,
                problem: DictionaryProblem::Io(ref io),
            } => Fail::io(path, io),
            TtaError::Dictionary { .. } => Fail::file(e.to_string()),
            TtaError::Model(m) => m.into(),
            TtaError::FrameSize { .. }
            | TtaError::NonFinitePixel { .. }
            | TtaError::NonFiniteImu { .. }
            | TtaError::ImuOrder { .. }
            | TtaError::Timestamp { .. }
            | TtaError::Arg(_) => Fail::Input(e.to_string()),
            other => Fail::Other(other.to_string()),
        }
    }
}

impl Fail {
    /// A boxed error from a data source: the typed ones it may hold, else `Error`.
    pub fn from_source(e: &(dyn std::error::Error + 'static)) -> Fail {
        if let Some(d) = e.downcast_ref::<DataError>() {
            return match d {
                DataError::Io { path, source } => Fail::io(path, source),
                DataError::Parse { .. } => Fail::file(d.to_string()),
                DataError::Invalid(m) => Fail::Input(m.clone()),
            };
        }
        if let Some(io) = e.downcast_ref::<std::io::Error>() {
            return Fail::File {
                msg: io.to_string(),
                errno: io.raw_os_error(),
                path: None,
            };
        }
        Fail::Other(e.to_string())
    }
}

impl From<Box<dyn std::error::Error + Send + Sync>> for Fail {
    fn from(e: Box<dyn std::error::Error + Send + Sync>) -> Self {
        Fail::from_source(e.as_ref())
    }
}

impl From<Fail> for PyErr {
    fn from(f: Fail) -> PyErr {
        Python::attach(|py| {
            let c = match classes(py) {
                Ok(c) => c,
                Err(e) => return e,
            };
            let (ty, args): (&Py<PyType>, PyResult<Bound<'_, PyTuple>>) = match f {
                Fail::Py(e) => return e,
                Fail::Other(m) => return Error::new_err(m),
                Fail::Input(m) => (&c.input, PyTuple::new(py, [m])),
                Fail::ImuCoverage(m) => (&c.imu_coverage, PyTuple::new(py, [m])),
                Fail::NotCalibrated(m) => (&c.not_calibrated, PyTuple::new(py, [m])),
                Fail::File { msg, errno, path } => {
                    let args = match (errno, path) {
                        // OSError(errno, strerror, filename) sets the three attributes.
                        (Some(n), Some(p)) => {
                            let strerror = msg
                                .rsplit_once(" (os error")
                                .map_or(msg.as_str(), |(s, _)| s)
                                .to_string();
                            (n, strerror, p).into_pyobject(py)
                        }
                        (_, Some(p)) => PyTuple::new(py, [format!("{}: {msg}", p.display())]),
                        _ => PyTuple::new(py, [msg]),
                    };
                    (&c.file, args)
                }
            };
            match args {
                Ok(a) => PyErr::from_type(ty.bind(py).clone(), a.unbind()),
                Err(e) => e,
            }
        })
    }
}
