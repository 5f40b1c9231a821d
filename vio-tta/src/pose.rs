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
