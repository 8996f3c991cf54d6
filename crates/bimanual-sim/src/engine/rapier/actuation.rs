//! Actuation: the joint PD (Rapier's implicit joint springs and damping), the explicit
//! velocity and torque feed-forward as equal and opposite torques on each joint's two bodies,
//! and the effort limits. The feed-forward itself is rigid-body mechanics without Rapier
//! ([`bimanual_kinematics::mechanics::feedforward_torques`]).

use bimanual_kinematics::control::ArmCommand;
use bimanual_kinematics::mechanics::feedforward_torques;
use nalgebra::SVector;

use super::world::read_joints;
use super::{RapierEngine, rv};
use crate::engine::DOF;
use crate::error::SimError;

/// What the actuators did over one control period.
pub(super) struct Actuation {
    /// Joint torques applied at the end of the period (N·m).
    pub applied: [SVector<f64, DOF>; 2],
    /// Joints at their effort limit, per arm.
    pub saturated: [usize; 2],
    /// The feed-forward torques (N·m).
    pub feedforward: [SVector<f64, DOF>; 2],
}

impl RapierEngine {
    /// Gravity compensation of the arm plus its share of the payload's required wrench, from
    /// the commanded joint motion.
    fn feedforward(&mut self, commands: [&ArmCommand<DOF>; 2]) -> Result<[SVector<f64, DOF>; 2], SimError> {
        let [a0, a1] = &mut self.arms;
        feedforward_torques(
            [(&a0.chain, &mut a0.work), (&a1.chain, &mut a1.work)],
            &self.grasp,
            &self.geometry,
            self.payload_props.mass_kg,
            &self.payload_props.inertia_kg_m2,
            commands,
            &self.settings.gravity,
        )
        .map_err(SimError::from)
    }

    /// Drives the joints towards `commands` for one control period starting at `t` and steps
    /// the world through it.
    pub(super) fn actuate(&mut self, commands: [&ArmCommand<DOF>; 2], t: f64) -> Result<Actuation, SimError> {
        let ff = if self.settings.feedforward {
            self.feedforward(commands)?
        } else {
            [SVector::zeros(); 2]
        };
        let (k, d) = (
            self.settings.joint_stiffness_nm_per_rad,
            self.settings.joint_damping_nms_per_rad,
        );
        let mut applied = [SVector::<f64, DOF>::zeros(); 2];
        let mut saturated = [0usize; 2];
        // Per joint: implicit spring to q*, implicit damping, explicit d·q̇* + τ_ff; a joint whose
        // PD torque would exceed its effort limit gets the limit, applied explicitly.
        let mut explicit = [SVector::<f64, DOF>::zeros(); 2];
        let mut stiff = [[0.0; DOF]; 2];
        for i in 0..2 {
            let arm = &self.arms[i];
            let c = commands[i];
            for j in 0..DOF {
                let tau = k[j] * (c.q[j] - arm.state.q[j]) + d[j] * (c.qd[j] - arm.state.qd[j]) + ff[i][j];
                if tau.abs() > arm.effort[j] {
                    explicit[i][j] = tau.clamp(-arm.effort[j], arm.effort[j]);
                    saturated[i] += 1;
                } else {
                    explicit[i][j] = d[j] * c.qd[j] + ff[i][j];
                    stiff[i][j] = 1.0;
                }
            }
        }
        for sub in 0..self.steps_per_control {
            let frac = (sub + 1) as f64 / self.steps_per_control as f64;
            for i in 0..2 {
                let c = commands[i];
                let arm = &self.arms[i];
                let target = arm.previous_target + (c.q - arm.previous_target) * frac;
                let (mb, _) = self
                    .multibody_joints
                    .get_mut(arm.first_joint)
                    .ok_or_else(|| SimError::Diverged {
                        time_s: t,
                        cause: "a multibody vanished from the world".into(),
                    })?;
                for j in 0..DOF {
                    if let Some(link) = mb.link_mut(arm.link_ids[j]) {
                        link.joint.set_spring(3, k[j] * stiff[i][j], target[j]);
                    }
                    mb.damping_mut()[arm.dofs[j]] = d[j] * stiff[i][j];
                }
                // Equal and opposite torques about the joint axis on its two bodies (torques are
                // cleared after every physics step).
                for (j, &tau) in explicit[i].iter().enumerate() {
                    let parent = &self.bodies[arm.parents[j]];
                    let torque = *parent.rotation() * rv(&(arm.axis_in_parent[j] * tau));
                    let fixed = parent.is_fixed();
                    self.bodies[arm.bodies[j]].add_torque(torque, true);
                    if !fixed {
                        self.bodies[arm.parents[j]].add_torque(-torque, true);
                    }
                }
            }
            self.step_once();
            for i in 0..2 {
                for j in 0..DOF {
                    self.bodies[self.arms[i].bodies[j]].reset_torques(false);
                }
            }
        }
        for i in 0..2 {
            let arm = &mut self.arms[i];
            arm.state = read_joints(&self.multibody_joints, arm);
            arm.previous_target = commands[i].q;
            let c = commands[i];
            for j in 0..DOF {
                applied[i][j] =
                    stiff[i][j] * (k[j] * (c.q[j] - arm.state.q[j]) - d[j] * arm.state.qd[j]) + explicit[i][j];
            }
        }
        Ok(Actuation {
            applied,
            saturated,
            feedforward: ff,
        })
    }
}
