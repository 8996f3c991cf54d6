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
use bimanual_kinematics::wrench::{rotate, transport};
use nalgebra::{Vector3, Vector6};

use super::{CARRIER, RapierEngine, from_rapier, v3};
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
            let Some(joint) = arm.weld.and_then(|w| self.impulse_joints.get(w)) else {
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

    /// The payload's linear momentum (N·s) and angular momentum about its centre (N·m·s),
    /// torso axes.
    fn payload_momentum(&self) -> [Vector3<f64>; 2] {
        let body = &self.bodies[self.payload];
        let rot = from_rapier(body.position()).rotation;
        let inertia = rot * self.payload_props.inertia_kg_m2 * rot.transpose();
        [
            v3(body.linvel()) * self.payload_props.mass_kg,
            inertia * v3(body.angvel()),
        ]
    }

    /// The wrench the carrying hand applies to the payload over the control period, `[f; τ]` at
    /// its tool point `at`, torso axes: the payload's Newton–Euler over the period (momentum
    /// `start` → `now`, as [`Self::payload_momentum`]) less the other hand's weld (`other`, at
    /// `other_at`), gravity and the external load.
    fn carrier_wrench_on_payload(
        &self,
        dt: f64,
        [start, now]: [&[Vector3<f64>; 2]; 2],
        at: &Vector3<f64>,
        other: &Vector6<f64>,
        other_at: &Vector3<f64>,
    ) -> Vector6<f64> {
        let c = self.sensing.payload_pose.translation.vector;
        let (dp, dl) = ((now[0] - start[0]) / dt, (now[1] - start[1]) / dt);
        let weight = self.settings.gravity * self.payload_props.mass_kg;
        let at_centre = Vector6::new(dp.x - weight.x, dp.y - weight.y, dp.z - weight.z, dl.x, dl.y, dl.z)
            - transport(other, other_at, &c)
            - self.payload_external;
        transport(&at_centre, &c, at)
    }

    /// Updates the payload pose, the hands' wrenches on it, the weld errors and the wrist sensors
    /// in `self.sensing` after a control period of `control_dt` (None: before the first; the
    /// joint torques are written by the actuation).
    pub(super) fn read_sensing(&mut self, control_dt: Option<f64>, saturated: [usize; 2]) {
        let payload_pose = from_rapier(self.bodies[self.payload].position());
        self.sensing.payload_pose = payload_pose;
        self.sensing.torque_saturated = saturated;
        let tools = self.tool_poses();
        self.sensing.tool_pose = tools;
        // The welded hand's wrench from the weld impulses: on the last link (body 1) from the
        // payload over the period, moments about the tool point at the period's end.
        for (i, arm) in self.arms.iter().enumerate() {
            let tool = &tools[i];
            let frame2 = payload_pose * self.grasp[i];
            let dp = (frame2.translation.vector - tool.translation.vector).norm();
            let da = so3_log(&(frame2.rotation * tool.rotation.inverse())).norm();
            self.sensing.weld_error[i] = (dp, da);
            let Some(weld) = arm.weld else { continue };
            self.sensing.on_payload[i] = match (control_dt, self.impulse_joints.get(weld)) {
                (Some(dt), Some(_)) => {
                    let [f, m_origin] = arm.weld_impulse;
                    let about_origin = Vector6::new(f.x, f.y, f.z, m_origin.x, m_origin.y, m_origin.z);
                    -transport(&about_origin, &Vector3::zeros(), &tool.translation.vector) / dt
                }
                (None, Some(_)) => Vector6::zeros(),
                (_, None) => {
                    self.sensing.weld_error[i] = (f64::INFINITY, f64::INFINITY);
                    Vector6::zeros()
                }
            };
        }
        // The carrying hand's from the payload's Newton–Euler.
        let momentum = self.payload_momentum();
        if let (Some(dt), Some(start)) = (control_dt, self.payload_start_momentum) {
            let (c, w) = (CARRIER, 1 - CARRIER);
            self.sensing.on_payload[c] = self.carrier_wrench_on_payload(
                dt,
                [&start, &momentum],
                &tools[c].translation.vector,
                &self.sensing.on_payload[w],
                &tools[w].translation.vector,
            );
        }
        self.payload_start_momentum = Some(momentum);
        let g = self.settings.gravity;
        for (i, arm) in self.arms.iter_mut().enumerate() {
            let last = &self.bodies[arm.last_body()];
            let sensor = from_rapier(last.position()) * arm.last_link_from_sensor;
            let wrench_on_hand = -self.sensing.on_payload[i];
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
                &tools[i].translation.vector,
                &g,
            );
            self.sensing.wrist_wrench[i] = WristWrench {
                in_torso,
                in_sensor: rotate(&in_torso, &sensor.rotation.inverse()),
            };
        }
    }
}
