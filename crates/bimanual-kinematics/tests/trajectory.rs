//! The payload trajectory's accessors and the constant-acceleration extrapolation of a motion
//! state, against closed forms.

use bimanual_kinematics::Pose;
use bimanual_kinematics::se3::{from_euler_xyz, pose, rot_z};
use bimanual_kinematics::spline::SplinePose;
use bimanual_kinematics::trajectory::{MotionState, OrientationPath, PayloadTrajectory, QuinticPose};
use nalgebra::Vector3;

fn start_end() -> (Pose, Pose) {
    (
        pose(from_euler_xyz(0.1, -0.2, 0.3), Vector3::new(0.6, 0.0, 0.272)),
        pose(from_euler_xyz(0.2, 0.1, -0.4), Vector3::new(0.8, 0.1, 0.0)),
    )
}

fn close(a: &Pose, b: &Pose) -> bool {
    (a.to_homogeneous() - b.to_homogeneous()).amax() < 1e-12
}

#[test]
fn a_trajectory_says_where_it_starts_and_ends_and_how_long_it_takes() {
    let (start, end) = start_end();
    let quintic =
        PayloadTrajectory::Quintic(QuinticPose::new(start, end, 2.5, OrientationPath::Geodesic, None).unwrap());
    let times = [0.0, 1.0, 4.0];
    let positions = [
        Vector3::new(0.6, 0.0, 0.272),
        Vector3::new(0.7, 0.05, 0.2),
        Vector3::new(0.8, 0.1, 0.0),
    ];
    let euler = [
        Vector3::new(0.1, -0.2, 0.3),
        Vector3::new(0.15, 0.0, 0.0),
        Vector3::new(0.2, 0.1, -0.4),
    ];
    let waypoints = PayloadTrajectory::Waypoints(SplinePose::new(&times, &positions, &euler).unwrap());
    for (trajectory, duration) in [(&quintic, 2.5), (&waypoints, 4.0)] {
        assert_eq!(trajectory.duration_s(), duration);
        assert!(close(trajectory.start(), &start), "{:?}", trajectory.start());
        assert!(close(trajectory.end(), &end), "{:?}", trajectory.end());
        // The motion itself starts and ends there, at rest.
        assert!(close(&trajectory.sample(0.0).pose, &start));
        let last = trajectory.sample(duration);
        assert!(close(&last.pose, &end));
        assert!(last.linear_velocity.norm() < 1e-12 && last.angular_velocity.norm() < 1e-12);
    }
}

#[test]
fn extrapolation_at_constant_acceleration_is_the_closed_form() {
    // Angular velocity and acceleration about one axis (z): the rotation is exactly
    // Rz(ω h + α h² / 2) applied in the reference frame.
    let (start, _) = start_end();
    let s = MotionState {
        pose: start,
        linear_velocity: Vector3::new(0.3, -0.2, 0.1),
        angular_velocity: Vector3::new(0.0, 0.0, 0.7),
        linear_acceleration: Vector3::new(-1.0, 2.0, 0.5),
        angular_acceleration: Vector3::new(0.0, 0.0, -1.5),
    };
    let h = 0.04;
    let e = s.extrapolate(h);
    let p = start.translation.vector + s.linear_velocity * h + s.linear_acceleration * (h * h / 2.0);
    let r = rot_z(0.7 * h - 1.5 * h * h / 2.0) * start.rotation;
    assert!(close(&e.pose, &pose(r, p)), "{e:?}");
    assert!((e.linear_velocity - (s.linear_velocity + s.linear_acceleration * h)).amax() < 1e-15);
    assert!((e.angular_velocity - Vector3::new(0.0, 0.0, 0.7 - 1.5 * h)).amax() < 1e-15);
    assert_eq!(e.linear_acceleration, s.linear_acceleration);
    assert_eq!(e.angular_acceleration, s.angular_acceleration);
    // Nothing moves at rest; zero time changes nothing.
    assert_eq!(MotionState::at_rest(start).extrapolate(h), MotionState::at_rest(start));
    assert!(close(&s.extrapolate(0.0).pose, &start));
}
