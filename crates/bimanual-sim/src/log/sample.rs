//! One sample of the run as the log takes it.

use bimanual_kinematics::se3::Pose;

use crate::engine::DOF;

/// One sample of the run, copied to the writer thread.
#[derive(Debug, Clone, Copy)]
pub struct LogSample {
    pub t: f64,
    pub q: [[f64; DOF]; 2],
    pub qd: [[f64; DOF]; 2],
    pub effort: Option<[[f64; DOF]; 2]>,
    pub desired: Pose,
    pub actual: Pose,
    /// `[f; τ]` the arm exerts on the hand at the sensor origin, sensor and torso axes.
    pub wrench_sensor: Option<[[f64; 6]; 2]>,
    pub wrench_torso: Option<[[f64; 6]; 2]>,
    /// squeeze (N), |internal force| (N), |internal moment| (N·m)
    pub internal: Option<[f64; 3]>,
}
