//! Rigid motions and the pose conventions of spec section 2, in f64 so that long
//! trajectories do not drift by rounding:
//!
//! - [`Pose`], a rigid motion `x -> r x + t` (a camera's pose in the world, an extrinsic
//!   such as `T_cam_imu`), with rotation matrices, Euler angles, quaternions and slerp beside
//!   it;
//! - [`RelativePose`], the network's output for a frame pair, `[rx, ry, rz, tx, ty, tz]` with
//!   `R = Rz(rz) Ry(ry) Rx(rx)`;
//! - trajectories chained from the identity by `P_(i+1) = P_i [R(r) | t]` ([`chain`]), and the
//!   relative targets `inv(P_i) P_(i+1)` they are taken apart into ([`relative_targets`]).
//!
//! Quaternions are `[w, x, y, z]` (Hamilton, scalar first), as EuRoC writes them; TUM files
//! and ROS messages order them `x, y, z, w`, and their readers swap.

/// A 3 x 3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// A rigid motion: `x -> r x + t`. KITTI's `P_i` maps camera-i coordinates to world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation, orthonormal with determinant 1.
    pub r: Mat3,
    /// Translation in metres: where the moving frame's origin lies in the reference frame.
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

/// `a^-1` by the adjugate, or `None` when `a` is singular (`|det a| <= 1e-12`) or not finite.
pub fn mat_inverse(a: &Mat3) -> Option<Mat3> {
    // The signed cofactor of (i, j): with indices taken cyclically the sign comes out right.
    let c = |i: usize, j: usize| {
        let (i1, i2, j1, j2) = ((i + 1) % 3, (i + 2) % 3, (j + 1) % 3, (j + 2) % 3);
        a[i1][j1] * a[i2][j2] - a[i1][j2] * a[i2][j1]
    };
    let det = a[0][0] * c(0, 0) + a[0][1] * c(0, 1) + a[0][2] * c(0, 2);
    // `>` is false for a NaN determinant too.
    (det.abs() > 1e-12).then(|| std::array::from_fn(|i| std::array::from_fn(|j| c(j, i) / det)))
}

/// Rotation about the x axis by `a` radians (right-handed: y towards z for positive `a`).
pub fn rot_x(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}
/// Rotation about the y axis by `a` radians (right-handed: z towards x for positive `a`).
pub fn rot_y(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}
/// Rotation about the z axis by `a` radians (right-handed: x towards y for positive `a`).
pub fn rot_z(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// `R = Rz(rz) Ry(ry) Rx(rx)`.
pub fn rot_from_euler(e: [f64; 3]) -> Mat3 {
    let (sx, cx) = e[0].sin_cos();
    let (sy, cy) = e[1].sin_cos();
    let (sz, cz) = e[2].sin_cos();
    [
        [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
        [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
        [-sy, cy * sx, cy * cx],
    ]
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

/// `q / |q|`, or `None` for a quaternion of (almost) zero or non-finite norm, which is no
/// rotation.
pub fn unit_quat(q: [f64; 4]) -> Option<[f64; 4]> {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    (n.is_finite() && n >= 1e-6).then(|| q.map(|x| x / n))
}

/// The unit quaternion `[w, x, y, z]` of the rotation `r`, with `w >= 0` (the inverse of
/// [`quat_to_rot`]). Shepperd's method: the largest of the four diagonal combinations is the
/// one taken a square root of, so no component is lost to cancellation.
pub fn rot_to_quat(r: &Mat3) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr >= r[0][0].max(r[1][1]).max(r[2][2]) {
        let w = (1.0 + tr).sqrt() * 0.5;
        let f = 0.25 / w;
        [
            w,
            (r[2][1] - r[1][2]) * f,
            (r[0][2] - r[2][0]) * f,
            (r[1][0] - r[0][1]) * f,
        ]
    } else if r[0][0] >= r[1][1] && r[0][0] >= r[2][2] {
        let x = (1.0 + 2.0 * r[0][0] - tr).sqrt() * 0.5;
        let f = 0.25 / x;
        [
            (r[2][1] - r[1][2]) * f,
            x,
            (r[0][1] + r[1][0]) * f,
            (r[0][2] + r[2][0]) * f,
        ]
    } else if r[1][1] >= r[2][2] {
        let y = (1.0 + 2.0 * r[1][1] - tr).sqrt() * 0.5;
        let f = 0.25 / y;
        [
            (r[0][2] - r[2][0]) * f,
            (r[0][1] + r[1][0]) * f,
            y,
            (r[1][2] + r[2][1]) * f,
        ]
    } else {
        let z = (1.0 + 2.0 * r[2][2] - tr).sqrt() * 0.5;
        let f = 0.25 / z;
        [
            (r[1][0] - r[0][1]) * f,
            (r[0][2] + r[2][0]) * f,
            (r[1][2] + r[2][1]) * f,
            z,
        ]
    };
    if q[0] < 0.0 {
        q.map(|v| -v)
    } else {
        q
    }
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

    /// The exact inverse of the map `x -> r x + t` for any invertible `r`, `None` for a
    /// singular one. Unlike [`Pose::inverse`] (the transpose) it does not assume `r` is
    /// orthonormal, which poses read from files are only to their printed digits: KITTI's
    /// ground truth to about 1e-7.
    pub fn affine_inverse(&self) -> Option<Pose> {
        let ri = mat_inverse(&self.r)?;
        let t = mat_vec(&ri, &self.t);
        Some(Pose {
            r: ri,
            t: [-t[0], -t[1], -t[2]],
        })
    }

    /// `inv(self) * next`: the motion from this frame to `next`, in this frame.
    pub fn relative_to(&self, next: &Pose) -> Pose {
        self.inverse().compose(next)
    }

    /// The 4 x 4 homogeneous matrix `[[r, t], [0, 0, 0, 1]]`, row-major.
    pub fn to_matrix(&self) -> [[f64; 4]; 4] {
        let (r, t) = (&self.r, &self.t);
        [
            [r[0][0], r[0][1], r[0][2], t[0]],
            [r[1][0], r[1][1], r[1][2], t[1]],
            [r[2][0], r[2][1], r[2][2], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// The rotation as a unit quaternion `[w, x, y, z]` with `w >= 0` ([`rot_to_quat`]).
    pub fn quaternion(&self) -> [f64; 4] {
        rot_to_quat(&self.r)
    }

    /// The pose of unit quaternion `q = [w, x, y, z]` and translation `t`.
    pub fn from_quaternion(q: [f64; 4], t: [f64; 3]) -> Pose {
        Pose {
            r: quat_to_rot(q),
            t,
        }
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

/// Spherical interpolation from unit quaternion `a` (`s = 0`) to `b` (`s = 1`) along the
/// shorter arc.
pub fn slerp(a: [f64; 4], b: [f64; 4], s: f64) -> [f64; 4] {
    let mut dot: f64 = (0..4).map(|k| a[k] * b[k]).sum();
    // q and -q are the same rotation: flip to take the short way round.
    let b = if dot < 0.0 {
        dot = -dot;
        b.map(|v| -v)
    } else {
        b
    };
    let (wa, wb) = if dot > 1.0 - 1e-12 {
        (1.0 - s, s)
    } else {
        let th = dot.acos();
        let st = th.sin();
        (((1.0 - s) * th).sin() / st, (s * th).sin() / st)
    };
    let q: [f64; 4] = std::array::from_fn(|k| wa * a[k] + wb * b[k]);
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

/// A relative pose, the network's output for a frame pair: how the camera moved from the
/// previous frame to this one, in the previous frame's camera frame (x right, y down,
/// z forward). The rotation is `R = Rz(rz) Ry(ry) Rx(rx)`; the transform maps points of the
/// new camera frame into the previous one, `P_(i+1) = P_i [R | t]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RelativePose {
    /// Rotation about x (pitch in the camera frame), radians.
    pub rx: f32,
    /// Rotation about y (yaw, the camera's down axis), radians.
    pub ry: f32,
    /// Rotation about z (roll, the viewing axis), radians.
    pub rz: f32,
    /// Translation along x (right), metres.
    pub tx: f32,
    /// Translation along y (down), metres.
    pub ty: f32,
    /// Translation along z (forward), metres.
    pub tz: f32,
}

impl RelativePose {
    /// From the network's layout `[rx, ry, rz, tx, ty, tz]`.
    pub fn from_array(v: [f32; 6]) -> Self {
        let [rx, ry, rz, tx, ty, tz] = v;
        RelativePose {
            rx,
            ry,
            rz,
            tx,
            ty,
            tz,
        }
    }

    /// The network's layout `[rx, ry, rz, tx, ty, tz]`.
    pub fn to_array(self) -> [f32; 6] {
        [self.rx, self.ry, self.rz, self.tx, self.ty, self.tz]
    }

    /// The rigid transform `[R | t]` ([`Pose::from_6vec`] of the values widened to f64).
    pub fn transform(self) -> Pose {
        Pose::from_6vec(&self.to_array().map(f64::from))
    }

    /// The 4 x 4 homogeneous matrix `[[R, t], [0, 0, 0, 1]]`, row-major.
    pub fn to_matrix(self) -> [[f64; 4]; 4] {
        self.transform().to_matrix()
    }

    /// Translation length, metres.
    pub fn distance(self) -> f32 {
        (self.tx * self.tx + self.ty * self.ty + self.tz * self.tz).sqrt()
    }

    /// Whether every value is finite.
    pub fn is_finite(self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

impl From<[f32; 6]> for RelativePose {
    fn from(v: [f32; 6]) -> Self {
        Self::from_array(v)
    }
}

impl From<RelativePose> for [f32; 6] {
    fn from(p: RelativePose) -> Self {
        p.to_array()
    }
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
    fn quaternions_round_trip_through_every_branch_of_shepperd() {
        // Angles near 0 (the trace branch) and near 180 degrees about each axis (the x, y and
        // z branches), plus a general rotation.
        let cases = [
            [0.1, -0.2, 0.3],
            [3.1, 0.05, -0.02],
            [0.02, 3.1, 0.01],
            [0.0, 0.01, -3.1],
            [1.0, -0.7, 2.5],
        ];
        for e in cases {
            let r = rot_from_axis_angle(e);
            let q = rot_to_quat(&r);
            assert!(q[0] >= 0.0);
            assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
            let back = quat_to_rot(q);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((r[i][j] - back[i][j]).abs() < 1e-12, "{e:?}");
                }
            }
        }
        // A rotation of a about z is cos(a/2) + sin(a/2) k.
        let q = rot_to_quat(&rot_z(0.6));
        assert!((q[0] - 0.3f64.cos()).abs() < 1e-15 && (q[3] - 0.3f64.sin()).abs() < 1e-15);
        assert_eq!(unit_quat([0.0, 0.0, 2.0, 0.0]), Some([0.0, 0.0, 1.0, 0.0]));
        assert_eq!(unit_quat([0.0; 4]), None);
        assert_eq!(unit_quat([f64::NAN, 0.0, 0.0, 1.0]), None);
    }

    #[test]
    fn the_affine_inverse_undoes_any_invertible_map() {
        let p = Pose {
            r: [[2.0, 0.5, 0.0], [0.1, 1.0, -0.3], [0.0, 0.2, 0.5]],
            t: [1.0, -2.0, 3.0],
        };
        let q = p.affine_inverse().unwrap().compose(&p);
        for i in 0..3 {
            assert!(q.t[i].abs() < 1e-15);
            for j in 0..3 {
                assert!((q.r[i][j] - f64::from(u8::from(i == j))).abs() < 1e-15);
            }
        }
        // For a rotation it is the transpose.
        let r = Pose {
            r: rot_from_euler([0.3, -0.2, 1.1]),
            t: [4.0, 5.0, 6.0],
        };
        let (a, b) = (r.affine_inverse().unwrap(), r.inverse());
        for i in 0..3 {
            assert!((a.t[i] - b.t[i]).abs() < 1e-14);
            for j in 0..3 {
                assert!((a.r[i][j] - b.r[i][j]).abs() < 1e-15);
            }
        }
        let flat = Pose {
            r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]],
            t: [0.0; 3],
        };
        assert_eq!(flat.affine_inverse(), None);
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

    #[test]
    fn relative_pose_matrix_by_hand() {
        // A quarter turn about y (the camera's down axis) and a metre forward: the new frame's
        // forward axis, column 2 of R = Ry(pi/2), is the old frame's x (right).
        let p = RelativePose {
            ry: std::f32::consts::FRAC_PI_2,
            tz: 1.0,
            ..Default::default()
        };
        let m = p.to_matrix();
        let fwd: Vec<f64> = (0..3).map(|i| m[i][2]).collect();
        for (a, b) in fwd.iter().zip([1.0, 0.0, 0.0]) {
            assert!((a - b).abs() < 1e-7, "{fwd:?}");
        }
        assert_eq!([m[0][3], m[1][3], m[2][3]], [0.0, 0.0, 1.0]);
        assert_eq!(m[3], [0.0, 0.0, 0.0, 1.0]);
        // The array layout round-trips and names the fields in the network's order.
        let a = [0.1, 0.2, 0.3, 4.0, 5.0, 6.0];
        let q = RelativePose::from(a);
        assert_eq!((q.rx, q.rz, q.tx, q.tz), (0.1, 0.3, 4.0, 6.0));
        assert_eq!(<[f32; 6]>::from(q), a);
        assert_eq!(
            RelativePose::from([0.0, 0.0, 0.0, 3.0, 0.0, 4.0]).distance(),
            5.0
        );
    }

    #[test]
    fn slerp_halves_a_turn_and_takes_the_short_way() {
        let a = rot_to_quat(&rot_z(0.2));
        let b = rot_to_quat(&rot_z(1.0));
        let m = slerp(a, b, 0.5);
        let want = rot_to_quat(&rot_z(0.6));
        for k in 0..4 {
            assert!((m[k] - want[k]).abs() < 1e-12, "{m:?}");
        }
        // -b is the same rotation: the result is too.
        let n = slerp(a, b.map(|v| -v), 0.5);
        let (rm, rn) = (quat_to_rot(m), quat_to_rot(n));
        for i in 0..3 {
            for j in 0..3 {
                assert!((rm[i][j] - rn[i][j]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn euler_closed_form_is_the_product_of_the_three_turns() {
        let e = [0.3, -1.1, 2.2];
        let a = rot_from_euler(e);
        let b = mat_mul(&rot_z(e[2]), &mat_mul(&rot_y(e[1]), &rot_x(e[0])));
        for i in 0..3 {
            for j in 0..3 {
                assert!((a[i][j] - b[i][j]).abs() < 1e-15);
            }
        }
    }
}
