//! Pose maths of spec section 2: a relative pose `[rx, ry, rz, tx, ty, tz]` as the transform
//! `[R(r) | t]` with `R = Rz(rz) Ry(ry) Rx(rx)`, and trajectories chained from the identity by
//! `P_(i+1) = P_i [R(r) | t]`. In f64, so that long trajectories do not drift by rounding.

/// A rigid transform `[R | t]` as the top three rows of its 4x4 matrix, row-major: rotation in
/// columns 0..3, translation (m) in column 3. The bottom row is `[0, 0, 0, 1]`.
pub type Pose = [[f64; 4]; 3];

/// The identity transform.
pub const IDENTITY: Pose = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
];

/// `Rz(rz) Ry(ry) Rx(rx)` of Euler angles in radians.
pub fn rotation(rx: f64, ry: f64, rz: f64) -> [[f64; 3]; 3] {
    let (sx, cx) = rx.sin_cos();
    let (sy, cy) = ry.sin_cos();
    let (sz, cz) = rz.sin_cos();
    [
        [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
        [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
        [-sy, cy * sx, cy * cx],
    ]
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

    /// The rigid transform `[R | t]` as its top three rows ([`Pose`]).
    pub fn transform(self) -> Pose {
        from_relative(&self.to_array())
    }

    /// The 4 x 4 homogeneous matrix `[[R, t], [0, 0, 0, 1]]`, row-major.
    pub fn to_matrix(self) -> [[f64; 4]; 4] {
        let p = self.transform();
        [p[0], p[1], p[2], [0.0, 0.0, 0.0, 1.0]]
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

/// The transform of a relative pose `[rx, ry, rz, tx, ty, tz]` (radians, metres).
pub fn from_relative(v: &[f32; 6]) -> Pose {
    let r = rotation(v[0] as f64, v[1] as f64, v[2] as f64);
    let mut p = [[0.0; 4]; 3];
    for i in 0..3 {
        p[i][..3].copy_from_slice(&r[i]);
        p[i][3] = v[3 + i] as f64;
    }
    p
}

/// `a b`, the transform `b` applied in `a`'s frame.
pub fn compose(a: &Pose, b: &Pose) -> Pose {
    let mut c = [[0.0; 4]; 3];
    for i in 0..3 {
        for j in 0..4 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum::<f64>();
        }
        c[i][3] += a[i][3];
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
