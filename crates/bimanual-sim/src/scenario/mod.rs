//! Scenario files: TOML with unit-suffixed keys, validated with errors that name the key.
//!
//! - `schema`: the file as serde reads it (unknown keys rejected).
//! - `validate`: the checks, from the file to a [`Scenario`] in SI units.
//! - `builtin`: the built-in scenarios ([`BUILT_IN`]).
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

mod builtin;
pub mod compose;
mod edit;
mod schema;
mod validate;

use bimanual_kinematics::control::{Feedback, Gains, Level, NullSpace};
use bimanual_kinematics::se3::{Pose, pose};
use bimanual_kinematics::trajectory::PayloadTrajectory;
use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::error::SimError;

pub use builtin::BUILT_IN;
pub use edit::MAX_VALUE_ITEMS;
/// A TOML value, as [`Scenario::with_values`] takes it.
pub use toml::{Table as TomlTable, Value as TomlValue};

/// The payload: a box with its mass properties about its centre, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// Edge lengths of the box along the payload's x, y, z axes (m).
    pub size_m: Vector3<f64>,
    /// Mass (kg).
    pub mass_kg: f64,
    /// About the centre, payload axes (kg·m²).
    pub inertia_kg_m2: Matrix3<f64>,
}

/// How the hands hold the payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GraspKind {
    /// Tool frames at the centres of the ±y faces, z (approach) into the face, x along +x.
    SideFaces,
    /// Wherever the given initial posture puts the hands, relative to the payload's start pose.
    FromHands,
    /// `payload_from_hand` of the left-side and right-side hand, as the file gives them.
    Given([Pose; 2]),
}

/// Where the arms start.
#[derive(Debug, Clone, PartialEq)]
pub enum Initial {
    /// Solved by IK from the grasp at the initial payload pose: from the humanoid's natural seed
    /// (`bimanual_humanoid::natural_seed`) on the built-in humanoid, by the multi-start search of
    /// [`crate::posture`] on any other robot.
    Natural,
    /// Given in the file (rad), one entry per joint of the arm holding the payload's left
    /// (+y) and right (−y) side.
    Given {
        /// Joint angles of the left-side arm (rad).
        left: Vec<f64>,
        /// Joint angles of the right-side arm (rad).
        right: Vec<f64>,
    },
}

/// A validated scenario, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The file's `name`.
    pub name: String,
    /// The file's `description` (empty if absent).
    pub description: String,
    /// Source text (for logs and reproducibility).
    pub source_text: String,
    /// What errors call the scenario: its file path or built-in name (relative `[robot] urdf`
    /// paths were resolved against its folder).
    pub source_name: String,
    /// The file's `level`, the default of `bimanual run` (None: not given).
    pub default_level: Option<Level>,
    /// The payload's size and mass properties.
    pub payload: Payload,
    /// The payload's desired motion, `root_from_payload` over time.
    pub trajectory: PayloadTrajectory,
    /// Extra time at the end pose after the motion (s).
    pub hold_s: f64,
    /// How the hands hold the payload.
    pub grasp: GraspKind,
    /// Where the arms start.
    pub initial: Initial,
    /// `[control] control_rate_hz` (Hz; 1000 if absent).
    pub control_rate_hz: f64,
    /// The secondary objective in the null space (`[control] null_space`).
    pub null_space: NullSpace,
    /// `[control] null_ramp_s` (s) and `saturate_in_null_space`; controller defaults if absent.
    pub null_ramp_s: Option<f64>,
    /// `[control] saturate_in_null_space`: take joints at a limit out of the solve.
    pub saturate_in_null_space: Option<bool>,
    /// The feedback and null-space gains (`[control]`).
    pub gains: Gains,
    /// Joint state RMRC and RMAC close their feedback on.
    pub feedback: Feedback,
    /// `[control] open_loop`: the paper's pure resolution (gains zero, Euler, no null space).
    pub open_loop: bool,
    /// Physics settings the file asks for (`[simulation]`); engine defaults where absent.
    pub physics_rate_hz: Option<f64>,
    /// `[simulation] substeps`: Rapier substeps per physics step.
    pub substeps: Option<usize>,
    /// `[simulation] pgs_iterations`: solver passes per substep (default 1: each solves the weld
    /// exactly).
    pub pgs_iterations: Option<usize>,
    /// `[simulation] feedforward`: gravity compensation and load sharing on or off.
    pub feedforward: Option<bool>,
    /// `[simulation] joint_stiffness_nm_per_rad`: joint PD stiffness (N·m/rad), one per joint of
    /// both arms (arm 0 first), or of one arm when both have that many (both get them).
    pub joint_stiffness_nm_per_rad: Option<Vec<f64>>,
    /// `[simulation] joint_damping_nms_per_rad`: joint PD damping (N·m·s/rad), one per joint.
    pub joint_damping_nms_per_rad: Option<Vec<f64>>,
    /// Gravitational acceleration in the root frame (m/s²); None: 9.81 along −z.
    pub gravity_m_s2: Option<[f64; 3]>,
    /// Multiplies the URDF effort limits (what-if studies of weaker actuators).
    pub effort_scale: Option<f64>,
    /// Physics engines only: where the left-side (0) and right-side (1) hand really hold the
    /// payload, relative to the grasp frames the controller uses, in payload axes (m). A
    /// misplaced grasp: the controller's model (its feed-forward, the closed chain it resolves)
    /// keeps the nominal grasp, the welds hold the payload here. Zero by default.
    pub grasp_offset_m: [Vector3<f64>; 2],
    /// Deprecated keys the file used, one sentence each (the bindings warn with them).
    pub deprecations: Vec<String>,
    /// The robot the file names (`[robot]`), if it does.
    pub robot: Option<RobotSpec>,
    /// The arms holding the payload's left (+y) and right (−y) side (`[robot] left_arm`,
    /// `right_arm`); None: the arms named "left" and "right".
    pub arms: Option<[String; 2]>,
}

/// Where a scenario's robot comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotSource {
    /// A built-in robot by name ("humanoid").
    Builtin(String),
    /// A URDF file (resolved against the scenario file's folder).
    Urdf(std::path::PathBuf),
}

/// One arm of a scenario's robot: its chain in the URDF and its wrist sensor frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSpec {
    /// The arm's name, as runs refer to it.
    pub name: String,
    /// The URDF link the chain starts from.
    pub base_link: String,
    /// The URDF link the chain ends at.
    pub tip_link: String,
    /// The wrist force/torque sensor frame (None: `<arm>_ft_sensor` if the chain has it, else the
    /// tip link).
    pub sensor_frame: Option<String>,
    /// The tool frame on the tip link (None: the tip link).
    pub tip_from_tool: Option<Pose>,
}

/// The `[robot]` table, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    /// Where the robot comes from.
    pub source: RobotSource,
    /// Empty for a built-in robot (its arms are its own).
    pub arms: Vec<ArmSpec>,
    /// Locked joints and limit overrides (rad), applied to the URDF model.
    pub overrides: bimanual_kinematics::urdf::Overrides,
}

impl RobotSpec {
    /// Loads the robot; `scenario` names the file in errors.
    pub fn load(&self, scenario: &str) -> Result<bimanual_kinematics::Robot, SimError> {
        match &self.source {
            RobotSource::Builtin(name) => match name.as_str() {
                "humanoid" => bimanual_humanoid::robot().map_err(SimError::from),
                other => Err(SimError::scenario(
                    scenario,
                    "robot.builtin",
                    format!("expected \"humanoid\", got {other:?}"),
                )),
            },
            RobotSource::Urdf(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| {
                    SimError::scenario(scenario, "robot.urdf", format!("cannot read {}: {e}", path.display()))
                })?;
                let arms: Vec<bimanual_kinematics::robot::ArmSpec> = self
                    .arms
                    .iter()
                    .map(|a| bimanual_kinematics::robot::ArmSpec {
                        name: a.name.clone(),
                        base_link: a.base_link.clone(),
                        tip_link: a.tip_link.clone(),
                        tip_from_tool: a.tip_from_tool,
                    })
                    .collect();
                bimanual_kinematics::Robot::from_urdf_with(&text, &arms, &self.overrides)
                    .map_err(|e| SimError::scenario(scenario, "robot", format!("{}: {e}", path.display())))
            }
        }
    }

    /// The sensor frame the file gives for arm `name`, if any.
    pub fn sensor_frame(&self, name: &str) -> Option<&str> {
        self.arms.iter().find(|a| a.name == name)?.sensor_frame.as_deref()
    }
}

impl Scenario {
    /// A built-in scenario by name, or a file path.
    pub fn load(name_or_path: &str) -> Result<Scenario, SimError> {
        if let Some(text) = builtin::text(name_or_path) {
            return Scenario::parse(text, name_or_path);
        }
        let path = std::path::Path::new(name_or_path);
        if path.extension().is_none() && !path.exists() {
            return Err(SimError::scenario(
                name_or_path,
                "name",
                format!(
                    "no built-in scenario of that name (built in: {})",
                    builtin::names().join(", ")
                ),
            ));
        }
        let text = std::fs::read_to_string(path)
            .map_err(|e| SimError::scenario(name_or_path, "file", format!("cannot read: {e}")))?;
        let scenario = Scenario::parse(&text, name_or_path)?;
        // A file's URDF is there when the file is read: said now, not first at check or run
        // time (a review). Text parsed on its own (a composed scenario names the URDF its saved
        // file will sit beside) is checked when the robot is loaded.
        if let Some(RobotSpec {
            source: RobotSource::Urdf(urdf),
            ..
        }) = &scenario.robot
            && !urdf.is_file()
        {
            let why = if urdf.is_dir() {
                "is a directory"
            } else {
                "does not exist"
            };
            return Err(SimError::scenario(
                name_or_path,
                "robot.urdf",
                format!(
                    "{} {why} (a relative path is taken from the scenario file's folder)",
                    urdf.display()
                ),
            ));
        }
        Ok(scenario)
    }

    /// Parses and validates scenario text; `source` names it in errors, and a relative
    /// `[robot] urdf` path is resolved against `source`'s folder.
    pub fn parse(text: &str, source: &str) -> Result<Scenario, SimError> {
        let f: schema::File = toml::from_str(text).map_err(|e| {
            let msg = plain_types(e.message());
            match e.span() {
                None => SimError::scenario(source, "(whole file)", msg),
                // A value of the wrong type names its key; a syntax error only has a position.
                Some(s) => match key_at(text, s.start) {
                    Some(key) => SimError::scenario(source, &key, format!("{msg} ({})", line_col(text, s.start))),
                    None => SimError::scenario(source, &line_col(text, s.start), msg),
                },
            }
        })?;
        validate::scenario(f, text, source)
    }

    /// Total simulated time: the motion plus the hold (s).
    pub fn duration_s(&self) -> f64 {
        self.trajectory.duration_s() + self.hold_s
    }

    /// `payload_from_hand` of the left (0) and right (1) tool frames for this grasp; None for
    /// [`GraspKind::FromHands`], whose frames come from the robot's FK at the initial posture.
    pub fn grasp_frames(&self) -> Option<[Pose; 2]> {
        match self.grasp {
            GraspKind::FromHands => None,
            GraspKind::Given(frames) => Some(frames),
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
                Some([
                    pose(left, Vector3::new(0.0, half, 0.0)),
                    pose(right, Vector3::new(0.0, -half, 0.0)),
                ])
            }
        }
    }
}

/// The dotted key (`simulation.substeps`, `trajectory.waypoints[2].time_s`) of the innermost
/// value at byte `offset` of the TOML `text`, if the text parses and a value lies there.
fn key_at(text: &str, offset: usize) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    fn in_table(t: &DeTable<'_>, offset: usize, path: &str) -> Option<String> {
        t.iter().find_map(|(k, v)| {
            let path = if path.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{path}.{}", k.get_ref())
            };
            in_value(v.get_ref(), v.span(), offset, path)
        })
    }
    fn in_value(v: &DeValue<'_>, span: std::ops::Range<usize>, offset: usize, path: String) -> Option<String> {
        match v {
            // A table's own span may be its header only: look inside whatever it says.
            DeValue::Table(t) => in_table(t, offset, &path).or_else(|| span.contains(&offset).then_some(path)),
            DeValue::Array(a) => a
                .iter()
                .enumerate()
                .find_map(|(i, item)| in_value(item.get_ref(), item.span(), offset, format!("{path}[{i}]")))
                .or_else(|| span.contains(&offset).then_some(path)),
            _ => span.contains(&offset).then_some(path),
        }
    }
    let doc = DeTable::parse(text).ok()?;
    in_table(doc.get_ref(), offset, "")
}

/// serde's Rust type names in a message, in words a scenario's author knows.
fn plain_types(message: &str) -> String {
    message
        // The range is checked after parsing, with its own message (substeps from 1).
        .replace("expected usize", "expected a whole number ≥ 0")
        .replace("expected f64", "expected a number")
}

/// `line L, column C` (1-based) of the byte `offset` in `text`.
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
    fn grasp_frames_point_into_the_faces() {
        let s = Scenario::load("paper-rmpc").unwrap();
        let [l, r] = s.grasp_frames().unwrap();
        // Tool z (third column) points from the face centre towards the payload centre.
        assert_eq!(l.rotation.matrix().column(2), -Vector3::y());
        assert_eq!(r.rotation.matrix().column(2), Vector3::y());
        assert_eq!(l.rotation.matrix().column(0), Vector3::x());
        assert!((l.rotation.matrix().determinant() - 1.0).abs() < 1e-15);
        assert!((r.rotation.matrix().determinant() - 1.0).abs() < 1e-15);
        assert_eq!(l.translation.vector, Vector3::new(0.0, 0.2, 0.0));
    }

    pub(super) fn err(text: &str) -> String {
        Scenario::parse(text, "test.toml").unwrap_err().to_string()
    }

    pub(super) const GOOD: &str = r#"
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
    fn toml_errors_name_the_key_or_the_position() {
        assert!(err(&GOOD.replace("duration_s", "duration")).contains("unknown field `duration`"));
        assert!(err(&GOOD.replace("mass_kg = 10.0\n", "")).contains("missing field `mass_kg`"));
        // A value of the wrong type: its key, then where it is.
        let e = err(&GOOD.replace("mass_kg = 10.0", "mass_kg = \"heavy\""));
        assert!(e.starts_with("test.toml: payload.mass_kg: "), "{e}");
        assert!(e.contains("expected a number (line 5, column 11)"), "{e}");
        // A whole number asked for (a review: "expected usize" with only a position).
        let e = err(&format!("{GOOD}[simulation]\nsubsteps = 2.5\n"));
        assert!(e.starts_with("test.toml: simulation.substeps: "), "{e}");
        assert!(e.contains("expected a whole number ≥ 0 (line 12, column 12)"), "{e}");
        // Inside an inline table, and an array's element.
        let e = err(&GOOD.replace("position_mm = [700, 0, 272]", "position_mm = [700, \"x\", 272]"));
        assert!(e.starts_with("test.toml: trajectory.end.position_mm[1]: "), "{e}");
        // A syntax error has only the position.
        assert!(err(&GOOD.replace("mass_kg = 10.0", "mass_kg = = 10.0")).starts_with("test.toml: line 5, column"));
    }

    #[test]
    fn load_errors_name_the_scenario_or_the_file() {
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
