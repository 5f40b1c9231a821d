//! Triangle set-up and span rasterisation with a 1/z buffer.
//!
//! Triangles arrive in camera coordinates, are clipped against the near plane, projected
//! and stored with their three edge functions and the screen-affine `1/z` of their plane, so
//! the depth of every covered pixel is exact for the planar triangle.

use vio_data::camera::Pinhole;

/// The nearest depth drawn, in metres.
pub const NEAR: f64 = 0.05;

/// A projected triangle: pixel `(x, y)` is inside when all three edge functions
/// `a x + b y + c` are >= 0; its depth is `1 / (iz[0] x + iz[1] y + iz[2])`.
#[derive(Clone, Copy, Debug)]
pub struct ScreenTri {
    /// Coefficients `[a, b, c]` of each edge function, oriented so that inside is positive.
    pub edges: [[f64; 3]; 3],
    /// 1 / `a` of each edge (0 where `a` is), so a row's span needs no division.
    pub inv_a: [f64; 3],
    /// Plane coefficients of `1/z` over pixel coordinates, so `1/z = iz[0] x + iz[1] y + iz[2]`.
    pub iz: [f64; 3],
    /// First and last pixel row of the bounding box (inclusive), clipped to the image.
    pub rows: [i32; 2],
    /// First and last pixel column of the bounding box (inclusive), clipped to the image.
    pub cols: [i32; 2],
    /// Index of the face the triangle lies on (the world's numbering).
    pub face: u32,
    /// Unit normal in world coordinates.
    pub normal: [f32; 3],
}

/// The triangles of one frame, ready to rasterise.
#[derive(Default)]
pub struct Setup {
    /// The triangles, in the order they were added.
    pub tris: Vec<ScreenTri>,
}

fn lerp3(a: &[f64; 3], b: &[f64; 3], t: f64) -> [f64; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

impl Setup {
    /// Adds the camera-space triangle `p` (wound so that `cross(p2 - p0, p1 - p0)` is its
    /// outward normal `n_cam`), unless it faces away, lies behind the camera or off-screen.
    pub fn add(
        &mut self,
        p: &[[f64; 3]; 3],
        n_cam: &[f64; 3],
        normal: [f32; 3],
        face: u32,
        k: &Pinhole,
    ) {
        let d = n_cam[0] * p[0][0] + n_cam[1] * p[0][1] + n_cam[2] * p[0][2];
        // Facing away (or edge-on): the camera at the origin is not on the front side.
        if d >= -1e-9 {
            return;
        }
        if p.iter().all(|q| q[2] < NEAR) {
            return;
        }
        // 1/z over the image for this plane: n . (z ray) = d with ray = ((u-cx)/fx, (v-cy)/fy, 1).
        let iz = [
            n_cam[0] / k.fx / d,
            n_cam[1] / k.fy / d,
            (n_cam[2] - n_cam[0] * k.cx / k.fx - n_cam[1] * k.cy / k.fy) / d,
        ];
        // Clip against z >= NEAR (Sutherland-Hodgman, one plane).
        let mut poly: [[f64; 3]; 4] = [[0.0; 3]; 4];
        let mut n = 0;
        for i in 0..3 {
            let a = &p[i];
            let b = &p[(i + 1) % 3];
            let (ina, inb) = (a[2] >= NEAR, b[2] >= NEAR);
            if ina {
                poly[n] = *a;
                n += 1;
            }
            if ina != inb {
                poly[n] = lerp3(a, b, (NEAR - a[2]) / (b[2] - a[2]));
                n += 1;
            }
        }
        let mut s = [[0.0f64; 2]; 4];
        for i in 0..n {
            let q = &poly[i];
            s[i] = [k.fx * q[0] / q[2] + k.cx, k.fy * q[1] / q[2] + k.cy];
        }
        for j in 1..n.saturating_sub(1) {
            self.push([s[0], s[j], s[j + 1]], iz, normal, face, k);
        }
    }

    fn push(
        &mut self,
        mut v: [[f64; 2]; 3],
        iz: [f64; 3],
        normal: [f32; 3],
        face: u32,
        k: &Pinhole,
    ) {
        let area =
            (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[1][1] - v[0][1]) * (v[2][0] - v[0][0]);
        if area.abs() < 1e-12 {
            return;
        }
        if area < 0.0 {
            v.swap(1, 2);
        }
        let lo = |i: usize| v.iter().map(|q| q[i]).fold(f64::INFINITY, f64::min);
        let hi = |i: usize| v.iter().map(|q| q[i]).fold(f64::NEG_INFINITY, f64::max);
        let x0 = lo(0).ceil().max(0.0);
        let x1 = hi(0).floor().min(k.width as f64 - 1.0);
        let y0 = lo(1).ceil().max(0.0);
        let y1 = hi(1).floor().min(k.height as f64 - 1.0);
        if x0 > x1 || y0 > y1 {
            return;
        }
        // Edge i runs from v[i] to v[i+1]; inside is on its left (positive cross product).
        let edges = std::array::from_fn(|i| {
            let a = v[i];
            let b = v[(i + 1) % 3];
            [
                -(b[1] - a[1]),
                b[0] - a[0],
                (b[1] - a[1]) * a[0] - (b[0] - a[0]) * a[1],
            ]
        });
        let inv_a = edges.map(|e: [f64; 3]| if e[0] != 0.0 { 1.0 / e[0] } else { 0.0 });
        self.tris.push(ScreenTri {
            edges,
            inv_a,
            iz,
            rows: [y0 as i32, y1 as i32],
            cols: [x0 as i32, x1 as i32],
            face,
            normal,
        });
    }
}

/// The triangles of a [`Setup`] sorted into bands of rows: each band's triangle indices, in
/// set-up order (so depth ties resolve as when drawing them all), without the triangles
/// that miss it; a band then reads only its own triangles.
pub struct Bins {
    /// Band `b`'s triangles are `tris[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    tris: Vec<u32>,
}

impl Bins {
    /// Bins `setup` for bands of `band` rows covering `height` rows.
    pub fn new(setup: &Setup, band: usize, height: usize) -> Bins {
        let n = height.div_ceil(band);
        let span = |t: &ScreenTri| {
            let last = n as i32 - 1;
            let b0 = (t.rows[0] / band as i32).clamp(0, last) as usize;
            let b1 = (t.rows[1] / band as i32).clamp(0, last) as usize;
            b0..b1 + 1
        };
        // Counting sort by band: count, prefix sums, fill.
        let mut start = vec![0u32; n + 1];
        for t in &setup.tris {
            for b in span(t) {
                start[b + 1] += 1;
            }
        }
        for b in 0..n {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut tris = vec![0u32; start[n] as usize];
        for (ti, t) in setup.tris.iter().enumerate() {
            for b in span(t) {
                tris[fill[b] as usize] = ti as u32;
                fill[b] += 1;
            }
        }
        Bins { start, tris }
    }

    /// The triangles that may cover band `b` (rows `b * band ..`).
    pub fn band(&self, b: usize) -> &[u32] {
        &self.tris[self.start[b] as usize..self.start[b + 1] as usize]
    }
}

/// Rasterises every triangle into rows `row0 ..` of the band buffers (`width` wide):
/// `inv_z` keeps the nearest `1/z` (0 where nothing is drawn) and `id` the triangle index.
pub fn raster_band(setup: &Setup, row0: usize, width: usize, inv_z: &mut [f32], id: &mut [u32]) {
    let all: Vec<u32> = (0..setup.tris.len() as u32).collect();
    raster_tris(setup, &all, row0, width, inv_z, id);
}

/// [`raster_band`] for the triangles `tris` (indices into `setup`, in increasing order)
/// only, e.g. a band's from [`Bins::band`].
pub fn raster_tris(
    setup: &Setup,
    tris: &[u32],
    row0: usize,
    width: usize,
    inv_z: &mut [f32],
    id: &mut [u32],
) {
    let rows = inv_z.len() / width;
    let (b0, b1) = (row0 as i32, (row0 + rows) as i32 - 1);
    for &ti in tris {
        let t = &setup.tris[ti as usize];
        let (r0, r1) = (t.rows[0].max(b0), t.rows[1].min(b1));
        if r0 > r1 {
            continue;
        }
        for y in r0..=r1 {
            let yf = y as f64;
            // The span of x where all three edge functions are >= 0.
            let (mut xl, mut xr) = (t.cols[0] as f64, t.cols[1] as f64);
            for (e, &inv) in t.edges.iter().zip(&t.inv_a) {
                let c = e[1] * yf + e[2];
                if e[0] > 0.0 {
                    xl = xl.max((-c * inv).ceil());
                } else if e[0] < 0.0 {
                    xr = xr.min((-c * inv).floor());
                } else if c < 0.0 {
                    xr = -1.0;
                }
            }
            if xl > xr {
                continue;
            }
            let base = (y - b0) as usize * width;
            let row_iz = t.iz[1] * yf + t.iz[2];
            let (xl, xr) = (xl as usize, xr as usize);
            let span = base + xl..base + xr + 1;
            // Branch-free depth test over the span (the slices make the bounds checks one per
            // span), so the loop vectorises.
            let (zs, ids) = (&mut inv_z[span.clone()], &mut id[span]);
            for (k, (zr, ir)) in zs.iter_mut().zip(ids.iter_mut()).enumerate() {
                let z = (t.iz[0] * (xl + k) as f64 + row_iz) as f32;
                let nearer = z > *zr;
                *zr = if nearer { z } else { *zr };
                *ir = if nearer { ti } else { *ir };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fronto_parallel_square_covers_its_projection_at_its_depth() {
        let k = Pinhole {
            fx: 100.0,
            fy: 50.0,
            cx: 50.0,
            cy: 25.0,
            width: 100,
            height: 50,
        };
        // A 2 m square at z = 4, centred on the axis, facing the camera (normal -z).
        let (a, b, c, d) = (
            [-1.0, -1.0, 4.0],
            [1.0, -1.0, 4.0],
            [1.0, 1.0, 4.0],
            [-1.0, 1.0, 4.0],
        );
        let mut s = Setup::default();
        let n = [0.0, 0.0, -1.0];
        // Two triangles wound so that cross(p2 - p0, p1 - p0) points along -z.
        s.add(&[a, b, c], &n, [0.0; 3], 0, &k);
        s.add(&[a, c, d], &n, [0.0; 3], 0, &k);
        let mut iz = vec![0.0f32; 100 * 50];
        let mut id = vec![u32::MAX; 100 * 50];
        raster_band(&s, 0, 100, &mut iz, &mut id);
        // By hand: x from 50 - 25 to 50 + 25 (fx 100, 1/4), y from 25 - 12.5 to 25 + 12.5.
        let covered = iz.iter().filter(|&&v| v > 0.0).count();
        assert_eq!(covered, 51 * 25);
        assert!((iz[25 * 100 + 50] - 0.25).abs() < 1e-6);
        assert_eq!(iz[12 * 100 + 50], 0.0);
        assert!(iz[13 * 100 + 25] > 0.0 && iz[13 * 100 + 24] == 0.0);
        // A back face draws nothing.
        let mut s2 = Setup::default();
        s2.add(&[a, b, c], &[0.0, 0.0, 1.0], [0.0; 3], 0, &k);
        assert!(s2.tris.is_empty());
    }

    #[test]
    fn near_plane_clipping_keeps_the_visible_part_with_exact_depth() {
        let k = Pinhole {
            fx: 100.0,
            fy: 100.0,
            cx: 50.0,
            cy: 50.0,
            width: 100,
            height: 100,
        };
        // A floor 1 m below the camera (y down), from behind the camera to 20 m ahead.
        let n = [0.0, -1.0, 0.0];
        let (a, b, c) = ([-5.0, 1.0, -3.0], [5.0, 1.0, -3.0], [0.0, 1.0, 20.0]);
        let mut s = Setup::default();
        s.add(&[a, c, b], &n, [0.0; 3], 0, &k);
        assert!(!s.tris.is_empty());
        let mut iz = vec![0.0f32; 100 * 100];
        let mut id = vec![u32::MAX; 100 * 100];
        raster_band(&s, 0, 100, &mut iz, &mut id);
        // Row v sees the floor at z = fy * 1 / (v - cy): row 60 at 10 m.
        assert!((1.0 / iz[60 * 100 + 50] - 10.0).abs() < 1e-3);
        assert_eq!(iz[40 * 100 + 50], 0.0);
    }
}
