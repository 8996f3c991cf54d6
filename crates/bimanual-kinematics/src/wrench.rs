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
/// together give `required` with no internal wrench; `grasp_points` in the torso frame.
/// [`GraspGeometry::share`] with the grasp points brought into the payload frame.
pub fn share_load(payload: &Pose, grasp_points: &[Vector3<f64>; 2], required: &Vector6<f64>) -> [Vector6<f64>; 2] {
    let local = grasp_points.map(|p| payload.rotation.inverse() * (p - payload.translation.vector));
    GraspGeometry::from_points(local).share(payload, required)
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
    /// |internal moment| of hand 1's share (N·m), about its grasp point.
    pub moment_norm_nm: f64,
}

/// Decomposes the hands' wrenches on the payload (about their grasp points, torso axes), for
/// a payload centred at `centre`: [`GraspGeometry::internal`] with torso-aligned payload axes.
pub fn internal_wrench(
    centre: &Vector3<f64>,
    grasp_points: &[Vector3<f64>; 2],
    on_payload: &[Vector6<f64>; 2],
) -> InternalWrench {
    let payload = crate::se3::translation(centre.x, centre.y, centre.z);
    GraspGeometry::from_points(grasp_points.map(|p| p - centre)).internal(&payload, on_payload)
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
        GraspGeometry::from_points([
            payload_from_hand[0].translation.vector,
            payload_from_hand[1].translation.vector,
        ])
    }

    /// From the grasp points in the payload frame (m).
    pub fn from_points(points: [Vector3<f64>; 2]) -> Self {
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

    /// Load sharing for a payload at `payload`: each hand's wrench on the payload (about its
    /// grasp point, torso axes) that together give `required` (about the centre, torso axes)
    /// with no internal wrench, `G⁺ required` computed in the payload frame.
    pub fn share(&self, payload: &Pose, required: &Vector6<f64>) -> [Vector6<f64>; 2] {
        let back = payload.rotation;
        let h: SVector<f64, 12> = self.pinv * rotate(required, &back.inverse());
        [
            rotate(&h.fixed_rows::<6>(0).into_owned(), &back),
            rotate(&h.fixed_rows::<6>(6).into_owned(), &back),
        ]
    }

    /// The internal part `(I − G⁺G) h` of the hands' wrenches `on_payload` (about the grasp
    /// points, torso axes) for a payload at `payload`, and the squeeze.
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
    fn payload_frame_geometry_matches_the_world_frame_formulas() {
        // Reference: G and G⁺ built in the torso frame at the payload's pose, h = G⁺ w and
        // h_I = (I − G⁺G) h, independent of the payload-frame implementation.
        let payload = crate::se3::pose(crate::se3::from_rpy(0.3, -0.4, 1.2), Vector3::new(0.6, 0.1, 0.27));
        let grasps = [
            crate::se3::pose(crate::se3::from_rpy(-1.5, 0.0, 0.1), Vector3::new(0.01, 0.2, -0.02)),
            crate::se3::pose(crate::se3::from_rpy(1.5, 0.2, 0.0), Vector3::new(-0.01, -0.2, 0.03)),
        ];
        let geo = GraspGeometry::new(&grasps);
        let pts = geo.points_in(&payload);
        assert!((pts[0] - (payload * grasps[0]).translation.vector).amax() < 1e-15);
        let g = grasp_matrix(&payload.translation.vector, &pts);
        let pinv = grasp_pinv(&g);
        let stack = |w: &[Vector6<f64>; 2]| {
            let mut h = SVector::<f64, 12>::zeros();
            h.fixed_rows_mut::<6>(0).copy_from(&w[0]);
            h.fixed_rows_mut::<6>(6).copy_from(&w[1]);
            h
        };
        let req = Vector6::new(1.0, -2.0, 98.1, 0.3, -0.2, 0.5);
        let h = pinv * req;
        for a in [geo.share(&payload, &req), share_load(&payload, &pts, &req)] {
            assert!((stack(&a) - h).amax() < 1e-12);
        }
        let w = [
            Vector6::new(3.0, 1.0, 50.0, 0.5, 2.0, -1.0),
            Vector6::new(-2.0, 0.5, 47.0, -0.2, 1.0, 0.3),
        ];
        let hi = stack(&w) - pinv * (g * stack(&w));
        let e12 = (pts[1] - pts[0]).normalize();
        let squeeze = 0.5 * (w[0].fixed_rows::<3>(0) - w[1].fixed_rows::<3>(0)).dot(&e12);
        let x = geo.internal(&payload, &w);
        assert!((stack(&x.per_hand) - hi).amax() < 1e-12);
        assert!((x.squeeze_n - squeeze).abs() < 1e-12);
        assert!((x.force_norm_n - hi.fixed_rows::<3>(0).norm()).abs() < 1e-12);
        assert!((x.moment_norm_nm - hi.fixed_rows::<3>(3).norm()).abs() < 1e-12);
        let y = internal_wrench(&Vector3::zeros(), &pts.map(|p| p - payload.translation.vector), &w);
        assert!((stack(&y.per_hand) - hi).amax() < 1e-12 && (y.squeeze_n - squeeze).abs() < 1e-12);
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

    #[test]
    fn a_squeeze_off_the_origin_is_found_along_the_line_between_the_hands() {
        // Payload centred away from the torso origin; hands at ±0.2 m along y press inward
        // with 10 N each and carry nothing else.
        let centre = Vector3::new(0.6, 0.1, 0.3);
        let points = [
            centre + Vector3::new(0.0, 0.2, 0.0),
            centre - Vector3::new(0.0, 0.2, 0.0),
        ];
        let push = [
            Vector6::new(0.0, -10.0, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(0.0, 10.0, 0.0, 0.0, 0.0, 0.0),
        ];
        let i = internal_wrench(&centre, &points, &push);
        assert!((i.squeeze_n - 10.0).abs() < 1e-12, "{i:?}");
        assert!(
            (i.force_norm_n - 10.0).abs() < 1e-12 && i.moment_norm_nm.abs() < 1e-12,
            "{i:?}"
        );
        // Moving the payload and its grasp points together changes nothing, for any wrenches
        // (here one hand pushing down alone): the internal part does not depend on the point
        // moments are taken about (shifting it maps G to T·G with T invertible, so G⁺G stays).
        let lopsided = [Vector6::new(0.0, 0.0, -10.0, 0.0, 0.0, 0.0), Vector6::zeros()];
        let here = internal_wrench(&centre, &points, &lopsided);
        let origin = internal_wrench(&Vector3::zeros(), &points.map(|p| p - centre), &lopsided);
        assert!(here.force_norm_n > 1.0, "{here:?}");
        assert!(
            (here.force_norm_n - origin.force_norm_n).abs() < 1e-12,
            "{here:?} vs {origin:?}"
        );
        assert!(
            (here.moment_norm_nm - origin.moment_norm_nm).abs() < 1e-12,
            "{here:?} vs {origin:?}"
        );
    }

    #[test]
    fn the_wrench_a_payload_needs_in_closed_form() {
        // m (a − g) and I α + ω × I ω with I = diag(1, 2, 3), ω = (1, 1, 0): ω × Iω = (0, 0, 1).
        let inertia = nalgebra::Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 3.0));
        let w = required_payload_wrench(
            2.0,
            &inertia,
            &Vector3::new(1.0, 0.0, 0.0),
            &Vector3::new(1.0, 1.0, 0.0),
            &Vector3::new(0.5, 0.0, 0.0),
            &Vector3::new(0.0, 0.0, -9.81),
        );
        assert_eq!(w, Vector6::new(2.0, 0.0, 19.62, 0.5, 0.0, 1.0));
    }
}
