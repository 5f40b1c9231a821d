//! Pinhole intrinsics of the rendered cameras.
//!
//! Pixel `(i, j)` (column, row) has its centre at continuous image coordinates `(i, j)`;
//! a camera point `(x, y, z)` projects to `u = fx x / z + cx`, `v = fy y / z + cy`. Scaling
//! to another size keeps pixel centres aligned as an antialiased resize does
//! (`c' = (c + 0.5) s - 0.5`, `f' = f s` with `s = W' / W` across and `H' / H` down), so the
//! pixels become anisotropic like resized KITTI frames.

/// Focal lengths and principal point in pixels, for an image of `width` x `height`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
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

impl Intrinsics {
    /// KITTI's colour camera P2 at its native 1241 x 376.
    pub const KITTI_P2: Intrinsics = Intrinsics {
        fx: 718.856,
        fy: 718.856,
        cx: 607.1928,
        cy: 185.2157,
        width: 1241,
        height: 376,
    };

    /// EuRoC cam0 at its native 752 x 480 (undistorted pinhole part).
    pub const EUROC_CAM0: Intrinsics = Intrinsics {
        fx: 458.654,
        fy: 457.296,
        cx: 367.215,
        cy: 248.375,
        width: 752,
        height: 480,
    };

    /// The same camera rendering `width` x `height` pixels.
    pub fn scaled(&self, width: usize, height: usize) -> Intrinsics {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Intrinsics {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            width,
            height,
        }
    }

    /// Image coordinates of a camera point, `None` behind the camera.
    pub fn project(&self, p: &[f64; 3]) -> Option<[f64; 2]> {
        (p[2] > 1e-9).then(|| {
            [
                self.fx * p[0] / p[2] + self.cx,
                self.fy * p[1] / p[2] + self.cy,
            ]
        })
    }

    /// The camera ray through image point `(u, v)`, scaled to `z = 1`.
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        [(u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaling_keeps_pixel_centres_and_projection_inverts_rays() {
        let k = Intrinsics::KITTI_P2.scaled(512, 256);
        assert!((k.fx - 718.856 * 512.0 / 1241.0).abs() < 1e-9);
        assert!((k.fy - 718.856 * 256.0 / 376.0).abs() < 1e-9);
        // The native image's outer edge (-0.5 .. W - 0.5) maps onto the new outer edge.
        let s = Intrinsics::KITTI_P2;
        let edge = |u: f64| (u - s.cx) / s.fx * k.fx + k.cx;
        assert!((edge(-0.5) + 0.5).abs() < 1e-9 && (edge(1240.5) - 511.5).abs() < 1e-9);
        let r = k.ray(100.0, 30.0);
        let p = k.project(&[r[0] * 7.0, r[1] * 7.0, 7.0]).unwrap();
        assert!((p[0] - 100.0).abs() < 1e-9 && (p[1] - 30.0).abs() < 1e-9);
        assert!(k.project(&[0.0, 0.0, -1.0]).is_none());
    }
}
