//! One frame: gather the world's triangles near the camera, rasterise them band by band
//! (rayon over bands of rows), then shade each pixel from its world position (deferred, so
//! each pixel's texture is computed once).

use super::camera::Intrinsics;
use super::light::Lighting;
use super::raster::{raster_band, Setup};
use crate::geometry::Pose;
use crate::image::Image;
use rayon::prelude::*;

/// A world that can be drawn: its triangles for a camera, and the albedo of a surface point.
pub trait Shader: Sync {
    /// Adds the triangles that may be visible from `cam` (camera to world).
    fn setup(&self, cam: &Pose, k: &Intrinsics, out: &mut Setup);
    /// The albedo at the world point `cam + p` on `face` (`p` is the offset from the camera,
    /// world axes); `fp` is the pixel's footprint in metres across the view ray and `fp_long`
    /// along the surface's slant.
    fn albedo(&self, face: u32, p: &[f32; 3], cam: &[f64; 3], fp: f32, fp_long: f32) -> [f32; 3];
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
pub fn render(world: &dyn Shader, cam: &Pose, k: &Intrinsics, grey: bool) -> (Image, Vec<f32>) {
    // One copy of the pixel loop per output format, so it has no per-pixel branch on it.
    if grey {
        render_as::<true>(world, cam, k)
    } else {
        render_as::<false>(world, cam, k)
    }
}

fn render_as<const GREY: bool>(
    world: &dyn Shader,
    cam: &Pose,
    k: &Intrinsics,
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
    img.data
        .par_chunks_mut(BAND * w * ch)
        .zip(depth.par_chunks_mut(BAND * w))
        .enumerate()
        .for_each(|(b, (pix, dep))| {
            let row0 = b * BAND;
            let rows = dep.len() / w;
            let mut iz = vec![0.0f32; rows * w];
            let mut id = vec![u32::MAX; rows * w];
            raster_band(&setup, row0, w, &mut iz, &mut id);
            for y in 0..rows {
                let yn = (((row0 + y) as f64 - k.cy) / k.fy) as f32;
                // The ray (xn, yn, 1) in world axes is c0 xn + c12.
                let c12: [f32; 3] = std::array::from_fn(|j| r[j][1] * yn + r[j][2]);
                for (x, &xn) in xs.iter().enumerate() {
                    let i = y * w + x;
                    let dw: [f32; 3] = std::array::from_fn(|j| r[j][0] * xn + c12[j]);
                    let len = (xn * xn + yn * yn + 1.0).sqrt();
                    let rgb = if id[i] == u32::MAX {
                        let il = 1.0 / len;
                        light.sky(&[dw[0] * il, dw[1] * il, dw[2] * il], inv_f)
                    } else {
                        let t = &shade[id[i] as usize];
                        let z = 1.0 / iz[i];
                        dep[i] = z;
                        let p = [z * dw[0], z * dw[1], z * dw[2]];
                        let n = &t.normal;
                        let dist = z * len;
                        let cos = (n[0] * dw[0] + n[1] * dw[1] + n[2] * dw[2]).abs() / len;
                        let fp = dist * inv_f;
                        let a = world.albedo(t.face, &p, &cam.t, fp, fp / cos.max(0.02));
                        light.fog(std::array::from_fn(|c| a[c] * t.light[c]), dist)
                    };
                    let c = light.to_u8(rgb);
                    if GREY {
                        pix[i] = ((c[0] as u32 * 77 + c[1] as u32 * 150 + c[2] as u32 * 29 + 128)
                            >> 8) as u8;
                    } else {
                        pix[3 * i..3 * i + 3].copy_from_slice(&c);
                    }
                }
            }
        });
    (img, depth)
}
