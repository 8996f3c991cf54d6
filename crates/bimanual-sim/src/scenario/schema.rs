//! The scenario file as serde reads it: one struct per TOML table, unknown keys rejected.
//!
//! Nothing here is checked beyond TOML types; `validate` turns a [`File`] into a
//! [`super::Scenario`] in SI units.

use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct File {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub level: Option<String>,
    pub payload: PayloadFile,
    pub trajectory: TrajectoryFile,
    #[serde(default)]
    pub grasp: GraspFile,
    #[serde(default)]
    pub initial: InitialFile,
    #[serde(default)]
    pub control: ControlFile,
    #[serde(default)]
    pub simulation: SimulationFile,
    pub robot: Option<RobotFile>,
}

/// `[robot]`: the robot the scenario is for, and which of its arms holds which side.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RobotFile {
    /// A built-in robot ("humanoid").
    pub builtin: Option<String>,
    /// A URDF file, relative to the scenario file.
    pub urdf: Option<String>,
    /// The arms that hold the payload's left (+y) and right (−y) side.
    pub left_arm: Option<String>,
    pub right_arm: Option<String>,
    /// `[robot.arms.<name>]`: each arm's chain in the URDF.
    #[serde(default)]
    pub arms: std::collections::BTreeMap<String, ArmFile>,
    /// `[robot.locked_deg]`: joints held at an angle (deg), fixed joints from then on.
    #[serde(default)]
    pub locked_deg: std::collections::BTreeMap<String, f64>,
    /// `[robot.limits_deg]`: joint limits replacing the URDF's, `[lower, upper]` (deg).
    #[serde(default)]
    pub limits_deg: std::collections::BTreeMap<String, Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ArmFile {
    pub base_link: String,
    pub tip_link: String,
    /// The wrist force/torque sensor frame (default: `<arm>_ft_sensor` if present, else the tip).
    pub sensor_frame: Option<String>,
    /// A tool frame on the tip link (default: the tip link itself).
    pub tip_from_tool: Option<WaypointFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
// Fixed-length arrays are read as `Vec`s and checked by `validate::array`: serde's `[f64; N]`
// ignores entries past the N-th, so `[0.4, 0.5, 0.6, 99]` would pass as three numbers.
pub(super) struct PayloadFile {
    pub size_m: Vec<f64>,
    pub mass_kg: f64,
    pub inertia_kg_m2: Vec<f64>,
    pub products_of_inertia_kg_m2: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WaypointFile {
    pub position_mm: Vec<f64>,
    /// x-y-z Euler angles, or (exactly one of the two) a unit quaternion `[w, x, y, z]`.
    pub euler_xyz_deg: Option<Vec<f64>>,
    pub quaternion_wxyz: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TrajectoryFile {
    /// Point to point: `duration_s`, `start`, `end` (and `orientation`).
    pub duration_s: Option<f64>,
    #[serde(default = "default_orientation")]
    pub orientation: String,
    pub start: Option<WaypointFile>,
    pub end: Option<WaypointFile>,
    /// Or through timed waypoints, the first at time 0.
    pub waypoints: Option<Vec<TimedWaypointFile>>,
    #[serde(default)]
    pub hold_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TimedWaypointFile {
    pub time_s: f64,
    pub position_mm: Vec<f64>,
    pub euler_xyz_deg: Vec<f64>,
}

fn default_orientation() -> String {
    "euler_xyz".into()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GraspFile {
    #[serde(default = "default_grasp")]
    pub kind: String,
    /// `kind = "given"`: each hand's tool frame in the payload frame.
    pub payload_from_left_hand: Option<WaypointFile>,
    pub payload_from_right_hand: Option<WaypointFile>,
}

impl Default for GraspFile {
    fn default() -> Self {
        GraspFile {
            kind: default_grasp(),
            payload_from_left_hand: None,
            payload_from_right_hand: None,
        }
    }
}

fn default_grasp() -> String {
    "side_faces".into()
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct InitialFile {
    pub seed: Option<String>,
    pub q_left_deg: Option<Vec<f64>>,
    pub q_right_deg: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ControlFile {
    pub control_rate_hz: Option<f64>,
    pub null_space: Option<String>,
    pub open_loop: Option<bool>,
    pub velocity_kp_per_s: Option<f64>,
    pub acceleration_kp_per_s2: Option<f64>,
    pub acceleration_kd_per_s: Option<f64>,
    pub null_gain: Option<f64>,
    pub null_damping_per_s: Option<f64>,
    /// The null-space objective ramps in over this long (s).
    pub null_ramp_s: Option<f64>,
    /// Take joints at a limit out of the solve (default true).
    pub saturate_in_null_space: Option<bool>,
    // Deprecated spellings (before units were in every name); accepted for one release.
    pub velocity_kp: Option<f64>,
    pub acceleration_kp: Option<f64>,
    pub acceleration_kd: Option<f64>,
    pub null_damping: Option<f64>,
    pub feedback: Option<String>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SimulationFile {
    pub physics_rate_hz: Option<f64>,
    pub substeps: Option<usize>,
    pub pgs_iterations: Option<usize>,
    pub feedforward: Option<bool>,
    pub joint_stiffness_nm_per_rad: Option<Vec<f64>>,
    pub joint_damping_nms_per_rad: Option<Vec<f64>>,
    /// Gravitational acceleration in the root frame (m/s²).
    pub gravity_m_s2: Option<Vec<f64>>,
    /// Multiplies the URDF effort limits.
    pub effort_scale: Option<f64>,
    /// Where each hand really holds the payload, relative to the grasp the controller uses
    /// (payload frame, mm).
    pub grasp_offset_left_mm: Option<Vec<f64>>,
    pub grasp_offset_right_mm: Option<Vec<f64>>,
}
