//! Wrenches on a grasped payload: the grasp matrix, load sharing between the hands, and the
//! internal (squeeze) wrench.
//!
//! A wrench is `[f; m]` (N, N·m), a force and a moment about a stated point, in torso axes.
//! With the hands at r_i from the payload centre, the grasp matrix `G = [W_1 W_2]`,
//! `W_i = [[I, 0], [S(r_i), I]]`, maps the stacked hand wrenches on the payload (each about its
//! own grasp point) to the net wrench about the centre. The internal wrench is the part of the
//! hand wrenches that does nothing to the payload: `h_I = (I − G⁺G) h`.

use nalgebra::{Matrix6, SMatrix, SVector, Vector3, Vector6};

use crate::se3::{Pose, skew};

/// Moves a wrench from point `from` to point `to` (same axes): the force is unchanged, the
/// moment gains `(from − to) × f`.
#[inline]
pub fn transport(w: &Vector6<f64>, from: &Vector3<f64>, to: &Vector3<f64>) -> Vector6<f64> {
    let f = Vector3::new(w[0], w[1], w[2]);
    let m = Vector3::new(w[3], w[4], w[5]) + (from - to).cross(&f);
    Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
}

/// Rotates both parts of a wrench (or twist) by `r`.
#[inline]
pub fn rotate(w: &Vector6<f64>, r: &nalgebra::Rotation3<f64>) -> Vector6<f64> {
    let f = r * Vector3::new(w[0], w[1], w[2]);
    let m = r * Vector3::new(w[3], w[4], w[5]);
    Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
}

/// The grasp matrix of two point grasps at `grasp_points` on a payload centred at `centre`.
pub fn grasp_matrix(centre: &Vector3<f64>, grasp_points: &[Vector3<f64>; 2]) -> SMatrix<f64, 6, 12> {
    let mut g = SMatrix::<f64, 6, 12>::zeros();
    for (i, p) in grasp_points.iter().enumerate() {
        let mut w = Matrix6::identity();
        w.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&(p - centre)));
        g.fixed_view_mut::<6, 6>(0, 6 * i).copy_from(&w);
    }
    g
}

/// `G⁺ = Gᵀ (G Gᵀ)⁻¹`: the minimum-norm hand wrenches that produce a payload wrench.
pub fn grasp_pinv(g: &SMatrix<f64, 6, 12>) -> SMatrix<f64, 12, 6> {
    let ggt: Matrix6<f64> = g * g.transpose();
    // G Gᵀ = diag(2I, …) + couplings: always positive definite for two distinct grasps.
    let inv = ggt.cholesky().map(|c| c.inverse()).unwrap_or_else(Matrix6::zeros);
    g.transpose() * inv
}

/// The wrench (about the payload centre, torso axes) the hands together must apply for the
/// payload to move with linear acceleration `a` (of its centre) and angular velocity and
/// acceleration `w`, `alpha`, under `gravity`. `inertia` is about the centre, torso axes.
pub fn required_payload_wrench(
    mass: f64,
    inertia: &nalgebra::Matrix3<f64>,
    a: &Vector3<f64>,
    w: &Vector3<f64>,
    alpha: &Vector3<f64>,
    gravity: &Vector3<f64>,
) -> Vector6<f64> {
    let f = (a - gravity) * mass;
    let m = inertia * alpha + w.cross(&(inertia * w));
    Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
}

/// Load sharing: each hand's wrench on the payload (about its grasp point, torso axes) that
/// together give `required` with no internal wrench.
pub fn share_load(payload: &Pose, grasp_points: &[Vector3<f64>; 2], required: &Vector6<f64>) -> [Vector6<f64>; 2] {
    let g = grasp_matrix(&payload.translation.vector, grasp_points);
    let h: SVector<f64, 12> = grasp_pinv(&g) * required;
    [h.fixed_rows::<6>(0).into_owned(), h.fixed_rows::<6>(6).into_owned()]
}

/// Internal wrench of a pair of hand wrenches on the payload and its squeeze.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InternalWrench {
    /// `(I − G⁺G) h`, stacked per hand, each about its grasp point (torso axes).
    pub per_hand: [Vector6<f64>; 2],
    /// Squeeze `½ (f_1 − f_2) · e_12` (N), e_12 the unit vector from grasp 1 to grasp 2;
    /// positive when the hands press the payload together.
    pub squeeze_n: f64,
    /// |internal force| and |internal moment| of hand 1's share (N, N·m); hand 2's are equal
    /// and opposite for the force.
    pub force_norm_n: f64,
    pub moment_norm_nm: f64,
}

/// Decomposes the hands' wrenches on the payload (about their grasp points, torso axes).
pub fn internal_wrench(
    centre: &Vector3<f64>,
    grasp_points: &[Vector3<f64>; 2],
    on_payload: &[Vector6<f64>; 2],
) -> InternalWrench {
    let g = grasp_matrix(centre, grasp_points);
    let mut h = SVector::<f64, 12>::zeros();
    h.fixed_rows_mut::<6>(0).copy_from(&on_payload[0]);
    h.fixed_rows_mut::<6>(6).copy_from(&on_payload[1]);
    let hi = h - grasp_pinv(&g) * (g * h);
    let per_hand = [hi.fixed_rows::<6>(0).into_owned(), hi.fixed_rows::<6>(6).into_owned()];
    let e12 = (grasp_points[1] - grasp_points[0]).normalize();
    let f = |w: &Vector6<f64>| Vector3::new(w[0], w[1], w[2]);
    let squeeze = 0.5 * (f(&on_payload[0]) - f(&on_payload[1])).dot(&e12);
    InternalWrench {
        per_hand,
        squeeze_n: squeeze,
        force_norm_n: f(&per_hand[0]).norm(),
        moment_norm_nm: Vector3::new(per_hand[0][3], per_hand[0][4], per_hand[0][5]).norm(),
    }
}

/// The grasp matrix and its pseudo-inverse in the payload's own frame, where they are
/// constant: world wrenches are rotated in and out instead of rebuilding G⁺ every step.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspGeometry {
    /// Grasp points in the payload frame (m).
    pub points: [Vector3<f64>; 2],
    g: SMatrix<f64, 6, 12>,
    pinv: SMatrix<f64, 12, 6>,
}

impl GraspGeometry {
    /// From `payload_from_hand` of both grasps.
    pub fn new(payload_from_hand: &[Pose; 2]) -> Self {
        let points = [
            payload_from_hand[0].translation.vector,
            payload_from_hand[1].translation.vector,
        ];
        let g = grasp_matrix(&Vector3::zeros(), &points);
        GraspGeometry {
            points,
            pinv: grasp_pinv(&g),
            g,
        }
    }

    /// The grasp points in the torso frame for a payload at `payload`.
    pub fn points_in(&self, payload: &Pose) -> [Vector3<f64>; 2] {
        self.points.map(|p| (payload * nalgebra::Point3::from(p)).coords)
    }

    /// [`share_load`] for a payload at `payload` (torso axes in and out).
    pub fn share(&self, payload: &Pose, required: &Vector6<f64>) -> [Vector6<f64>; 2] {
        let back = payload.rotation;
        let h: SVector<f64, 12> = self.pinv * rotate(required, &back.inverse());
        [
            rotate(&h.fixed_rows::<6>(0).into_owned(), &back),
            rotate(&h.fixed_rows::<6>(6).into_owned(), &back),
        ]
    }

    /// [`internal_wrench`] for a payload at `payload`; `on_payload` about the grasp points,
    /// torso axes.
    pub fn internal(&self, payload: &Pose, on_payload: &[Vector6<f64>; 2]) -> InternalWrench {
        let back = payload.rotation;
        let into = back.inverse();
        let mut h = SVector::<f64, 12>::zeros();
        h.fixed_rows_mut::<6>(0).copy_from(&rotate(&on_payload[0], &into));
        h.fixed_rows_mut::<6>(6).copy_from(&rotate(&on_payload[1], &into));
        let hi = h - self.pinv * (self.g * h);
        let per_hand = [
            rotate(&hi.fixed_rows::<6>(0).into_owned(), &back),
            rotate(&hi.fixed_rows::<6>(6).into_owned(), &back),
        ];
        let e12 = back * (self.points[1] - self.points[0]).normalize();
        let f = |w: &Vector6<f64>| Vector3::new(w[0], w[1], w[2]);
        InternalWrench {
            per_hand,
            squeeze_n: 0.5 * (f(&on_payload[0]) - f(&on_payload[1])).dot(&e12),
            force_norm_n: f(&per_hand[0]).norm(),
            moment_norm_nm: Vector3::new(per_hand[0][3], per_hand[0][4], per_hand[0][5]).norm(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (Vector3<f64>, [Vector3<f64>; 2]) {
        let c = Vector3::new(0.6, 0.0, 0.27);
        (
            c,
            [c + Vector3::new(0.01, 0.2, -0.02), c + Vector3::new(-0.01, -0.2, 0.03)],
        )
    }

    #[test]
    fn grasp_matrix_sums_forces_and_moments_about_the_centre() {
        let (c, p) = setup();
        let g = grasp_matrix(&c, &p);
        let w1 = Vector6::new(1.0, -2.0, 3.0, 0.1, 0.2, -0.3);
        let w2 = Vector6::new(-4.0, 5.0, 0.5, -0.2, 0.0, 0.4);
        let mut h = SVector::<f64, 12>::zeros();
        h.fixed_rows_mut::<6>(0).copy_from(&w1);
        h.fixed_rows_mut::<6>(6).copy_from(&w2);
        let by_hand = transport(&w1, &p[0], &c) + transport(&w2, &p[1], &c);
        assert!((g * h - by_hand).amax() < 1e-15);
        assert!((g * grasp_pinv(&g) - Matrix6::identity()).amax() < 1e-14);
    }

    #[test]
    fn shared_load_is_equal_for_symmetric_grasps_and_has_no_internal_part() {
        let c = Vector3::new(0.6, 0.0, 0.27);
        let p = [c + Vector3::new(0.0, 0.2, 0.0), c - Vector3::new(0.0, 0.2, 0.0)];
        let payload = crate::se3::translation(c.x, c.y, c.z);
        let req = required_payload_wrench(
            10.0,
            &nalgebra::Matrix3::identity(),
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, -9.81),
        );
        assert!((req - Vector6::new(0.0, 0.0, 98.1, 0.0, 0.0, 0.0)).amax() < 1e-12);
        let share = share_load(&payload, &p, &req);
        for s in &share {
            assert!((s - Vector6::new(0.0, 0.0, 49.05, 0.0, 0.0, 0.0)).amax() < 1e-12, "{s}");
        }
        let iw = internal_wrench(&c, &p, &share);
        assert!(iw.force_norm_n < 1e-12 && iw.moment_norm_nm < 1e-12 && iw.squeeze_n.abs() < 1e-12);
    }

    #[test]
    fn payload_frame_geometry_matches_the_direct_formulas() {
        let payload = crate::se3::pose(crate::se3::from_rpy(0.3, -0.4, 1.2), Vector3::new(0.6, 0.1, 0.27));
        let grasps = [
            crate::se3::pose(crate::se3::from_rpy(-1.5, 0.0, 0.1), Vector3::new(0.01, 0.2, -0.02)),
            crate::se3::pose(crate::se3::from_rpy(1.5, 0.2, 0.0), Vector3::new(-0.01, -0.2, 0.03)),
        ];
        let geo = GraspGeometry::new(&grasps);
        let pts = geo.points_in(&payload);
        assert!((pts[0] - (payload * grasps[0]).translation.vector).amax() < 1e-15);
        let req = Vector6::new(1.0, -2.0, 98.1, 0.3, -0.2, 0.5);
        let (a, b) = (geo.share(&payload, &req), share_load(&payload, &pts, &req));
        assert!((a[0] - b[0]).amax() < 1e-12 && (a[1] - b[1]).amax() < 1e-12);
        let w = [
            Vector6::new(3.0, 1.0, 50.0, 0.5, 2.0, -1.0),
            Vector6::new(-2.0, 0.5, 47.0, -0.2, 1.0, 0.3),
        ];
        let (x, y) = (
            geo.internal(&payload, &w),
            internal_wrench(&payload.translation.vector, &pts, &w),
        );
        assert!((x.per_hand[0] - y.per_hand[0]).amax() < 1e-12 && (x.per_hand[1] - y.per_hand[1]).amax() < 1e-12);
        assert!((x.squeeze_n - y.squeeze_n).abs() < 1e-12);
    }

    #[test]
    fn a_pure_squeeze_is_all_internal() {
        let (c, p) = setup();
        let e = (p[1] - p[0]).normalize();
        let f = 7.0;
        // Hand 1 pushes towards hand 2 and vice versa: compression.
        let w = [
            Vector6::new(f * e.x, f * e.y, f * e.z, 0.0, 0.0, 0.0),
            Vector6::new(-f * e.x, -f * e.y, -f * e.z, 0.0, 0.0, 0.0),
        ];
        let iw = internal_wrench(&c, &p, &w);
        assert!((iw.squeeze_n - f).abs() < 1e-12);
        assert!((iw.per_hand[0] - w[0]).amax() < 1e-12 && (iw.per_hand[1] - w[1]).amax() < 1e-12);
        let g = grasp_matrix(&c, &p);
        let mut h = SVector::<f64, 12>::zeros();
        h.fixed_rows_mut::<6>(0).copy_from(&iw.per_hand[0]);
        h.fixed_rows_mut::<6>(6).copy_from(&iw.per_hand[1]);
        assert!((g * h).amax() < 1e-12, "internal wrenches cancel on the payload");
    }
}
