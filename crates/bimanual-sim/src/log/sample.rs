//! One sample of the run as the log takes it.

use bimanual_kinematics::se3::Pose;

use bimanual_kinematics::arm_control::MAX_ARM_JOINTS;

/// One value per joint of an arm, on the stack (so a sample is copied to the writer thread
/// without allocating), whatever the arm's joint count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointValues {
    len: usize,
    values: [f64; MAX_ARM_JOINTS],
}

impl JointValues {
    /// The values of `v` (at most [`MAX_ARM_JOINTS`]; the rest are dropped, which the
    /// controllers' joint-count bound rules out).
    pub fn new(v: &[f64]) -> Self {
        let len = v.len().min(MAX_ARM_JOINTS);
        let mut values = [0.0; MAX_ARM_JOINTS];
        values[..len].copy_from_slice(&v[..len]);
        JointValues { len, values }
    }

    /// The values, one per joint.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no joints.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl std::ops::Index<usize> for JointValues {
    type Output = f64;
    fn index(&self, i: usize) -> &f64 {
        &self.as_slice()[i]
    }
}

impl std::ops::IndexMut<usize> for JointValues {
    fn index_mut(&mut self, i: usize) -> &mut f64 {
        &mut self.values[..self.len][i]
    }
}

/// One sample of the run, copied to the writer thread.
#[derive(Debug, Clone, Copy)]
pub struct LogSample {
    /// Simulation time (s).
    pub t: f64,
    /// Measured joint angles (rad) of the left-side and right-side arm.
    pub q: [JointValues; 2],
    /// Measured joint velocities (rad/s) of each arm; None when they are not known (a loop that
    /// logs only angles), and the log then holds no velocity rather than a made-up zero.
    pub qd: Option<[JointValues; 2]>,
    /// Actuator joint torques (N·m) of each arm (physics engines only).
    pub joint_torque_nm: Option<[JointValues; 2]>,
    /// Desired payload pose in the root frame (`root_from_payload`).
    pub desired: Pose,
    /// Actual payload pose in the root frame: the engine's payload body, or the midpoint of the
    /// two arms' estimates from FK.
    pub actual: Pose,
    /// Desired − actual x-y-z then z-y-x Euler angles (deg, wrapped), as
    /// [`crate::summary::euler_errors_deg`] gives them for `desired` and `actual` (the run
    /// has them from its summary; `/tracking_error` logs them).
    pub euler_error_deg: [[f64; 3]; 2],
    /// `[f; τ]` the arm exerts on the hand at the sensor origin, sensor and torso axes.
    pub wrench_sensor: Option<[[f64; 6]; 2]>,
    /// The same wrenches in torso axes (same point), per arm (physics engines only).
    pub wrench_torso: Option<[[f64; 6]; 2]>,
    /// squeeze (N), |internal force| (N), |internal moment| (N·m)
    pub internal: Option<[f64; 3]>,
}

/// The names a message about a sample's values uses.
#[derive(Debug, Clone)]
pub struct SampleNames {
    /// Each arm's name.
    pub arms: [String; 2],
    /// Each arm's joint names, in chain order.
    pub joints: [Vec<String>; 2],
}

/// The largest magnitude a logged value may have. The encoders take norms, unit conversions and
/// rotations of the values; below this bound every one of those stays finite (a square is at most
/// 1e300, under `f64::MAX` ≈ 1.8e308), so no message ever holds `null`.
pub const MAX_LOGGED_MAGNITUDE: f64 = 1e150;

/// Whether `v` can be logged faithfully: false for NaN too, and the bound also excludes the
/// infinities.
fn loggable(v: f64) -> bool {
    v.abs() <= MAX_LOGGED_MAGNITUDE
}

impl LogSample {
    /// Whether every number of the sample can be logged: one pass over each group's slice
    /// (this runs every step; an iterator chain over them cost five times as much).
    fn all_loggable(&self) -> bool {
        let fine = |values: &[f64]| values.iter().all(|v| loggable(*v));
        let joints = |v: &[JointValues; 2]| fine(v[0].as_slice()) && fine(v[1].as_slice());
        let pose = |p: &Pose| fine(p.translation.vector.as_slice()) && fine(p.rotation.matrix().as_slice());
        let wrenches = |w: &Option<[[f64; 6]; 2]>| w.as_ref().is_none_or(|w| fine(&w[0]) && fine(&w[1]));
        fine(&[self.t])
            && joints(&self.q)
            && self.qd.as_ref().is_none_or(joints)
            && self.joint_torque_nm.as_ref().is_none_or(joints)
            && pose(&self.desired)
            && pose(&self.actual)
            && wrenches(&self.wrench_sensor)
            && wrenches(&self.wrench_torso)
            && self.internal.as_ref().is_none_or(|i| fine(i))
    }

    /// The first value that cannot be logged faithfully — not finite, or beyond
    /// ±[`MAX_LOGGED_MAGNITUDE`] — as "what (= value)", naming arms and joints by `names`; None
    /// when the whole sample can be.
    pub fn unloggable(&self, names: &SampleNames) -> Option<String> {
        // The common case, checked without building any text: every value is fine.
        if self.all_loggable() {
            return None;
        }
        let first = |what: &str, values: &[f64]| {
            values.iter().position(|v| !loggable(*v)).map(|i| match values.len() {
                // `{:?}`: the shortest form that reads back (1e200, not 201 digits).
                1 => format!("{what} (= {:?})", values[i]),
                _ => format!("{what} [{i}] (= {:?})", values[i]),
            })
        };
        let arms = |what: &str, v: &[JointValues; 2]| {
            (0..2).find_map(|a| {
                let values = v[a].as_slice();
                let i = values.iter().position(|v| !loggable(*v))?;
                let joint = names.joints[a]
                    .get(i)
                    .map_or_else(|| format!("{i}"), |n| format!("'{n}'"));
                Some(format!(
                    "{what} of joint {joint} of the {} arm (= {:?})",
                    names.arms[a], values[i]
                ))
            })
        };
        let wrench = |what: &str, w: &Option<[[f64; 6]; 2]>| {
            w.as_ref()
                .and_then(|w| (0..2).find_map(|a| first(&format!("{what} of the {} arm", names.arms[a]), &w[a])))
        };
        let pose = |what: &str, p: &Pose| {
            first(&format!("{what} position"), p.translation.vector.as_slice())
                .or_else(|| first(&format!("{what} rotation"), p.rotation.matrix().as_slice()))
        };
        first("time", &[self.t])
            .or_else(|| arms("position", &self.q))
            .or_else(|| self.qd.as_ref().and_then(|v| arms("velocity", v)))
            .or_else(|| self.joint_torque_nm.as_ref().and_then(|e| arms("effort", e)))
            .or_else(|| pose("desired payload", &self.desired))
            .or_else(|| pose("actual payload", &self.actual))
            .or_else(|| wrench("wrist wrench (sensor axes)", &self.wrench_sensor))
            .or_else(|| wrench("wrist wrench (torso axes)", &self.wrench_torso))
            .or_else(|| self.internal.as_ref().and_then(|i| first("internal force", i)))
    }
}
