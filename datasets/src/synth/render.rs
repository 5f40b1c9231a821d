//! One frame: gather the world's triangles near the camera, rasterise them band by band
//! (rayon over bands of rows), then shade each pixel from its world position (deferred, so
//! each pixel's texture is computed once).
//!
//! Each row of a band goes through three passes over small row buffers: the per-pixel
//! geometry (depth, distance, footprint and their reciprocals) in straight loops that
//! vectorise, the shading proper (one texture evaluation per pixel, branchy), then haze and
//! tone mapping, vectorised again.

use super::light::Lighting;
use super::noise::Fp;
use super::raster::{raster_tris, Bins, Setup};
use crate::image::Image;
use rayon::prelude::*;
use vio_data::camera::Pinhole;
use vio_data::pose::Pose;

/// A world that can be drawn: its triangles for a camera, and the albedo of a surface point.
pub trait Shader: Sync {
    /// Adds the triangles that may be visible from `cam` (camera to world).
    fn setup(&self, cam: &Pose, k: &Pinhole, out: &mut Setup);
    /// The albedo at the world point `cam + p` on `face` (`p` is the offset from the camera,
    /// world axes); `fp` is the pixel's footprint in metres across the view ray and `fp_long`
    /// along the surface's slant, with their reciprocals (the renderer gets them for a whole
    /// row at once).
    fn albedo(&self, face: u32, p: &[f32; 3], cam: &[f64; 3], fp: Fp, fp_long: Fp) -> [f32; 3];
    /// The world's light.
    fn light(&self) -> &Lighting;
}

/// A triangle as the shading sees it.
struct TriShade {
    normal: [f32; 3],
    /// Sun and ambient light on it, per channel ([`Lighting::irradiance`]).
    light: [f32; 3],
    face: u32,
}

/// Rows per rayon task.
const BAND: usize = 4;

/// Renders `world` from `cam`: the image (3 channels, or 1 when `grey`) and the depth of
/// every pixel in metres along the camera z axis (`f32::INFINITY` where the sky shows).
pub fn render<S: Shader + ?Sized>(
    world: &S,
    cam: &Pose,
    k: &Pinhole,
    grey: bool,
) -> (Image, Vec<f32>) {
    // One copy of the pixel loop per output format, so it has no per-pixel branch on it.
    if grey {
        render_as::<S, true>(world, cam, k)
    } else {
        render_as::<S, false>(world, cam, k)
    }
}

/// What a band task reuses from band to band: the raster buffers and one row's values.
struct Scratch {
    iz: Vec<f32>,
    id: Vec<u32>,
    geo: RowGeometry,
    /// Linear radiance of a row, one plane per channel.
    rgb: [Vec<f32>; 3],
    /// Tone-curve indices of a row, one plane per channel.
    tone: [Vec<u16>; 3],
}

/// Per-pixel geometry of one row.
struct RowGeometry {
    /// 1 / |ray| (the ray is (xn, yn, 1)).
    inv_len: Vec<f32>,
    /// Distance along the ray (m); after shading, the haze over it.
    dist: Vec<f32>,
    /// Footprint across the ray (clamped as [`Fp::new`]) and its reciprocal.
    fp: Vec<f32>,
    fp_inv: Vec<f32>,
}

impl Scratch {
    fn new(w: usize) -> Scratch {
        let row = || vec![0.0f32; w];
        Scratch {
            iz: vec![0.0; BAND * w],
            id: vec![u32::MAX; BAND * w],
            geo: RowGeometry {
                inv_len: row(),
                dist: row(),
                fp: row(),
                fp_inv: row(),
            },
            rgb: [row(), row(), row()],
            tone: [vec![0; w], vec![0; w], vec![0; w]],
        }
    }
}

/// The geometry of the row at `yn` from its rasterised `iz`: depth into `dep` (infinite
/// where `iz` is 0, the sky), and `g`. Straight loops over slices of one length: vectorised,
/// so the reciprocals cost little.
fn geometry_row(g: &mut RowGeometry, xs: &[f32], yn: f32, inv_f: f32, iz: &[f32], dep: &mut [f32]) {
    let n = xs.len();
    let (iz, dep) = (&iz[..n], &mut dep[..n]);
    let (inv_len, dist) = (&mut g.inv_len[..n], &mut g.dist[..n]);
    let (fp, fp_inv) = (&mut g.fp[..n], &mut g.fp_inv[..n]);
    let yy = yn * yn + 1.0;
    for x in 0..n {
        let len = (xs[x] * xs[x] + yy).sqrt();
        let z = 1.0 / iz[x];
        dep[x] = z;
        inv_len[x] = 1.0 / len;
        dist[x] = z * len;
        let f = (z * len * inv_f).max(1e-5);
        fp[x] = f;
        fp_inv[x] = 1.0 / f;
    }
}

fn render_as<S: Shader + ?Sized, const GREY: bool>(
    world: &S,
    cam: &Pose,
    k: &Pinhole,
) -> (Image, Vec<f32>) {
    let (w, h) = (k.width, k.height);
    let ch = if GREY { 1 } else { 3 };
    let mut setup = Setup::default();
    world.setup(cam, k, &mut setup);
    let mut img = Image::new(w, h, ch);
    let mut depth = vec![f32::INFINITY; w * h];
    let light = world.light();
    let r: [[f32; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| cam.r[i][j] as f32));
    let inv_f = 1.0 / (k.fx * k.fy).sqrt() as f32;
    let xs: Vec<f32> = (0..w).map(|x| ((x as f64 - k.cx) / k.fx) as f32).collect();
    // What the shading needs of each triangle, packed (and its light, which depends only on
    // the normal), so the pixel loop reads 32 bytes per triangle instead of the whole set-up.
    let shade: Vec<TriShade> = setup
        .tris
        .iter()
        .map(|t| TriShade {
            normal: t.normal,
            light: light.irradiance(&t.normal),
            face: t.face,
        })
        .collect();
    let bins = Bins::new(&setup, BAND, h);
    img.data
        .par_chunks_mut(BAND * w * ch)
        .zip(depth.par_chunks_mut(BAND * w))
        .enumerate()
        .for_each_init(
            || Scratch::new(w),
            |s, (b, (pix, dep))| {
                let row0 = b * BAND;
                let rows = dep.len() / w;
                let (iz, id) = (&mut s.iz[..rows * w], &mut s.id[..rows * w]);
                iz.fill(0.0);
                id.fill(u32::MAX);
                raster_tris(&setup, bins.band(b), row0, w, iz, id);
                for y in 0..rows {
                    let yn = (((row0 + y) as f64 - k.cy) / k.fy) as f32;
                    let span = y * w..(y + 1) * w;
                    let dep = &mut dep[span.clone()];
                    geometry_row(&mut s.geo, &xs, yn, inv_f, &s.iz[span.clone()], dep);
                    let g = &mut s.geo;
                    // The ray (xn, yn, 1) in world axes is c0 xn + c12.
                    let c12: [f32; 3] = std::array::from_fn(|j| r[j][1] * yn + r[j][2]);
                    for (x, (&xn, &id)) in xs.iter().zip(&s.id[span]).enumerate() {
                        let dw: [f32; 3] = std::array::from_fn(|j| r[j][0] * xn + c12[j]);
                        let il = g.inv_len[x];
                        let c = if id == u32::MAX {
                            // No haze in front of the sky: below the horizon it is the haze.
                            g.dist[x] = 0.0;
                            light.sky(&[dw[0] * il, dw[1] * il, dw[2] * il], inv_f)
                        } else {
                            let t = &shade[id as usize];
                            let z = dep[x];
                            let p = [z * dw[0], z * dw[1], z * dw[2]];
                            let n = &t.normal;
                            let cos = (n[0] * dw[0] + n[1] * dw[1] + n[2] * dw[2]).abs() * il;
                            let cos = cos.max(0.02);
                            let fp = Fp {
                                m: g.fp[x],
                                inv: g.fp_inv[x],
                            };
                            // Along the surface's slant the footprint stretches by 1 / cos.
                            let fpl = Fp {
                                m: fp.m / cos,
                                inv: fp.inv * cos,
                            };
                            let a = world.albedo(t.face, &p, &cam.t, fp, fpl);
                            std::array::from_fn(|c| a[c] * t.light[c])
                        };
                        for (plane, v) in s.rgb.iter_mut().zip(c) {
                            plane[x] = v;
                        }
                    }
                    let out = &mut pix[y * w * ch..(y + 1) * w * ch];
                    light.finish_row::<GREY>(&mut s.rgb, &mut g.dist, &mut s.tone, out);
                }
            },
        );
    (img, depth)
}
