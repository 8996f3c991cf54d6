//! The run record: columnar, preallocated for every sample, so recording never allocates.

use bimanual_kinematics::Pose;
use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::control::StepInfo;
use bimanual_kinematics::coordination::JointState;
use nalgebra::{DVector, Vector6};

use bimanual_kinematics::wrench::InternalWrench;

use crate::engine::Sensing;
use crate::error::SimError;
use crate::summary::SummaryRow;

/// Total physical memory, where the OS says (Linux: /proc/meminfo).
fn physical_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

fn too_large(samples: usize) -> SimError {
    SimError::OutOfMemory(format!(
        "cannot reserve memory to record {samples} samples; use record=\"decimated\" or \"summary\" for long runs"
    ))
}

/// Samples of a run at t = 0 and after every control period. Arrays are row-major: one row per
/// sample, arms one after the other as `[left..., right...]` where a field is per arm. Per-joint
/// fields have `dofs[0] + dofs[1]` entries per row (samples × 2 × n when both arms have n).
#[derive(Debug, Clone, Default)]
pub struct Record {
    /// Joints of the left-side and right-side arm.
    pub dofs: [usize; 2],
    /// Sample times (s).
    pub time_s: Vec<f64>,
    /// Measured joint angles (rad), velocities (rad/s), accelerations (rad/s², from the engine
    /// state differences): samples × (n_left + n_right).
    pub q: Vec<f64>,
    /// Measured joint velocities (rad/s): samples × (n_left + n_right).
    pub qd: Vec<f64>,
    /// Measured joint accelerations (rad/s², zero at t = 0): samples × (n_left + n_right).
    pub qdd: Vec<f64>,
    /// Commanded joint angles, velocities, accelerations: samples × (n_left + n_right).
    pub q_cmd: Vec<f64>,
    /// Commanded joint velocities (rad/s): samples × (n_left + n_right).
    pub qd_cmd: Vec<f64>,
    /// Commanded joint accelerations (rad/s²): samples × (n_left + n_right).
    pub qdd_cmd: Vec<f64>,
    /// Payload pose desired, actual (engine body, or the two arms' FK midpoint), and as seen
    /// through each arm's FK: samples × 16 (row-major 4x4), the last samples × 2 × 16.
    pub payload_desired: Vec<f64>,
    /// Actual payload pose (`root_from_payload`): samples × 16.
    pub payload_actual: Vec<f64>,
    /// The payload as each arm's FK and grasp carry it: samples × 2 × 16.
    pub payload_by_arm: Vec<f64>,
    /// Pose error desired − actual `[Δp; Δθ]` (m, rad), torso frame: samples × 6.
    pub error: Vec<f64>,
    /// Closed-chain residual `[Δp; Δθ]` (m, rad) in the left hand frame: samples × 6.
    pub residual: Vec<f64>,
    /// Smallest singular value of each arm's J and the damping used: samples × 2.
    pub sigma_min: Vec<f64>,
    /// λ of each arm's damped inverse (0 away from singularities): samples × 2.
    pub damping: Vec<f64>,
    /// Per-step saturation flags (1.0 or 0.0): samples × 2.
    pub velocity_saturated: Vec<f64>,
    /// Whether a joint position limit clipped each arm's command (1.0 or 0.0): samples × 2.
    pub position_saturated: Vec<f64>,
    /// Wrist wrenches `[f; τ]` at the sensor origin, in sensor and torso axes: samples × 2 × 6
    /// (physics engines only; empty otherwise).
    pub wrench_sensor: Vec<f64>,
    /// The same wrist wrenches in torso axes (same point): samples × 2 × 6 (physics engines
    /// only).
    pub wrench_torso: Vec<f64>,
    /// Wrench each hand applies to the payload about its grasp point (torso axes):
    /// samples × 2 × 6.
    pub on_payload: Vec<f64>,
    /// Actuator joint torques (N·m): samples × (n_left + n_right).
    pub joint_torque: Vec<f64>,
    /// Feed-forward part of the joint torques (N·m): samples × (n_left + n_right).
    pub joint_feedforward: Vec<f64>,
    /// Internal wrench of the hands on the payload: squeeze along the line between the grasp
    /// points (N, positive pressing together), |internal force| (N), |internal moment| (N·m):
    /// samples × 3.
    pub internal: Vec<f64>,
    /// Weld opening per hand, position (m) and angle (rad): samples × 2 × 2.
    pub weld_error: Vec<f64>,
    /// Joints at their torque limit, per arm: samples × 2.
    pub torque_saturated: Vec<f64>,
}

fn push_pose(v: &mut Vec<f64>, p: &Pose) {
    let r = p.rotation.matrix();
    let t = p.translation.vector;
    for i in 0..3 {
        v.extend_from_slice(&[r[(i, 0)], r[(i, 1)], r[(i, 2)], t[i]]);
    }
    v.extend_from_slice(&[0.0, 0.0, 0.0, 1.0]);
}

/// The pose stored at row `k` of a samples × 16 array.
pub fn pose_at(v: &[f64], k: usize) -> Pose {
    let m = nalgebra::Matrix4::from_row_slice(&v[16 * k..16 * k + 16]);
    let r = nalgebra::Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    bimanual_kinematics::se3::pose(r, m.fixed_view::<3, 1>(0, 3).into_owned())
}

/// One sample's worth of data.
pub struct Sample<'a> {
    /// Simulation time (s).
    pub t: f64,
    /// Measured joint state of each arm.
    pub state: [&'a JointState; 2],
    /// Measured joint accelerations (rad/s²) of each arm, by difference over the last control
    /// period.
    pub qdd: &'a [DVector<f64>; 2],
    /// Each arm's command for the coming control period.
    pub command: [CommandView<'a>; 2],
    /// Desired payload pose, root frame.
    pub desired: &'a Pose,
    /// Actual payload pose, root frame: the engine's payload body, or the two arms' FK midpoint.
    pub actual: &'a Pose,
    /// The payload as each arm's FK and grasp carry it, root frame.
    pub by_arm: &'a [Pose; 2],
    /// Closed-chain residual `[Δp; Δθ]` (m, rad) in hand 0's frame.
    pub residual: &'a Vector6<f64>,
    /// What each arm's last control step did.
    pub info: &'a [StepInfo; 2],
    /// The physics engine's readings (None for the kinematic engine).
    pub sensing: Option<&'a Sensing>,
    /// Internal wrench of the hands on the payload (physics engines only).
    pub internal: Option<&'a InternalWrench>,
}

/// What a run keeps of its samples. The summary (and the health checks, and a log) always see
/// every control period, whatever is kept here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RecordMode {
    /// Every sample (t = 0 and after every control period).
    Full,
    /// About `rate_hz` samples per second (every k-th control period), plus the last one.
    Decimated {
        /// Samples to keep per second of simulated time (Hz), at most the control rate.
        rate_hz: f64,
    },
    /// No samples: only the summary.
    Summary,
}

impl RecordMode {
    /// Keep one sample every this many control periods (None: keep none).
    pub fn stride(self, control_rate_hz: f64) -> Option<usize> {
        match self {
            RecordMode::Full => Some(1),
            RecordMode::Decimated { rate_hz } => Some(((control_rate_hz / rate_hz).round() as usize).max(1)),
            RecordMode::Summary => None,
        }
    }

    /// Samples kept by a run of `steps` control periods.
    pub fn samples(self, control_rate_hz: f64, steps: usize) -> usize {
        match self.stride(control_rate_hz) {
            None => 0,
            // t = 0, every stride-th step, and the last step if the stride skips it.
            Some(k) => 1 + steps / k + usize::from(!steps.is_multiple_of(k)),
        }
    }
}

impl Sample<'_> {
    /// What the summary needs of this sample.
    pub fn summary_row(&self) -> SummaryRow {
        let sensing = self.sensing;
        SummaryRow {
            error: bimanual_kinematics::pose_error(self.desired, self.actual),
            euler_error_deg: crate::summary::euler_errors_deg(self.desired, self.actual),
            residual: *self.residual,
            velocity_saturated: [self.info[0].velocity_saturated, self.info[1].velocity_saturated],
            position_saturated: [self.info[0].position_saturated, self.info[1].position_saturated],
            sigma_min: [self.info[0].sigma_min, self.info[1].sigma_min],
            internal: self.internal.map(|i| [i.squeeze_n, i.force_norm_n, i.moment_norm_nm]),
            weld_error: sensing.map_or([0.0; 4], |s| {
                [
                    s.weld_error[0].0,
                    s.weld_error[0].1,
                    s.weld_error[1].0,
                    s.weld_error[1].1,
                ]
            }),
            torque_saturated: sensing.map_or([0.0; 2], |s| {
                [s.torque_saturated[0] as f64, s.torque_saturated[1] as f64]
            }),
        }
    }
}

impl Record {
    /// A record with room for `samples` samples, reserved fallibly: a size no machine can
    /// hold is an error, not an abort.
    pub fn try_with_capacity(samples: usize, sensing: bool, dofs: [usize; 2]) -> Result<Record, SimError> {
        let mut r = Record {
            dofs,
            ..Record::default()
        };
        let joints = dofs[0] + dofs[1];
        let fields: [(&mut Vec<f64>, usize, bool); 24] = [
            (&mut r.time_s, 1, true),
            (&mut r.q, joints, true),
            (&mut r.qd, joints, true),
            (&mut r.qdd, joints, true),
            (&mut r.q_cmd, joints, true),
            (&mut r.qd_cmd, joints, true),
            (&mut r.qdd_cmd, joints, true),
            (&mut r.payload_desired, 16, true),
            (&mut r.payload_actual, 16, true),
            (&mut r.payload_by_arm, 32, true),
            (&mut r.error, 6, true),
            (&mut r.residual, 6, true),
            (&mut r.sigma_min, 2, true),
            (&mut r.damping, 2, true),
            (&mut r.velocity_saturated, 2, true),
            (&mut r.position_saturated, 2, true),
            (&mut r.wrench_sensor, 12, sensing),
            (&mut r.wrench_torso, 12, sensing),
            (&mut r.on_payload, 12, sensing),
            (&mut r.joint_torque, joints, sensing),
            (&mut r.joint_feedforward, joints, sensing),
            (&mut r.internal, 3, sensing),
            (&mut r.weld_error, 4, sensing),
            (&mut r.torque_saturated, 2, sensing),
        ];
        let per_sample: usize = fields.iter().filter(|f| f.2).map(|f| f.1 * 8).sum();
        let bytes = samples.saturating_mul(per_sample);
        // Overcommitting systems grant reservations they cannot back: compare with the
        // machine's memory first, so the failure is an error now and not a kill later.
        if physical_memory_bytes().is_some_and(|total| bytes as u64 > total) {
            return Err(too_large(samples));
        }
        for (v, per, used) in fields {
            if !used {
                continue;
            }
            let n = samples.checked_mul(per).ok_or_else(|| too_large(samples))?;
            v.try_reserve_exact(n).map_err(|_| too_large(samples))?;
        }
        Ok(r)
    }

    /// Row `k` as the summary reads it.
    pub fn summary_row(&self, k: usize) -> SummaryRow {
        let six = |v: &[f64]| Vector6::from_column_slice(&v[6 * k..6 * k + 6]);
        let two = |v: &[f64]| [v[2 * k] != 0.0, v[2 * k + 1] != 0.0];
        let sensing = self.internal.len() >= 3 * (k + 1);
        SummaryRow {
            error: six(&self.error),
            euler_error_deg: crate::summary::euler_errors_deg(
                &pose_at(&self.payload_desired, k),
                &pose_at(&self.payload_actual, k),
            ),
            residual: six(&self.residual),
            velocity_saturated: two(&self.velocity_saturated),
            position_saturated: two(&self.position_saturated),
            sigma_min: [self.sigma_min[2 * k], self.sigma_min[2 * k + 1]],
            internal: sensing.then(|| [self.internal[3 * k], self.internal[3 * k + 1], self.internal[3 * k + 2]]),
            weld_error: if sensing {
                [
                    self.weld_error[4 * k],
                    self.weld_error[4 * k + 1],
                    self.weld_error[4 * k + 2],
                    self.weld_error[4 * k + 3],
                ]
            } else {
                [0.0; 4]
            },
            torque_saturated: if sensing {
                [self.torque_saturated[2 * k], self.torque_saturated[2 * k + 1]]
            } else {
                [0.0; 2]
            },
        }
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Appends sample `s`; within the room [`Record::try_with_capacity`] reserved it does not
    /// allocate.
    pub fn push(&mut self, s: &Sample<'_>) {
        self.time_s.push(s.t);
        for i in 0..2 {
            self.q.extend_from_slice(s.state[i].q.as_slice());
            self.qd.extend_from_slice(s.state[i].qd.as_slice());
            self.qdd.extend_from_slice(s.qdd[i].as_slice());
            self.q_cmd.extend_from_slice(s.command[i].q);
            self.qd_cmd.extend_from_slice(s.command[i].qd);
            self.qdd_cmd.extend_from_slice(s.command[i].qdd);
            self.sigma_min.push(s.info[i].sigma_min);
            self.damping.push(s.info[i].damping);
            self.velocity_saturated
                .push(if s.info[i].velocity_saturated { 1.0 } else { 0.0 });
            self.position_saturated
                .push(if s.info[i].position_saturated { 1.0 } else { 0.0 });
            push_pose(&mut self.payload_by_arm, &s.by_arm[i]);
        }
        push_pose(&mut self.payload_desired, s.desired);
        push_pose(&mut self.payload_actual, s.actual);
        self.error
            .extend_from_slice(bimanual_kinematics::pose_error(s.desired, s.actual).as_slice());
        self.residual.extend_from_slice(s.residual.as_slice());
        if let Some(sense) = s.sensing {
            for i in 0..2 {
                self.wrench_sensor
                    .extend_from_slice(sense.wrist_wrench[i].in_sensor.as_slice());
                self.wrench_torso
                    .extend_from_slice(sense.wrist_wrench[i].in_torso.as_slice());
                self.on_payload.extend_from_slice(sense.on_payload[i].as_slice());
                self.joint_torque.extend_from_slice(sense.joint_torque_nm[i].as_slice());
                self.joint_feedforward
                    .extend_from_slice(sense.joint_feedforward_nm[i].as_slice());
                self.weld_error
                    .extend_from_slice(&[sense.weld_error[i].0, sense.weld_error[i].1]);
                self.torque_saturated.push(sense.torque_saturated[i] as f64);
            }
            if let Some(iw) = s.internal {
                self.internal
                    .extend_from_slice(&[iw.squeeze_n, iw.force_norm_n, iw.moment_norm_nm]);
            }
        }
    }
}
