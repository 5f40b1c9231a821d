//! The static geometry of a world: objects made of single-sided triangles, each triangle on a
//! textured face, and a 2D grid over the horizontal plane (world x, z) that finds the objects
//! near a point. World y points down.

use std::collections::HashMap;

/// What a face is made of; the world's shader turns it into a colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Material {
    /// A building wall; the index picks the building's facade style.
    Facade(u16),
    /// A flat roof of a given tone.
    Roof(u8),
    /// Tree bark.
    Trunk,
    /// A tree crown of a given hue.
    Foliage(u8),
    /// Painted metal (poles).
    Metal,
    /// A lamp housing.
    Lamp,
    /// A room wall of a given style.
    Wall(u8),
    /// A room floor.
    Floor,
    /// A room ceiling.
    Ceiling,
    /// A crate, cabinet or pillar of a given style.
    Crate(u8),
}

/// A planar face: its outward unit normal, and a texture frame (`origin`, unit axes `u`, `v`
/// and extent `size` along them) in which the shader evaluates its pattern.
#[derive(Clone, Copy, Debug)]
pub struct Face {
    /// Outward unit normal, world frame (y down).
    pub normal: [f32; 3],
    /// Origin of the texture frame, world coordinates in metres.
    pub origin: [f64; 3],
    /// Unit texture axis `u`, world frame.
    pub u: [f32; 3],
    /// Unit texture axis `v`, world frame.
    pub v: [f32; 3],
    /// Extent along `u` and `v`, in metres (`[1, 1]` for a single-triangle facet).
    pub size: [f32; 2],
    /// What the face is made of.
    pub mat: Material,
    /// A per-object number for variation (hashing).
    pub tag: u32,
}

/// One object's slice of the vertex and triangle arrays, and its horizontal bounds.
#[derive(Clone, Debug)]
pub struct Object {
    /// The object's vertices in [`Geometry::verts`].
    pub verts: std::ops::Range<usize>,
    /// The object's triangles in [`Geometry::tris`].
    pub tris: std::ops::Range<usize>,
    /// Centre of the bounding sphere and its radius.
    pub centre: [f64; 3],
    /// Radius of the bounding sphere, in metres.
    pub radius: f64,
    /// The convex horizontal footprint `[x, z]` that contains the whole object.
    pub footprint: Vec<[f64; 2]>,
}

/// Objects, their triangles (vertex indices and face index) and the horizontal grid.
#[derive(Clone, Debug, Default)]
pub struct Geometry {
    /// Vertex positions, world coordinates in metres (y down).
    pub verts: Vec<[f64; 3]>,
    /// Triangles: three indices into `verts` and the index of their face in `faces`.
    pub tris: Vec<([u32; 3], u32)>,
    /// The faces triangles lie on.
    pub faces: Vec<Face>,
    /// The objects, each owning a contiguous run of `verts` and `tris`.
    pub objects: Vec<Object>,
    grid: HashMap<(i32, i32), Vec<u32>>,
}

/// Grid cell size in metres.
const CELL: f64 = 16.0;

fn cell_of(x: f64) -> i32 {
    (x / CELL).floor() as i32
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt().max(1e-300);
    [a[0] / n, a[1] / n, a[2] / n]
}

fn f32v(a: [f64; 3]) -> [f32; 3] {
    [a[0] as f32, a[1] as f32, a[2] as f32]
}

/// World "up" (y points down).
pub const UP: [f64; 3] = [0.0, -1.0, 0.0];

/// Builds one object's triangles.
pub struct ObjectBuilder<'g> {
    g: &'g mut Geometry,
    v0: usize,
    t0: usize,
}

impl ObjectBuilder<'_> {
    /// Adds a vertex, returning its index.
    pub fn vertex(&mut self, p: [f64; 3]) -> u32 {
        self.g.verts.push(p);
        (self.g.verts.len() - 1) as u32
    }

    /// Adds a face record, returning its index.
    pub fn face(&mut self, f: Face) -> u32 {
        self.g.faces.push(f);
        (self.g.faces.len() - 1) as u32
    }

    /// Adds a triangle on face `f`.
    pub fn tri(&mut self, a: u32, b: u32, c: u32, f: u32) {
        self.g.tris.push(([a, b, c], f));
    }

    /// A planar quad `a b c d` (in order around it) facing `normal`, textured with `u` along
    /// `a -> b` and `v` along `a -> d` from `a`.
    pub fn quad(&mut self, p: [[f64; 3]; 4], mat: Material, tag: u32) {
        let e1 = sub(&p[1], &p[0]);
        let e2 = sub(&p[3], &p[0]);
        let n = unit(cross(&e2, &e1));
        let lu = (e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]).sqrt();
        let lv = (e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2]).sqrt();
        let f = self.face(Face {
            normal: f32v(n),
            origin: p[0],
            u: f32v(unit(e1)),
            v: f32v(unit(e2)),
            size: [lu as f32, lv as f32],
            mat,
            tag,
        });
        let i: Vec<u32> = p.iter().map(|&q| self.vertex(q)).collect();
        self.tri(i[0], i[1], i[2], f);
        self.tri(i[0], i[2], i[3], f);
    }

    /// A triangle with its own face, textured in the triangle's plane.
    pub fn facet(&mut self, p: [[f64; 3]; 3], mat: Material, tag: u32) {
        let e1 = sub(&p[1], &p[0]);
        let n = unit(cross(&sub(&p[2], &p[0]), &e1));
        let u = unit(e1);
        let v = cross(&n, &u);
        let f = self.face(Face {
            normal: f32v(n),
            origin: p[0],
            u: f32v(u),
            v: f32v(v),
            size: [1.0, 1.0],
            mat,
            tag,
        });
        let i: Vec<u32> = p.iter().map(|&q| self.vertex(q)).collect();
        self.tri(i[0], i[1], i[2], f);
    }

    /// An upright box: horizontal unit axes `a` (length `la`) and `b` (length `lb`) from the
    /// corner `c0`, from world y `y_base` (buried a little below the ground) up to `h` above
    /// `y_ground`; `inward` turns the walls to be seen from inside (a room). Walls are
    /// textured from `v = 0` at `y_ground`; `top`, if given, adds a roof facing up.
    #[allow(clippy::too_many_arguments)]
    pub fn upright_box(
        &mut self,
        c0: [f64; 2],
        a: [f64; 2],
        la: f64,
        b: [f64; 2],
        lb: f64,
        y_base: f64,
        y_ground: f64,
        h: f64,
        wall: Material,
        top: Option<Material>,
        inward: bool,
        tag: u32,
    ) {
        let corner = |i: usize, y: f64| {
            let (sa, sb) = [(0.0, 0.0), (la, 0.0), (la, lb), (0.0, lb)][i];
            [
                c0[0] + a[0] * sa + b[0] * sb,
                y,
                c0[1] + a[1] * sa + b[1] * sb,
            ]
        };
        // The corners go round a -> b, so with y down the outward side of edge i -> i+1 is
        // on the right of the walk seen from above when a x b points down.
        let turn = a[0] * b[1] - a[1] * b[0];
        let top_y = y_ground - h;
        for i in 0..4 {
            let j = (i + 1) % 4;
            let (p, q) = if (turn > 0.0) != inward {
                (j, i)
            } else {
                (i, j)
            };
            self.quad(
                [
                    corner(p, y_base),
                    corner(q, y_base),
                    corner(q, top_y),
                    corner(p, top_y),
                ],
                wall,
                tag,
            );
            // Texture frame at ground level, so windows stack from the street up.
            let f = self.g.faces.last_mut().expect("just added");
            f.origin = corner(p, y_ground);
            f.size[1] = h as f32;
        }
        if let Some(m) = top {
            let mut c = [
                corner(0, top_y),
                corner(1, top_y),
                corner(2, top_y),
                corner(3, top_y),
            ];
            // The roof faces up (-y).
            if turn > 0.0 {
                c.reverse();
            }
            self.quad(c, m, tag);
        }
    }

    /// An upright prism of `n` sides about `(x, z)`, radius `r`, from world y `y0` up to `y1`
    /// (`y1 < y0`), with a top cap.
    #[allow(clippy::too_many_arguments)]
    pub fn prism(
        &mut self,
        x: f64,
        z: f64,
        r: f64,
        y0: f64,
        y1: f64,
        n: usize,
        mat: Material,
        tag: u32,
    ) {
        let p = |k: usize, y: f64| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            [x + r * a.cos(), y, z + r * a.sin()]
        };
        for k in 0..n {
            // Going round with increasing angle is clockwise seen from above (y down):
            // k+1 -> k is the outward-facing order.
            self.quad([p(k + 1, y0), p(k, y0), p(k, y1), p(k + 1, y1)], mat, tag);
        }
        let c = self.vertex([x, y1, z]);
        let f = self.face(Face {
            normal: [0.0, -1.0, 0.0],
            origin: [x, y1, z],
            u: [1.0, 0.0, 0.0],
            v: [0.0, 0.0, 1.0],
            size: [r as f32, r as f32],
            mat,
            tag,
        });
        let ring: Vec<u32> = (0..n).map(|k| self.vertex(p(k, y1))).collect();
        for k in 0..n {
            self.tri(c, ring[(k + 1) % n], ring[k], f);
        }
    }

    /// A lumpy ellipsoid (a tree crown): a twice-subdivided octahedron about `c` with radii
    /// `r` (horizontal) and `ry` (vertical), each vertex pushed out by up to `lump` x radius.
    pub fn blob(&mut self, c: [f64; 3], r: f64, ry: f64, lump: f64, mat: Material, tag: u32) {
        let mut tris: Vec<[[f64; 3]; 3]> = Vec::new();
        let o = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        for &(i, j, k) in &[
            (0, 2, 4),
            (2, 1, 4),
            (1, 3, 4),
            (3, 0, 4),
            (2, 0, 5),
            (1, 2, 5),
            (3, 1, 5),
            (0, 3, 5),
        ] {
            tris.push([o[i], o[j], o[k]]);
        }
        for _ in 0..2 {
            let mid = |a: &[f64; 3], b: &[f64; 3]| unit([a[0] + b[0], a[1] + b[1], a[2] + b[2]]);
            tris = tris
                .iter()
                .flat_map(|[a, b, c]| {
                    let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
                    [[*a, ab, ca], [ab, *b, bc], [ca, bc, *c], [ab, bc, ca]]
                })
                .collect();
        }
        let bump = |p: &[f64; 3]| {
            let h = super::noise::hash2(
                (p[0] * 1000.0) as i32,
                (p[1] * 1000.0 + p[2] * 7919.0) as i32,
                tag,
            );
            1.0 + lump * (super::noise::unit(h) as f64 - 0.5) * 2.0
        };
        for t in &tris {
            let w = t.map(|p| {
                let s = bump(&p);
                [
                    c[0] + p[0] * r * s,
                    c[1] + p[1] * ry * s,
                    c[2] + p[2] * r * s,
                ]
            });
            // Outward order: with the octahedron's winding, (a, c, b) faces out.
            self.facet([w[0], w[2], w[1]], mat, tag);
        }
    }
}

impl Geometry {
    /// Starts a new object.
    pub fn begin(&mut self) -> ObjectBuilder<'_> {
        let (v0, t0) = (self.verts.len(), self.tris.len());
        ObjectBuilder { g: self, v0, t0 }
    }

    /// Closes the object begun at `b`'s start with its footprint, indexing it in the grid.
    pub fn finish(&mut self, v0: usize, t0: usize, footprint: Vec<[f64; 2]>) -> u32 {
        let vs = &self.verts[v0..];
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in vs {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        let centre = [
            (lo[0] + hi[0]) / 2.0,
            (lo[1] + hi[1]) / 2.0,
            (lo[2] + hi[2]) / 2.0,
        ];
        let radius = vs
            .iter()
            .map(|p| {
                ((p[0] - centre[0]).powi(2)
                    + (p[1] - centre[1]).powi(2)
                    + (p[2] - centre[2]).powi(2))
                .sqrt()
            })
            .fold(0.0, f64::max);
        let id = self.objects.len() as u32;
        for cx in cell_of(lo[0])..=cell_of(hi[0]) {
            for cz in cell_of(lo[2])..=cell_of(hi[2]) {
                self.grid.entry((cx, cz)).or_default().push(id);
            }
        }
        self.objects.push(Object {
            verts: v0..self.verts.len(),
            tris: t0..self.tris.len(),
            centre,
            radius,
            footprint,
        });
        id
    }

    /// Ids of objects whose grid cells come within `r` of `(x, z)`, each once, ascending.
    pub fn near(&self, x: f64, z: f64, r: f64, out: &mut Vec<u32>) {
        out.clear();
        for cx in cell_of(x - r)..=cell_of(x + r) {
            for cz in cell_of(z - r)..=cell_of(z + r) {
                if let Some(v) = self.grid.get(&(cx, cz)) {
                    out.extend_from_slice(v);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }

    /// Every object triangle in world coordinates.
    pub fn triangles(&self) -> Vec<[[f64; 3]; 3]> {
        self.tris
            .iter()
            .map(|(t, _)| t.map(|i| self.verts[i as usize]))
            .collect()
    }
}

impl ObjectBuilder<'_> {
    /// Closes this object with `footprint`, returning its id.
    pub fn done(self, footprint: Vec<[f64; 2]>) -> u32 {
        let (v0, t0) = (self.v0, self.t0);
        self.g.finish(v0, t0, footprint)
    }
}

/// Horizontal distance from `p` to a convex polygon (0 inside).
pub fn dist_to_polygon(p: [f64; 2], poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    if n == 0 {
        return f64::INFINITY;
    }
    let mut inside = true;
    let mut best = f64::INFINITY;
    let mut sign = 0.0;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let e = [b[0] - a[0], b[1] - a[1]];
        let w = [p[0] - a[0], p[1] - a[1]];
        let c = e[0] * w[1] - e[1] * w[0];
        if c != 0.0 {
            if sign == 0.0 {
                sign = c.signum();
            } else if c.signum() != sign {
                inside = false;
            }
        }
        let l2 = (e[0] * e[0] + e[1] * e[1]).max(1e-300);
        let t = ((w[0] * e[0] + w[1] * e[1]) / l2).clamp(0.0, 1.0);
        let d = ((w[0] - t * e[0]).powi(2) + (w[1] - t * e[1]).powi(2)).sqrt();
        best = best.min(d);
    }
    if inside && n >= 3 {
        0.0
    } else {
        best
    }
}

/// Whether two convex polygons overlap (separating-axis test), grown by `margin`.
pub fn polygons_overlap(a: &[[f64; 2]], b: &[[f64; 2]], margin: f64) -> bool {
    for poly in [a, b] {
        let n = poly.len();
        for i in 0..n {
            let p = poly[i];
            let q = poly[(i + 1) % n];
            let ax = [-(q[1] - p[1]), q[0] - p[0]];
            let l = (ax[0] * ax[0] + ax[1] * ax[1]).sqrt().max(1e-300);
            let proj = |s: &[[f64; 2]]| {
                s.iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        let d = (v[0] * ax[0] + v[1] * ax[1]) / l;
                        (lo.min(d), hi.max(d))
                    })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            if a1 + margin < b0 || b1 + margin < a0 {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_faces_point_outward_and_polygon_tools_agree_with_hand_geometry() {
        let mut g = Geometry::default();
        let mut b = g.begin();
        b.upright_box(
            [0.0, 0.0],
            [1.0, 0.0],
            4.0,
            [0.0, 1.0],
            2.0,
            0.5,
            0.0,
            3.0,
            Material::Facade(0),
            Some(Material::Roof(0)),
            false,
            1,
        );
        b.done(vec![[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]);
        let centre = [2.0, -1.5, 1.0];
        for (t, f) in &g.tris {
            let face = g.faces[*f as usize];
            let p = g.verts[t[0] as usize];
            let out = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
            let d: f64 = (0..3).map(|i| out[i] * face.normal[i] as f64).sum();
            assert!(d > 0.0, "face {:?} points inward", face.normal);
            // The triangle's winding agrees with the stored normal.
            let [a, bb, c] = t.map(|i| g.verts[i as usize]);
            let n = cross(&sub(&c, &a), &sub(&bb, &a));
            let dn: f64 = (0..3).map(|i| n[i] * face.normal[i] as f64).sum();
            assert!(dn > 0.0);
        }
        // 4 walls + roof, 2 triangles each.
        assert_eq!(g.tris.len(), 10);
        // Prisms and crowns also face outward, seen from their centres.
        let mut h = Geometry::default();
        let mut b = h.begin();
        b.prism(1.0, 2.0, 0.3, 0.0, -3.0, 6, Material::Metal, 0);
        b.blob([5.0, -4.0, 5.0], 1.5, 2.0, 0.15, Material::Foliage(0), 0);
        b.done(vec![]);
        for (t, f) in &h.tris {
            let face = h.faces[*f as usize];
            let p = t.map(|i| h.verts[i as usize]);
            let centre = if p[0][0] < 3.0 {
                [1.0, -1.5, 2.0]
            } else {
                [5.0, -4.0, 5.0]
            };
            let m = [
                (p[0][0] + p[1][0] + p[2][0]) / 3.0,
                (p[0][1] + p[1][1] + p[2][1]) / 3.0,
                (p[0][2] + p[1][2] + p[2][2]) / 3.0,
            ];
            let d: f64 = (0..3)
                .map(|i| (m[i] - centre[i]) * face.normal[i] as f64)
                .sum();
            assert!(d > 0.0, "a face at {m:?} points inward");
        }
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert_eq!(dist_to_polygon([1.0, 1.0], &sq), 0.0);
        assert!((dist_to_polygon([5.0, 6.0], &sq) - 5.0).abs() < 1e-12);
        let moved: Vec<[f64; 2]> = sq.iter().map(|p| [p[0] + 2.5, p[1]]).collect();
        assert!(!polygons_overlap(&sq, &moved, 0.0));
        assert!(polygons_overlap(&sq, &moved, 0.6));
        let mut ids = Vec::new();
        g.near(1.0, 1.0, 1.0, &mut ids);
        assert_eq!(ids, vec![0]);
        g.near(100.0, 100.0, 1.0, &mut ids);
        assert!(ids.is_empty());
    }
}
