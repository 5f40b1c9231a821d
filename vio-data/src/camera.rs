//! Camera models and the remap of any calibrated camera into the network's virtual camera.
//!
//! The network was trained on KITTI's colour camera P2 resized to its input size. A camera
//! of another resolution, field of view or lens is first resampled into that geometry
//! ([`CameraModel::network`]) by a [`Rectifier`], so that a pixel offset means the same
//! angle as in training.
//!
//! # Conventions
//!
//! - Camera frame: x right, y down, z forward (OpenCV's, Kalibr's, the network's).
//! - Pixels: pixel `(i, j)` (column, row) has its centre at continuous image coordinates
//!   `(i, j)`; the image covers `-0.5 ..= W - 0.5` across and `-0.5 ..= H - 0.5` down (as in
//!   OpenCV and Kalibr).
//! - A camera point `(x, y, z)`, `z > 0`, projects to the normalised point `(x / z, y / z)`,
//!   which the [`Distortion`] moves to `(xd, yd)`, and the [`Pinhole`] to the pixel
//!   `u = fx xd + cx`, `v = fy yd + cy`.
//!
//! # Distortion models (exactly Kalibr's, which are OpenCV's)
//!
//! - [`Distortion::Radtan`] (Kalibr `radtan`, OpenCV's plumb-bob with `k3 = 0`):
//!   `r2 = x^2 + y^2`, `xd = x (1 + k1 r2 + k2 r2^2) + 2 p1 x y + p2 (r2 + 2 x^2)`,
//!   `yd = y (1 + k1 r2 + k2 r2^2) + p1 (r2 + 2 y^2) + 2 p2 x y`.
//! - [`Distortion::Equidistant`] (Kalibr `equidistant`, OpenCV's `cv::fisheye`): with
//!   `r = |(x, y)|` and `theta = atan(r)`, `theta_d = theta (1 + k1 theta^2 + k2 theta^4 +
//!   k3 theta^6 + k4 theta^8)` and `(xd, yd) = (theta_d / r) (x, y)`.
//!
//! A polynomial lens model folds over beyond some radius (a strong barrel `k1 < 0` turns
//! back towards the centre), where one distorted pixel would see two directions. A
//! [`CameraModel`] finds that radius when it is built and treats the directions beyond it as
//! not seen: [`CameraModel::project`] gives `None` there, so a remap never shows a mirrored
//! ghost of the image's middle near its borders.

use crate::frame::{Frame, MAX_SIDE};
use rayon::prelude::*;

/// What is wrong with a camera model, or with a frame or buffer given to a [`Rectifier`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// The pinhole part is not a camera: a focal length not positive, a value not finite, a
    /// side 0 or larger than [`MAX_SIDE`].
    #[error("pinhole camera {width} x {height} (fx {fx}, fy {fy}, cx {cx}, cy {cy}): {reason}")]
    Pinhole {
        /// Horizontal focal length.
        fx: f64,
        /// Vertical focal length.
        fy: f64,
        /// Principal point's column.
        cx: f64,
        /// Principal point's row.
        cy: f64,
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A distortion coefficient is not finite.
    #[error("distortion {0:?}: every coefficient must be finite")]
    Distortion(Distortion),
    /// A frame whose size is not the source camera model's.
    #[error(
        "a {got_width} x {got_height} frame for a camera calibrated at {width} x {height} \
         (a calibration holds for its own resolution only)"
    )]
    FrameSize {
        /// The model's width.
        width: usize,
        /// The model's height.
        height: usize,
        /// The frame's width.
        got_width: usize,
        /// The frame's height.
        got_height: usize,
    },
    /// An output buffer of the wrong length.
    #[error("the output needs {want} values, the buffer holds {got}")]
    Output {
        /// Values the output needs.
        want: usize,
        /// Values in the buffer.
        got: usize,
    },
    /// A source camera of fewer than 2 x 2 pixels, which bilinear sampling cannot read.
    #[error("a source camera of {width} x {height}: a remap needs at least 2 x 2 pixels")]
    SourceTooSmall {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// The remap table could not be allocated.
    #[error("cannot allocate the remap of {pixels} pixels")]
    Alloc {
        /// Pixels of the virtual camera.
        pixels: usize,
    },
}

/// Focal lengths and principal point in pixels, for an image of `width` x `height`.
///
/// [`Pinhole::scaled`] gives the same camera at another resolution, keeping pixel centres
/// aligned as an antialiased resize does (`c' = (c + 0.5) s - 0.5`, `f' = f s` with
/// `s = W' / W` across and `H' / H` down), so the pixels become anisotropic as resized KITTI
/// frames are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    /// Horizontal focal length, pixels.
    pub fx: f64,
    /// Vertical focal length, pixels.
    pub fy: f64,
    /// Principal point's column, pixels (0 is the centre of the leftmost pixel).
    pub cx: f64,
    /// Principal point's row, pixels (0 is the centre of the top pixel).
    pub cy: f64,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

impl Pinhole {
    /// KITTI's colour camera P2 at its native 1241 x 376: the camera the network was trained
    /// on.
    pub const KITTI_P2: Pinhole = Pinhole {
        fx: 718.856,
        fy: 718.856,
        cx: 607.1928,
        cy: 185.2157,
        width: 1241,
        height: 376,
    };

    /// EuRoC cam0 at its native 752 x 480 (the pinhole part; its lens is radtan).
    pub const EUROC_CAM0: Pinhole = Pinhole {
        fx: 458.654,
        fy: 457.296,
        cx: 367.215,
        cy: 248.375,
        width: 752,
        height: 480,
    };

    /// The same camera rendering `width` x `height` pixels.
    pub fn scaled(&self, width: usize, height: usize) -> Pinhole {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Pinhole {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            width,
            height,
        }
    }

    /// Errors unless the focal lengths are positive, every value finite and each side
    /// `1..=MAX_SIDE`.
    pub fn validate(&self) -> Result<(), CameraError> {
        let reason = if ![self.fx, self.fy, self.cx, self.cy]
            .iter()
            .all(|v| v.is_finite())
        {
            Some("every value must be finite")
        } else if self.fx <= 0.0 || self.fy <= 0.0 {
            Some("focal lengths must be positive")
        } else if !(1..=MAX_SIDE).contains(&self.width) || !(1..=MAX_SIDE).contains(&self.height) {
            Some("each side must be 1..=16384 pixels")
        } else {
            None
        };
        match reason {
            None => Ok(()),
            Some(reason) => Err(CameraError::Pinhole {
                fx: self.fx,
                fy: self.fy,
                cx: self.cx,
                cy: self.cy,
                width: self.width,
                height: self.height,
                reason,
            }),
        }
    }

    /// Image coordinates of a camera point, `None` behind the camera (`z <= 1e-9`).
    pub fn project(&self, p: &[f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 1e-9).then(|| self.to_pixel([p[0] / p[2], p[1] / p[2]]))
    }

    /// The camera ray through image point `(u, v)`, scaled to `z = 1`.
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        let [x, y] = self.to_normalised([u, v]);
        [x, y, 1.0]
    }

    /// The pixel of normalised image point `(x, y)`: `(fx x + cx, fy y + cy)`.
    pub fn to_pixel(&self, xy: [f64; 2]) -> [f64; 2] {
        [self.fx * xy[0] + self.cx, self.fy * xy[1] + self.cy]
    }

    /// The normalised image point of pixel `(u, v)`: `((u - cx) / fx, (v - cy) / fy)`.
    pub fn to_normalised(&self, uv: [f64; 2]) -> [f64; 2] {
        [(uv[0] - self.cx) / self.fx, (uv[1] - self.cy) / self.fy]
    }

    /// Whether image point `(u, v)` lies on the image: `-0.5 ..= W - 0.5` across,
    /// `-0.5 ..= H - 0.5` down.
    pub fn contains(&self, uv: [f64; 2]) -> bool {
        (-0.5..=self.width as f64 - 0.5).contains(&uv[0])
            && (-0.5..=self.height as f64 - 0.5).contains(&uv[1])
    }
}

/// A lens distortion, acting on normalised image points (see the module docs for the
/// formulas). The coefficients are Kalibr's `distortion_coeffs` in its order.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[non_exhaustive]
pub enum Distortion {
    /// No distortion (Kalibr `none`, or an already rectified image).
    #[default]
    None,
    /// Radial-tangential (Kalibr `radtan`: `[k1, k2, r1, r2]`; OpenCV's `k1, k2, p1, p2`).
    Radtan {
        /// Second-order radial coefficient.
        k1: f64,
        /// Fourth-order radial coefficient.
        k2: f64,
        /// First tangential coefficient.
        p1: f64,
        /// Second tangential coefficient.
        p2: f64,
    },
    /// Equidistant fisheye (Kalibr `equidistant`: `[k1, k2, k3, k4]`; OpenCV's `cv::fisheye`).
    Equidistant {
        /// `theta^3` coefficient.
        k1: f64,
        /// `theta^5` coefficient.
        k2: f64,
        /// `theta^7` coefficient.
        k3: f64,
        /// `theta^9` coefficient.
        k4: f64,
    },
}

impl Distortion {
    /// Kalibr's name of the model: `none`, `radtan` or `equidistant`.
    pub fn kalibr_name(&self) -> &'static str {
        match self {
            Distortion::None => "none",
            Distortion::Radtan { .. } => "radtan",
            Distortion::Equidistant { .. } => "equidistant",
        }
    }

    /// The coefficients in Kalibr's order (empty for [`Distortion::None`]).
    pub fn coeffs(&self) -> Vec<f64> {
        match *self {
            Distortion::None => Vec::new(),
            Distortion::Radtan { k1, k2, p1, p2 } => vec![k1, k2, p1, p2],
            Distortion::Equidistant { k1, k2, k3, k4 } => vec![k1, k2, k3, k4],
        }
    }

    /// Whether every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.coeffs().iter().all(|c| c.is_finite())
    }

    /// The distorted normalised point of the undistorted normalised point `xy`, by the
    /// model's formula alone (no check of where the lens folds over; [`CameraModel::project`]
    /// makes that check).
    pub fn distort(&self, xy: [f64; 2]) -> [f64; 2] {
        let [x, y] = xy;
        match *self {
            Distortion::None => xy,
            Distortion::Radtan { k1, k2, p1, p2 } => {
                let r2 = x * x + y * y;
                let radial = 1.0 + k1 * r2 + k2 * r2 * r2;
                [
                    x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                    y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
                ]
            }
            Distortion::Equidistant { .. } => {
                let r = (x * x + y * y).sqrt();
                if r < 1e-12 {
                    return xy;
                }
                let s = self.theta_d(r.atan()) / r;
                [x * s, y * s]
            }
        }
    }

    /// The Jacobian of [`Distortion::distort`] for radtan, `[[dxd/dx, dxd/dy], [dyd/dx,
    /// dyd/dy]]`.
    fn radtan_jacobian(k1: f64, k2: f64, p1: f64, p2: f64, [x, y]: [f64; 2]) -> [[f64; 2]; 2] {
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2;
        // d radial / d r2.
        let dr = k1 + 2.0 * k2 * r2;
        let cross = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
        [
            [
                radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x,
                cross,
            ],
            [
                cross,
                radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x,
            ],
        ]
    }

    /// The equidistant model's `theta_d(theta)` (the identity for the other models).
    fn theta_d(&self, th: f64) -> f64 {
        match *self {
            Distortion::Equidistant { k1, k2, k3, k4 } => {
                let t2 = th * th;
                th * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
            }
            _ => th,
        }
    }

    /// `d theta_d / d theta` of the equidistant model.
    fn theta_d_slope(&self, th: f64) -> f64 {
        match *self {
            Distortion::Equidistant { k1, k2, k3, k4 } => {
                let t2 = th * th;
                1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
            }
            _ => 1.0,
        }
    }

    /// Where the model stops being one-to-one: for radtan the undistorted radius at which
    /// the radial factor's `d(r (1 + k1 r^2 + k2 r^4)) / dr` first reaches 0, for equidistant
    /// the angle `theta` at which `d theta_d / d theta` first does (at most 90 degrees);
    /// infinite where it never does.
    fn fold_limit(&self) -> f64 {
        match *self {
            Distortion::None => f64::INFINITY,
            Distortion::Radtan { k1, k2, .. } => {
                // 1 + 3 k1 s + 5 k2 s^2 = 0 with s = r^2: its smallest positive root.
                let (a, b) = (5.0 * k2, 3.0 * k1);
                let s = if a == 0.0 {
                    if b < 0.0 {
                        -1.0 / b
                    } else {
                        f64::INFINITY
                    }
                } else {
                    let disc = b * b - 4.0 * a;
                    if disc < 0.0 {
                        f64::INFINITY
                    } else {
                        let q = disc.sqrt();
                        [(-b - q) / (2.0 * a), (-b + q) / (2.0 * a)]
                            .into_iter()
                            .filter(|s| *s > 0.0)
                            .fold(f64::INFINITY, f64::min)
                    }
                };
                s.sqrt()
            }
            Distortion::Equidistant { .. } => {
                // Scan up to 90 degrees for the first angle where the slope is not positive,
                // then bisect.
                const STEPS: usize = 4096;
                let top = std::f64::consts::FRAC_PI_2;
                let mut lo = 0.0;
                for i in 1..=STEPS {
                    let th = top * i as f64 / STEPS as f64;
                    if self.theta_d_slope(th) <= 0.0 {
                        let mut hi = th;
                        for _ in 0..60 {
                            let mid = 0.5 * (lo + hi);
                            if self.theta_d_slope(mid) > 0.0 {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        return lo;
                    }
                    lo = th;
                }
                top
            }
        }
    }
}

/// A calibrated camera: its [`Pinhole`] and its lens [`Distortion`], checked when built,
/// with the radius where the lens model folds over found once (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraModel {
    pinhole: Pinhole,
    distortion: Distortion,
    /// The fold limit of the distortion ([`Distortion::fold_limit`]).
    limit: f64,
}

impl CameraModel {
    /// The camera of `pinhole` and `distortion`; errors unless the pinhole is valid
    /// ([`Pinhole::validate`]) and the coefficients finite.
    pub fn new(pinhole: Pinhole, distortion: Distortion) -> Result<CameraModel, CameraError> {
        pinhole.validate()?;
        if !distortion.is_finite() {
            return Err(CameraError::Distortion(distortion));
        }
        Ok(CameraModel {
            pinhole,
            distortion,
            limit: distortion.fold_limit(),
        })
    }

    /// The camera of `pinhole` without lens distortion.
    pub fn undistorted(pinhole: Pinhole) -> Result<CameraModel, CameraError> {
        CameraModel::new(pinhole, Distortion::None)
    }

    /// The network's virtual camera at its input size `width` x `height`: the training
    /// camera (KITTI's P2, [`Pinhole::KITTI_P2`]) scaled to that size, undistorted. A frame
    /// in this geometry goes into the network as it is.
    pub fn network(width: usize, height: usize) -> Result<CameraModel, CameraError> {
        CameraModel::undistorted(Pinhole::KITTI_P2.scaled(width, height))
    }

    /// The pinhole part.
    pub fn intrinsics(&self) -> &Pinhole {
        &self.pinhole
    }

    /// The lens distortion.
    pub fn distortion(&self) -> &Distortion {
        &self.distortion
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.pinhole.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.pinhole.height
    }

    /// The distorted pixel a camera point `p` images to (it may lie off the image), or
    /// `None` for a point behind the camera (`z <= 1e-9`) or beyond where the lens model
    /// folds over.
    pub fn project(&self, p: &[f64; 3]) -> Option<[f64; 2]> {
        if p[2] <= 1e-9 {
            return None;
        }
        let xy = [p[0] / p[2], p[1] / p[2]];
        let d = self.distort_checked(xy)?;
        Some(self.pinhole.to_pixel(d))
    }

    /// The camera ray (scaled to `z = 1`) that images to pixel `(u, v)`: the inverse of
    /// [`CameraModel::project`], `None` where no direction within the lens model's one-to-one
    /// range images there.
    pub fn unproject(&self, uv: [f64; 2]) -> Option<[f64; 3]> {
        let d = self.pinhole.to_normalised(uv);
        let [x, y] = self.undistort(d)?;
        Some([x, y, 1.0])
    }

    /// [`Distortion::distort`] within the one-to-one range.
    fn distort_checked(&self, xy: [f64; 2]) -> Option<[f64; 2]> {
        let [x, y] = xy;
        let r = (x * x + y * y).sqrt();
        match self.distortion {
            Distortion::None => Some(xy),
            Distortion::Radtan { k1, k2, p1, p2 } => {
                if r.is_nan() || r >= self.limit {
                    return None;
                }
                let j = Distortion::radtan_jacobian(k1, k2, p1, p2, xy);
                let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                (det > 0.0).then(|| self.distortion.distort(xy))
            }
            Distortion::Equidistant { .. } => {
                (r.is_finite() && r.atan() < self.limit).then(|| self.distortion.distort(xy))
            }
        }
    }

    /// The undistorted normalised point that distorts to `d`, within the one-to-one range.
    fn undistort(&self, d: [f64; 2]) -> Option<[f64; 2]> {
        if !(d[0].is_finite() && d[1].is_finite()) {
            return None;
        }
        match self.distortion {
            Distortion::None => Some(d),
            Distortion::Radtan { k1, k2, p1, p2 } => {
                // Newton's method from the distorted point.
                let mut p = d;
                for _ in 0..100 {
                    let f = self.distortion.distort(p);
                    let (ex, ey) = (f[0] - d[0], f[1] - d[1]);
                    if ex.abs().max(ey.abs()) < 1e-14 * (1.0 + d[0].abs().max(d[1].abs())) {
                        return self.distort_checked(p).map(|_| p);
                    }
                    let j = Distortion::radtan_jacobian(k1, k2, p1, p2, p);
                    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                    if det.is_nan() || det.abs() <= 1e-300 {
                        return None;
                    }
                    let dx = (j[1][1] * ex - j[0][1] * ey) / det;
                    let dy = (j[0][0] * ey - j[1][0] * ex) / det;
                    p = [p[0] - dx, p[1] - dy];
                    if !(p[0].is_finite() && p[1].is_finite()) {
                        return None;
                    }
                }
                // Newton stalls a few ulps short of the tolerance on some points: accept it
                // when the residual is still tiny.
                let f = self.distortion.distort(p);
                let e = (f[0] - d[0]).abs().max((f[1] - d[1]).abs());
                (e < 1e-12)
                    .then(|| self.distort_checked(p).map(|_| p))
                    .flatten()
            }
            Distortion::Equidistant { .. } => {
                let td = (d[0] * d[0] + d[1] * d[1]).sqrt();
                if td < 1e-12 {
                    return Some(d);
                }
                // theta_d is increasing on [0, limit]: bracket and use Newton steps that stay
                // inside the bracket, else bisect.
                let (mut lo, mut hi) = (0.0, self.limit);
                if td > self.distortion.theta_d(hi) {
                    return None;
                }
                let mut th = td.min(hi);
                for _ in 0..200 {
                    let f = self.distortion.theta_d(th) - td;
                    if f.abs() < 1e-16 * (1.0 + td) {
                        break;
                    }
                    if f > 0.0 {
                        hi = th;
                    } else {
                        lo = th;
                    }
                    let next = th - f / self.distortion.theta_d_slope(th);
                    th = if next > lo && next < hi {
                        next
                    } else {
                        0.5 * (lo + hi)
                    };
                    if hi - lo < 1e-17 {
                        break;
                    }
                }
                if th.is_nan() || th >= std::f64::consts::FRAC_PI_2 {
                    return None;
                }
                let s = th.tan() / td;
                Some([d[0] * s, d[1] * s])
            }
        }
    }
}

/// Fixed-point bits of a bilinear weight: weights are `0..=1 << WEIGHT_BITS`.
const WEIGHT_BITS: u32 = 11;
const ONE: u32 = 1 << WEIGHT_BITS;
/// Marks a virtual pixel the source camera does not see.
const UNSEEN: u32 = u32::MAX;

/// Where one virtual pixel reads the source: the source pixel above left of its position
/// and the position's fractions towards the next column and row, in units of `1 / ONE`.
#[derive(Clone, Copy, Debug, Default)]
struct Tap {
    offset: u32,
    wx: u16,
    wy: u16,
}

/// A precomputed remap from a source camera into a virtual camera: for each virtual pixel the
/// source position that sees the same direction, sampled bilinearly.
///
/// Built once ([`Rectifier::new`]); then each frame is one pass over the table, with no
/// allocation. Virtual pixels whose direction the source camera does not see (off its
/// image, or beyond where its lens model folds over) are filled with [`Rectifier::fill`]
/// (black unless set); [`Rectifier::coverage`] is the fraction that are seen, which callers
/// report once when it is below 1.
///
/// Sampling is bilinear at the source position, with no prefilter: a source camera with
/// several times the virtual camera's resolution over the same view aliases fine texture.
#[derive(Clone, Debug)]
pub struct Rectifier {
    source: CameraModel,
    target: CameraModel,
    map: Vec<Tap>,
    seen: usize,
    fill: u8,
}

impl Rectifier {
    /// The remap of frames of `source` into `target` (typically
    /// [`CameraModel::network`]): both cameras at the same place and orientation.
    /// Errors for a source camera smaller than 2 x 2 pixels, or when the table (8 bytes a
    /// virtual pixel) cannot be allocated.
    pub fn new(source: &CameraModel, target: &CameraModel) -> Result<Rectifier, CameraError> {
        let (sw, sh) = (source.width(), source.height());
        if sw < 2 || sh < 2 {
            return Err(CameraError::SourceTooSmall {
                width: sw,
                height: sh,
            });
        }
        let (tw, th) = (target.width(), target.height());
        let pixels = tw * th;
        let mut map = Vec::new();
        map.try_reserve_exact(pixels)
            .map_err(|_| CameraError::Alloc { pixels })?;
        map.resize(pixels, Tap::default());
        let sp = source.intrinsics();
        map.par_chunks_mut(tw).enumerate().for_each(|(j, row)| {
            for (i, tap) in row.iter_mut().enumerate() {
                let uv = target
                    .unproject([i as f64, j as f64])
                    .and_then(|ray| source.project(&ray))
                    .filter(|uv| sp.contains(*uv));
                *tap = match uv {
                    Some([u, v]) => {
                        let (x0, fx) = split(u, sw);
                        let (y0, fy) = split(v, sh);
                        Tap {
                            offset: (y0 * sw + x0) as u32,
                            wx: fx,
                            wy: fy,
                        }
                    }
                    None => Tap {
                        offset: UNSEEN,
                        wx: 0,
                        wy: 0,
                    },
                };
            }
        });
        let seen = map.iter().filter(|t| t.offset != UNSEEN).count();
        Ok(Rectifier {
            source: *source,
            target: *target,
            map,
            seen,
            fill: 0,
        })
    }

    /// The same remap filling unseen virtual pixels with `value` (every channel).
    pub fn with_fill(mut self, value: u8) -> Rectifier {
        self.fill = value;
        self
    }

    /// The value unseen virtual pixels get.
    pub fn fill(&self) -> u8 {
        self.fill
    }

    /// The source camera.
    pub fn source(&self) -> &CameraModel {
        &self.source
    }

    /// The virtual camera.
    pub fn target(&self) -> &CameraModel {
        &self.target
    }

    /// The fraction of the virtual camera's pixels that the source camera sees, 0 to 1.
    pub fn coverage(&self) -> f64 {
        self.seen as f64 / self.map.len() as f64
    }

    /// Whether virtual pixel `(i, j)` (column, row) is seen by the source camera (`false`
    /// off the virtual image).
    pub fn sees(&self, i: usize, j: usize) -> bool {
        i < self.target.width()
            && j < self.target.height()
            && self.map[j * self.target.width() + i].offset != UNSEEN
    }

    fn check(&self, frame: &Frame) -> Result<(), CameraError> {
        if (frame.width(), frame.height()) != (self.source.width(), self.source.height()) {
            return Err(CameraError::FrameSize {
                width: self.source.width(),
                height: self.source.height(),
                got_width: frame.width(),
                got_height: frame.height(),
            });
        }
        Ok(())
    }

    /// Writes `frame` (the source camera's size, RGB or grey) remapped into the virtual
    /// camera: `out` holds `W x H` pixels of the frame's format, row-major, channels
    /// interleaved (as a [`Frame`]). Errors for a frame of another size than the source
    /// model's or an `out` of the wrong length.
    pub fn rectify_into(&self, frame: &Frame, out: &mut [u8]) -> Result<(), CameraError> {
        self.check(frame)?;
        let ch = frame.format().channels();
        let (tw, th) = (self.target.width(), self.target.height());
        let want = tw * th * ch;
        if out.len() != want {
            return Err(CameraError::Output {
                want,
                got: out.len(),
            });
        }
        let (src, sw) = (frame.data(), self.source.width());
        let rows = out.par_chunks_mut(tw * ch).zip(self.map.par_chunks(tw));
        match ch {
            1 => rows.for_each(|(o, taps)| {
                for (v, tap) in o.iter_mut().zip(taps) {
                    [*v] = sample::<1>(src, sw, tap, self.fill);
                }
            }),
            _ => rows.for_each(|(o, taps)| {
                for (px, tap) in o.chunks_exact_mut(3).zip(taps) {
                    px.copy_from_slice(&sample::<3>(src, sw, tap, self.fill));
                }
            }),
        }
        Ok(())
    }

    /// [`Rectifier::rectify_into`] a buffer that is resized to fit (which allocates only
    /// while it grows), returned as a [`Frame`].
    pub fn rectify<'b>(
        &self,
        frame: &Frame,
        buf: &'b mut Vec<u8>,
    ) -> Result<Frame<'b>, CameraError> {
        self.check(frame)?;
        let (tw, th) = (self.target.width(), self.target.height());
        buf.resize(tw * th * frame.format().channels(), 0);
        self.rectify_into(frame, buf)?;
        Frame::new(tw, th, frame.format(), buf).map_err(|_| CameraError::Output {
            want: tw * th * frame.format().channels(),
            got: buf.len(),
        })
    }

    /// Writes `frame` remapped into the virtual camera as the network reads it: `3 x H x W`
    /// values `v / 255 - 0.5`, channel-major, a grey frame in all three planes; the same
    /// values as [`Rectifier::rectify_into`] then the normalisation of
    /// [`crate::frame::Resizer::to_network`] at the virtual camera's size, in one pass.
    pub fn rectify_to_network(&self, frame: &Frame, out: &mut [f32]) -> Result<(), CameraError> {
        self.check(frame)?;
        let (tw, th) = (self.target.width(), self.target.height());
        let want = 3 * tw * th;
        if out.len() != want {
            return Err(CameraError::Output {
                want,
                got: out.len(),
            });
        }
        let (src, sw) = (frame.data(), self.source.width());
        let lut = lut();
        let plane = tw * th;
        let (r, gb) = out.split_at_mut(plane);
        let (g, b) = gb.split_at_mut(plane);
        let rows = r
            .par_chunks_mut(tw)
            .zip(g.par_chunks_mut(tw))
            .zip(b.par_chunks_mut(tw))
            .zip(self.map.par_chunks(tw));
        match frame.format().channels() {
            1 => rows.for_each(|(((r, g), b), taps)| {
                for (i, tap) in taps.iter().enumerate() {
                    let [v] = sample::<1>(src, sw, tap, self.fill);
                    let v = lut[v as usize];
                    (r[i], g[i], b[i]) = (v, v, v);
                }
            }),
            _ => rows.for_each(|(((r, g), b), taps)| {
                for (i, tap) in taps.iter().enumerate() {
                    let [x, y, z] = sample::<3>(src, sw, tap, self.fill);
                    (r[i], g[i], b[i]) = (lut[x as usize], lut[y as usize], lut[z as usize]);
                }
            }),
        }
        Ok(())
    }
}

/// `v / 255 - 0.5` for every 8-bit value (the network's normalisation).
fn lut() -> &'static [f32; 256] {
    static LUT: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|v| v as f32 / 255.0 - 0.5))
}

/// A coordinate on an image side of `n >= 2` pixels (within `-0.5 ..= n - 0.5`) as the pixel
/// to its left (`0..=n - 2`) and the fixed-point fraction towards the next, clamped to the
/// edge pixels' centres.
fn split(u: f64, n: usize) -> (usize, u16) {
    let u = u.clamp(0.0, (n - 1) as f64);
    let i = (u.floor() as usize).min(n - 2);
    let f = ((u - i as f64) * ONE as f64).round() as u32;
    (i, f.min(ONE) as u16)
}

/// The bilinear sample at `tap` of `src` (`sw` pixels a row, `CH` channels interleaved).
#[inline]
fn sample<const CH: usize>(src: &[u8], sw: usize, tap: &Tap, fill: u8) -> [u8; CH] {
    if tap.offset == UNSEEN {
        return [fill; CH];
    }
    let i = tap.offset as usize * CH;
    let row = sw * CH;
    let (wx, wy) = (tap.wx as u32, tap.wy as u32);
    let (ax, ay) = (ONE - wx, ONE - wy);
    let (top, bottom) = (&src[i..i + 2 * CH], &src[i + row..i + row + 2 * CH]);
    std::array::from_fn(|c| {
        let t = top[c] as u32 * ax + top[c + CH] as u32 * wx;
        let b = bottom[c] as u32 * ax + bottom[c + CH] as u32 * wx;
        ((t * ay + b * wy + (1 << (2 * WEIGHT_BITS - 1))) >> (2 * WEIGHT_BITS)) as u8
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::PixelFormat;

    #[test]
    fn scaling_keeps_pixel_centres_and_projection_inverts_rays() {
        let k = Pinhole::KITTI_P2.scaled(512, 256);
        assert!((k.fx - 718.856 * 512.0 / 1241.0).abs() < 1e-9);
        assert!((k.fy - 718.856 * 256.0 / 376.0).abs() < 1e-9);
        // The native image's outer edge (-0.5 .. W - 0.5) maps onto the new outer edge.
        let s = Pinhole::KITTI_P2;
        let edge = |u: f64| (u - s.cx) / s.fx * k.fx + k.cx;
        assert!((edge(-0.5) + 0.5).abs() < 1e-9 && (edge(1240.5) - 511.5).abs() < 1e-9);
        let r = k.ray(100.0, 30.0);
        let p = k.project(&[r[0] * 7.0, r[1] * 7.0, 7.0]).unwrap();
        assert!((p[0] - 100.0).abs() < 1e-9 && (p[1] - 30.0).abs() < 1e-9);
        assert!(k.project(&[0.0, 0.0, -1.0]).is_none());
        assert!(k.contains([-0.5, 255.5]) && !k.contains([511.6, 0.0]));
    }

    #[test]
    fn invalid_models_are_errors() {
        let mut p = Pinhole::KITTI_P2;
        p.fx = 0.0;
        assert!(matches!(
            CameraModel::undistorted(p),
            Err(CameraError::Pinhole { .. })
        ));
        p = Pinhole::KITTI_P2;
        p.cy = f64::NAN;
        assert!(CameraModel::undistorted(p).is_err());
        p = Pinhole::KITTI_P2;
        p.width = 0;
        assert!(CameraModel::undistorted(p).is_err());
        let d = Distortion::Radtan {
            k1: f64::INFINITY,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        };
        assert!(matches!(
            CameraModel::new(Pinhole::KITTI_P2, d),
            Err(CameraError::Distortion(_))
        ));
        assert!(CameraModel::network(0, 0).is_err());
        let small = CameraModel::undistorted(Pinhole::KITTI_P2.scaled(1, 5)).unwrap();
        let net = CameraModel::network(64, 32).unwrap();
        assert!(matches!(
            Rectifier::new(&small, &net),
            Err(CameraError::SourceTooSmall { .. })
        ));
    }

    /// Radtan with a hand-computed point: x = 0.1, y = -0.2, r2 = 0.05.
    #[test]
    fn radtan_hand_computed() {
        let d = Distortion::Radtan {
            k1: -0.3,
            k2: 0.1,
            p1: 0.001,
            p2: -0.002,
        };
        // radial = 1 - 0.015 + 0.00025 = 0.98525; xd = 0.098525 + 2 (0.001)(0.1)(-0.2)
        // - 0.002 (0.05 + 0.02) = 0.098525 - 0.00004 - 0.00014 = 0.098345;
        // yd = -0.19705 + 0.001 (0.05 + 0.08) + 2 (-0.002)(0.1)(-0.2) = -0.19705 + 0.00013
        // + 0.00008 = -0.19684.
        let [xd, yd] = d.distort([0.1, -0.2]);
        assert!((xd - 0.098345).abs() < 1e-15 && (yd + 0.19684).abs() < 1e-15);
        let m = CameraModel::new(Pinhole::EUROC_CAM0, d).unwrap();
        let uv = m.project(&[0.2, -0.4, 2.0]).unwrap();
        let ray = m.unproject(uv).unwrap();
        assert!((ray[0] - 0.1).abs() < 1e-12 && (ray[1] + 0.2).abs() < 1e-12);
    }

    /// Equidistant with a hand-computed point: r = 1 (45 degrees), theta = pi / 4.
    #[test]
    fn equidistant_hand_computed() {
        let d = Distortion::Equidistant {
            k1: 0.1,
            k2: 0.0,
            k3: 0.0,
            k4: 0.0,
        };
        let th = std::f64::consts::FRAC_PI_4;
        let td = th * (1.0 + 0.1 * th * th);
        let [xd, yd] = d.distort([0.6, 0.8]);
        assert!((xd - 0.6 * td).abs() < 1e-15 && (yd - 0.8 * td).abs() < 1e-15);
        let m = CameraModel::new(Pinhole::EUROC_CAM0, d).unwrap();
        let ray = m.unproject(m.project(&[0.6, 0.8, 1.0]).unwrap()).unwrap();
        assert!((ray[0] - 0.6).abs() < 1e-12 && (ray[1] - 0.8).abs() < 1e-12);
        // The centre stays put.
        let c = m.project(&[0.0, 0.0, 3.0]).unwrap();
        assert_eq!(c, [Pinhole::EUROC_CAM0.cx, Pinhole::EUROC_CAM0.cy]);
    }

    #[test]
    fn folding_lenses_see_nothing_beyond_the_fold() {
        // r (1 - 0.5 r^2) turns back at r^2 = 2/3.
        let d = Distortion::Radtan {
            k1: -0.5,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        };
        let m = CameraModel::new(Pinhole::EUROC_CAM0, d).unwrap();
        let lim = (2.0f64 / 3.0).sqrt();
        assert!(m.project(&[lim * 0.999, 0.0, 1.0]).is_some());
        assert!(m.project(&[lim * 1.001, 0.0, 1.0]).is_none());
        // A pixel beyond the fold's image has no ray.
        let peak = lim * (1.0 - 0.5 * lim * lim);
        let u = Pinhole::EUROC_CAM0.to_pixel([peak * 1.01, 0.0]);
        assert!(m.unproject(u).is_none());
        // theta (1 - 0.3 theta^2) turns back at theta^2 = 1/0.9.
        let e = Distortion::Equidistant {
            k1: -0.3,
            k2: 0.0,
            k3: 0.0,
            k4: 0.0,
        };
        let m = CameraModel::new(Pinhole::EUROC_CAM0, e).unwrap();
        let th = (1.0f64 / 0.9).sqrt();
        assert!((e.fold_limit() - th).abs() < 1e-9);
        assert!(m.project(&[(th * 0.999).tan(), 0.0, 1.0]).is_some());
        assert!(m.project(&[(th * 1.001).tan(), 0.0, 1.0]).is_none());
        // Behind the camera.
        assert!(m.project(&[0.0, 0.0, -1.0]).is_none());
    }

    /// A smooth test image: a function of the viewing direction, so that any camera can
    /// render it exactly.
    fn scene(ray: [f64; 3]) -> f64 {
        let (a, b) = (ray[0] / ray[2], ray[1] / ray[2]);
        128.0 + 60.0 * (a * 9.0).sin() * (b * 7.0).cos() + 40.0 * (a * 3.0 + b * 5.0).cos()
    }

    fn render(m: &CameraModel, ch: usize) -> Vec<u8> {
        let mut out = Vec::new();
        for j in 0..m.height() {
            for i in 0..m.width() {
                let v = m
                    .unproject([i as f64, j as f64])
                    .map(|r| scene(r).round() as u8)
                    .unwrap_or(0);
                for c in 0..ch {
                    out.push(v.saturating_add(c as u8 * 3));
                }
            }
        }
        out
    }

    #[test]
    fn rectified_frames_match_the_scene_seen_directly() {
        let src = CameraModel::new(
            Pinhole {
                fx: 300.0,
                fy: 300.0,
                cx: 319.5,
                cy: 239.5,
                width: 640,
                height: 480,
            },
            Distortion::Radtan {
                k1: -0.25,
                k2: 0.06,
                p1: 0.0005,
                p2: -0.0003,
            },
        )
        .unwrap();
        let net = CameraModel::network(128, 64).unwrap();
        let r = Rectifier::new(&src, &net).unwrap();
        // The wide camera sees all of the network's narrow view.
        assert_eq!(r.coverage(), 1.0);
        for (ch, fmt) in [(1, PixelFormat::Grey8), (3, PixelFormat::Rgb8)] {
            let img = render(&src, ch);
            let f = Frame::new(640, 480, fmt, &img).unwrap();
            let mut buf = Vec::new();
            let out = r.rectify(&f, &mut buf).unwrap();
            assert_eq!((out.width(), out.height(), out.format()), (128, 64, fmt));
            let want = render(&net, ch);
            let worst = out
                .data()
                .iter()
                .zip(&want)
                .map(|(a, b)| (*a as i32 - *b as i32).abs())
                .max()
                .unwrap();
            // Two roundings and the bilinear interpolation of a smooth image.
            assert!(worst <= 3, "worst {worst}");
            // The network buffer holds the same values, normalised.
            let mut net_buf = vec![0.0; 3 * 128 * 64];
            r.rectify_to_network(&f, &mut net_buf).unwrap();
            let mut direct = vec![0.0; 3 * 128 * 64];
            crate::frame::to_network(&out, (64, 128), &mut direct).unwrap();
            assert_eq!(net_buf, direct);
        }
    }

    #[test]
    fn a_narrow_camera_covers_part_of_the_view() {
        // Half the network's field of view across and down: about a quarter is seen.
        let net = CameraModel::network(128, 64).unwrap();
        let k = net.intrinsics();
        let narrow = CameraModel::undistorted(Pinhole {
            fx: k.fx * 2.0,
            fy: k.fy * 2.0,
            ..*k
        })
        .unwrap();
        let r = Rectifier::new(&narrow, &net).unwrap();
        assert!((r.coverage() - 0.25).abs() < 0.02, "{}", r.coverage());
        assert!(r.sees(64, 32) && !r.sees(0, 0) && !r.sees(128, 0));
        // Unseen pixels take the fill.
        let img = vec![200u8; 128 * 64];
        let f = Frame::grey8(128, 64, &img).unwrap();
        let r = r.with_fill(7);
        let mut buf = Vec::new();
        let out = r.rectify(&f, &mut buf).unwrap();
        assert_eq!(out.data()[0], 7);
        assert_eq!(out.data()[32 * 128 + 64], 200);
        // The identity remap returns the frame.
        let id = Rectifier::new(&net, &net).unwrap();
        let img: Vec<u8> = (0..128 * 64).map(|i| (i * 7 % 251) as u8).collect();
        let f = Frame::grey8(128, 64, &img).unwrap();
        assert_eq!(id.rectify(&f, &mut buf).unwrap().data(), &img[..]);
    }

    #[test]
    fn wrong_sizes_are_errors() {
        let net = CameraModel::network(32, 16).unwrap();
        let r = Rectifier::new(&net, &net).unwrap();
        let img = vec![0u8; 31 * 16];
        let f = Frame::grey8(31, 16, &img).unwrap();
        assert!(matches!(
            r.rectify(&f, &mut Vec::new()),
            Err(CameraError::FrameSize { got_width: 31, .. })
        ));
        let img = vec![0u8; 32 * 16];
        let f = Frame::grey8(32, 16, &img).unwrap();
        assert!(matches!(
            r.rectify_into(&f, &mut [0u8; 10]),
            Err(CameraError::Output { want: 512, got: 10 })
        ));
        assert!(matches!(
            r.rectify_to_network(&f, &mut [0.0; 10]),
            Err(CameraError::Output { want: 1536, .. })
        ));
    }
}
