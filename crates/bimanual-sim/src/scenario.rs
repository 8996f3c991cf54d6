//! Scenario files: TOML with unit-suffixed keys, validated with errors that name the key.
//!
//! ```toml
//! name = "paper-rmrc"
//! level = "velocity"                       # default level for `bimanual run`
//! [payload]
//! size_m = [0.4, 0.4, 0.4]
//! mass_kg = 10.0
//! inertia_kg_m2 = [0.013418, 0.013418, 0.013418]   # principal moments about the centre
//! [trajectory]
//! duration_s = 10.0
//! orientation = "euler_xyz"                # or "geodesic"
//! start = { position_mm = [600, 0, 272], euler_xyz_deg = [0, 0, 0] }
//! end = { position_mm = [800, 0, 0], euler_xyz_deg = [5, 10, 0] }
//! [grasp]
//! kind = "side_faces"
//! [initial]
//! seed = "natural"                         # or q_left_deg / q_right_deg
//! [control]
//! control_rate_hz = 1000
//! ```

use bimanual_kinematics::control::{Feedback, Gains, Level, NullSpace};
use bimanual_kinematics::se3::{Pose, from_euler_xyz, pose};
use bimanual_kinematics::trajectory::{OrientationPath, QuinticPose};
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Deserialize;

use crate::error::SimError;

/// The built-in scenarios, compiled in from `assets/scenarios/`.
pub const BUILT_IN: [(&str, &str); 3] = [
    ("paper-rmpc", include_str!("../../../assets/scenarios/paper-rmpc.toml")),
    ("paper-rmrc", include_str!("../../../assets/scenarios/paper-rmrc.toml")),
    ("paper-rmac", include_str!("../../../assets/scenarios/paper-rmac.toml")),
];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: String,
    #[serde(default)]
    description: String,
    level: Option<String>,
    payload: PayloadFile,
    trajectory: TrajectoryFile,
    #[serde(default)]
    grasp: GraspFile,
    #[serde(default)]
    initial: InitialFile,
    #[serde(default)]
    control: ControlFile,
    #[serde(default)]
    simulation: SimulationFile,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
// Fixed-length arrays are read as `Vec`s and checked by `array`: serde's `[f64; N]` ignores
// entries past the N-th, so `[0.4, 0.5, 0.6, 99]` would pass as three numbers.
struct PayloadFile {
    size_m: Vec<f64>,
    mass_kg: f64,
    inertia_kg_m2: Vec<f64>,
    products_of_inertia_kg_m2: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct WaypointFile {
    position_mm: Vec<f64>,
    euler_xyz_deg: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrajectoryFile {
    duration_s: f64,
    #[serde(default = "default_orientation")]
    orientation: String,
    start: WaypointFile,
    end: WaypointFile,
    #[serde(default)]
    hold_s: f64,
}

fn default_orientation() -> String {
    "euler_xyz".into()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct GraspFile {
    #[serde(default = "default_grasp")]
    kind: String,
}

impl Default for GraspFile {
    fn default() -> Self {
        GraspFile { kind: default_grasp() }
    }
}

fn default_grasp() -> String {
    "side_faces".into()
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct InitialFile {
    seed: Option<String>,
    q_left_deg: Option<Vec<f64>>,
    q_right_deg: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlFile {
    control_rate_hz: Option<f64>,
    null_space: Option<String>,
    open_loop: Option<bool>,
    velocity_kp: Option<f64>,
    acceleration_kp: Option<f64>,
    acceleration_kd: Option<f64>,
    null_gain: Option<f64>,
    null_damping: Option<f64>,
    feedback: Option<String>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SimulationFile {
    physics_rate_hz: Option<f64>,
    substeps: Option<usize>,
    pgs_iterations: Option<usize>,
    feedforward: Option<bool>,
    joint_stiffness_nm_per_rad: Option<Vec<f64>>,
    joint_damping_nms_per_rad: Option<Vec<f64>>,
}

/// The payload: a box with its mass properties about its centre, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    pub size_m: Vector3<f64>,
    pub mass_kg: f64,
    /// About the centre, payload axes (kg·m²).
    pub inertia_kg_m2: Matrix3<f64>,
}

/// How the hands hold the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspKind {
    /// Tool frames at the centres of the ±y faces, z (approach) into the face, x along +x.
    SideFaces,
}

/// Where the arms start.
#[derive(Debug, Clone, PartialEq)]
pub enum Initial {
    /// Solved by IK from the grasp at the initial payload pose, from [`natural_seed`].
    Natural,
    /// Given in the file (rad).
    Given { left: [f64; 7], right: [f64; 7] },
}

/// A validated scenario, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    /// Source text (for logs and reproducibility).
    pub source_text: String,
    pub default_level: Option<Level>,
    pub payload: Payload,
    pub trajectory: QuinticPose,
    /// Extra time at the end pose after the motion (s).
    pub hold_s: f64,
    pub grasp: GraspKind,
    pub initial: Initial,
    pub control_rate_hz: f64,
    pub null_space: NullSpace,
    pub gains: Gains,
    /// Joint state RMRC and RMAC close their feedback on.
    pub feedback: Feedback,
    /// `[control] open_loop`: the paper's pure resolution (gains zero, Euler, no null space).
    pub open_loop: bool,
    /// Physics settings the file asks for (`[simulation]`); engine defaults where absent.
    pub physics_rate_hz: Option<f64>,
    pub substeps: Option<usize>,
    pub pgs_iterations: Option<usize>,
    pub feedforward: Option<bool>,
    pub joint_stiffness: Option<[f64; 7]>,
    pub joint_damping: Option<[f64; 7]>,
}

/// The natural-posture IK seeds (deg): elbow bent, hand in front of the shoulder. Both arms use
/// the same (unmirrored) D-H table, so the two seeds are not mirror images.
pub const NATURAL_SEED_LEFT_DEG: [f64; 7] = [-30.0, 0.0, -60.0, 105.0, 45.0, -60.0, -90.0];
pub const NATURAL_SEED_RIGHT_DEG: [f64; 7] = [95.0, 5.0, 50.0, -105.0, 10.0, 5.0, 45.0];

/// The natural seed of arm 0 (left) or 1 (right), rad.
pub fn natural_seed(arm: usize) -> [f64; 7] {
    let deg = if arm == 0 {
        NATURAL_SEED_LEFT_DEG
    } else {
        NATURAL_SEED_RIGHT_DEG
    };
    deg.map(f64::to_radians)
}

impl Scenario {
    /// A built-in scenario by name, or a file path.
    pub fn load(name_or_path: &str) -> Result<Scenario, SimError> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Scenario::parse(text, name_or_path);
        }
        let path = std::path::Path::new(name_or_path);
        if path.extension().is_none() && !path.exists() {
            let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
            return Err(SimError::scenario(
                name_or_path,
                "name",
                format!("no built-in scenario of that name (built in: {})", names.join(", ")),
            ));
        }
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::scenario(name_or_path, "file", format!("cannot read: {e}")))?;
        Scenario::parse(&text, name_or_path)
    }

    /// Parses and validates scenario text; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<Scenario, SimError> {
        let f: File = toml::from_str(text).map_err(|e| {
            let msg = e.message().to_string();
            let at = e
                .span()
                .map_or_else(|| "(whole file)".to_string(), |s| line_col(text, s.start));
            SimError::scenario(source, &at, msg)
        })?;
        let bad = |key: &str, problem: String| SimError::scenario(source, key, problem);
        let array3 = |key: &str, v: &[f64]| array::<3>(source, key, v);
        let joints = |key: &str, v: &Option<Vec<f64>>| v.as_deref().map(|v| array::<7>(source, key, v)).transpose();
        let finite = |key: &str, v: &[f64]| -> Result<(), SimError> {
            match v.iter().find(|x| !x.is_finite()) {
                Some(x) => Err(bad(key, format!("{x} is not a finite number"))),
                None => Ok(()),
            }
        };

        let p = &f.payload;
        let size_m = array3("payload.size_m", &p.size_m)?;
        finite("payload.size_m", &size_m)?;
        if size_m.iter().any(|v| *v <= 0.0) {
            return Err(bad("payload.size_m", format!("sides must be positive, got {size_m:?}")));
        }
        finite("payload.mass_kg", &[p.mass_kg])?;
        if p.mass_kg <= 0.0 {
            return Err(bad("payload.mass_kg", format!("must be positive, got {}", p.mass_kg)));
        }
        let moments = array3("payload.inertia_kg_m2", &p.inertia_kg_m2)?;
        let products = match &p.products_of_inertia_kg_m2 {
            Some(v) => array3("payload.products_of_inertia_kg_m2", v)?,
            None => [0.0; 3],
        };
        finite("payload.inertia_kg_m2", &moments)?;
        finite("payload.products_of_inertia_kg_m2", &products)?;
        let [ixx, iyy, izz] = moments;
        let [ixy, ixz, iyz] = products;
        let inertia = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let eig = inertia.symmetric_eigenvalues();
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        if a <= 0.0 || b <= 0.0 || c <= 0.0 || a + b < c || a + c < b || b + c < a {
            return Err(bad(
                "payload.inertia_kg_m2",
                format!(
                    "principal moments {:?} are not those of a rigid body (positive, triangle inequality)",
                    [a, b, c]
                ),
            ));
        }

        let t = &f.trajectory;
        finite("trajectory.duration_s", &[t.duration_s])?;
        if t.duration_s <= 0.0 {
            return Err(bad(
                "trajectory.duration_s",
                format!("must be positive, got {}", t.duration_s),
            ));
        }
        finite("trajectory.hold_s", &[t.hold_s])?;
        if t.hold_s < 0.0 {
            return Err(bad(
                "trajectory.hold_s",
                format!("must not be negative, got {}", t.hold_s),
            ));
        }
        let path = match t.orientation.as_str() {
            "euler_xyz" => OrientationPath::EulerXyz,
            "geodesic" => OrientationPath::Geodesic,
            other => {
                return Err(bad(
                    "trajectory.orientation",
                    format!("expected \"euler_xyz\" or \"geodesic\", got {other:?}"),
                ));
            }
        };
        let waypoint = |key: &str, w: &WaypointFile| -> Result<(Pose, Vector3<f64>), SimError> {
            let position_key = format!("trajectory.{key}.position_mm");
            let euler_key = format!("trajectory.{key}.euler_xyz_deg");
            let position_mm = array3(&position_key, &w.position_mm)?;
            let euler_xyz_deg = array3(&euler_key, &w.euler_xyz_deg)?;
            finite(&position_key, &position_mm)?;
            finite(&euler_key, &euler_xyz_deg)?;
            let e = Vector3::from(euler_xyz_deg).map(f64::to_radians);
            let r: Rotation3<f64> = from_euler_xyz(e.x, e.y, e.z);
            Ok((pose(r, Vector3::from(position_mm) * 1e-3), e))
        };
        let (start, e0) = waypoint("start", &t.start)?;
        let (end, e1) = waypoint("end", &t.end)?;
        let trajectory = QuinticPose::new(start, end, t.duration_s, path, Some((e0, e1)))
            .map_err(|e| bad("trajectory.duration_s", e.to_string()))?;

        let grasp = match f.grasp.kind.as_str() {
            "side_faces" => GraspKind::SideFaces,
            other => {
                return Err(bad("grasp.kind", format!("expected \"side_faces\", got {other:?}")));
            }
        };
        let q_left = joints("initial.q_left_deg", &f.initial.q_left_deg)?;
        let q_right = joints("initial.q_right_deg", &f.initial.q_right_deg)?;
        let initial = match (&f.initial.seed, q_left, q_right) {
            (None, None, None) => Initial::Natural,
            (Some(s), None, None) if s == "natural" => Initial::Natural,
            (Some(s), None, None) => {
                return Err(bad("initial.seed", format!("expected \"natural\", got {s:?}")));
            }
            (None, Some(l), Some(r)) => {
                finite("initial.q_left_deg", &l)?;
                finite("initial.q_right_deg", &r)?;
                Initial::Given {
                    left: l.map(f64::to_radians),
                    right: r.map(f64::to_radians),
                }
            }
            (Some(_), _, _) => {
                return Err(bad(
                    "initial",
                    "give either seed or q_left_deg and q_right_deg, not both".into(),
                ));
            }
            _ => {
                return Err(bad("initial", "q_left_deg and q_right_deg go together".into()));
            }
        };

        let c = &f.control;
        let control_rate_hz = c.control_rate_hz.unwrap_or(1000.0);
        if !(control_rate_hz.is_finite() && control_rate_hz > 0.0) {
            return Err(bad(
                "control.control_rate_hz",
                format!("must be positive, got {control_rate_hz}"),
            ));
        }
        let null_space = match &c.null_space {
            None => NullSpace::JointCentring,
            Some(s) => NullSpace::parse(s).ok_or_else(|| {
                bad(
                    "control.null_space",
                    format!("expected \"none\", \"joint_centring\" or \"manipulability\", got {s:?}"),
                )
            })?,
        };
        let mut gains = if c.open_loop.unwrap_or(false) {
            Gains::open_loop()
        } else {
            Gains::default()
        };
        for (key, value, slot) in [
            ("velocity_kp", c.velocity_kp, &mut gains.velocity_kp),
            ("acceleration_kp", c.acceleration_kp, &mut gains.acceleration_kp),
            ("acceleration_kd", c.acceleration_kd, &mut gains.acceleration_kd),
            ("null_gain", c.null_gain, &mut gains.null_gain),
            ("null_damping", c.null_damping, &mut gains.null_damping),
        ] {
            if let Some(v) = value {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(bad(
                        &format!("control.{key}"),
                        format!("must be a non-negative number, got {v}"),
                    ));
                }
                *slot = v;
            }
        }
        let feedback = match c.feedback.as_deref() {
            None | Some("commanded") => Feedback::Commanded,
            Some("measured") => Feedback::Measured,
            Some(other) => {
                return Err(bad(
                    "control.feedback",
                    format!("expected \"commanded\" or \"measured\", got {other:?}"),
                ));
            }
        };
        let default_level = match &f.level {
            None => None,
            Some(s) => Some(Level::parse(s).ok_or_else(|| {
                bad(
                    "level",
                    format!("expected \"position\", \"velocity\" or \"acceleration\" (or RMPC/RMRC/RMAC), got {s:?}"),
                )
            })?),
        };
        let s = &f.simulation;
        let joint_stiffness = joints("simulation.joint_stiffness_nm_per_rad", &s.joint_stiffness_nm_per_rad)?;
        let joint_damping = joints("simulation.joint_damping_nms_per_rad", &s.joint_damping_nms_per_rad)?;
        if let Some(r) = s.physics_rate_hz
            && !(r.is_finite() && r >= control_rate_hz)
        {
            return Err(bad(
                "simulation.physics_rate_hz",
                format!("must be at least control.control_rate_hz ({control_rate_hz}), got {r}"),
            ));
        }
        for (key, v) in [("substeps", s.substeps), ("pgs_iterations", s.pgs_iterations)] {
            if v == Some(0) {
                return Err(bad(&format!("simulation.{key}"), "must be at least 1".into()));
            }
        }
        for (key, v) in [
            ("joint_stiffness_nm_per_rad", &joint_stiffness),
            ("joint_damping_nms_per_rad", &joint_damping),
        ] {
            if let Some(v) = v
                && let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0))
            {
                return Err(bad(
                    &format!("simulation.{key}"),
                    format!("values must be non-negative numbers, got {x}"),
                ));
            }
        }
        Ok(Scenario {
            name: f.name,
            description: f.description,
            source_text: text.to_string(),
            default_level,
            payload: Payload {
                size_m: Vector3::from(size_m),
                mass_kg: p.mass_kg,
                inertia_kg_m2: inertia,
            },
            trajectory,
            hold_s: t.hold_s,
            grasp,
            initial,
            control_rate_hz,
            null_space,
            gains,
            feedback,
            open_loop: c.open_loop.unwrap_or(false),
            physics_rate_hz: s.physics_rate_hz,
            substeps: s.substeps,
            pgs_iterations: s.pgs_iterations,
            feedforward: s.feedforward,
            joint_stiffness,
            joint_damping,
        })
    }

    /// Total simulated time: the motion plus the hold (s).
    pub fn duration_s(&self) -> f64 {
        self.trajectory.duration_s() + self.hold_s
    }

    /// `payload_from_hand` of the left (0) and right (1) tool frames for this grasp.
    pub fn grasp_frames(&self) -> [Pose; 2] {
        match self.grasp {
            GraspKind::SideFaces => {
                let half = 0.5 * self.payload.size_m.y;
                // Left hand on the +y face: z = -y (into the face), x = +x, so y = z × x = +z.
                let left = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
                    Vector3::x(),
                    Vector3::z(),
                    -Vector3::y(),
                ]));
                let right = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
                    Vector3::x(),
                    -Vector3::z(),
                    Vector3::y(),
                ]));
                [
                    pose(left, Vector3::new(0.0, half, 0.0)),
                    pose(right, Vector3::new(0.0, -half, 0.0)),
                ]
            }
        }
    }
}

/// Checks that the array at `key` has `expected` numbers; the error names both lengths.
fn check_len(source: &str, key: &str, values: &[f64], expected: usize) -> Result<(), SimError> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(SimError::scenario(
            source,
            key,
            format!("expected {expected} numbers, got {}", values.len()),
        ))
    }
}

/// The array at `key` as `[f64; N]`, after [`check_len`].
fn array<const N: usize>(source: &str, key: &str, values: &[f64]) -> Result<[f64; N], SimError> {
    check_len(source, key, values, N)?;
    let mut out = [0.0; N];
    out.copy_from_slice(values);
    Ok(out)
}

fn line_col(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map(|l| l.chars().count() + 1).unwrap_or(1);
    format!("line {line}, column {col}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_scenarios_parse() {
        for (name, _) in BUILT_IN {
            let s = Scenario::load(name).unwrap();
            assert_eq!(s.name, name);
            assert_eq!(s.payload.mass_kg, 10.0);
            assert!((s.payload.inertia_kg_m2[(0, 0)] - 1.3418e-2).abs() < 1e-15);
            assert_eq!(s.trajectory.duration_s(), 10.0);
        }
        let s = Scenario::load("paper-rmac").unwrap();
        let end = s.trajectory.sample(10.0).pose;
        assert!((end.translation.vector - Vector3::new(0.8, 0.2, 0.0)).amax() < 1e-15);
        let e = bimanual_kinematics::se3::to_euler_xyz(&end.rotation).map(f64::to_degrees);
        assert!((e - Vector3::new(5.0, 10.0, 15.0)).amax() < 1e-12);
    }

    #[test]
    fn grasp_frames_point_into_the_faces() {
        let s = Scenario::load("paper-rmpc").unwrap();
        let [l, r] = s.grasp_frames();
        // Tool z (third column) points from the face centre towards the payload centre.
        assert_eq!(l.rotation.matrix().column(2), -Vector3::y());
        assert_eq!(r.rotation.matrix().column(2), Vector3::y());
        assert_eq!(l.rotation.matrix().column(0), Vector3::x());
        assert!((l.rotation.matrix().determinant() - 1.0).abs() < 1e-15);
        assert!((r.rotation.matrix().determinant() - 1.0).abs() < 1e-15);
        assert_eq!(l.translation.vector, Vector3::new(0.0, 0.2, 0.0));
    }

    fn err(text: &str) -> String {
        Scenario::parse(text, "test.toml").unwrap_err().to_string()
    }

    const GOOD: &str = r#"
name = "t"
[payload]
size_m = [0.4, 0.4, 0.4]
mass_kg = 10.0
inertia_kg_m2 = [0.1, 0.1, 0.1]
[trajectory]
duration_s = 2.0
start = { position_mm = [600, 0, 272], euler_xyz_deg = [0, 0, 0] }
end = { position_mm = [700, 0, 272], euler_xyz_deg = [0, 0, 10] }
"#;

    #[test]
    fn fixed_length_arrays_check_their_length() {
        let seven = "[0, 0, 0, 0, 0, 0, 0]";
        let eight = "[0, 0, 0, 0, 0, 0, 0, 0]";
        let cases = [
            (
                GOOD.replace("size_m = [0.4, 0.4, 0.4]", "size_m = [0.4, 0.5, 0.6, 99]"),
                "payload.size_m: expected 3 numbers, got 4",
            ),
            (
                GOOD.replace("inertia_kg_m2 = [0.1, 0.1, 0.1]", "inertia_kg_m2 = [0.1, 0.1]"),
                "payload.inertia_kg_m2: expected 3 numbers, got 2",
            ),
            (
                GOOD.replace("mass_kg = 10.0", "mass_kg = 10.0\nproducts_of_inertia_kg_m2 = []"),
                "payload.products_of_inertia_kg_m2: expected 3 numbers, got 0",
            ),
            (
                GOOD.replace("position_mm = [600, 0, 272]", "position_mm = [600, 0, 272, 1]"),
                "trajectory.start.position_mm: expected 3 numbers, got 4",
            ),
            (
                GOOD.replace("euler_xyz_deg = [0, 0, 10]", "euler_xyz_deg = [0, 0, 10, 0, 0]"),
                "trajectory.end.euler_xyz_deg: expected 3 numbers, got 5",
            ),
            (
                format!("{GOOD}[initial]\nq_left_deg = {seven}\nq_right_deg = {eight}\n"),
                "initial.q_right_deg: expected 7 numbers, got 8",
            ),
            (
                format!("{GOOD}[simulation]\njoint_stiffness_nm_per_rad = {eight}\n"),
                "simulation.joint_stiffness_nm_per_rad: expected 7 numbers, got 8",
            ),
            (
                format!("{GOOD}[simulation]\njoint_damping_nms_per_rad = [1, 2]\n"),
                "simulation.joint_damping_nms_per_rad: expected 7 numbers, got 2",
            ),
        ];
        for (text, expected) in cases {
            assert_eq!(err(&text), format!("test.toml: {expected}"));
        }
        // The right lengths still give the values.
        let given = format!(
            "{GOOD}[initial]\nq_left_deg = {seven}\nq_right_deg = [0, 0, 0, 0, 0, 0, 90]\n[simulation]\njoint_damping_nms_per_rad = [1, 2, 3, 4, 5, 6, 7]\n"
        );
        let s = Scenario::parse(&given, "t").unwrap();
        assert_eq!(s.joint_damping, Some([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]));
        let Initial::Given { right, .. } = s.initial else {
            panic!("initial angles were given")
        };
        assert_eq!(right[6], 90f64.to_radians());
        let products = GOOD.replace(
            "mass_kg = 10.0",
            "mass_kg = 10.0\nproducts_of_inertia_kg_m2 = [0.01, 0, 0]",
        );
        assert_eq!(
            Scenario::parse(&products, "t").unwrap().payload.inertia_kg_m2[(0, 1)],
            0.01
        );
    }

    #[test]
    fn every_error_starts_with_the_source_name() {
        let texts = [
            String::new(),
            "name = ".into(),                                                       // TOML syntax
            "[payload".into(),                                                      // TOML syntax
            GOOD.replace("name = \"t\"\n", ""),                                     // missing top-level field
            GOOD.replace("mass_kg = 10.0\n", ""),                                   // missing nested field
            format!("colour = \"red\"\n{GOOD}"),                                    // unknown field
            GOOD.replace("size_m = [0.4, 0.4, 0.4]", "size_m = [0.4, \"x\", 0.4]"), // wrong type
            GOOD.replace("size_m = [0.4, 0.4, 0.4]", "size_m = [0.4, 0.4]"),        // wrong length
            GOOD.replace("duration_s = 2.0", "duration_s = -1e308"),                // bad value
        ];
        for text in &texts {
            let e = Scenario::parse(text, "dir/my scenario.toml").unwrap_err().to_string();
            assert!(e.starts_with("dir/my scenario.toml: "), "{e}");
            assert!(!e.contains(": : "), "empty key in {e:?}");
        }
        // Scenario::load names the path it read.
        let path = std::env::temp_dir().join(format!("bimanual-scenario-{}.toml", std::process::id()));
        std::fs::write(&path, GOOD.replace("size_m = [0.4, 0.4, 0.4]", "size_m = [0.4]")).unwrap();
        let e = Scenario::load(path.to_str().unwrap()).unwrap_err().to_string();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(
            e,
            format!("{}: payload.size_m: expected 3 numbers, got 1", path.display())
        );
    }

    #[test]
    fn bad_files_name_the_key() {
        assert!(Scenario::parse(GOOD, "t").is_ok());
        assert_eq!(
            err(&GOOD.replace("mass_kg = 10.0", "mass_kg = -1.0")),
            "test.toml: payload.mass_kg: must be positive, got -1"
        );
        assert_eq!(
            err(&GOOD.replace("duration_s = 2.0", "duration_s = 0.0")),
            "test.toml: trajectory.duration_s: must be positive, got 0"
        );
        assert!(err(&GOOD.replace("duration_s", "duration")).contains("unknown field `duration`"));
        assert!(err(&GOOD.replace("mass_kg = 10.0\n", "")).contains("missing field `mass_kg`"));
        assert!(
            err(&GOOD.replace("mass_kg = 10.0", "mass_kg = \"heavy\"")).starts_with("test.toml: line 5, column 11:")
        );
        assert_eq!(
            err(&GOOD.replace("inertia_kg_m2 = [0.1, 0.1, 0.1]", "inertia_kg_m2 = [0.1, 0.1, 0.5]")),
            "test.toml: payload.inertia_kg_m2: principal moments [0.1, 0.1, 0.5] are not those of a rigid body (positive, triangle inequality)"
        );
        assert_eq!(
            err(&format!("{GOOD}[control]\nnull_space = \"elbow_up\"\n")),
            "test.toml: control.null_space: expected \"none\", \"joint_centring\" or \"manipulability\", got \"elbow_up\""
        );
        assert_eq!(
            err(&format!("level = \"torque\"\n{GOOD}")).split(": ").nth(1),
            Some("level")
        );
        assert_eq!(
            err(&format!("{GOOD}[initial]\nq_left_deg = [0, 0, 0, 0, 0, 0, 0]\n")),
            "test.toml: initial: q_left_deg and q_right_deg go together"
        );
        assert_eq!(
            err(&format!(
                "{GOOD}[initial]\nq_left_deg = [0, 0, 0]\nq_right_deg = [0, 0, 0]\n"
            )),
            "test.toml: initial.q_left_deg: expected 7 numbers, got 3"
        );
        assert_eq!(
            err(&GOOD.replace("size_m = [0.4, 0.4, 0.4]", "size_m = [0.4, nan, 0.4]")),
            "test.toml: payload.size_m: NaN is not a finite number"
        );
        assert!(
            Scenario::load("paper-xyz")
                .unwrap_err()
                .to_string()
                .contains("no built-in scenario of that name (built in: paper-rmpc, paper-rmrc, paper-rmac)")
        );
        assert!(
            Scenario::load("/nonexistent/s.toml")
                .unwrap_err()
                .to_string()
                .contains("file: cannot read")
        );
    }
}
