//! Rigid-body helpers and the one pose-error convention every comparison of poses uses.
//!
//! A pose is `IsometryMatrix3<f64>` (rotation matrix plus translation). Names follow
//! `a_from_b`: `point_in_a = a_from_b * point_in_b`.
//!
//! **Pose error** of an actual pose against a desired one, both in the same frame A:
//! `e = [p_d − p_a ; log(R_d · R_aᵀ)]`, a 6-vector, metres over radians, expressed in A. It is
//! what a velocity `v = J q̇` in A must supply to close the gap, which is why the controllers
//! and the IK share it.

use nalgebra::{Isometry3, IsometryMatrix3, Matrix3, Matrix4, Rotation3, Translation3, Vector3, Vector6};

/// A rigid transform: rotation matrix plus translation.
pub type Pose = IsometryMatrix3<f64>;

/// Skew-symmetric matrix with `skew(a) * b == a × b`.
#[inline]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation about x by `angle` rad.
pub fn rot_x(angle: f64) -> Rotation3<f64> {
    let (s, c) = angle.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
}

/// Rotation about y by `angle` rad.
pub fn rot_y(angle: f64) -> Rotation3<f64> {
    let (s, c) = angle.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c))
}

/// Rotation about z by `angle` rad.
pub fn rot_z(angle: f64) -> Rotation3<f64> {
    let (s, c) = angle.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
}

/// Pose from a rotation and a translation.
pub fn pose(rotation: Rotation3<f64>, translation: Vector3<f64>) -> Pose {
    Pose::from_parts(Translation3::from(translation), rotation)
}

/// Pure translation.
pub fn translation(x: f64, y: f64, z: f64) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), Rotation3::identity())
}

/// Pure rotation.
pub fn rotation(r: Rotation3<f64>) -> Pose {
    Pose::from_parts(Translation3::identity(), r)
}

/// URDF `rpy`: fixed-axis roll, pitch, yaw, `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> Rotation3<f64> {
    rot_z(yaw) * rot_y(pitch) * rot_x(roll)
}

/// Inverse of [`from_rpy`], exact to rounding also at pitch = ±90°.
pub fn to_rpy(r: &Rotation3<f64>) -> [f64; 3] {
    let m = r.matrix();
    // R = Rz(y) Ry(p) Rx(r): m20 = -sin p, m21 = cos p sin r, m22 = cos p cos r.
    let pitch = (-m[(2, 0)]).atan2((m[(2, 1)].powi(2) + m[(2, 2)].powi(2)).sqrt());
    if m[(2, 1)].abs() < 1e-14 && m[(2, 2)].abs() < 1e-14 {
        // Gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in roll.
        let yaw = 0.0;
        let roll = if pitch > 0.0 {
            m[(0, 1)].atan2(m[(1, 1)])
        } else {
            (-m[(0, 1)]).atan2(m[(1, 1)])
        };
        [roll, pitch, yaw]
    } else {
        let roll = m[(2, 1)].atan2(m[(2, 2)]);
        let yaw = m[(1, 0)].atan2(m[(0, 0)]);
        [roll, pitch, yaw]
    }
}

/// x-y-z Euler angles as the paper uses them: `R = Rx(a) · Ry(b) · Rz(c)` (rad).
pub fn from_euler_xyz(a: f64, b: f64, c: f64) -> Rotation3<f64> {
    rot_x(a) * rot_y(b) * rot_z(c)
}

/// Inverse of [`from_euler_xyz`] with b in [-π/2, π/2].
pub fn to_euler_xyz(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    // m02 = sin b, m12 = -sin a cos b, m22 = cos a cos b, m01 = -cos b sin c, m00 = cos b cos c.
    let b = m[(0, 2)].clamp(-1.0, 1.0).asin();
    // At b = ±90° only a ± c is defined (gimbal lock): take c = 0, then m21 = sin a, m11 = cos a.
    if m[(0, 0)].hypot(m[(0, 1)]) < 1e-12 {
        return Vector3::new(m[(2, 1)].atan2(m[(1, 1)]), b, 0.0);
    }
    let a = (-m[(1, 2)]).atan2(m[(2, 2)]);
    let c = (-m[(0, 1)]).atan2(m[(0, 0)]);
    Vector3::new(a, b, c)
}

/// z-y-x Euler angles (yaw, pitch, roll): `R = Rz(a) · Ry(b) · Rx(c)`, returned as `[a, b, c]`.
pub fn to_euler_zyx(r: &Rotation3<f64>) -> Vector3<f64> {
    let [roll, pitch, yaw] = to_rpy(r);
    Vector3::new(yaw, pitch, roll)
}

/// The rotation vector (axis · angle, angle in [0, π]) of `r`: the SO(3) log map.
///
/// Accurate to rounding for all angles, unlike `acos`-based formulas that lose half the digits
/// near 0 (an angle of 1e-10 rad would read as 0).
pub fn so3_log(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    // 2 sin θ · axis
    let v = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]);
    let cos = 0.5 * (m.trace() - 1.0);
    let sin = 0.5 * v.norm();
    let angle = sin.atan2(cos);
    if cos > -0.9 {
        // θ / (2 sin θ) → 1/2 as θ → 0.
        let scale = if sin < 1e-300 { 0.5 } else { 0.5 * angle / sin };
        return v * scale;
    }
    // Near π: sin θ is small, read the axis from the symmetric part
    // (R + Rᵀ)/2 = cos θ I + (1 − cos θ) a aᵀ.
    let sym = (m + m.transpose()) * 0.5;
    let one_minus_cos = 1.0 - cos;
    let k = (0..3).max_by(|&i, &j| sym[(i, i)].total_cmp(&sym[(j, j)])).unwrap_or(0);
    let mut axis = Vector3::zeros();
    let akk = ((sym[(k, k)] - cos) / one_minus_cos).max(0.0).sqrt();
    for i in 0..3 {
        axis[i] = if i == k {
            akk
        } else {
            sym[(i, k)] / (one_minus_cos * akk)
        };
    }
    // The antisymmetric part fixes the sign (v = 2 sin θ a with sin θ ≥ 0).
    if axis.dot(&v) < 0.0 {
        axis = -axis;
    }
    axis.normalize() * angle
}

/// The SO(3) exponential map of a rotation vector.
pub fn so3_exp(w: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::new(*w)
}

/// The pose error `[p_d − p_a ; log(R_d R_aᵀ)]` (m, rad), expressed in the frame both poses
/// are given in. See the module documentation.
#[inline]
pub fn pose_error(desired: &Pose, actual: &Pose) -> Vector6<f64> {
    let dp = desired.translation.vector - actual.translation.vector;
    let dr = so3_log(&(desired.rotation * actual.rotation.inverse()));
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Homogeneous 4x4 matrix of a pose.
pub fn to_matrix4(p: &Pose) -> Matrix4<f64> {
    p.to_homogeneous()
}

/// Pose from a homogeneous 4x4 matrix, checking that it is one: orthonormal rotation with
/// determinant +1 (to `tol`) and bottom row `[0 0 0 1]`. The rotation is re-orthonormalised.
pub fn from_matrix4(m: &Matrix4<f64>, tol: f64) -> Result<Pose, &'static str> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err("contains NaN or infinity");
    }
    if m[(3, 0)].abs() > tol || m[(3, 1)].abs() > tol || m[(3, 2)].abs() > tol || (m[(3, 3)] - 1.0).abs() > tol {
        return Err("bottom row is not [0, 0, 0, 1]");
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    if (r.transpose() * r - Matrix3::identity()).amax() > tol {
        return Err("rotation block is not orthonormal");
    }
    if r.determinant() < 0.0 {
        return Err("rotation block has determinant -1 (a reflection)");
    }
    // Nearly-rigid input (float32 sources) is projected onto SO(3) by the polar decomposition
    // R = U Vᵀ, so chained products stay exactly orthonormal.
    let rot = if (r.transpose() * r - Matrix3::identity()).amax() <= 1e-14 {
        Rotation3::from_matrix_unchecked(r)
    } else {
        let svd = r.svd(true, true);
        match (svd.u, svd.v_t) {
            (Some(u), Some(v_t)) => Rotation3::from_matrix_unchecked(u * v_t),
            _ => return Err("rotation block could not be orthonormalised"),
        }
    };
    Ok(pose(rot, m.fixed_view::<3, 1>(0, 3).into_owned()))
}

/// Convert a quaternion-based isometry to the rotation-matrix form.
pub fn from_isometry(iso: &Isometry3<f64>) -> Pose {
    pose(iso.rotation.to_rotation_matrix(), iso.translation.vector)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_xyz_round_trips_at_the_gimbal_lock() {
        for b in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2] {
            for (a, c) in [(0.3, 0.0), (-1.2, 0.0), (0.0, 0.0)] {
                let r = from_euler_xyz(a, b, c);
                let e = to_euler_xyz(&r);
                let back = from_euler_xyz(e.x, e.y, e.z);
                assert!((back.matrix() - r.matrix()).amax() < 1e-15, "a {a} b {b}: {e}");
            }
        }
        // A turned hand whose z points along x (R02 = 1): the rotation survives the round trip.
        let r = Rotation3::from_matrix_unchecked(Matrix3::new(0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0));
        let e = to_euler_xyz(&r);
        assert!(
            (from_euler_xyz(e.x, e.y, e.z).matrix() - r.matrix()).amax() < 1e-15,
            "{e}"
        );
    }
    use crate::rng::SplitMix64;

    fn random_rotation(rng: &mut SplitMix64) -> Rotation3<f64> {
        from_rpy(rng.range(-3.1, 3.1), rng.range(-1.5, 1.5), rng.range(-3.1, 3.1))
    }

    #[test]
    fn log_inverts_exp_at_all_angles() {
        let mut rng = SplitMix64::new(7);
        for &angle in &[
            0.0,
            1e-14,
            1e-10,
            1e-5,
            0.3,
            1.0,
            2.0,
            3.0,
            std::f64::consts::PI - 2.65e-6, // 3.14159
            std::f64::consts::PI - 1e-9,
        ] {
            for _ in 0..50 {
                let axis = Vector3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)).normalize();
                let w = axis * angle;
                let back = so3_log(&so3_exp(&w));
                // Rotation vector near π is defined up to sign only when θ = π exactly.
                assert!(
                    (back - w).norm() < 1e-12 * angle.max(1.0),
                    "angle {angle}: {w} vs {back}"
                );
            }
        }
    }

    #[test]
    fn log_of_tiny_rotation_keeps_its_digits() {
        let w = Vector3::new(3e-11, -2e-11, 1e-11);
        let back = so3_log(&so3_exp(&w));
        assert!((back - w).norm() < 1e-24, "{back}");
    }

    #[test]
    fn rpy_round_trip_including_gimbal_lock() {
        let mut rng = SplitMix64::new(3);
        for i in 0..2000 {
            let mut r = random_rotation(&mut rng);
            if i % 10 == 0 {
                r = from_rpy(
                    rng.range(-3.0, 3.0),
                    std::f64::consts::FRAC_PI_2 * if i % 20 == 0 { 1.0 } else { -1.0 },
                    rng.range(-3.0, 3.0),
                );
            }
            let [a, b, c] = to_rpy(&r);
            let back = from_rpy(a, b, c);
            assert!((back.matrix() - r.matrix()).amax() < 1e-15 * 4.0, "{r} vs {back}");
        }
    }

    #[test]
    fn euler_xyz_matches_its_definition() {
        let (a, b, c) = (0.1, -0.4, 0.7);
        let r = from_euler_xyz(a, b, c);
        // Rx(a) Ry(b) Rz(c) written out by hand for b: element (0,2) is sin b.
        assert!((r.matrix()[(0, 2)] - b.sin()).abs() < 1e-16);
        let e = to_euler_xyz(&r);
        assert!((e - Vector3::new(a, b, c)).amax() < 1e-15);
        let z = to_euler_zyx(&(rot_z(0.3) * rot_y(0.2) * rot_x(-0.1)));
        assert!((z - Vector3::new(0.3, 0.2, -0.1)).amax() < 1e-15);
    }

    #[test]
    fn pose_error_is_first_order_velocity() {
        // For a small motion over dt with twist (v, w), the error of the moved pose against the
        // original is (v dt, w dt) to first order.
        let a = pose(from_rpy(0.3, -0.2, 1.1), Vector3::new(0.1, 0.2, 0.3));
        let (v, w, dt) = (Vector3::new(0.3, -0.1, 0.2), Vector3::new(-0.5, 0.4, 0.1), 1e-7);
        let b = pose(so3_exp(&(w * dt)) * a.rotation, a.translation.vector + v * dt);
        let e = pose_error(&b, &a) / dt;
        assert!((e.fixed_rows::<3>(0) - v).norm() < 1e-8);
        assert!((e.fixed_rows::<3>(3) - w).norm() < 1e-6);
    }

    #[test]
    fn from_matrix4_rejects_non_rigid() {
        let mut m = Matrix4::identity();
        assert!(from_matrix4(&m, 1e-9).is_ok());
        m[(0, 0)] = 2.0;
        assert!(from_matrix4(&m, 1e-9).is_err());
        let mut m = Matrix4::identity();
        m[(2, 2)] = -1.0;
        assert_eq!(
            from_matrix4(&m, 1e-9).unwrap_err(),
            "rotation block has determinant -1 (a reflection)"
        );
        let mut m = Matrix4::identity();
        m[(3, 0)] = 1.0;
        assert!(from_matrix4(&m, 1e-9).is_err());
        let mut m = Matrix4::identity();
        m[(1, 3)] = f64::NAN;
        assert!(from_matrix4(&m, 1e-9).is_err());
    }

    #[test]
    fn from_matrix4_projects_nearly_rigid_rotations_exactly() {
        // A half-turn (far from the identity) perturbed at the 1e-8 level, as float32 data is.
        let r = from_rpy(3.1, -0.4, 2.0);
        let mut m = pose(r, Vector3::new(0.1, 0.2, 0.3)).to_homogeneous();
        m[(0, 1)] += 3e-8;
        m[(2, 0)] -= 2e-8;
        let p = from_matrix4(&m, 1e-6).unwrap();
        let rr = p.rotation.matrix();
        assert!((rr.transpose() * rr - Matrix3::identity()).amax() < 1e-15);
        assert!((rr - r.matrix()).amax() < 1e-7);
        // Exactly rigid input passes through untouched.
        let exact = pose(r, Vector3::zeros());
        assert_eq!(
            from_matrix4(&exact.to_homogeneous(), 1e-6).unwrap().rotation,
            exact.rotation
        );
    }
}
