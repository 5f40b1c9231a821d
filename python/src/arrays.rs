//! numpy arrays in and out: camera images borrowed as [`Frame`]s (no copy when C-contiguous),
//! float arrays, poses as 4 x 4 matrices.

use crate::errors::{Fail, Res};
use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use ulvio::datasets::image::Image;
use ulvio::{Frame, PixelFormat, Pose};

/// The pixels of an image argument: the array's own buffer, or a C-ordered copy of a
/// non-contiguous array.
enum Pixels<'py> {
    Borrowed(PyReadonlyArrayDyn<'py, u8>),
    Copied(Vec<u8>),
}

/// One uint8 image argument, `(H, W, 3)` RGB or `(H, W)` / `(H, W, 1)` grey, or a stack of
/// them, `(N, H, W, 3)` / `(N, H, W)`.
pub struct ImageArg<'py> {
    pixels: Pixels<'py>,
    pub n: usize,
    pub height: usize,
    pub width: usize,
    pub format: PixelFormat,
}

/// The dtype's name and the shape, for messages.
fn describe(a: &Bound<'_, PyUntypedArray>) -> String {
    let dtype = a
        .dtype()
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "?".into());
    format!("an array of dtype {dtype} and shape {:?}", a.shape())
}

/// `obj` as a uint8 array, or an `InputError` saying what it is.
fn u8_array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> Res<Bound<'py, PyArrayDyn<u8>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<u8>>() {
        return Ok(a.clone());
    }
    Err(match obj.cast::<PyUntypedArray>() {
        Ok(a) => Fail::input(format!(
            "{what}: {}, expected dtype uint8 (8-bit pixels)",
            describe(a)
        )),
        Err(_) => Fail::input(format!(
            "{what}: a {}, expected a numpy uint8 array",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "?".into())
        )),
    })
}

impl<'py> ImageArg<'py> {
    /// One image: `(H, W, 3)`, `(H, W)` or `(H, W, 1)`.
    pub fn one(obj: &Bound<'py, PyAny>, what: &str) -> Res<Self> {
        let a = u8_array(obj, what)?;
        let shape = a.shape().to_vec();
        let (h, w, format) = match shape[..] {
            [h, w] | [h, w, 1] => (h, w, PixelFormat::Grey8),
            [h, w, 3] => (h, w, PixelFormat::Rgb8),
            _ => {
                return Err(Fail::input(format!(
                    "{what}: shape {shape:?}, expected (H, W, 3) RGB or (H, W) grey"
                )))
            }
        };
        Self::from_array(a, 1, h, w, format)
    }

    /// A stack: `(N, H, W, 3)` RGB or `(N, H, W)` grey.
    pub fn stack(a: Bound<'py, PyArrayDyn<u8>>, what: &str) -> Res<Self> {
        let shape = a.shape().to_vec();
        let (n, h, w, format) = match shape[..] {
            [n, h, w] | [n, h, w, 1] => (n, h, w, PixelFormat::Grey8),
            [n, h, w, 3] => (n, h, w, PixelFormat::Rgb8),
            _ => {
                return Err(Fail::input(format!(
                    "{what}: shape {shape:?}, expected (N, H, W, 3) RGB or (N, H, W) grey frames"
                )))
            }
        };
        Self::from_array(a, n, h, w, format)
    }

    fn from_array(
        a: Bound<'py, PyArrayDyn<u8>>,
        n: usize,
        height: usize,
        width: usize,
        format: PixelFormat,
    ) -> Res<Self> {
        let c_order = a.is_c_contiguous();
        let ro = a.try_readonly().map_err(|e| Fail::input(e.to_string()))?;
        // (numpy's `as_slice` also takes Fortran order, whose bytes are not row-major.)
        let pixels = if c_order && ro.as_slice().is_ok() {
            Pixels::Borrowed(ro)
        } else {
            // Not C-contiguous (a crop, a transposed or reversed view): one copy, row-major.
            Pixels::Copied(ro.as_array().iter().copied().collect())
        };
        Ok(ImageArg {
            pixels,
            n,
            height,
            width,
            format,
        })
    }

    /// The bytes: the array's own buffer when it was C-contiguous.
    pub fn bytes(&self) -> &[u8] {
        match &self.pixels {
            Pixels::Borrowed(a) => a.as_slice().unwrap_or(&[]),
            Pixels::Copied(v) => v,
        }
    }

    /// Whether the pixels had to be copied (a non-contiguous array).
    pub fn copied(&self) -> bool {
        matches!(self.pixels, Pixels::Copied(_))
    }

    /// Image `i` as a frame borrowing the bytes.
    pub fn frame(&self, i: usize) -> Res<Frame<'_>> {
        let len = self.height * self.width * self.format.channels();
        let bytes = self
            .bytes()
            .get(i * len..(i + 1) * len)
            .ok_or_else(|| Fail::input(format!("frame {i} of {}", self.n)))?;
        Ok(Frame::new(self.width, self.height, self.format, bytes)?)
    }

    /// An owned image (for the corruptions, which work on a copy anyway).
    pub fn to_image(&self) -> Image {
        Image {
            width: self.width,
            height: self.height,
            channels: self.format.channels(),
            data: self.bytes().to_vec(),
        }
    }
}

/// A list of frames for calibration: a sequence of images, or one stacked array.
pub struct FrameSet<'py> {
    parts: Vec<ImageArg<'py>>,
}

impl<'py> FrameSet<'py> {
    pub fn new(obj: &Bound<'py, PyAny>, what: &str) -> Res<Self> {
        if let Ok(a) = obj.cast::<PyArrayDyn<u8>>() {
            return Ok(FrameSet {
                parts: vec![ImageArg::stack(a.clone(), what)?],
            });
        }
        if obj.cast::<PyUntypedArray>().is_ok() {
            // A non-uint8 array: let the one-image check word the error.
            ImageArg::one(obj, what)?;
        }
        let mut parts = Vec::new();
        let iter = obj.try_iter().map_err(|_| {
            Fail::input(format!(
                "{what}: expected a list of uint8 images or an (N, H, W[, 3]) uint8 array"
            ))
        })?;
        for (i, item) in iter.enumerate() {
            parts.push(ImageArg::one(&item?, &format!("{what}[{i}]"))?);
        }
        Ok(FrameSet { parts })
    }

    /// Every frame, borrowing the arrays.
    pub fn frames(&self) -> Res<Vec<Frame<'_>>> {
        let mut out = Vec::new();
        for p in &self.parts {
            for i in 0..p.n {
                out.push(p.frame(i)?);
            }
        }
        Ok(out)
    }
}

/// `obj` as a float64 array: as it is when it is one, else through `numpy.asarray`.
pub fn f64_array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> Res<(Vec<usize>, Vec<f64>)> {
    let py = obj.py();
    let a = match obj.cast::<PyArrayDyn<f64>>() {
        Ok(a) => a.clone(),
        Err(_) => {
            let np = py.import("numpy")?;
            let conv = np
                .getattr("asarray")?
                .call1((obj, np.getattr("float64")?))
                .map_err(|e| Fail::input(format!("{what}: not numbers ({e})")))?;
            conv.cast_into::<PyArrayDyn<f64>>()
                .map_err(|e| Fail::input(format!("{what}: {e}")))?
        }
    };
    let c_order = a.is_c_contiguous();
    let ro = a.try_readonly().map_err(|e| Fail::input(e.to_string()))?;
    let shape = ro.shape().to_vec();
    let data = match ro.as_slice() {
        Ok(s) if c_order => s.to_vec(),
        _ => ro.as_array().iter().copied().collect(),
    };
    Ok((shape, data))
}

/// Poses from an `(N, 4, 4)`, `(N, 3, 4)` or `(N, 12)` array (rows of KITTI's 3 x 4).
pub fn poses_from_array(obj: &Bound<'_, PyAny>, what: &str) -> Res<Vec<Pose>> {
    let (shape, v) = f64_array(obj, what)?;
    let (n, stride) = match shape[..] {
        [n, 4, 4] => (n, 16),
        [n, 3, 4] | [n, 12] => (n, 12),
        _ => {
            return Err(Fail::input(format!(
                "{what}: shape {shape:?}, expected (N, 4, 4), (N, 3, 4) or (N, 12) poses"
            )))
        }
    };
    if v.iter().any(|x| !x.is_finite()) {
        return Err(Fail::input(format!("{what}: a NaN or infinite value")));
    }
    Ok((0..n)
        .map(|i| {
            let m = &v[i * stride..];
            Pose::from_kitti(&std::array::from_fn(|k| m[k]))
        })
        .collect())
}

/// `(N, 4, 4)` float64 from poses.
pub fn poses_to_array<'py>(py: Python<'py>, poses: &[Pose]) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let flat: Vec<f64> = poses
        .iter()
        .flat_map(|p| p.to_matrix().into_iter().flatten())
        .collect();
    PyArray1::from_vec(py, flat).reshape([poses.len(), 4, 4])
}

/// One pose as `(4, 4)` float64.
pub fn pose_to_array<'py>(py: Python<'py>, p: &Pose) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = p.to_matrix().into_iter().flatten().collect();
    PyArray1::from_vec(py, flat).reshape([4, 4])
}

/// An owned image as `(H, W, 3)` or `(H, W)` uint8.
pub fn image_to_array<'py>(py: Python<'py>, img: Image) -> PyResult<Bound<'py, PyAny>> {
    let (h, w, c) = (img.height, img.width, img.channels);
    let a = PyArray1::from_vec(py, img.data);
    Ok(if c == 1 {
        a.reshape([h, w])?.into_any()
    } else {
        a.reshape([h, w, c])?.into_any()
    })
}
