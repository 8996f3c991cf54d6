//! Rigid-body mechanics of the two-arm grasp, free of any physics engine: the payload motion the
//! commanded hands imply, the feed-forward joint torques that carry it (load sharing of the
//! payload's Newton–Euler wrench between the hands, then recursive Newton–Euler per arm), and
//! the Newton–Euler model of a wrist force/torque sensor.
//!
//! Wrenches are `[f; m]` (N, N·m) in torso axes, about a stated point (see [`crate::wrench`]).

use nalgebra::{DVectorView, Matrix3, SMatrix, Vector3, Vector6};

use crate::arm_control::{CommandView, MAX_ARM_JOINTS};
use crate::chain::{Chain, Inertial};
use crate::dynamics::DynamicsWork;
use crate::error::KinematicsError;
use crate::kinematics::JacobianFrame;
use crate::se3::Pose;
use crate::wrench::{GraspGeometry, required_payload_wrench, transport};

/// Motion of a rigid body: the linear acceleration of a reference point (m/s²) and the angular
/// velocity (rad/s) and acceleration (rad/s²), torso axes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyMotion {
    /// Linear acceleration of the reference point (m/s²).
    pub a: Vector3<f64>,
    /// Angular velocity (rad/s).
    pub w: Vector3<f64>,
    /// Angular acceleration (rad/s²).
    pub alpha: Vector3<f64>,
}

/// Where the payload is and how it moves (about its centre) if it follows the commanded hands:
/// the pose from arm 0's hand, the motion averaged over the two arms.
pub fn payload_motion(
    chains: [&Chain; 2],
    payload_from_hand: &[Pose; 2],
    commands: [CommandView<'_>; 2],
) -> Result<(Pose, BodyMotion), KinematicsError> {
    let mut tools = [(Pose::identity(), BodyMotion::default()); 2];
    for (i, tool) in tools.iter_mut().enumerate() {
        let c = commands[i];
        let n = chains[i].dof();
        if n > MAX_ARM_JOINTS {
            return Err(KinematicsError::UnsupportedJointCount {
                got: n,
                min: crate::arm_control::MIN_ARM_JOINTS,
                max: MAX_ARM_JOINTS,
            });
        }
        crate::error::check_finite_slice("commanded qd", c.qd, n)?;
        crate::error::check_finite_slice("commanded qdd", c.qdd, n)?;
        // On the stack whatever the arm's joint count.
        let mut buffer = SMatrix::<f64, 6, MAX_ARM_JOINTS>::zeros();
        let mut j = buffer.columns_mut(0, n);
        let (bias, pose) = chains[i].jacobian_and_bias_into(c.q, c.qd, JacobianFrame::Base, &mut j)?;
        let twist: Vector6<f64> = &j * DVectorView::from_slice(c.qd, n);
        let acc: Vector6<f64> = &j * DVectorView::from_slice(c.qdd, n) + bias;
        let motion = BodyMotion {
            a: Vector3::new(acc[0], acc[1], acc[2]),
            w: Vector3::new(twist[3], twist[4], twist[5]),
            alpha: Vector3::new(acc[3], acc[4], acc[5]),
        };
        *tool = (pose, motion);
    }
    Ok(payload_motion_from_tools(&tools, payload_from_hand))
}

/// The payload's pose and motion about its centre from each hand's pose and motion (of the
/// tool origin): the pose through arm 0's grasp, the motion averaged over the two arms.
fn payload_motion_from_tools(tools: &[(Pose, BodyMotion); 2], payload_from_hand: &[Pose; 2]) -> (Pose, BodyMotion) {
    let (mut a_sum, mut w_sum, mut al_sum) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
    let mut payload_pose = Pose::identity();
    for (i, (tool, m)) in tools.iter().enumerate() {
        let p = tool * payload_from_hand[i].inverse();
        let r = p.translation.vector - tool.translation.vector;
        let a = m.a + m.alpha.cross(&r) + m.w.cross(&m.w.cross(&r));
        a_sum += a * 0.5;
        w_sum += m.w * 0.5;
        al_sum += m.alpha * 0.5;
        if i == 0 {
            payload_pose = p;
        }
    }
    (
        payload_pose,
        BodyMotion {
            a: a_sum,
            w: w_sum,
            alpha: al_sum,
        },
    )
}

/// Feed-forward joint torques of both arms: each arm's inverse dynamics (gravity, its own
/// motion) with, at its tool, its share of the wrench the payload needs to follow the commanded
/// hands. The payload has `mass` (kg) and `inertia` (kg·m², about its centre, payload axes).
///
/// One forward pass per arm serves both: the outward half of the inverse dynamics also gives
/// the hand motion that [`payload_motion`] would compute from J and J̇q̇.
#[allow(clippy::too_many_arguments)]
pub fn feedforward_torques(
    arms: [(&Chain, &mut DynamicsWork); 2],
    payload_from_hand: &[Pose; 2],
    geometry: &GraspGeometry,
    mass: f64,
    inertia: &Matrix3<f64>,
    commands: [CommandView<'_>; 2],
    gravity: &Vector3<f64>,
    out: [&mut [f64]; 2],
) -> Result<(), KinematicsError> {
    let [(chain0, work0), (chain1, work1)] = arms;
    let [c0, c1] = commands;
    let tools = [
        chain0.outward_pass(c0.q, c0.qd, c0.qdd, gravity, work0)?,
        chain1.outward_pass(c1.q, c1.qd, c1.qdd, gravity, work1)?,
    ];
    let (payload_pose, m) = payload_motion_from_tools(&tools, payload_from_hand);
    let rot = payload_pose.rotation.matrix();
    let inertia: Matrix3<f64> = rot * inertia * rot.transpose();
    let required = required_payload_wrench(mass, &inertia, &m.a, &m.w, &m.alpha, gravity);
    let shares = geometry.share(&payload_pose, &required);
    let [out0, out1] = out;
    chain0.inward_pass(&tools[0].0, Some(&shares[0]), work0, out0)?;
    chain1.inward_pass(&tools[1].0, Some(&shares[1]), work1, out1)
}

/// Rate of change of a rigid body's momentum about its centre of mass, `[m a; I α + ω × I ω]`,
/// with `a` the acceleration of the centre of mass and `inertia` about it in torso axes.
#[inline]
pub fn momentum_rate(mass: f64, inertia: &Matrix3<f64>, motion: &BodyMotion) -> Vector6<f64> {
    let (a, w, alpha) = (&motion.a, &motion.w, &motion.alpha);
    let f = a * mass;
    let m = inertia * alpha + w.cross(&(inertia * w));
    Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
}

/// Centre of mass (torso frame) and inertia about it (torso axes) of `body`, given in the
/// frame at `frame`.
#[inline]
pub fn inertial_in(body: &Inertial, frame: &Pose) -> (Vector3<f64>, Matrix3<f64>) {
    let com = (frame * nalgebra::Point3::from(body.com_m)).coords;
    let r = frame.rotation.matrix();
    (com, r * body.inertia_kg_m2 * r.transpose())
}

/// The wrist force/torque sensor: the wrench the arm exerts on the hand beyond the sensor, at
/// the sensor origin, torso axes, by Newton–Euler of the hand: arm-on-hand = momentum rate −
/// what the payload exerts on the hand − the hand's weight.
///
/// `hand` is the hand's mass properties in the sensor frame, `sensor` the sensor's pose,
/// `motion` the hand's (acceleration of its centre of mass), `payload_on_hand` the wrench the
/// payload exerts on the hand about `at` (the grasp point).
#[inline]
pub fn wrist_wrench(
    hand: &Inertial,
    sensor: &Pose,
    motion: &BodyMotion,
    payload_on_hand: &Vector6<f64>,
    at: &Vector3<f64>,
    gravity: &Vector3<f64>,
) -> Vector6<f64> {
    let (com, inertia) = inertial_in(hand, sensor);
    let inertial = momentum_rate(hand.mass_kg, &inertia, motion);
    let weight = {
        let f = gravity * hand.mass_kg;
        Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0)
    };
    let s = sensor.translation.vector;
    transport(&inertial, &com, &s) - transport(payload_on_hand, at, &s) - transport(&weight, &com, &s)
}
