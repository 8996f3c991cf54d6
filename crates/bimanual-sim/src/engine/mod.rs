//! Engines the runner drives: they take each control period's joint commands and report the
//! measured joint state (and, for physics engines, the payload and the wrist sensors).
//!
//! - [`kinematic`]: the ideal plant.
//! - [`rapier`]: the Rapier physics engine.
//! - [`checks`]: when a physics run has left physical sense (the failure policy).

use bimanual_kinematics::Pose;
use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::coordination::JointState;
use nalgebra::{DVector, Vector6};

use crate::error::SimError;

pub mod checks;
pub mod kinematic;
pub mod rapier;

pub use kinematic::KinematicEngine;

/// Wrist force/torque readings of one arm: the wrench the arm's last link exerts on the hand at
/// the sensor frame origin, `[f; τ]` (N, N·m). In a static hold its torso-frame z force is
/// +(payload share + hand) · g: the sensor reads the load the arm carries.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WristWrench {
    /// In the sensor frame's axes.
    pub in_sensor: Vector6<f64>,
    /// In the torso frame's axes (same point, the sensor origin).
    pub in_torso: Vector6<f64>,
}

/// What a physics engine measures beyond the joints.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sensing {
    /// The payload body's pose in the torso frame (`torso_from_payload`, origin at its centre).
    pub payload_pose: Pose,
    /// Each arm's tool frame in the torso frame (`torso_from_tool`), from its simulated last
    /// link: the model's forward kinematics of the measured joints, to rounding.
    pub tool_pose: [Pose; 2],
    /// Wrist force/torque readings of the left-side (0) and right-side (1) arm.
    pub wrist_wrench: [WristWrench; 2],
    /// Wrench each hand applies to the payload about its grasp point, torso axes, `[f; τ]`.
    pub on_payload: [Vector6<f64>; 2],
    /// Joint torques applied by the actuators (N·m), one entry per joint of each arm.
    pub joint_torque_nm: [DVector<f64>; 2],
    /// Of which feed-forward (gravity compensation and load sharing), N·m.
    pub joint_feedforward_nm: [DVector<f64>; 2],
    /// How far each weld is from closed: position (m) and angle (rad).
    pub weld_error: [(f64, f64); 2],
    /// Joints whose torque hit the effort limit in the last control period, per arm.
    pub torque_saturated: [usize; 2],
}

/// A simulated or ideal plant for the two arms.
pub trait Engine: Send {
    /// Short name: "kinematic", "rapier".
    fn name(&self) -> &'static str;

    /// Measured joint state of arm 0 (left) and 1 (right).
    fn joint_states(&self) -> [&JointState; 2];

    /// Applies the commands for one control period of `dt` seconds starting at time `t`.
    fn advance(&mut self, commands: [CommandView<'_>; 2], t: f64, dt: f64) -> Result<(), SimError>;

    /// Payload pose and sensor readings, for engines that simulate them.
    fn sensing(&self) -> Option<&Sensing> {
        None
    }
}
