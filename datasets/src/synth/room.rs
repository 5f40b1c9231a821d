//! The drone world: a textured box room (EuRoC's machine hall in miniature) with crates,
//! cabinets and pillars, none of them within `ROOM_CLEARANCE` of the flight path.

use super::drive::ROOM_HALF;
use super::light::Lighting;
use super::mesh::{Geometry, Material};
use super::noise::{band, hash2, periodic_band, tnoise, unit, Fp};
use super::raster::Setup;
use super::render::Shader;
use super::street::setup_objects;
use tensor::dropout::SplitMix64;
use vio_data::camera::Pinhole;
use vio_data::pose::Pose;

/// No object comes closer than this (3D, metres) to any camera position of the flight.
pub const ROOM_CLEARANCE: f64 = 0.8;

/// A room scene.
pub struct RoomScene {
    geo: Geometry,
    light: Lighting,
    seed: u32,
}

/// Distance from `p` to the axis-aligned box `lo..hi`.
fn box_dist(p: &[f64; 3], lo: &[f64; 3], hi: &[f64; 3]) -> f64 {
    let d: [f64; 3] = std::array::from_fn(|i| (lo[i] - p[i]).max(p[i] - hi[i]).max(0.0));
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

impl RoomScene {
    /// Builds the room for the flight `poses` (camera to world, world y down, floor at y = 0).
    pub fn build(poses: &[Pose], seed: u64) -> RoomScene {
        let mut geo = Geometry::default();
        let [hx, hy, hz] = ROOM_HALF;
        let mut b = geo.begin();
        b.upright_box(
            [-hx, -hz],
            [1.0, 0.0],
            2.0 * hx,
            [0.0, 1.0],
            2.0 * hz,
            0.0,
            0.0,
            2.0 * hy,
            Material::Wall(0),
            None,
            true,
            0,
        );
        b.quad(
            [
                [-hx, 0.0, -hz],
                [-hx, 0.0, hz],
                [hx, 0.0, hz],
                [hx, 0.0, -hz],
            ],
            Material::Floor,
            0,
        );
        let top = -2.0 * hy;
        b.quad(
            [
                [-hx, top, -hz],
                [hx, top, -hz],
                [hx, top, hz],
                [-hx, top, hz],
            ],
            Material::Ceiling,
            0,
        );
        b.done(vec![[-hx, -hz], [hx, -hz], [hx, hz], [-hx, hz]]);
        // Each wall gets its own style.
        for (i, f) in geo.faces.iter_mut().take(4).enumerate() {
            f.mat = Material::Wall(((seed as usize + i) % 4) as u8);
            f.tag = i as u32 + 1;
        }
        let mut rng = SplitMix64(seed.wrapping_mul(0x51af_d7ed_558c_cd1d).wrapping_add(7));
        let mut placed: Vec<([f64; 3], [f64; 3])> = Vec::new();
        let mut tries = 0;
        while placed.len() < 14 && tries < 400 {
            tries += 1;
            let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform() as f64;
            let pillar = u(0.0, 1.0) < 0.2;
            let (sx, sz) = if pillar {
                (0.5, 0.5)
            } else {
                (u(0.5, 2.0), u(0.5, 2.0))
            };
            let h = if pillar { 2.0 * hy } else { u(0.4, 1.8) };
            let x = u(-hx + 0.1, hx - 0.1 - sx);
            let z = u(-hz + 0.1, hz - 0.1 - sz);
            let (lo, hi) = ([x, -h, z], [x + sx, 0.0, z + sz]);
            let ok = poses
                .iter()
                .all(|p| box_dist(&p.t, &lo, &hi) >= ROOM_CLEARANCE)
                && placed
                    .iter()
                    .all(|(l, h)| (0..3).any(|i| hi[i] < l[i] - 0.05 || lo[i] > h[i] + 0.05));
            if !ok {
                continue;
            }
            let style = (rng.uniform() * 4.0) as u8;
            let tag = geo.objects.len() as u32 + 10;
            let mut b = geo.begin();
            let roof = if pillar {
                None
            } else {
                Some(Material::Crate(style))
            };
            let mat = if pillar {
                Material::Crate(4)
            } else {
                Material::Crate(style)
            };
            b.upright_box(
                [x, z],
                [1.0, 0.0],
                sx,
                [0.0, 1.0],
                sz,
                0.0,
                0.0,
                h,
                mat,
                roof,
                false,
                tag,
            );
            b.done(vec![[x, z], [x + sx, z], [x + sx, z + sz], [x, z + sz]]);
            placed.push((lo, hi));
        }
        RoomScene {
            geo,
            light: Lighting::indoor(seed),
            seed: seed as u32 ^ 0x5eed,
        }
    }

    /// Every triangle of the room and its objects, world coordinates; the first object is
    /// the room's shell.
    pub fn object_triangles(&self) -> Vec<[[f64; 3]; 3]> {
        self.geo.triangles()
    }

    /// The objects' boxes `(min, max)` (the shell excluded).
    pub fn boxes(&self) -> Vec<([f64; 3], [f64; 3])> {
        self.geo.objects[1..]
            .iter()
            .map(|o| {
                let vs = &self.geo.verts[o.verts.clone()];
                let lo =
                    std::array::from_fn(|i| vs.iter().map(|p| p[i]).fold(f64::INFINITY, f64::min));
                let hi = std::array::from_fn(|i| {
                    vs.iter().map(|p| p[i]).fold(f64::NEG_INFINITY, f64::max)
                });
                (lo, hi)
            })
            .collect()
    }

    fn wall(&self, style: u8, u: f32, v: f32, tag: u32, fp: Fp) -> f32 {
        let sd = self.seed ^ tag.wrapping_mul(0x27d4_eb2d);
        match style {
            0 => {
                // Concrete blocks 0.4 x 0.2 m, staggered.
                let row = (v / 0.2).floor();
                let off = if (row as i32) & 1 == 1 { 0.2 } else { 0.0 };
                let tone =
                    0.8 + 0.25 * unit(hash2(((u + off) / 0.4).floor() as i32, row as i32, sd));
                let tone = tone + (0.925 - tone) * (1.0 - super::noise::lod(0.3, fp));
                let mortar = periodic_band(v, 0.2, 0.0, 0.015, fp).max(periodic_band(
                    u + off,
                    0.4,
                    0.0,
                    0.015,
                    fp,
                ));
                0.55 * tone * (1.0 - 0.45 * mortar) * (1.0 + 0.15 * tnoise(u, v, 3.0, fp, sd))
            }
            1 => {
                // Painted wall with posters and markers on a coarse grid.
                let base = 0.6 * (1.0 + 0.06 * tnoise(u, v, 1.0, fp, sd));
                let (cu, cv) = ((u / 1.7).floor(), (v / 1.3).floor());
                let h = hash2(cu as i32, cv as i32, sd);
                if unit(h) < 0.45 {
                    let (lu, lv) = (u - cu * 1.7, v - cv * 1.3);
                    let cov = band(lu, 0.2, 1.4, fp) * band(lv, 0.15, 1.1, fp);
                    let inner = 0.15 + 0.7 * (0.5 + 1.6 * tnoise(lu, lv, 1.5, fp, h));
                    base + (inner - base) * cov
                } else {
                    base
                }
            }
            2 => {
                // Corrugated metal: vertical ribs, panels every 1.2 m.
                let rib = periodic_band(u, 0.15, 0.0, 0.06, fp);
                let seam = periodic_band(u, 1.2, 0.0, 0.02, fp);
                0.45 * (1.0 - 0.25 * rib)
                    * (1.0 - 0.5 * seam)
                    * (1.0 + 0.2 * tnoise(u, v, 0.7, fp, sd))
            }
            _ => {
                // A band of checkerboard targets at eye height over a plain wall.
                let base = 0.5 * (1.0 + 0.1 * tnoise(u, v, 2.0, fp, sd));
                let cov = band(v, 1.2, 2.8, fp) * periodic_band(u, 2.4, 0.2, 2.0, fp);
                let cu = (u / 0.2).floor() as i32;
                let cv = (v / 0.2).floor() as i32;
                let chk = if (cu + cv) & 1 == 0 { 0.9 } else { 0.08 };
                let chk = chk + (0.49 - chk) * (1.0 - super::noise::lod(0.2, fp));
                base + (chk - base) * cov
            }
        }
    }
}

impl Shader for RoomScene {
    fn setup(&self, cam: &Pose, k: &Pinhole, out: &mut Setup) {
        setup_objects(&self.geo, cam, k, 100.0, out);
    }

    fn albedo(&self, face: u32, p: &[f32; 3], cam: &[f64; 3], _fp: Fp, fp_long: Fp) -> [f32; 3] {
        let f = &self.geo.faces[face as usize];
        let rel: [f32; 3] = std::array::from_fn(|i| (cam[i] - f.origin[i]) as f32 + p[i]);
        let u = rel[0] * f.u[0] + rel[1] * f.u[1] + rel[2] * f.u[2];
        let v = rel[0] * f.v[0] + rel[1] * f.v[1] + rel[2] * f.v[2];
        // The room filters by the slanted footprint alone, its reciprocal taken afresh.
        let fp = Fp::new(fp_long.m);
        let sd = self.seed ^ f.tag;
        let g = match f.mat {
            Material::Wall(s) => self.wall(s, u, v, f.tag, fp),
            Material::Floor => {
                let tile =
                    periodic_band(u, 1.0, 0.0, 0.02, fp).max(periodic_band(v, 1.0, 0.0, 0.02, fp));
                let stain = tnoise(u, v, 0.6, fp, sd);
                let tape =
                    band((u - 4.0).abs(), 0.0, 0.05, fp).max(band((v - 3.0).abs(), 0.0, 0.05, fp));
                let c = 0.4 * (1.0 + 0.5 * stain) * (1.0 - 0.35 * tile);
                c + (0.85 - c) * tape
            }
            Material::Ceiling => {
                let panel =
                    periodic_band(u, 1.2, 0.0, 0.04, fp).max(periodic_band(v, 1.2, 0.0, 0.04, fp));
                let lamp =
                    periodic_band(u, 3.6, 1.2, 2.4, fp) * periodic_band(v, 2.4, 1.0, 1.4, fp);
                let c = 0.5 * (1.0 - 0.4 * panel);
                c + (3.0 - c) * lamp
            }
            Material::Crate(s) => {
                let n = tnoise(u, v, 2.0, fp, sd);
                match s {
                    0 => {
                        // Wooden planks.
                        let plank = periodic_band(v, 0.15, 0.0, 0.01, fp);
                        0.45 * (1.0 + 0.5 * tnoise(u * 0.0625, v, 8.0, fp, sd))
                            * (1.0 - 0.5 * plank)
                    }
                    1 => {
                        0.5 * (1.0 + 0.3 * n)
                            * (1.0 - 0.6 * band(u, 0.1, 0.2, fp) * band(v, 0.1, 0.35, fp))
                    }
                    2 => 0.3 * (1.0 + 0.3 * n) + 0.5 * periodic_band(u + v, 0.5, 0.0, 0.2, fp),
                    3 => 0.7 * (1.0 + 0.2 * n),
                    _ => 0.6 * (1.0 + 0.2 * n) * (1.0 - 0.5 * band(v, 0.9, 1.1, fp)),
                }
            }
            _ => 0.5,
        };
        let tint = 1.0 + 0.02 * ((sd & 7) as f32 - 3.5);
        [g * tint, g, g / tint]
    }

    fn light(&self) -> &Lighting {
        &self.light
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_distance_by_hand() {
        let (lo, hi) = ([0.0; 3], [1.0, 2.0, 3.0]);
        assert_eq!(box_dist(&[0.5, 1.0, 1.0], &lo, &hi), 0.0);
        assert!((box_dist(&[4.0, 6.0, 3.0], &lo, &hi) - 5.0).abs() < 1e-12);
    }
}
