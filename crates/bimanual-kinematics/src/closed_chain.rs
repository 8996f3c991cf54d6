//! Closed-chain resolution: two hands rigidly holding one payload.
//!
//! The grasp transforms `payload_from_hand` are fixed at grasp time from the arms' actual FK,
//! so the chain closes exactly. The payload's desired motion then gives each hand's desired
//! pose, twist and acceleration (rigid-body kinematics with the lever arm r = p_hand − p_payload
//! in the reference frame):
//!
//! ```text
//! v_h = v_o + ω_o × r          ω_h = ω_o
//! a_h = a_o + α_o × r + ω_o × (ω_o × r)          α_h = α_o
//! ```

use nalgebra::Vector6;

use crate::se3::{Pose, pose, pose_error, so3_exp, so3_log};
use crate::trajectory::MotionState;

/// Desired motion of one hand (reference frame, at the tool origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandTarget {
    /// Desired pose of the hand's tool frame in the reference frame (`ref_from_hand`).
    pub pose: Pose,
    /// [v; ω] (m/s, rad/s)
    pub twist: Vector6<f64>,
    /// [a; α] (m/s², rad/s²)
    pub acceleration: Vector6<f64>,
}

impl HandTarget {
    /// A hand target that is `motion` itself (a hand target given directly, not resolved from
    /// a payload's motion).
    pub fn from_motion(m: &MotionState) -> Self {
        let (v, w, a, alpha) = (
            m.linear_velocity,
            m.angular_velocity,
            m.linear_acceleration,
            m.angular_acceleration,
        );
        HandTarget {
            pose: m.pose,
            twist: Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z),
            acceleration: Vector6::new(a.x, a.y, a.z, alpha.x, alpha.y, alpha.z),
        }
    }
}

/// The rigid grasp of a payload by two hands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// `payload_from_hand` of hand 0 (left) and hand 1 (right).
    pub payload_from_hand: [Pose; 2],
}

impl Grasp {
    /// Fixes the grasp from the payload pose and the hands' actual poses at grasp time.
    pub fn from_poses(ref_from_payload: &Pose, ref_from_hands: &[Pose; 2]) -> Grasp {
        let inv = ref_from_payload.inverse();
        Grasp {
            payload_from_hand: [inv * ref_from_hands[0], inv * ref_from_hands[1]],
        }
    }

    /// The hands' desired motion for the payload's desired motion.
    #[inline]
    pub fn resolve(&self, payload: &MotionState) -> [HandTarget; 2] {
        let (w, alpha) = (payload.angular_velocity, payload.angular_acceleration);
        self.payload_from_hand.map(|payload_from_hand| {
            let hand = payload.pose * payload_from_hand;
            let r = hand.translation.vector - payload.pose.translation.vector;
            let v = payload.linear_velocity + w.cross(&r);
            let a = payload.linear_acceleration + alpha.cross(&r) + w.cross(&w.cross(&r));
            HandTarget {
                pose: hand,
                twist: Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z),
                acceleration: Vector6::new(a.x, a.y, a.z, alpha.x, alpha.y, alpha.z),
            }
        })
    }

    /// `ref_from_payload` as hand `i` carries it, from that hand's actual pose.
    #[inline]
    pub fn ref_from_payload_via_hand(&self, i: usize, ref_from_hand: &Pose) -> Pose {
        ref_from_hand * self.payload_from_hand[i].inverse()
    }

    /// The payload pose as both hands see it: the midpoint of the two estimates (mean position,
    /// rotation half-way along the geodesic between them).
    #[inline]
    pub fn payload_pose(&self, ref_from_hands: &[Pose; 2]) -> Pose {
        let a = self.ref_from_payload_via_hand(0, &ref_from_hands[0]);
        let b = self.ref_from_payload_via_hand(1, &ref_from_hands[1]);
        let half = so3_log(&(a.rotation.inverse() * b.rotation)) * 0.5;
        pose(
            a.rotation * so3_exp(&half),
            (a.translation.vector + b.translation.vector) * 0.5,
        )
    }

    /// Closed-chain residual: the actual pose of hand 1 relative to hand 0 against the grasp's,
    /// as a pose error `[Δp; Δθ]` (m, rad) in hand 0's frame. Zero when the chain is closed.
    #[inline]
    pub fn residual(&self, ref_from_hands: &[Pose; 2]) -> Vector6<f64> {
        let desired = self.payload_from_hand[0].inverse() * self.payload_from_hand[1];
        let actual = ref_from_hands[0].inverse() * ref_from_hands[1];
        pose_error(&desired, &actual)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3::{from_euler_xyz, from_rpy};
    use crate::trajectory::{OrientationPath, QuinticPose};
    use nalgebra::Vector3;

    fn grasp() -> (Grasp, QuinticPose) {
        let start = pose(from_euler_xyz(0.0, 0.0, 0.0), Vector3::new(0.6, 0.0, 0.272));
        let end = pose(from_euler_xyz(0.3, 0.5, -0.8), Vector3::new(0.8, 0.2, 0.0));
        let hands = [
            start * pose(from_rpy(-1.5, 0.1, 0.0), Vector3::new(0.01, 0.2, -0.02)),
            start * pose(from_rpy(1.5, 0.0, 0.2), Vector3::new(0.0, -0.2, 0.03)),
        ];
        (
            Grasp::from_poses(&start, &hands),
            QuinticPose::new(start, end, 2.0, OrientationPath::EulerXyz, None).unwrap(),
        )
    }

    #[test]
    fn resolved_hand_motion_matches_differences_of_hand_poses() {
        let (g, traj) = grasp();
        let h = 1e-5;
        for k in 1..50 {
            let t = 2.0 * k as f64 / 50.0;
            let (a, b, c) = (
                g.resolve(&traj.sample(t - h)),
                g.resolve(&traj.sample(t)),
                g.resolve(&traj.sample(t + h)),
            );
            for i in 0..2 {
                let v_fd = (c[i].pose.translation.vector - a[i].pose.translation.vector) / (2.0 * h);
                let w_fd = so3_log(&(c[i].pose.rotation * a[i].pose.rotation.inverse())) / (2.0 * h);
                let tw = b[i].twist;
                assert!((tw.fixed_rows::<3>(0) - v_fd).amax() < 1e-9, "v");
                assert!((tw.fixed_rows::<3>(3) - w_fd).amax() < 1e-8, "ω");
                let acc_fd = (c[i].twist - a[i].twist) / (2.0 * h);
                assert!((b[i].acceleration - acc_fd).amax() < 1e-7, "a");
            }
        }
    }

    #[test]
    fn resolved_poses_close_the_chain() {
        let (g, traj) = grasp();
        for k in 0..=20 {
            let hands = g.resolve(&traj.sample(0.1 * k as f64));
            let poses = [hands[0].pose, hands[1].pose];
            assert!(g.residual(&poses).amax() < 1e-15);
            let payload = g.payload_pose(&poses);
            assert!(pose_error(&traj.sample(0.1 * k as f64).pose, &payload).amax() < 1e-15);
        }
    }
}
