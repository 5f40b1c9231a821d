//! The street world: one scene per sequence, built once from the whole trajectory and a seed.
//!
//! The road follows the trajectory: the ground lies `CAMERA_HEIGHT` below the camera along the
//! trajectory's smoothed local down, the road's centreline runs `LANE_OFFSET` to the car's left
//! (the car keeps to the right lane, so a drive the other way along the same street shares the
//! centreline), and the ground everywhere takes its height from a blend of the nearby road
//! heights. What the ground looks like (asphalt, lane marks, gutter, kerb, sidewalk, verge)
//! depends on the distance to the nearest centreline segment, found through a 0.5 m lookup map.
//! Buildings, street lamps and trees stand along the road, each placed only where it keeps
//! `ROAD_CLEARANCE` from every centreline sample, `TRAJECTORY_CLEARANCE` from every camera
//! position, and clear of every object already placed, so revisits see the same scene.

use super::light::Lighting;
use super::mesh::{dist_to_polygon, polygons_overlap, Geometry, Material};
use super::noise::{band, hash2, mix, periodic_band, scale, tnoise, unit, Fp};
use super::raster::Setup;
use super::render::Shader;
use crate::error::{DataError, Result};
use std::collections::HashMap;
use tensor::dropout::SplitMix64;
use vio_data::camera::Pinhole;
use vio_data::pose::Pose;

/// The camera's height above the road, metres (KITTI's colour camera).
pub const CAMERA_HEIGHT: f64 = 1.65;
/// How far right of the road's centreline the car drives, metres.
pub const LANE_OFFSET: f64 = 1.75;
/// Half the width of the road surface (two 3.5 m lanes and a gutter), metres.
pub const ROAD_HALF_WIDTH: f64 = 4.1;
/// No object comes closer than this (horizontally) to any centreline sample: the road's
/// half-width plus a 0.9 m margin.
pub const ROAD_CLEARANCE: f64 = 5.0;
/// No object comes closer than this (horizontally) to any camera position.
pub const TRAJECTORY_CLEARANCE: f64 = 3.0;
/// Face number of the ground's triangles.
pub const GROUND_FACE: u32 = u32::MAX - 1;

/// The largest trajectory extent (metres along world x or z) a scene is built for: the
/// ground grid grows with its square.
pub const MAX_EXTENT: f64 = 10_000.0;
/// Objects and ground are drawn out to this distance; haze hides the cut.
const VIEW: f64 = 200.0;
/// Ground mesh spacing, metres.
const HSTEP: f64 = 6.0;
/// Road lookup map: cell size, cells per tile side, and how far from the centreline it reaches.
const MAP_CELL: f64 = 0.5;
const MAP_TILE: usize = 32;
const MAP_REACH: f64 = 14.0;
/// Centreline samples per metre, and the straight road added before the start and after the end.
const EXTEND: usize = 80;

/// Points in the horizontal plane, bucketed for radius queries.
struct PointGrid {
    cell: f64,
    map: HashMap<(i32, i32), Vec<u32>>,
}

impl PointGrid {
    fn new(pts: impl Iterator<Item = [f64; 2]>, cell: f64) -> PointGrid {
        let mut map: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
        for (i, p) in pts.enumerate() {
            map.entry(((p[0] / cell).floor() as i32, (p[1] / cell).floor() as i32))
                .or_default()
                .push(i as u32);
        }
        PointGrid { cell, map }
    }

    /// Calls `f` with every point index in the cells touching the disc of radius `r` at `p`.
    fn near(&self, p: [f64; 2], r: f64, mut f: impl FnMut(u32)) {
        let c = |x: f64| (x / self.cell).floor() as i32;
        for i in c(p[0] - r)..=c(p[0] + r) {
            for j in c(p[1] - r)..=c(p[1] + r) {
                if let Some(v) = self.map.get(&(i, j)) {
                    v.iter().for_each(|&k| f(k));
                }
            }
        }
    }
}

/// Ground height (world y, down) on a regular grid, bilinear in between.
struct HeightGrid {
    x0: f64,
    z0: f64,
    nx: usize,
    nz: usize,
    h: Vec<f64>,
}

impl HeightGrid {
    fn node(&self, i: usize, j: usize) -> [f64; 3] {
        [
            self.x0 + i as f64 * HSTEP,
            self.h[j * self.nx + i],
            self.z0 + j as f64 * HSTEP,
        ]
    }

    fn at(&self, x: f64, z: f64) -> f64 {
        let fx = ((x - self.x0) / HSTEP).clamp(0.0, (self.nx - 1) as f64 - 1e-9);
        let fz = ((z - self.z0) / HSTEP).clamp(0.0, (self.nz - 1) as f64 - 1e-9);
        let (i, j) = (fx as usize, fz as usize);
        let (tx, tz) = (fx - i as f64, fz - j as f64);
        let h = |a: usize, b: usize| self.h[b * self.nx + a];
        let top = h(i, j) + (h(i + 1, j) - h(i, j)) * tx;
        let bot = h(i, j + 1) + (h(i + 1, j + 1) - h(i, j + 1)) * tx;
        top + (bot - top) * tz
    }
}

/// For each 0.5 m cell near the road, the nearest centreline segment.
struct RoadMap {
    x0: f64,
    z0: f64,
    tx: usize,
    tz: usize,
    tiles: Vec<u32>,
    cells: Vec<u32>,
}

const NONE: u32 = u32::MAX;

fn seg_dist(p: [f64; 2], a: &[f64; 3], b: &[f64; 3]) -> (f64, f64) {
    let e = [b[0] - a[0], b[2] - a[2]];
    let w = [p[0] - a[0], p[1] - a[2]];
    let l2 = e[0] * e[0] + e[1] * e[1];
    let t = if l2 > 0.0 {
        ((w[0] * e[0] + w[1] * e[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = ((w[0] - t * e[0]).powi(2) + (w[1] - t * e[1]).powi(2)).sqrt();
    (d, t * l2.sqrt())
}

impl RoadMap {
    fn build(c: &[[f64; 3]]) -> RoadMap {
        let span = MAP_TILE as f64 * MAP_CELL;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in c {
            lo = [lo[0].min(p[0]), lo[1].min(p[2])];
            hi = [hi[0].max(p[0]), hi[1].max(p[2])];
        }
        let x0 = lo[0] - MAP_REACH - span;
        let z0 = lo[1] - MAP_REACH - span;
        let tx = ((hi[0] - x0 + MAP_REACH) / span).ceil() as usize + 2;
        let tz = ((hi[1] - z0 + MAP_REACH) / span).ceil() as usize + 2;
        let mut m = RoadMap {
            x0,
            z0,
            tx,
            tz,
            tiles: vec![NONE; tx * tz],
            cells: Vec::new(),
        };
        let mut best: Vec<f32> = Vec::new();
        let n = MAP_TILE * MAP_TILE;
        for k in 0..c.len().saturating_sub(1) {
            let (a, b) = (&c[k], &c[k + 1]);
            let ci = |x: f64, o: f64| ((x - o) / MAP_CELL).floor() as i64;
            let (i0, i1) = (
                ci(a[0].min(b[0]) - MAP_REACH, x0),
                ci(a[0].max(b[0]) + MAP_REACH, x0),
            );
            let (j0, j1) = (
                ci(a[2].min(b[2]) - MAP_REACH, z0),
                ci(a[2].max(b[2]) + MAP_REACH, z0),
            );
            for j in j0.max(0)..=j1 {
                for i in i0.max(0)..=i1 {
                    let p = [
                        x0 + (i as f64 + 0.5) * MAP_CELL,
                        z0 + (j as f64 + 0.5) * MAP_CELL,
                    ];
                    let d = seg_dist(p, a, b).0;
                    if d >= MAP_REACH {
                        continue;
                    }
                    let (ti, tj) = (i as usize / MAP_TILE, j as usize / MAP_TILE);
                    if ti >= tx || tj >= tz {
                        continue;
                    }
                    let slot = &mut m.tiles[tj * tx + ti];
                    if *slot == NONE {
                        *slot = (m.cells.len() / n) as u32;
                        m.cells.extend(std::iter::repeat_n(NONE, n));
                        best.extend(std::iter::repeat_n(f32::INFINITY, n));
                    }
                    let idx = *slot as usize * n
                        + (j as usize % MAP_TILE) * MAP_TILE
                        + i as usize % MAP_TILE;
                    if (d as f32) < best[idx] {
                        best[idx] = d as f32;
                        m.cells[idx] = k as u32;
                    }
                }
            }
        }
        m
    }

    #[inline]
    fn segment(&self, x: f64, z: f64) -> u32 {
        let fi = (x - self.x0) / MAP_CELL;
        let fj = (z - self.z0) / MAP_CELL;
        if fi < 0.0 || fj < 0.0 {
            return NONE;
        }
        // Via i64: a float to u64 conversion is slow without AVX-512; saturation to i64::MAX
        // still lands outside the map.
        let (i, j) = (fi as i64 as usize, fj as i64 as usize);
        let (ti, tj) = (i / MAP_TILE, j / MAP_TILE);
        if ti >= self.tx || tj >= self.tz {
            return NONE;
        }
        let t = self.tiles[tj * self.tx + ti];
        if t == NONE {
            return NONE;
        }
        self.cells[t as usize * MAP_TILE * MAP_TILE + (j % MAP_TILE) * MAP_TILE + i % MAP_TILE]
    }
}

/// How one building's walls look.
#[derive(Clone, Copy, Debug)]
struct FacadeStyle {
    /// 0 plaster, 1 brick, 2 concrete panels, 3 glass curtain wall, 4 horizontal siding.
    kind: u8,
    wall: [f32; 3],
    trim: [f32; 3],
    frame: [f32; 3],
    glass: [f32; 3],
    floor_h: f32,
    bay: f32,
    win_w: f32,
    win_h: f32,
    sill: f32,
    shop: bool,
}

fn style(rng: &mut SplitMix64) -> FacadeStyle {
    let mut u = |a: f32, b: f32| a + (b - a) * rng.uniform();
    let kind = (u(0.0, 5.0) as u8).min(4);
    let palette: [[f32; 3]; 8] = [
        [0.62, 0.55, 0.45],
        [0.70, 0.66, 0.58],
        [0.52, 0.30, 0.22],
        [0.45, 0.47, 0.50],
        [0.75, 0.72, 0.62],
        [0.58, 0.48, 0.36],
        [0.35, 0.38, 0.36],
        [0.66, 0.60, 0.62],
    ];
    let base = palette[(u(0.0, 8.0) as usize).min(7)];
    let wall = match kind {
        1 => [
            0.45 + u(-0.08, 0.1),
            0.22 + u(-0.05, 0.08),
            0.15 + u(-0.03, 0.05),
        ],
        3 => [0.12, 0.16, 0.2],
        _ => {
            let k = u(0.75, 1.15);
            [base[0] * k, base[1] * k, base[2] * k]
        }
    };
    let t = u(0.0, 1.0);
    FacadeStyle {
        kind,
        wall,
        trim: if t < 0.5 {
            [0.8, 0.78, 0.72]
        } else {
            scale(wall, 0.7)
        },
        frame: if u(0.0, 1.0) < 0.6 {
            [0.85, 0.85, 0.82]
        } else {
            [0.2, 0.18, 0.16]
        },
        glass: [0.05 + u(0.0, 0.05), 0.07 + u(0.0, 0.05), 0.1 + u(0.0, 0.06)],
        floor_h: u(2.8, 3.5),
        bay: u(2.2, 3.8),
        win_w: u(0.9, 1.6),
        win_h: u(1.2, 1.8),
        sill: u(0.7, 1.0),
        shop: u(0.0, 1.0) < 0.35,
    }
}

/// Per-scene ground colours.
#[derive(Clone, Copy, Debug)]
struct Palette {
    asphalt: f32,
    paving: [f32; 3],
    grass: [f32; 3],
    dirt: [f32; 3],
    paint: f32,
}

/// A street scene: geometry, road map, ground heights and light.
pub struct StreetScene {
    geo: Geometry,
    centre: Vec<[f64; 3]>,
    /// Per centreline segment: start x, z, unit direction x, z, length, arc length at start.
    segs: Vec<[f32; 6]>,
    height: HeightGrid,
    map: RoadMap,
    styles: Vec<FacadeStyle>,
    pal: Palette,
    light: Lighting,
    seed: u32,
}

fn norm2(v: [f64; 2]) -> f64 {
    (v[0] * v[0] + v[1] * v[1]).sqrt()
}

/// Ground points under the trajectory, resampled every metre, with unit horizontal tangents.
fn ground_path(poses: &[Pose]) -> (Vec<[f64; 3]>, Vec<[f64; 2]>) {
    let n = poses.len();
    // Smoothed local down: the camera's y axis averaged over +-10 frames (about 1 s).
    let g: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(10), (i + 10).min(n - 1));
            let mut d = [0.0; 3];
            for p in &poses[a..=b] {
                for (dk, row) in d.iter_mut().zip(&p.r) {
                    *dk += row[1];
                }
            }
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
            std::array::from_fn(|k| poses[i].t[k] + CAMERA_HEIGHT * d[k] / l)
        })
        .collect();
    let mut pts = vec![g[0]];
    let mut carry = 0.0;
    for w in g.windows(2) {
        let d = [w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let mut s = 1.0 - carry;
        while s <= len {
            let t = s / len;
            pts.push(std::array::from_fn(|k| w[0][k] + d[k] * t));
            s += 1.0;
        }
        carry = len - (s - 1.0);
    }
    let fwd0 = {
        let f = [poses[0].r[0][2], poses[0].r[2][2]];
        let l = norm2(f);
        if l > 1e-9 {
            [f[0] / l, f[1] / l]
        } else {
            [0.0, 1.0]
        }
    };
    let m = pts.len();
    let mut tan = Vec::with_capacity(m);
    let mut last = fwd0;
    for k in 0..m {
        let (a, b) = (&pts[k.saturating_sub(2)], &pts[(k + 2).min(m - 1)]);
        let d = [b[0] - a[0], b[2] - a[2]];
        let l = norm2(d);
        if l > 0.5 {
            last = [d[0] / l, d[1] / l];
        }
        tan.push(last);
    }
    if m == 1 {
        tan[0] = fwd0;
    }
    // Straight road before the start and after the end.
    let (p0, t0) = (pts[0], tan[0]);
    let (p1, t1) = (pts[m - 1], tan[m - 1]);
    let mut all: Vec<[f64; 3]> = (1..=EXTEND)
        .rev()
        .map(|s| [p0[0] - t0[0] * s as f64, p0[1], p0[2] - t0[1] * s as f64])
        .collect();
    let mut tans = vec![t0; EXTEND];
    all.extend_from_slice(&pts);
    tans.extend_from_slice(&tan);
    all.extend((1..=EXTEND).map(|s| [p1[0] + t1[0] * s as f64, p1[1], p1[2] + t1[1] * s as f64]));
    tans.extend(std::iter::repeat_n(t1, EXTEND));
    (all, tans)
}

fn height_grid(c: &[[f64; 3]]) -> HeightGrid {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in c {
        lo = [lo[0].min(p[0]), lo[1].min(p[2])];
        hi = [hi[0].max(p[0]), hi[1].max(p[2])];
    }
    let m = VIEW + 2.0 * HSTEP;
    let (x0, z0) = (lo[0] - m, lo[1] - m);
    let nx = ((hi[0] + m - x0) / HSTEP).ceil() as usize + 1;
    let nz = ((hi[1] + m - z0) / HSTEP).ceil() as usize + 1;
    const R: f64 = 20.0;
    const SIGMA2: f64 = 2.0 * 6.0 * 6.0;
    let grid = PointGrid::new(c.iter().map(|p| [p[0], p[2]]), R);
    let coarse: Vec<&[f64; 3]> = c.iter().step_by(8).collect();
    let mut h = Vec::with_capacity(nx * nz);
    let mut near: Vec<(f64, f64)> = Vec::new();
    for j in 0..nz {
        for i in 0..nx {
            let p = [x0 + i as f64 * HSTEP, z0 + j as f64 * HSTEP];
            near.clear();
            grid.near(p, R, |k| {
                let q = &c[k as usize];
                let d2 = (q[0] - p[0]).powi(2) + (q[2] - p[1]).powi(2);
                if d2 < R * R {
                    near.push((d2, q[1]));
                }
            });
            let v = if near.is_empty() {
                coarse
                    .iter()
                    .map(|q| ((q[0] - p[0]).powi(2) + (q[2] - p[1]).powi(2), q[1]))
                    .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a })
                    .1
            } else {
                // Gaussian blend, relative to the nearest sample so far nodes keep weight.
                let dmin = near.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
                let (mut sw, mut sh) = (0.0, 0.0);
                for &(d2, y) in &near {
                    let w = (-(d2 - dmin) / SIGMA2).exp();
                    sw += w;
                    sh += w * y;
                }
                sh / sw
            };
            h.push(v);
        }
    }
    HeightGrid { x0, z0, nx, nz, h }
}

/// Places objects where they keep clear of the road, the trajectory and each other.
struct Placer<'a> {
    geo: Geometry,
    centre: &'a [[f64; 3]],
    cgrid: PointGrid,
    cams: Vec<[f64; 2]>,
    tgrid: PointGrid,
    ids: Vec<u32>,
}

impl Placer<'_> {
    fn clear(&mut self, fp: &[[f64; 2]]) -> bool {
        let n = fp.len() as f64;
        let c = [
            fp.iter().map(|p| p[0]).sum::<f64>() / n,
            fp.iter().map(|p| p[1]).sum::<f64>() / n,
        ];
        let rad = fp
            .iter()
            .map(|p| norm2([p[0] - c[0], p[1] - c[1]]))
            .fold(0.0, f64::max);
        let mut ok = true;
        // A small extra margin covers the road between two centreline samples.
        let need = ROAD_CLEARANCE + 0.1;
        let centre = self.centre;
        self.cgrid.near(c, rad + need, |k| {
            let q = &centre[k as usize];
            ok &= dist_to_polygon([q[0], q[2]], fp) >= need;
        });
        if !ok {
            return false;
        }
        let cams = &self.cams;
        self.tgrid.near(c, rad + TRAJECTORY_CLEARANCE + 0.1, |k| {
            ok &= dist_to_polygon(cams[k as usize], fp) >= TRAJECTORY_CLEARANCE + 0.1;
        });
        if !ok {
            return false;
        }
        self.geo.near(c[0], c[1], rad + 1.0, &mut self.ids);
        !self
            .ids
            .iter()
            .any(|&id| polygons_overlap(&self.geo.objects[id as usize].footprint, fp, 0.3))
    }
}

/// A regular octagon of circumradius `r` (containing the circle of radius `r cos(pi/8)`).
fn octagon(x: f64, z: f64, r: f64) -> Vec<[f64; 2]> {
    (0..8)
        .map(|k| {
            let a = std::f64::consts::TAU * (k as f64 + 0.5) / 8.0;
            [x + r * a.cos(), z + r * a.sin()]
        })
        .collect()
}

impl StreetScene {
    /// Builds the scene for camera-to-world `poses` (world y down, as KITTI's first camera).
    pub fn build(poses: &[Pose], seed: u64) -> Result<StreetScene> {
        if poses.is_empty() {
            return Err(DataError::Invalid(
                "a street scene needs at least one pose".into(),
            ));
        }
        if poses.iter().any(|p| {
            p.t.iter()
                .chain(p.r.iter().flatten())
                .any(|v| !v.is_finite())
        }) {
            return Err(DataError::Invalid("a pose has a non-finite value".into()));
        }
        let (lo, hi) = poses.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), p| {
                (
                    [lo[0].min(p.t[0]), lo[1].min(p.t[2])],
                    [hi[0].max(p.t[0]), hi[1].max(p.t[2])],
                )
            },
        );
        if hi[0] - lo[0] > MAX_EXTENT || hi[1] - lo[1] > MAX_EXTENT {
            return Err(DataError::Invalid(format!(
                "the trajectory spans {:.0} x {:.0} m; a street scene covers at most {MAX_EXTENT} m",
                hi[0] - lo[0],
                hi[1] - lo[1]
            )));
        }
        let (ground, tan) = ground_path(poses);
        let centre: Vec<[f64; 3]> = ground
            .iter()
            .zip(&tan)
            .map(|(g, t)| [g[0] - LANE_OFFSET * t[1], g[1], g[2] + LANE_OFFSET * t[0]])
            .collect();
        let mut s = vec![0.0];
        for w in centre.windows(2) {
            s.push(
                s.last().copied().unwrap_or(0.0) + norm2([w[1][0] - w[0][0], w[1][2] - w[0][2]]),
            );
        }
        let segs = centre
            .windows(2)
            .zip(&s)
            .map(|(w, &s0)| {
                let e = [w[1][0] - w[0][0], w[1][2] - w[0][2]];
                let l = norm2(e);
                let u = if l > 1e-6 {
                    [e[0] / l, e[1] / l]
                } else {
                    [1.0, 0.0]
                };
                [
                    w[0][0] as f32,
                    w[0][2] as f32,
                    u[0] as f32,
                    u[1] as f32,
                    l as f32,
                    s0 as f32,
                ]
            })
            .collect();
        let height = height_grid(&centre);
        let map = RoadMap::build(&centre);
        let mut rng = SplitMix64(seed.wrapping_mul(0x2545_f491_4f6c_dd1d).wrapping_add(17));
        let pal = {
            let mut u = |a: f32, b: f32| a + (b - a) * rng.uniform();
            let warm = u(-0.04, 0.06);
            Palette {
                asphalt: u(0.06, 0.12),
                paving: [0.33 + warm, 0.31 + warm * 0.5, 0.28],
                grass: [0.10 + u(0.0, 0.08), 0.17 + u(0.0, 0.08), 0.06],
                dirt: [0.26, 0.21 + u(-0.03, 0.02), 0.15],
                paint: u(0.55, 0.75),
            }
        };
        let cams: Vec<[f64; 2]> = poses.iter().map(|p| [p.t[0], p.t[2]]).collect();
        let mut placer = Placer {
            geo: Geometry::default(),
            centre: &centre,
            cgrid: PointGrid::new(centre.iter().map(|p| [p[0], p[2]]), 16.0),
            tgrid: PointGrid::new(cams.iter().copied(), 16.0),
            cams: cams.clone(),
            ids: Vec::new(),
        };
        let mut styles = Vec::new();
        place_buildings(
            &mut placer,
            &centre,
            &s,
            &tan,
            &height,
            &mut styles,
            &mut rng,
        );
        place_street_furniture(&mut placer, &centre, &s, &tan, &height, &mut rng);
        let geo = placer.geo;
        Ok(StreetScene {
            geo,
            centre,
            segs,
            height,
            map,
            styles,
            pal,
            light: Lighting::outdoor(seed),
            seed: (seed as u32) ^ ((seed >> 32) as u32),
        })
    }

    /// Every triangle of every object (not the ground), world coordinates.
    pub fn object_triangles(&self) -> Vec<[[f64; 3]; 3]> {
        self.geo.triangles()
    }

    /// The number of objects (buildings, lamps, trees).
    pub fn object_count(&self) -> usize {
        self.geo.objects.len()
    }

    /// The road's centreline samples (world, at road height), one a metre.
    pub fn centreline(&self) -> &[[f64; 3]] {
        &self.centre
    }

    /// The ground's height (world y) at `(x, z)`.
    pub fn ground_height(&self, x: f64, z: f64) -> f64 {
        self.height.at(x, z)
    }

    /// Adds the ground's triangles near the camera to `out`.
    fn setup_ground(&self, cam: &Pose, k: &Pinhole, out: &mut Setup) {
        let rt = vio_data::pose::transpose(&cam.r);
        let hg = &self.height;
        let gi =
            |x: f64, o: f64, n: usize| (((x - o) / HSTEP).floor().max(0.0) as usize).min(n - 1);
        let (i0, i1) = (
            gi(cam.t[0] - VIEW, hg.x0, hg.nx),
            gi(cam.t[0] + VIEW, hg.x0, hg.nx) + 1,
        );
        let (j0, j1) = (
            gi(cam.t[2] - VIEW, hg.z0, hg.nz),
            gi(cam.t[2] + VIEW, hg.z0, hg.nz) + 1,
        );
        let (i1, j1) = (i1.min(hg.nx - 1), j1.min(hg.nz - 1));
        let w = i1 - i0 + 1;
        let mut vc = Vec::with_capacity(w * (j1 - j0 + 1));
        let mut vw = Vec::with_capacity(vc.capacity());
        for j in j0..=j1 {
            for i in i0..=i1 {
                let p = hg.node(i, j);
                vc.push(cam_point(&rt, &cam.t, &p));
                vw.push(p);
            }
        }
        let (wf, hf) = (k.width as f64, k.height as f64);
        let outside = |q: &[&[f64; 3]; 4]| {
            if q.iter().all(|p| p[2] < super::raster::NEAR) {
                return true;
            }
            if q.iter().any(|p| p[2] < super::raster::NEAR) {
                return false;
            }
            let u = q.map(|p| [k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy]);
            u.iter().all(|p| p[0] < -1.0)
                || u.iter().all(|p| p[0] > wf)
                || u.iter().all(|p| p[1] < -1.0)
                || u.iter().all(|p| p[1] > hf)
        };
        for j in 0..(j1 - j0) {
            for i in 0..(i1 - i0) {
                let idx = [
                    j * w + i,
                    j * w + i + 1,
                    (j + 1) * w + i + 1,
                    (j + 1) * w + i,
                ];
                let cq = idx.map(|n| &vc[n]);
                let mid = &vw[idx[0]];
                if (mid[0] + HSTEP * 0.5 - cam.t[0]).hypot(mid[2] + HSTEP * 0.5 - cam.t[2])
                    > VIEW + HSTEP
                    || outside(&cq)
                {
                    continue;
                }
                for tri in [[idx[0], idx[1], idx[2]], [idx[0], idx[2], idx[3]]] {
                    let [a, b, c] = tri.map(|n| vw[n]);
                    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                    // Normal cross(c - a, b - a), turned to face up (-y).
                    let mut n = [
                        e2[1] * e1[2] - e2[2] * e1[1],
                        e2[2] * e1[0] - e2[0] * e1[2],
                        e2[0] * e1[1] - e2[1] * e1[0],
                    ];
                    if n[1] > 0.0 {
                        n = [-n[0], -n[1], -n[2]];
                    }
                    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                    let n = [n[0] / l, n[1] / l, n[2] / l];
                    let nc: [f64; 3] = std::array::from_fn(|r| {
                        rt[r][0] * n[0] + rt[r][1] * n[1] + rt[r][2] * n[2]
                    });
                    let p = tri.map(|n| vc[n]);
                    out.add(
                        &p,
                        &nc,
                        [n[0] as f32, n[1] as f32, n[2] as f32],
                        GROUND_FACE,
                        k,
                    );
                }
            }
        }
    }

    // Inlined, as the facade and the whole albedo, into the renderer's pixel loop: a colour
    // returned through memory costs a store-forwarding stall when the caller reads it back.
    #[inline(always)]
    fn ground(&self, x: f32, z: f32, fp: Fp, fpl: Fp) -> [f32; 3] {
        let k = self.map.segment(x as f64, z as f64);
        if k != NONE {
            if let Some(c) = self.road(k, x, z, fp, fpl) {
                return c;
            }
        }
        // The verge. One texture lookup per pixel: coarse patches and fine grain from the
        // same octaves.
        let pal = &self.pal;
        let n = tnoise(x, z, 0.12, fpl, self.seed ^ 77);
        let m = (n * 2.5 + 0.3).clamp(0.0, 1.0);
        scale(mix(pal.grass, pal.dirt, m), 1.0 + 0.8 * n)
    }

    /// The road, gutter, kerb and sidewalk at `(x, z)` near centreline segment `k`; `None`
    /// beyond the sidewalk.
    #[inline(always)]
    fn road(&self, k: u32, x: f32, z: f32, fp: Fp, fpl: Fp) -> Option<[f32; 3]> {
        let sd = self.seed;
        let pal = &self.pal;
        let g = &self.segs[k as usize];
        let (wx, wz) = (x - g[0], z - g[1]);
        let t = wx * g[2] + wz * g[3];
        let (a, along) = if t < 0.0 {
            ((wx * wx + wz * wz).sqrt(), 0.0)
        } else if t > g[4] {
            let (ex, ez) = (wx - g[2] * g[4], wz - g[3] * g[4]);
            ((ex * ex + ez * ez).sqrt(), g[4])
        } else {
            ((wx * g[3] - wz * g[2]).abs(), t)
        };
        let s = g[5] + along;
        if a < 3.9 {
            let n = tnoise(x, z, 1.0, fpl, sd);
            // Darker wheel tracks in both lanes.
            let track = band((a - 1.75).abs(), 0.45, 1.15, fp) * 0.12;
            let mut v = pal.asphalt * (1.0 + 1.2 * n - track);
            let dash = band(a, -0.07, 0.07, fp) * periodic_band(s, 9.0, 0.0, 3.0, fpl);
            let edge = band(a, 3.35, 3.5, fp);
            let paint = (dash + edge).min(1.0) * (0.9 + n);
            v += (pal.paint - v) * paint;
            return Some([v, v, v * 1.02]);
        }
        if a < 4.1 {
            let v = 0.2 * (1.0 + 0.3 * tnoise(s, a, 2.0, fpl, sd ^ 11));
            // The kerb's face throws a dark line onto the gutter.
            let shadow = band(a, 4.03, 4.1, fp) * 0.5;
            return Some([v * (1.0 - shadow); 3]);
        }
        if a < 4.3 {
            let joint = 1.0 - 0.3 * periodic_band(s, 1.0, 0.0, 0.02, fpl);
            return Some([0.45 * joint; 3]);
        }
        if a < 6.6 {
            let (u, v) = (s * (1.0 / 0.6), (a - 4.3) * (1.0 / 0.6));
            let tone = 0.9 + 0.2 * unit(hash2(u.floor() as i32, v.floor() as i32, sd ^ 13));
            let tone = tone + (1.0 - tone) * lod_mix(fpl, 0.6);
            let joints = periodic_band(s, 0.6, 0.0, 0.03, fpl).max(periodic_band(
                a - 4.3,
                0.6,
                0.0,
                0.03,
                fp,
            ));
            let n = 1.0 + 0.4 * tnoise(x, z, 1.5, fpl, sd ^ 14);
            return Some(scale(pal.paving, tone * n * (1.0 - 0.35 * joints)));
        }
        None
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn facade(
        &self,
        st: &FacadeStyle,
        u: f32,
        v: f32,
        w: f32,
        h: f32,
        tag: u32,
        fp: Fp,
    ) -> [f32; 3] {
        let sd = tag.wrapping_mul(0x9e37_79b9);
        let top = h - 0.5;
        if v > top {
            return scale(st.trim, 1.0 - 0.4 * band(v, top, top + 0.08, fp));
        }
        if v < 0.35 {
            return scale(st.trim, 0.6);
        }
        let (win, cover) = window(st, u, v, w, top, sd, fp).unwrap_or(([0.0; 3], 0.0));
        // Inside a window the wall does not show (mix(c, win, 1) is win to the last bit or so),
        // so its pattern is computed only where it shows, and at one place (all inlined).
        if cover >= 1.0 {
            return win;
        }
        let wall = facade_wall(st, u, v, sd, fp);
        if cover <= 0.0 {
            wall
        } else {
            mix(wall, win, cover)
        }
    }
}

/// The window of a facade (style `st`, width `w`, windows below `top`) at `(u, v)`, if any
/// covers the pixel: its colour and coverage in (0, 1].
#[inline(always)]
fn window(
    st: &FacadeStyle,
    u: f32,
    v: f32,
    w: f32,
    top: f32,
    sd: u32,
    fp: Fp,
) -> Option<([f32; 3], f32)> {
    // Windows on a grid of bays and floors, centred on the wall.
    let bay = if st.kind == 3 { 1.5 } else { st.bay };
    // Multiplications by reciprocals here and below: divisions are slow.
    let inv_bay = 1.0 / bay;
    let nb = ((w - 0.8) * inv_bay).floor();
    if nb < 1.0 {
        return None;
    }
    let margin = (w - nb * bay) * 0.5;
    let ub = u - margin;
    if ub < 0.0 || ub > nb * bay {
        return None;
    }
    let bi = (ub * inv_bay).floor();
    let uf = ub - bi * bay;
    let fl = (v / st.floor_h).floor();
    let vf = v - fl * st.floor_h;
    if (fl + 1.0) * st.floor_h > top + 0.3 {
        return None;
    }
    let (ww, wh, sill) = if st.kind == 3 {
        (1.42, st.floor_h - 0.5, 0.25)
    } else if fl == 0.0 && st.shop {
        (bay - 0.35, 2.3, 0.45)
    } else {
        (
            st.win_w.min(bay - 0.4),
            st.win_h.min(st.floor_h - 0.9),
            st.sill,
        )
    };
    let (u0, u1) = ((bay - ww) * 0.5, (bay + ww) * 0.5);
    let (v0, v1) = (sill, sill + wh);
    let cover = band(uf, u0, u1, fp) * band(vf, v0, v1, fp);
    if cover <= 0.0 {
        return None;
    }
    let wid = hash2(bi as i32 + (u0 * 10.0) as i32, fl as i32, sd ^ 0x51);
    let r = unit(wid);
    // Glass: dark with a brighter top (the sky's reflection), some with curtains or lit.
    let t = ((vf - v0) / wh).clamp(0.0, 1.0);
    let mut g = scale(st.glass, 1.0 + 1.5 * t);
    if r < 0.25 {
        g = mix(g, [0.55, 0.5, 0.42], 0.6 * band(vf, v0 + wh * 0.45, v1, fp));
    } else if r > 0.93 {
        g = [0.6, 0.5, 0.3];
    }
    let fw = 0.07;
    let inner = band(uf, u0 + fw, u1 - fw, fp) * band(vf, v0 + fw, v1 - fw, fp);
    let mullion = if ww > 1.2 {
        band(uf, bay * 0.5 - 0.03, bay * 0.5 + 0.03, fp)
    } else {
        0.0
    };
    Some((mix(st.frame, g, (inner - mullion).max(0.0)), cover))
}

/// The wall of a facade at `(u, v)` (without windows or trim), grimier near the ground.
#[inline(always)]
fn facade_wall(st: &FacadeStyle, u: f32, v: f32, sd: u32, fp: Fp) -> [f32; 3] {
    let c = match st.kind {
        1 => {
            // Bricks 0.24 x 0.075 m with staggered rows and 1 cm mortar.
            let row = (v * (1.0 / 0.075)).floor();
            let off = if (row as i32) & 1 == 1 { 0.12 } else { 0.0 };
            let col = ((u + off) * (1.0 / 0.24)).floor();
            let tone = 0.85 + 0.3 * unit(hash2(col as i32, row as i32, sd));
            // Per-brick tone fades to the mean once bricks are under a few pixels.
            let tone = tone + (1.0 - tone) * lod_mix(fp, 0.24);
            let brick = scale(st.wall, tone);
            let mortar = periodic_band(v, 0.075, 0.0, 0.012, fp).max(periodic_band(
                u + off,
                0.24,
                0.0,
                0.012,
                fp,
            ));
            mix(brick, [0.6, 0.58, 0.55], mortar * 0.8)
        }
        2 => {
            let pw = 1.5;
            let tone = 0.9
                + 0.2
                    * unit(hash2(
                        (u * (1.0 / pw)).floor() as i32,
                        (v / st.floor_h).floor() as i32,
                        sd,
                    ));
            let seam = periodic_band(u, pw, 0.0, 0.03, fp)
                .max(periodic_band(v, st.floor_h, 0.0, 0.03, fp));
            let n = 1.0 + 0.12 * tnoise(u, v, 2.0, fp, sd);
            scale(st.wall, tone * n * (1.0 - 0.4 * seam))
        }
        4 => {
            let board = 1.0 - 0.35 * periodic_band(v, 0.2, 0.0, 0.025, fp);
            scale(
                st.wall,
                board * (1.0 + 0.08 * tnoise(u * 0.1, v, 5.0, fp, sd)),
            )
        }
        _ => scale(st.wall, 1.0 + 0.12 * tnoise(u, v, 1.5, fp, sd)),
    };
    // Grime near the ground.
    scale(c, 1.0 - 0.2 * (v * (-1.0 / 1.2)).exp())
}

/// Blends a fine pattern's mean back in when its feature size `cell` is below a pixel.
#[inline]
fn lod_mix(fp: Fp, cell: f32) -> f32 {
    1.0 - super::noise::lod(cell, fp)
}

/// Index of the centreline sample at arc length `s`.
fn at_s(s: &[f64], x: f64) -> usize {
    s.partition_point(|&v| v < x).min(s.len() - 1)
}

fn place_buildings(
    pl: &mut Placer,
    c: &[[f64; 3]],
    s: &[f64],
    tan: &[[f64; 2]],
    height: &HeightGrid,
    styles: &mut Vec<FacadeStyle>,
    rng: &mut SplitMix64,
) {
    let end = *s.last().unwrap_or(&0.0);
    // (setback, width, depth, height) ranges of the front row and of the taller back row.
    let rows = [
        ((9.0, 13.0), (8.0, 22.0), (8.0, 15.0), (5.0, 20.0), 0.25),
        ((24.0, 38.0), (12.0, 34.0), (10.0, 22.0), (9.0, 38.0), 0.15),
    ];
    for (setb, wid, dep, hgt, p_lot) in rows {
        for side in [-1.0, 1.0] {
            let mut x = rng.uniform() as f64 * 8.0;
            while x < end {
                let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform() as f64;
                if u(0.0, 1.0) < p_lot {
                    x += u(8.0, 25.0);
                    continue;
                }
                let w = u(wid.0, wid.1);
                let d = u(dep.0, dep.1);
                let e = u(setb.0, setb.1);
                let h = u(hgt.0, hgt.1);
                let k = at_s(s, x + w * 0.5);
                let (t, p) = (tan[k], c[k]);
                let r = [t[1] * side, -t[0] * side];
                // Right of the tangent (t.z, -t.x) on side +1; `r` points away from the road.
                let f = [p[0] + r[0] * e, p[2] + r[1] * e];
                let c0 = [f[0] - t[0] * w * 0.5, f[1] - t[1] * w * 0.5];
                let fp = vec![
                    c0,
                    [c0[0] + t[0] * w, c0[1] + t[1] * w],
                    [c0[0] + t[0] * w + r[0] * d, c0[1] + t[1] * w + r[1] * d],
                    [c0[0] + r[0] * d, c0[1] + r[1] * d],
                ];
                if !pl.clear(&fp) {
                    x += 3.0;
                    continue;
                }
                let yg = height.at(f[0], f[1]);
                let ybase = fp.iter().map(|q| height.at(q[0], q[1])).fold(yg, f64::max) + 0.5;
                let si = styles.len() % (u16::MAX as usize);
                if styles.len() < u16::MAX as usize {
                    styles.push(style(rng));
                }
                let tag = pl.geo.objects.len() as u32;
                let mut b = pl.geo.begin();
                let roof = (rng.uniform() * 3.0) as u8;
                b.upright_box(
                    c0,
                    t,
                    w,
                    r,
                    d,
                    ybase,
                    yg,
                    h,
                    Material::Facade(si as u16),
                    Some(Material::Roof(roof)),
                    false,
                    tag,
                );
                b.done(fp);
                x += w + if rng.uniform() < 0.6 {
                    0.0
                } else {
                    rng.uniform() as f64 * 5.0
                };
            }
        }
    }
}

fn place_street_furniture(
    pl: &mut Placer,
    c: &[[f64; 3]],
    s: &[f64],
    tan: &[[f64; 2]],
    height: &HeightGrid,
    rng: &mut SplitMix64,
) {
    let end = *s.last().unwrap_or(&0.0);
    // Street lamps on the sidewalk of one side, alternating sides now and then.
    let mut x = rng.uniform() as f64 * 20.0;
    let mut side = 1.0;
    while x < end {
        if rng.uniform() < 0.2 {
            side = -side;
        }
        let k = at_s(s, x);
        let (t, p) = (tan[k], c[k]);
        let e = 5.75;
        let q = [p[0] + t[1] * side * e, p[2] - t[0] * side * e];
        let fp = octagon(q[0], q[1], 0.45);
        if pl.clear(&fp) {
            let yg = height.at(q[0], q[1]);
            let hh = 6.5 + rng.uniform() as f64 * 2.0;
            let tag = pl.geo.objects.len() as u32;
            let mut b = pl.geo.begin();
            b.prism(q[0], q[1], 0.09, yg + 0.3, yg - hh, 6, Material::Metal, tag);
            let a = [-t[1] * side, t[0] * side];
            let corner = [
                q[0] - a[0] * 0.05 - t[0] * 0.12,
                q[1] - a[1] * 0.05 - t[1] * 0.12,
            ];
            b.upright_box(
                corner,
                a,
                0.35,
                t,
                0.24,
                yg - hh + 0.05,
                yg - hh + 0.05,
                0.18,
                Material::Lamp,
                Some(Material::Lamp),
                false,
                tag,
            );
            b.done(fp);
        }
        x += 25.0 + rng.uniform() as f64 * 15.0;
    }
    // Trees in the verges, on both sides.
    for side in [-1.0, 1.0] {
        let mut x = rng.uniform() as f64 * 10.0;
        while x < end {
            let mut u = |a: f64, b: f64| a + (b - a) * rng.uniform() as f64;
            let gap = u(7.0, 22.0);
            if u(0.0, 1.0) < 0.35 {
                x += gap;
                continue;
            }
            let k = at_s(s, x);
            let (t, p) = (tan[k], c[k]);
            let r = u(1.2, 1.8);
            let e = u(7.1, 7.6) + (r - 1.2);
            let q = [p[0] + t[1] * side * e, p[2] - t[0] * side * e];
            let lump = 0.15;
            let fp = octagon(
                q[0],
                q[1],
                r * (1.0 + lump) / (std::f64::consts::PI / 8.0).cos() + 0.05,
            );
            if pl.clear(&fp) {
                let yg = height.at(q[0], q[1]);
                let trunk = u(1.8, 3.2);
                let ry = r * u(0.9, 1.4);
                let hue = (rng.uniform() * 4.0) as u8;
                let tag = pl.geo.objects.len() as u32;
                let mut b = pl.geo.begin();
                b.prism(
                    q[0],
                    q[1],
                    0.12 + 0.05 * r,
                    yg + 0.3,
                    yg - trunk - ry * 0.5,
                    6,
                    Material::Trunk,
                    tag,
                );
                b.blob(
                    [q[0], yg - trunk - ry * 0.8, q[1]],
                    r,
                    ry,
                    lump,
                    Material::Foliage(hue),
                    tag,
                );
                b.done(fp);
            }
            x += gap;
        }
    }
}

fn cam_point(rt: &[[f64; 3]; 3], t: &[f64; 3], p: &[f64; 3]) -> [f64; 3] {
    let d = [p[0] - t[0], p[1] - t[1], p[2] - t[2]];
    std::array::from_fn(|i| rt[i][0] * d[0] + rt[i][1] * d[1] + rt[i][2] * d[2])
}

/// Adds every object near the camera (sphere-culled) to `out`.
pub(crate) fn setup_objects(geo: &Geometry, cam: &Pose, k: &Pinhole, view: f64, out: &mut Setup) {
    let rt = vio_data::pose::transpose(&cam.r);
    let mut ids = Vec::new();
    geo.near(cam.t[0], cam.t[2], view, &mut ids);
    let mut vc: Vec<[f64; 3]> = Vec::new();
    for &id in &ids {
        let o = &geo.objects[id as usize];
        let cc = cam_point(&rt, &cam.t, &o.centre);
        if cc[2] + o.radius < super::raster::NEAR
            || (cc[0] * cc[0] + cc[2] * cc[2]).sqrt() > view + o.radius
        {
            continue;
        }
        vc.clear();
        vc.extend(
            geo.verts[o.verts.clone()]
                .iter()
                .map(|p| cam_point(&rt, &cam.t, p)),
        );
        let v0 = o.verts.start;
        for (tri, f) in &geo.tris[o.tris.clone()] {
            let face = &geo.faces[*f as usize];
            let nw = face.normal;
            let nc: [f64; 3] = std::array::from_fn(|i| {
                rt[i][0] * nw[0] as f64 + rt[i][1] * nw[1] as f64 + rt[i][2] * nw[2] as f64
            });
            let p = tri.map(|i| vc[i as usize - v0]);
            out.add(&p, &nc, nw, *f, k);
        }
    }
}

impl Shader for StreetScene {
    fn setup(&self, cam: &Pose, k: &Pinhole, out: &mut Setup) {
        // The ground and the objects are set up side by side, then concatenated in that
        // order, so the triangle order (and so the frame) does not depend on the threads.
        let mut objects = Setup::default();
        rayon::join(
            || self.setup_ground(cam, k, out),
            || setup_objects(&self.geo, cam, k, VIEW, &mut objects),
        );
        out.tris.append(&mut objects.tris);
    }

    #[inline(always)]
    fn albedo(&self, face: u32, p: &[f32; 3], cam: &[f64; 3], fp: Fp, fp_long: Fp) -> [f32; 3] {
        if face == GROUND_FACE {
            return self.ground(p[0] + cam[0] as f32, p[2] + cam[2] as f32, fp, fp_long);
        }
        let f = &self.geo.faces[face as usize];
        let rel: [f32; 3] = std::array::from_fn(|i| (cam[i] - f.origin[i]) as f32 + p[i]);
        let u = rel[0] * f.u[0] + rel[1] * f.u[1] + rel[2] * f.u[2];
        let v = rel[0] * f.v[0] + rel[1] * f.v[1] + rel[2] * f.v[2];
        let (xf, yf, zf) = (
            p[0] + cam[0] as f32,
            p[1] + cam[1] as f32,
            p[2] + cam[2] as f32,
        );
        match f.mat {
            Material::Facade(si) => self.facade(
                &self.styles[si as usize],
                u,
                v,
                f.size[0],
                f.size[1],
                f.tag,
                fp_long,
            ),
            Material::Roof(t) => scale(
                [0.22, 0.21, 0.2],
                (0.7 + 0.25 * t as f32) * (1.0 + 0.2 * tnoise(u, v, 1.0, fp_long, f.tag)),
            ),
            Material::Trunk => scale(
                [0.25, 0.18, 0.12],
                1.0 + 0.3 * tnoise(u * 7.5, v, 0.8, Fp::new(fp_long.m * 7.5), f.tag),
            ),
            Material::Foliage(h) => {
                let base = [
                    [0.12, 0.22, 0.06],
                    [0.16, 0.25, 0.07],
                    [0.1, 0.18, 0.08],
                    [0.2, 0.24, 0.08],
                ][h as usize & 3];
                let n = tnoise(xf + yf * 0.3, zf - yf * 0.3, 2.5, fp, f.tag);
                scale(base, 0.9 + 1.2 * n)
            }
            Material::Metal => [0.3, 0.31, 0.32],
            Material::Lamp => [0.7, 0.7, 0.65],
            _ => [0.5, 0.5, 0.5],
        }
    }

    fn light(&self) -> &Lighting {
        &self.light
    }
}
