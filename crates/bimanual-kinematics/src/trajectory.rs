//! Payload trajectories: point-to-point quintic polynomials in position and orientation, with
//! analytic velocity and acceleration.
//!
//! The orientation either follows x-y-z Euler angles `R = Rx(a)·Ry(b)·Rz(c)` interpolated
//! component-wise (as the paper does) or the geodesic (constant axis, angle along the quintic).
//! Angular velocity and acceleration are the true ones of the chosen interpolation, in the
//! reference (torso) frame.

use nalgebra::Vector3;

use crate::se3::{Pose, pose, rot_x, so3_exp, so3_log, to_euler_xyz};

/// Pose, twist and acceleration of a rigid body, all in the reference frame; linear quantities
/// refer to the body origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionState {
    /// Pose of the body in the reference frame.
    pub pose: Pose,
    /// m/s
    pub linear_velocity: Vector3<f64>,
    /// rad/s
    pub angular_velocity: Vector3<f64>,
    /// m/s²
    pub linear_acceleration: Vector3<f64>,
    /// rad/s²
    pub angular_acceleration: Vector3<f64>,
}

impl MotionState {
    /// At `pose` with zero velocity and acceleration.
    pub fn at_rest(pose: Pose) -> Self {
        MotionState {
            pose,
            linear_velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            linear_acceleration: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
        }
    }

    /// The motion `h` seconds on at constant linear and angular acceleration (the angular
    /// velocity integrated as a rotation vector applied in the reference frame): the middle and
    /// end of a control period for an online target that gives only the motion now.
    pub fn extrapolate(&self, h: f64) -> MotionState {
        let p = self.pose.translation.vector + self.linear_velocity * h + self.linear_acceleration * (0.5 * h * h);
        let turn = so3_exp(&(self.angular_velocity * h + self.angular_acceleration * (0.5 * h * h)));
        MotionState {
            pose: Pose::from_parts(p.into(), turn * self.pose.rotation),
            linear_velocity: self.linear_velocity + self.linear_acceleration * h,
            angular_velocity: self.angular_velocity + self.angular_acceleration * h,
            ..*self
        }
    }
}

/// A payload's desired motion: point to point, or through timed waypoints.
#[derive(Debug, Clone, PartialEq)]
pub enum PayloadTrajectory {
    /// Point to point: a quintic between two poses.
    Quintic(QuinticPose),
    /// Through timed waypoints: a smooth spline.
    Waypoints(crate::spline::SplinePose),
}

impl PayloadTrajectory {
    /// The desired motion at time `t` (s); at rest at the start before 0 and at the end after
    /// the duration.
    #[inline]
    pub fn sample(&self, t: f64) -> MotionState {
        match self {
            PayloadTrajectory::Quintic(q) => q.sample(t),
            PayloadTrajectory::Waypoints(s) => s.sample(t),
        }
    }

    /// Pose at t = 0.
    pub fn start(&self) -> &Pose {
        match self {
            PayloadTrajectory::Quintic(q) => q.start(),
            PayloadTrajectory::Waypoints(s) => s.start(),
        }
    }

    /// Pose at the end of the trajectory.
    pub fn end(&self) -> &Pose {
        match self {
            PayloadTrajectory::Quintic(q) => q.end(),
            PayloadTrajectory::Waypoints(s) => s.end(),
        }
    }

    /// Duration (s): the time at which the end pose is reached.
    pub fn duration_s(&self) -> f64 {
        match self {
            PayloadTrajectory::Quintic(q) => q.duration_s(),
            PayloadTrajectory::Waypoints(s) => s.duration_s(),
        }
    }

    /// How orientation is interpolated (waypoints: x-y-z Euler angles).
    pub fn path(&self) -> OrientationPath {
        match self {
            PayloadTrajectory::Quintic(q) => q.path(),
            PayloadTrajectory::Waypoints(_) => OrientationPath::EulerXyz,
        }
    }
}

impl From<QuinticPose> for PayloadTrajectory {
    fn from(q: QuinticPose) -> Self {
        PayloadTrajectory::Quintic(q)
    }
}

/// The quintic time scaling `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, τ = t/T clamped to [0, 1]: zero
/// velocity and acceleration at both ends. Returns (s, ds/dt, d²s/dt²).
#[inline]
pub fn quintic(t: f64, duration: f64) -> (f64, f64, f64) {
    if t <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if t >= duration {
        return (1.0, 0.0, 0.0);
    }
    let tau = t / duration;
    let (t2, t3) = (tau * tau, tau * tau * tau);
    let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
    let ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / duration;
    let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (duration * duration);
    (s, ds, dds)
}

/// How orientation is interpolated between the end poses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrientationPath {
    /// x-y-z Euler angles (a, b, c), `R = Rx(a)·Ry(b)·Rz(c)`, each along the quintic.
    EulerXyz,
    /// The shortest rotation from start to end, its angle along the quintic.
    Geodesic,
}

/// A point-to-point quintic trajectory of a pose.
#[derive(Debug, Clone, PartialEq)]
pub struct QuinticPose {
    start: Pose,
    end: Pose,
    duration_s: f64,
    path: OrientationPath,
    euler_start: Vector3<f64>,
    euler_delta: Vector3<f64>,
    /// log(R0ᵀ R1), in the start frame.
    body_rotation: Vector3<f64>,
}

impl QuinticPose {
    /// `euler` gives the end-point Euler angles for the `EulerXyz` path (so that angle ranges
    /// beyond what a rotation matrix can tell, e.g. a 350° turn, are honoured); when `None` they
    /// are read from the poses.
    pub fn new(
        start: Pose,
        end: Pose,
        duration_s: f64,
        path: OrientationPath,
        euler: Option<(Vector3<f64>, Vector3<f64>)>,
    ) -> Result<Self, &'static str> {
        if !(duration_s > 0.0 && duration_s.is_finite()) {
            return Err("duration must be positive and finite");
        }
        let (e0, e1) = euler.unwrap_or_else(|| (to_euler_xyz(&start.rotation), to_euler_xyz(&end.rotation)));
        Ok(QuinticPose {
            start,
            end,
            duration_s,
            path,
            euler_start: e0,
            euler_delta: e1 - e0,
            body_rotation: so3_log(&(start.rotation.inverse() * end.rotation)),
        })
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The start pose, as given.
    pub fn start(&self) -> &Pose {
        &self.start
    }

    /// The end pose, as given.
    pub fn end(&self) -> &Pose {
        &self.end
    }

    /// How the orientation is interpolated.
    pub fn path(&self) -> OrientationPath {
        self.path
    }

    /// The state at time `t` (s); constant before 0 and after the duration.
    pub fn sample(&self, t: f64) -> MotionState {
        let (s, ds, dds) = quintic(t, self.duration_s);
        let dp = self.end.translation.vector - self.start.translation.vector;
        let position = self.start.translation.vector + dp * s;
        let (rotation, w, alpha) = match self.path {
            OrientationPath::Geodesic => {
                // R(t) = R0 Exp(s w_b): the axis R0 w_b is fixed in the reference frame.
                let axis = self.start.rotation * self.body_rotation;
                (
                    self.start.rotation * so3_exp(&(self.body_rotation * s)),
                    axis * ds,
                    axis * dds,
                )
            }
            OrientationPath::EulerXyz => {
                let e = self.euler_start + self.euler_delta * s;
                let (ed, edd) = (self.euler_delta * ds, self.euler_delta * dds);
                euler_xyz_rates(&e, &ed, &edd)
            }
        };
        MotionState {
            pose: pose(rotation, position),
            linear_velocity: dp * ds,
            angular_velocity: w,
            linear_acceleration: dp * dds,
            angular_acceleration: alpha,
        }
    }
}

/// Rotation, angular velocity and angular acceleration (reference frame) of
/// `R = Rx(a)·Ry(b)·Rz(c)` with angle rates `ed` and accelerations `edd`.
///
/// ω = ȧ e₁ + ḃ e₂ + ċ e₃ with e₁ = x̂, e₂ = Rx(a) ŷ, e₃ = Rx(a) Ry(b) ẑ; differentiating,
/// ė₂ = (ȧ e₁) × e₂ and ė₃ = (ȧ e₁ + ḃ e₂) × e₃.
pub fn euler_xyz_rates(
    e: &Vector3<f64>,
    ed: &Vector3<f64>,
    edd: &Vector3<f64>,
) -> (nalgebra::Rotation3<f64>, Vector3<f64>, Vector3<f64>) {
    let rx = rot_x(e.x);
    let e1 = Vector3::x();
    let e2 = rx * Vector3::y();
    let rxy = rx * crate::se3::rot_y(e.y);
    let e3 = rxy * Vector3::z();
    let w = e1 * ed.x + e2 * ed.y + e3 * ed.z;
    let e2d = (e1 * ed.x).cross(&e2);
    let e3d = (e1 * ed.x + e2 * ed.y).cross(&e3);
    let alpha = e1 * edd.x + e2 * edd.y + e3 * edd.z + e2d * ed.y + e3d * ed.z;
    // Rx(a)·Ry(b)·Rz(c), as `from_euler_xyz` forms it, without the first two sines again.
    (rxy * crate::se3::rot_z(e.z), w, alpha)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3::from_euler_xyz;

    #[test]
    fn extrapolation_is_constant_acceleration_motion() {
        let start = MotionState {
            pose: pose(from_euler_xyz(0.1, -0.2, 0.3), Vector3::new(0.5, 0.1, 0.2)),
            linear_velocity: Vector3::new(0.1, -0.2, 0.05),
            angular_velocity: Vector3::new(0.3, 0.0, -0.4),
            linear_acceleration: Vector3::new(1.0, 0.5, -0.3),
            angular_acceleration: Vector3::zeros(),
        };
        let h = 0.01;
        let m = start.extrapolate(h);
        let p = Vector3::new(0.5, 0.1, 0.2) + start.linear_velocity * h + start.linear_acceleration * (0.5 * h * h);
        assert!((m.pose.translation.vector - p).amax() < 1e-16);
        assert!((m.linear_velocity - (start.linear_velocity + start.linear_acceleration * h)).amax() < 1e-16);
        // Constant ω: the rotation turns by exp(ω h) in the reference frame, exactly.
        let turn = so3_log(&(m.pose.rotation * start.pose.rotation.inverse()));
        assert!((turn - start.angular_velocity * h).amax() < 1e-15);
        assert_eq!(start.extrapolate(0.0), start);
    }
    use crate::se3::{from_rpy, pose_error};

    fn fd_check(traj: &QuinticPose) {
        let h = 1e-5;
        for k in 1..100 {
            let t = traj.duration_s() * k as f64 / 100.0;
            let (a, b, c) = (traj.sample(t - h), traj.sample(t), traj.sample(t + h));
            // ω from the rotation itself: log(R(t+h) R(t-h)ᵀ) / 2h.
            let w_fd = so3_log(&(c.pose.rotation * a.pose.rotation.inverse())) / (2.0 * h);
            assert!(
                (w_fd - b.angular_velocity).amax() < 1e-8,
                "t {t}: ω {} vs {}",
                b.angular_velocity,
                w_fd
            );
            let alpha_fd = (c.angular_velocity - a.angular_velocity) / (2.0 * h);
            assert!((alpha_fd - b.angular_acceleration).amax() < 1e-7, "t {t}: α");
            let v_fd = (c.pose.translation.vector - a.pose.translation.vector) / (2.0 * h);
            assert!((v_fd - b.linear_velocity).amax() < 1e-9);
            let a_fd = (c.linear_velocity - a.linear_velocity) / (2.0 * h);
            assert!((a_fd - b.linear_acceleration).amax() < 1e-8);
        }
    }

    #[test]
    fn quintic_boundary_conditions_and_derivatives() {
        let d = 10.0;
        assert_eq!(quintic(0.0, d), (0.0, 0.0, 0.0));
        assert_eq!(quintic(d, d), (1.0, 0.0, 0.0));
        let (s, ds, dds) = quintic(5.0, d);
        assert!((s - 0.5).abs() < 1e-15 && (ds - 1.875 / d).abs() < 1e-15 && dds.abs() < 1e-15);
        // Central differences with h = 1e-4: truncation h²/6 · s‴ ≈ 1e-10, rounding ≈ 1e-12.
        let h = 1e-4;
        for k in 1..100 {
            let t = d * k as f64 / 100.0;
            let (_, ds, dds) = quintic(t, d);
            assert!(((quintic(t + h, d).0 - quintic(t - h, d).0) / (2.0 * h) - ds).abs() < 1e-9);
            assert!(((quintic(t + h, d).1 - quintic(t - h, d).1) / (2.0 * h) - dds).abs() < 1e-9);
        }
    }

    #[test]
    fn euler_path_rates_match_differences_of_the_rotation() {
        let start = pose(from_euler_xyz(0.0, 0.0, 0.0), Vector3::new(0.6, 0.0, 0.0));
        let end = pose(
            from_euler_xyz(5f64.to_radians(), 10f64.to_radians(), 15f64.to_radians()),
            Vector3::new(0.8, 0.2, 0.0),
        );
        let traj = QuinticPose::new(start, end, 10.0, OrientationPath::EulerXyz, None).unwrap();
        fd_check(&traj);
        // The end points it reports are the ones it was given, and where it starts and stops.
        assert_eq!((traj.start(), traj.end()), (&start, &end));
        assert_eq!((traj.duration_s(), traj.path()), (10.0, OrientationPath::EulerXyz));
        assert!((traj.sample(0.0).pose.translation.vector - start.translation.vector).amax() < 1e-15);
        assert!((traj.sample(10.0).pose.translation.vector - end.translation.vector).amax() < 1e-15);
        // Mid-way the Euler angles are exactly half-way.
        let mid = to_euler_xyz(&traj.sample(5.0).pose.rotation);
        assert!((mid - Vector3::new(2.5, 5.0, 7.5).map(f64::to_radians)).amax() < 1e-14);
        // Its rotation is from_euler_xyz's, bit for bit (it shares the first two factors).
        let e = Vector3::new(0.7, -1.1, 2.9);
        assert_eq!(euler_xyz_rates(&e, &e, &e).0, from_euler_xyz(e.x, e.y, e.z));
        // A large, non-commuting motion too.
        let end = pose(from_euler_xyz(1.0, -0.7, 2.5), Vector3::new(0.1, 0.2, 0.3));
        fd_check(&QuinticPose::new(start, end, 3.0, OrientationPath::EulerXyz, None).unwrap());
    }

    #[test]
    fn geodesic_path_has_a_fixed_axis_and_reaches_the_end() {
        let start = pose(from_rpy(0.3, -0.2, 0.9), Vector3::new(0.1, 0.0, 0.2));
        let end = pose(from_rpy(-1.0, 0.5, 2.0), Vector3::new(0.4, -0.3, 0.0));
        let traj = QuinticPose::new(start, end, 4.0, OrientationPath::Geodesic, None).unwrap();
        fd_check(&traj);
        assert!(pose_error(&end, &traj.sample(4.0).pose).amax() < 1e-14);
        assert!(pose_error(&start, &traj.sample(0.0).pose).amax() < 1e-15);
        let (w1, w2) = (traj.sample(1.0).angular_velocity, traj.sample(3.3).angular_velocity);
        assert!(w1.normalize().cross(&w2.normalize()).norm() < 1e-14);
    }

    #[test]
    fn rejects_bad_duration() {
        let p = Pose::identity();
        assert!(QuinticPose::new(p, p, 0.0, OrientationPath::Geodesic, None).is_err());
        assert!(QuinticPose::new(p, p, f64::NAN, OrientationPath::Geodesic, None).is_err());
    }
}
