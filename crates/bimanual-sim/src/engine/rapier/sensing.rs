//! Sensing: the weld impulses read as the hands' wrenches on the payload, how far each weld is
//! open, and the wrist sensors by the hand's Newton–Euler model
//! ([`bimanual_kinematics::mechanics::wrist_wrench`]).
//!
//! Every reading is a control period's: the weld impulses of all its physics steps (each the
//! sum over the step's substeps) in torso axes, divided by the period, and the hand's
//! accelerations as velocity differences over the period; so the wrenches balance the momentum
//! the bodies gained in that period exactly, at any physics rate and substep count.

use bimanual_kinematics::mechanics::{BodyMotion, inertial_in, wrist_wrench};
use bimanual_kinematics::se3::{Pose, so3_log};
use bimanual_kinematics::wrench::rotate;
use nalgebra::{Vector3, Vector6};

use super::{RapierEngine, from_rapier, v3};
use crate::engine::WristWrench;

impl RapierEngine {
    /// The tool (weld frame 1) poses of both arms, torso frame.
    pub(super) fn tool_poses(&self) -> [Pose; 2] {
        [0, 1].map(|i| {
            let arm = &self.arms[i];
            from_rapier(self.bodies[arm.last_body()].position()) * arm.last_link_from_tool
        })
    }

    /// Adds one physics step's weld impulses to each arm's control-period sum; `before` are
    /// the tool poses at the step's start.
    pub(super) fn accumulate_weld_impulses(&mut self, before: &[Pose; 2]) {
        let n = self.params.num_solver_iterations as f64;
        // Substep k's rows are built at its start, k·h into the step (k = 0..n); their mean
        // instant is (n − 1)/(2n) of the step, where the summed local impulses are expressed.
        let frac = (n - 1.0) / (2.0 * n);
        let after = self.tool_poses();
        for (i, arm) in self.arms.iter_mut().enumerate() {
            let Some(joint) = self.impulse_joints.get(arm.weld) else {
                continue;
            };
            let imp = joint.impulses;
            let rot = before[i].rotation.slerp(&after[i].rotation, frac);
            let at = before[i].translation.vector.lerp(&after[i].translation.vector, frac);
            let force = rot * Vector3::new(imp[0], imp[1], imp[2]);
            let moment = rot * Vector3::new(imp[3], imp[4], imp[5]) * 0.5;
            arm.weld_impulse[0] += force;
            arm.weld_impulse[1] += moment + at.cross(&force);
        }
    }

    /// Updates the payload pose, the weld wrenches and errors and the wrist sensors in
    /// `self.sensing` after a control period of `control_dt` (None: before the first; the joint
    /// torques are written by the actuation).
    pub(super) fn read_sensing(&mut self, control_dt: Option<f64>, saturated: [usize; 2]) {
        let payload_pose = from_rapier(self.bodies[self.payload].position());
        let s = &mut self.sensing;
        s.payload_pose = payload_pose;
        s.torque_saturated = saturated;
        let g = self.settings.gravity;
        for i in 0..2 {
            let arm = &mut self.arms[i];
            let last = &self.bodies[arm.last_body()];
            let last_pose = from_rapier(last.position());
            let tool = last_pose * arm.last_link_from_tool;
            let sensor = last_pose * arm.last_link_from_sensor;
            // Weld: wrench on the last link (body 1) from the payload over the period, torso
            // axes, moments about the tool point at the period's end.
            let wrench_on_hand = match control_dt {
                Some(dt) => {
                    let [f, m_origin] = arm.weld_impulse;
                    let m = m_origin - tool.translation.vector.cross(&f);
                    Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z) / dt
                }
                None => Vector6::zeros(),
            };
            s.weld_error[i] = match self.impulse_joints.get(arm.weld) {
                Some(_) => {
                    let frame2 = payload_pose * self.grasp[i];
                    let dp = (frame2.translation.vector - tool.translation.vector).norm();
                    let da = so3_log(&(frame2.rotation * tool.rotation.inverse())).norm();
                    (dp, da)
                }
                None => (f64::INFINITY, f64::INFINITY),
            };
            s.on_payload[i] = -wrench_on_hand;
            // The hand's motion: velocities from Rapier, accelerations by differences over the
            // control period.
            let (hand_com, _) = inertial_in(&arm.hand, &sensor);
            let w = v3(last.angvel());
            let v_com = v3(last.linvel()) + w.cross(&(hand_com - v3(last.center_of_mass())));
            let (a, alpha) = match (control_dt, arm.hand_velocity) {
                (Some(dt), Some((v0, w0))) => ((v_com - v0) / dt, (w - w0) / dt),
                _ => (Vector3::zeros(), Vector3::zeros()),
            };
            arm.hand_velocity = Some((v_com, w));
            let motion = BodyMotion { a, w, alpha };
            let in_torso = wrist_wrench(
                &arm.hand,
                &sensor,
                &motion,
                &wrench_on_hand,
                &tool.translation.vector,
                &g,
            );
            s.wrist_wrench[i] = WristWrench {
                in_torso,
                in_sensor: rotate(&in_torso, &sensor.rotation.inverse()),
            };
        }
    }
}
