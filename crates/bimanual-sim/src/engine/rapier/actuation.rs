//! Actuation: the joint PD (Rapier's implicit joint springs and damping), the explicit
//! velocity and torque feed-forward as equal and opposite torques on each joint's two bodies,
//! and the effort limits. The feed-forward itself is rigid-body mechanics without Rapier
//! ([`bimanual_kinematics::mechanics::feedforward_torques`]).

use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::mechanics::feedforward_torques;
use nalgebra::Vector3;

use super::world::read_joints;
use super::{RapierEngine, rv};
use crate::error::SimError;

impl RapierEngine {
    /// Gravity compensation of the arm plus its share of the payload's required wrench, from
    /// the commanded joint motion, into `sensing.joint_feedforward_nm`.
    fn feedforward(&mut self, commands: [CommandView<'_>; 2]) -> Result<(), SimError> {
        let [a0, a1] = &mut self.arms;
        let [f0, f1] = &mut self.sensing.joint_feedforward_nm;
        feedforward_torques(
            [(&a0.chain, &mut a0.work), (&a1.chain, &mut a1.work)],
            &self.model_grasp,
            &self.geometry,
            self.payload_props.mass_kg,
            &self.payload_props.inertia_kg_m2,
            commands,
            &self.settings.gravity,
            [f0.as_mut_slice(), f1.as_mut_slice()],
        )
        .map_err(SimError::from)
    }

    /// Drives the joints towards `commands` for one control period starting at `t`, steps the
    /// world through it, and leaves the applied torques in `sensing.joint_torque_nm`. Returns
    /// the joints at their effort limit, per arm.
    pub(super) fn actuate(&mut self, commands: [CommandView<'_>; 2], t: f64) -> Result<[usize; 2], SimError> {
        if self.settings.feedforward {
            self.feedforward(commands)?;
        } else {
            self.sensing.joint_feedforward_nm.iter_mut().for_each(|f| f.fill(0.0));
        }
        let mut saturated = [0usize; 2];
        // Per joint: implicit spring to q*, implicit damping, explicit d·q̇* + τ_ff; a joint whose
        // PD torque would exceed its effort limit gets the limit, applied explicitly.
        for (i, arm) in self.arms.iter_mut().enumerate() {
            let c = commands[i];
            let ff = &self.sensing.joint_feedforward_nm[i];
            for j in 0..arm.dof() {
                let (k, d) = (arm.stiffness[j], arm.damping[j]);
                let tau = k * (c.q[j] - arm.state.q[j]) + d * (c.qd[j] - arm.state.qd[j]) + ff[j];
                if tau.abs() > arm.effort[j] {
                    arm.explicit[j] = tau.clamp(-arm.effort[j], arm.effort[j]);
                    arm.stiff[j] = 0.0;
                    saturated[i] += 1;
                } else {
                    arm.explicit[j] = d * c.qd[j] + ff[j];
                    arm.stiff[j] = 1.0;
                }
            }
        }
        for arm in self.arms.iter_mut() {
            arm.weld_impulse = [Vector3::zeros(); 2];
        }
        self.sensing.joint_torque_nm.iter_mut().for_each(|t| t.fill(0.0));
        // Rapier's substeps all see the target a physics step sets, so each physics step holds
        // the mean of its substeps' own targets (each at its substep's end, the backward-Euler
        // spring's instant): the target ramps across the period, the substep k of n of physics
        // step `sub` ends at (sub + (k + 1)/n)/steps, and the mean is (sub + (n + 1)/(2n))/steps.
        // Holding the period's end instead made the joints lead their commands by (n − 1)/(2n) of
        // a period's motion (measured: 0.2501 and 0.3750 of q̇*·dt at 2 and 4 substeps).
        let substeps = self.params.num_solver_iterations.max(1) as f64;
        let mean_substep_end = (substeps + 1.0) / (2.0 * substeps);
        for sub in 0..self.steps_per_control {
            let frac = (sub as f64 + mean_substep_end) / self.steps_per_control as f64;
            // The spring target this physics step holds, on the ramp from the last period's.
            let target = |previous: f64, commanded: f64| previous + (commanded - previous) * frac;
            for (arm, c) in self.arms.iter().zip(commands) {
                let (mb, _) = self
                    .multibody_joints
                    .get_mut(arm.first_joint)
                    .ok_or_else(|| SimError::Diverged {
                        time_s: t,
                        arm: None,
                        cause: "a multibody vanished from the world".into(),
                    })?;
                for j in 0..arm.dof() {
                    let target = target(arm.previous_target[j], c.q[j]);
                    if let Some(link) = mb.link_mut(arm.link_ids[j]) {
                        link.joint.set_spring(3, arm.stiffness[j] * arm.stiff[j], target);
                    }
                    mb.damping_mut()[arm.dofs[j]] = arm.damping[j] * arm.stiff[j];
                }
                // Equal and opposite torques about the joint axis on its two bodies (torques are
                // cleared after every physics step).
                for (j, &tau) in arm.explicit.iter().enumerate() {
                    let parent = &self.bodies[arm.parents[j]];
                    let torque = *parent.rotation() * rv(&(arm.axis_in_parent[j] * tau));
                    let fixed = parent.is_fixed();
                    self.bodies[arm.bodies[j]].add_torque(torque, true);
                    if !fixed {
                        self.bodies[arm.parents[j]].add_torque(-torque, true);
                    }
                }
            }
            let before = self.tool_poses();
            self.step_once();
            self.accumulate_weld_impulses(&before);
            // The torque this physics step applied: the implicit spring and damper at each
            // substep's end state (backward Euler), so at the substeps' mean state (Rapier patch
            // 17; with one substep, the step's end state), plus the explicit part; the period's
            // is the mean over its physics steps.
            let share = 1.0 / self.steps_per_control as f64;
            for (i, arm) in self.arms.iter_mut().enumerate() {
                for &body in &arm.bodies {
                    self.bodies[body].reset_torques(false);
                }
                read_joints(&self.multibody_joints, arm);
                let mb = self.multibody_joints.get(arm.first_joint).map(|(mb, _)| mb);
                let c = commands[i];
                let applied = &mut self.sensing.joint_torque_nm[i];
                for j in 0..arm.dof() {
                    let target = target(arm.previous_target[j], c.q[j]);
                    let (q, qd) = mb
                        .and_then(|mb| mb.substep_mean_state(arm.dofs[j]))
                        .unwrap_or((f64::NAN, f64::NAN));
                    applied[j] += share
                        * (arm.stiff[j] * (arm.stiffness[j] * (target - q) - arm.damping[j] * qd) + arm.explicit[j]);
                }
            }
        }
        for (arm, c) in self.arms.iter_mut().zip(commands) {
            arm.previous_target.copy_from_slice(c.q);
        }
        Ok(saturated)
    }
}
