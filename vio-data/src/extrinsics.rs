//! Where the IMU sits relative to the camera, in space and in time, and how its samples
//! become the network's body-frame samples.
//!
//! # Frames of reference
//!
//! | frame | axes | what it is |
//! |---|---|---|
//! | `{I}` IMU | the sensor's own axes | where the IMU measures; Kalibr's `imu0` |
//! | `{C}` camera | x right, y down, z forward | the image's frame; Kalibr's `cam0` |
//! | `{B}` body | x forward, y left, z up | the network's: KITTI's IMU frame, in which it was trained |
//!
//! - `C_T_I`, Kalibr's `T_cam_imu` ([`Extrinsics::t_cam_imu`]), maps IMU coordinates to camera
//!   coordinates: `p_C = C_R_I p_I + C_p_I`, where `C_p_I` is the IMU's origin in the camera
//!   frame. Its columns are the IMU's axes in camera coordinates.
//! - `B_R_C` ([`R_BODY_CAM`]) is fixed by convention: body x = camera z, body y = -camera x,
//!   body z = -camera y (the camera looks along the body's x axis, upright). The body frame
//!   is attached to the camera, not to the vehicle: a camera pitched down by 10 degrees has
//!   a body frame pitched down by 10 degrees, as the view it sees is.
//! - A vector measured in `{I}` (the specific force, the angular rate) is in `{B}`:
//!   `v_B = B_R_C C_R_I v_I` ([`Extrinsics::to_body`]).
//!
//! The translation `C_p_I` (the lever arm) is not used: the angular rate is the same at
//! every point of a rigid body, and the specific force at the camera differs from the IMU's
//! only by `alpha x r + w x (w x r)` (`r` the lever arm; about 0.1 m/s^2 for 10 cm at
//! 1 rad/s), small beside the accelerations of a vehicle and ignored here.
//!
//! # Clocks
//!
//! Kalibr's convention: `t_imu = t_cam + timeshift_cam_imu`, where one instant is stamped
//! `t_cam` by the camera's clock and `t_imu` by the IMU's. The network works on the camera's
//! clock (frames keep their own stamps), so an IMU sample stamped `t_imu` is at camera time
//! `t_imu - timeshift_cam_imu` ([`Extrinsics::imu_time_to_camera`]).

use crate::pose::{mat_mul, mat_vec, transpose, Mat3, Pose};
use crate::ImuSample;

/// `B_R_C`: the camera's axes in body coordinates (its columns are camera x, y, z as body
/// vectors): camera x = -body y, camera y = -body z, camera z = body x.
pub const R_BODY_CAM: Mat3 = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]];

/// The largest entry of `R R^T - I` accepted for a rotation read from a file (printed to 4
/// or more digits).
pub const MAX_ROTATION_ERROR: f64 = 1e-3;

/// What is wrong with an [`Extrinsics`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ExtrinsicsError {
    /// A value is NaN or infinite.
    #[error("the extrinsics hold a value that is not finite")]
    NotFinite,
    /// The rotation part is not a rotation: `R R^T` is `deviation` away from the identity
    /// (largest entry), or its determinant is not positive.
    #[error(
        "T_cam_imu's rotation is not a rotation (|R R^T - I| = {deviation:.2e}, det = {det:.6})"
    )]
    Rotation {
        /// The largest entry of `R R^T - I`.
        deviation: f64,
        /// The determinant.
        det: f64,
    },
}

/// The IMU's mounting relative to the camera (`T_cam_imu`) and its clock offset, as Kalibr
/// calibrates them (see the module docs for the frames and the time convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extrinsics {
    /// `C_T_I`: maps IMU coordinates to camera coordinates (Kalibr's `T_cam_imu`).
    pub t_cam_imu: Pose,
    /// Seconds such that `t_imu = t_cam + timeshift_cam_imu` (Kalibr's).
    pub timeshift_cam_imu: f64,
}

impl Default for Extrinsics {
    fn default() -> Self {
        Extrinsics::aligned()
    }
}

impl Extrinsics {
    /// The extrinsics `t_cam_imu` and `timeshift_cam_imu`, checked ([`Extrinsics::validate`]).
    pub fn new(t_cam_imu: Pose, timeshift_cam_imu: f64) -> Result<Extrinsics, ExtrinsicsError> {
        let e = Extrinsics {
            t_cam_imu,
            timeshift_cam_imu,
        };
        e.validate()?;
        Ok(e)
    }

    /// An IMU already in the network's body frame, on the camera's clock: `C_R_I` is
    /// `R_BODY_CAM^T`, no lever arm, no time shift. [`Extrinsics::to_body`] then changes
    /// nothing.
    pub fn aligned() -> Extrinsics {
        Extrinsics {
            t_cam_imu: Pose {
                r: transpose(&R_BODY_CAM),
                t: [0.0; 3],
            },
            timeshift_cam_imu: 0.0,
        }
    }

    /// The extrinsics of an IMU whose axes are given in body coordinates (`B_R_I`, its
    /// columns the IMU's axes as body vectors), for users who know how the IMU is mounted
    /// rather than a Kalibr `T_cam_imu`.
    pub fn from_body_imu(
        r_body_imu: Mat3,
        timeshift_cam_imu: f64,
    ) -> Result<Extrinsics, ExtrinsicsError> {
        Extrinsics::new(
            Pose {
                r: mat_mul(&transpose(&R_BODY_CAM), &r_body_imu),
                t: [0.0; 3],
            },
            timeshift_cam_imu,
        )
    }

    /// Errors unless every value is finite and the rotation part is a rotation to within
    /// [`MAX_ROTATION_ERROR`].
    pub fn validate(&self) -> Result<(), ExtrinsicsError> {
        let r = &self.t_cam_imu.r;
        let finite = r.iter().flatten().all(|v| v.is_finite())
            && self.t_cam_imu.t.iter().all(|v| v.is_finite())
            && self.timeshift_cam_imu.is_finite();
        if !finite {
            return Err(ExtrinsicsError::NotFinite);
        }
        let rrt = mat_mul(r, &transpose(r));
        let mut deviation = 0.0f64;
        for (i, row) in rrt.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                let id = if i == j { 1.0 } else { 0.0 };
                deviation = deviation.max((v - id).abs());
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if deviation > MAX_ROTATION_ERROR || det <= 0.0 {
            return Err(ExtrinsicsError::Rotation { deviation, det });
        }
        Ok(())
    }

    /// `B_R_I = B_R_C C_R_I`: the IMU's axes in body coordinates.
    pub fn r_body_imu(&self) -> Mat3 {
        mat_mul(&R_BODY_CAM, &self.t_cam_imu.r)
    }

    /// The camera-clock time of IMU stamp `t_imu`: `t_imu - timeshift_cam_imu`.
    pub fn imu_time_to_camera(&self, t_imu: f64) -> f64 {
        t_imu - self.timeshift_cam_imu
    }

    /// The IMU-clock time of camera stamp `t_cam`: `t_cam + timeshift_cam_imu`.
    pub fn camera_time_to_imu(&self, t_cam: f64) -> f64 {
        t_cam + self.timeshift_cam_imu
    }

    /// A sample measured in the IMU's frame and stamped by its clock, as the network takes it:
    /// both vectors rotated by `B_R_I` (computed in f64), the time moved to the camera's clock.
    pub fn to_body(&self, s: &ImuSample) -> ImuSample {
        rotate(&self.r_body_imu(), s, self.imu_time_to_camera(s.time))
    }

    /// The inverse of [`Extrinsics::to_body`]: a body-frame sample on the camera's clock as
    /// the mounted IMU would have measured and stamped it (for simulated recordings).
    pub fn from_body(&self, s: &ImuSample) -> ImuSample {
        rotate(
            &transpose(&self.r_body_imu()),
            s,
            self.camera_time_to_imu(s.time),
        )
    }
}

fn rotate(r: &Mat3, s: &ImuSample, time: f64) -> ImuSample {
    let v = s.values.map(f64::from);
    let a = mat_vec(r, &[v[0], v[1], v[2]]);
    let w = mat_vec(r, &[v[3], v[4], v[5]]);
    ImuSample::from_parts(time, a.map(|x| x as f32), w.map(|x| x as f32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::{rot_x, rot_z};

    #[test]
    fn aligned_changes_nothing() {
        let e = Extrinsics::aligned();
        e.validate().unwrap();
        let s = ImuSample::new(3.5, [0.1, -0.2, 9.81, 0.01, 0.02, -0.03]);
        assert_eq!(e.to_body(&s), s);
        assert_eq!(e.from_body(&s), s);
        assert_eq!(Extrinsics::default(), e);
    }

    /// The camera's own axes as IMU axes (`C_R_I = I`): an IMU x reading (the camera's right)
    /// is body -y, a y reading (down) body -z, a z reading (forward) body +x.
    #[test]
    fn an_imu_on_the_camera_axes() {
        let e = Extrinsics::new(Pose::IDENTITY, 0.0).unwrap();
        let s = ImuSample::new(0.0, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let b = e.to_body(&s);
        assert_eq!(b.values, [3.0, -1.0, -2.0, 6.0, -4.0, -5.0]);
    }

    /// A hand-computed mounting: an IMU turned 90 degrees about body z (its x axis along body
    /// y, its y axis along body -x) reads gravity unchanged and a yaw rate unchanged, and
    /// a forward acceleration (body x) on its -y axis.
    #[test]
    fn a_yawed_imu() {
        let half_pi = std::f64::consts::FRAC_PI_2;
        let e = Extrinsics::from_body_imu(rot_z(half_pi), 0.01).unwrap();
        // Body: 2 m/s^2 forward, gravity up, 0.3 rad/s yaw. The IMU reads a = [0, -2, 9.81].
        let imu = ImuSample::new(10.01, [0.0, -2.0, 9.81, 0.0, 0.0, 0.3]);
        let b = e.to_body(&imu);
        let want = [2.0, 0.0, 9.81, 0.0, 0.0, 0.3];
        for (g, w) in b.values.iter().zip(want) {
            assert!((g - w).abs() < 1e-6, "{:?}", b.values);
        }
        // Stamped 10.01 by the IMU, 10 ms late: 10.00 on the camera's clock.
        assert!((b.time - 10.0).abs() < 1e-12);
        let back = e.from_body(&b);
        assert!((back.time - imu.time).abs() < 1e-12);
        for (g, w) in back.values.iter().zip(imu.values) {
            assert!((g - w).abs() < 1e-6);
        }
    }

    #[test]
    fn bad_extrinsics_are_errors() {
        let mut p = Pose::IDENTITY;
        p.r[0][0] = 1.01;
        assert!(matches!(
            Extrinsics::new(p, 0.0),
            Err(ExtrinsicsError::Rotation { .. })
        ));
        // A reflection.
        let mut p = Pose::IDENTITY;
        p.r[2][2] = -1.0;
        assert!(matches!(
            Extrinsics::new(p, 0.0),
            Err(ExtrinsicsError::Rotation { .. })
        ));
        assert_eq!(
            Extrinsics::new(Pose::IDENTITY, f64::NAN),
            Err(ExtrinsicsError::NotFinite)
        );
        // Printed to 4 digits is accepted.
        let mut r = rot_x(0.3);
        for v in r.iter_mut().flatten() {
            *v = (*v * 1e4).round() / 1e4;
        }
        assert!(Extrinsics::new(Pose { r, t: [0.0; 3] }, 0.0).is_ok());
    }
}
