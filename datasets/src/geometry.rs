//! Rigid motions and the spec's pose conventions (section 2): relative poses `inv(P_i) P_(i+1)`,
//! 6-vectors `[rx, ry, rz, tx, ty, tz]` with `R = Rz(rz) Ry(ry) Rx(rx)`, and trajectories
//! rebuilt by chaining 6-vectors from the identity. All in f64.

/// A 3 x 3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// A rigid motion: `x -> r x + t`. KITTI's `P_i` maps camera-i coordinates to world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub r: Mat3,
    pub t: [f64; 3],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

/// `a * b`.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

/// `a^T`.
pub fn transpose(a: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

/// `a * v`.
pub fn mat_vec(a: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

/// Rotations about the x, y and z axes by `a` radians.
pub fn rot_x(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}
pub fn rot_y(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}
pub fn rot_z(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// `R = Rz(rz) Ry(ry) Rx(rx)`.
pub fn rot_from_euler(e: [f64; 3]) -> Mat3 {
    mat_mul(&rot_z(e[2]), &mat_mul(&rot_y(e[1]), &rot_x(e[0])))
}

/// The inverse of [`rot_from_euler`]: `rx = atan2(R21, R22)`, `ry = atan2(-R20,
/// sqrt(R00^2 + R10^2))`, `rz = atan2(R10, R00)`.
pub fn euler_from_rot(r: &Mat3) -> [f64; 3] {
    [
        r[2][1].atan2(r[2][2]),
        (-r[2][0]).atan2((r[0][0] * r[0][0] + r[1][0] * r[1][0]).sqrt()),
        r[1][0].atan2(r[0][0]),
    ]
}

/// The rotation of the unit quaternion `[w, x, y, z]` (Hamilton).
pub fn quat_to_rot(q: [f64; 4]) -> Mat3 {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The rotation of angle `|w|` about `w` (Rodrigues).
pub fn rot_from_axis_angle(w: [f64; 3]) -> Mat3 {
    let th = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    if th < 1e-12 {
        return [[1.0, -w[2], w[1]], [w[2], 1.0, -w[0]], [-w[1], w[0], 1.0]];
    }
    let k = [w[0] / th, w[1] / th, w[2] / th];
    let (s, c) = th.sin_cos();
    let v = 1.0 - c;
    [
        [
            c + k[0] * k[0] * v,
            k[0] * k[1] * v - k[2] * s,
            k[0] * k[2] * v + k[1] * s,
        ],
        [
            k[1] * k[0] * v + k[2] * s,
            c + k[1] * k[1] * v,
            k[1] * k[2] * v - k[0] * s,
        ],
        [
            k[2] * k[0] * v - k[1] * s,
            k[2] * k[1] * v + k[0] * s,
            c + k[2] * k[2] * v,
        ],
    ]
}

/// The rotation angle of `r` in radians.
pub fn rot_angle(r: &Mat3) -> f64 {
    ((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
}

impl Pose {
    /// The identity.
    pub const IDENTITY: Pose = Pose {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// From KITTI's 12 values (3 x 4, row-major).
    pub fn from_kitti(v: &[f64; 12]) -> Self {
        Pose {
            r: [[v[0], v[1], v[2]], [v[4], v[5], v[6]], [v[8], v[9], v[10]]],
            t: [v[3], v[7], v[11]],
        }
    }

    /// KITTI's 12 values.
    pub fn to_kitti(&self) -> [f64; 12] {
        let (r, t) = (&self.r, &self.t);
        [
            r[0][0], r[0][1], r[0][2], t[0], r[1][0], r[1][1], r[1][2], t[1], r[2][0], r[2][1],
            r[2][2], t[2],
        ]
    }

    /// `self * other`: first `other`, then `self`.
    pub fn compose(&self, o: &Pose) -> Pose {
        let t = mat_vec(&self.r, &o.t);
        Pose {
            r: mat_mul(&self.r, &o.r),
            t: [t[0] + self.t[0], t[1] + self.t[1], t[2] + self.t[2]],
        }
    }

    /// The inverse motion.
    pub fn inverse(&self) -> Pose {
        let rt = transpose(&self.r);
        let t = mat_vec(&rt, &self.t);
        Pose {
            r: rt,
            t: [-t[0], -t[1], -t[2]],
        }
    }

    /// `inv(self) * next`: the motion from this frame to `next`, in this frame.
    pub fn relative_to(&self, next: &Pose) -> Pose {
        self.inverse().compose(next)
    }

    /// Applies the motion to a point.
    pub fn apply(&self, p: &[f64; 3]) -> [f64; 3] {
        let q = mat_vec(&self.r, p);
        [q[0] + self.t[0], q[1] + self.t[1], q[2] + self.t[2]]
    }

    /// `[rx, ry, rz, tx, ty, tz]`.
    pub fn to_6vec(&self) -> [f64; 6] {
        let e = euler_from_rot(&self.r);
        [e[0], e[1], e[2], self.t[0], self.t[1], self.t[2]]
    }

    /// From `[rx, ry, rz, tx, ty, tz]`.
    pub fn from_6vec(v: &[f64; 6]) -> Pose {
        Pose {
            r: rot_from_euler([v[0], v[1], v[2]]),
            t: [v[3], v[4], v[5]],
        }
    }
}

/// The relative-pose targets of consecutive poses: `inv(P_i) P_(i+1)` as 6-vectors.
pub fn relative_targets(poses: &[Pose]) -> Vec<[f64; 6]> {
    poses
        .windows(2)
        .map(|w| w[0].relative_to(&w[1]).to_6vec())
        .collect()
}

/// A trajectory from 6-vectors: `P_0 = I`, `P_(i+1) = P_i [R(r) | t]`.
pub fn chain(rel: &[[f64; 6]]) -> Vec<Pose> {
    let mut out = Vec::with_capacity(rel.len() + 1);
    out.push(Pose::IDENTITY);
    for v in rel {
        let last = *out.last().expect("starts non-empty");
        out.push(last.compose(&Pose::from_6vec(v)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip_and_convention() {
        let e = [0.1, -0.2, 0.3];
        let r = rot_from_euler(e);
        let back = euler_from_rot(&r);
        for i in 0..3 {
            assert!((e[i] - back[i]).abs() < 1e-12);
        }
        // Rz(90 deg) maps x to y: R10 = 1, so rz = atan2(1, 0).
        let r = rot_from_euler([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!((mat_vec(&r, &[1.0, 0.0, 0.0])[1] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn chain_rebuilds_what_relative_targets_take_apart() {
        let poses: Vec<Pose> = (0..5)
            .map(|i| {
                let f = i as f64;
                Pose {
                    r: rot_from_euler([0.01 * f, 0.2 * f, -0.05 * f]),
                    t: [f, 0.1 * f * f, -2.0 * f],
                }
            })
            .collect();
        let rel = relative_targets(&poses);
        let back = chain(&rel);
        let p0inv = poses[0].inverse();
        for (p, q) in poses.iter().zip(&back) {
            let want = p0inv.compose(p);
            for i in 0..3 {
                assert!((want.t[i] - q.t[i]).abs() < 1e-9);
                for j in 0..3 {
                    assert!((want.r[i][j] - q.r[i][j]).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn axis_angle_matches_elementary_rotations() {
        let a = rot_from_axis_angle([0.0, 0.7, 0.0]);
        let b = rot_y(0.7);
        for i in 0..3 {
            for j in 0..3 {
                assert!((a[i][j] - b[i][j]).abs() < 1e-12);
            }
        }
        assert!((rot_angle(&a) - 0.7).abs() < 1e-12);
    }
}
