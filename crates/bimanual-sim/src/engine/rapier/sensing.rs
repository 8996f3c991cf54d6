//! Sensing: the weld impulses read as the hands' wrenches on the payload, how far each weld is
//! open, and the wrist sensors by the hand's Newton–Euler model
//! ([`bimanual_kinematics::mechanics::wrist_wrench`]).

use bimanual_kinematics::mechanics::{BodyMotion, inertial_in, wrist_wrench};
use bimanual_kinematics::se3::so3_log;
use bimanual_kinematics::wrench::rotate;
use nalgebra::{Vector3, Vector6};

use super::{RapierEngine, from_rapier, v3};
use crate::engine::WristWrench;

impl RapierEngine {
    /// The substep length the weld impulses are accumulated over (s).
    fn substep_s(&self) -> f64 {
        self.params.dt / self.params.num_solver_iterations as f64
    }

    /// Updates the payload pose, the weld wrenches and errors and the wrist sensors in
    /// `self.sensing` (the joint torques are written by the actuation).
    pub(super) fn read_sensing(&mut self, control_dt: Option<f64>, saturated: [usize; 2]) {
        let h = self.substep_s();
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
            // Weld: wrench on the last link (body 1) from the payload, tool axes, at the tool
            // point.
            let (wrench_on_hand, weld_error) = match self.impulse_joints.get(arm.weld) {
                Some(j) => {
                    let imp = j.impulses;
                    let local = Vector6::new(
                        imp[0] / h,
                        imp[1] / h,
                        imp[2] / h,
                        0.5 * imp[3] / h,
                        0.5 * imp[4] / h,
                        0.5 * imp[5] / h,
                    );
                    let frame2 = payload_pose * self.grasp[i];
                    let dp = (frame2.translation.vector - tool.translation.vector).norm();
                    let da = so3_log(&(frame2.rotation * tool.rotation.inverse())).norm();
                    (rotate(&local, &tool.rotation), (dp, da))
                }
                None => (Vector6::zeros(), (f64::INFINITY, f64::INFINITY)),
            };
            s.weld_error[i] = weld_error;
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
