//! From a [`File`] as serde read it to a [`Scenario`] in SI units: every check, each error
//! naming the key it is about (`payload.mass_kg: must be positive, got -1`).
//!
//! The sections are checked in file order (payload, trajectory, grasp, initial, control, level,
//! simulation), so a file with several problems reports the first.

use bimanual_kinematics::arm_control::{MAX_ARM_JOINTS, MIN_ARM_JOINTS};
use bimanual_kinematics::control::{Feedback, Gains, Level, NullSpace};
use bimanual_kinematics::se3::{Pose, from_euler_xyz, pose};
use bimanual_kinematics::spline::SplinePose;
use bimanual_kinematics::trajectory::{OrientationPath, PayloadTrajectory, QuinticPose};
use nalgebra::{Matrix3, Rotation3, Vector3};

use super::schema::{
    ControlFile, File, PayloadFile, RobotFile, SimulationFile, TimedWaypointFile, TrajectoryFile, WaypointFile,
};
use super::{ArmSpec, GraspKind, Initial, Payload, RobotSource, RobotSpec, Scenario};
use crate::error::SimError;

/// The validated scenario of `f`; `text` is its source text, `source` names it in errors.
pub(super) fn scenario(f: File, text: &str, source: &str) -> Result<Scenario, SimError> {
    let check = Checks { source };
    let payload = check.payload(&f.payload)?;
    let (trajectory, hold_s) = check.trajectory(&f.trajectory)?;
    let initial = check.initial(&f)?;
    let grasp = check.grasp(&f, &initial)?;
    let mut deprecations = Vec::new();
    let control = check.control(&f.control, &mut deprecations)?;
    let default_level = match &f.level {
        None => None,
        Some(s) => Some(Level::parse(s).ok_or_else(|| {
            check.bad(
                "level",
                format!("expected \"position\", \"velocity\" or \"acceleration\" (or RMPC/RMRC/RMAC), got {s:?}"),
            )
        })?),
    };
    let s = &f.simulation;
    let (joint_stiffness, joint_damping) = check.simulation(s, control.rate_hz)?;
    let (robot, arms) = match &f.robot {
        Some(r) => check.robot(r)?,
        None => (None, None),
    };
    Ok(Scenario {
        name: f.name,
        description: f.description,
        source_text: text.to_string(),
        source_name: source.to_string(),
        default_level,
        payload,
        trajectory,
        hold_s,
        grasp,
        initial,
        control_rate_hz: control.rate_hz,
        null_space: control.null_space,
        null_ramp_s: match f.control.null_ramp_s {
            Some(x) if !(x.is_finite() && x >= 0.0) => {
                return Err(check.bad(
                    "control.null_ramp_s",
                    format!("must be a non-negative number of seconds, got {x}"),
                ));
            }
            other => other,
        },
        saturate_in_null_space: f.control.saturate_in_null_space,
        gains: control.gains,
        feedback: control.feedback,
        open_loop: f.control.open_loop.unwrap_or(false),
        physics_rate_hz: s.physics_rate_hz,
        substeps: s.substeps,
        pgs_iterations: s.pgs_iterations,
        feedforward: s.feedforward,
        joint_stiffness_nm_per_rad: joint_stiffness,
        joint_damping_nms_per_rad: joint_damping,
        gravity_m_s2: match &s.gravity_m_s2 {
            Some(g) => {
                let g = check.array3("simulation.gravity_m_s2", g)?;
                check.finite("simulation.gravity_m_s2", &g)?;
                Some(g)
            }
            None => None,
        },
        effort_scale: match s.effort_scale {
            Some(x) if !(x.is_finite() && x > 0.0) => {
                return Err(check.bad(
                    "simulation.effort_scale",
                    format!("must be a positive finite number, got {x}"),
                ));
            }
            other => other,
        },
        grasp_offset_m: [
            check.offset_mm("simulation.grasp_offset_left_mm", &s.grasp_offset_left_mm)?,
            check.offset_mm("simulation.grasp_offset_right_mm", &s.grasp_offset_right_mm)?,
        ],
        deprecations,
        robot,
        arms,
    })
}

/// The `[control]` table, checked.
struct Control {
    rate_hz: f64,
    null_space: NullSpace,
    gains: Gains,
    feedback: Feedback,
}

/// The checks, each error prefixed with the file's name.
struct Checks<'a> {
    source: &'a str,
}

impl Checks<'_> {
    fn bad(&self, key: &str, problem: String) -> SimError {
        SimError::scenario(self.source, key, problem)
    }

    fn array3(&self, key: &str, v: &[f64]) -> Result<[f64; 3], SimError> {
        array::<3>(self.source, key, v)
    }

    /// An optional displacement in mm (three finite numbers), in metres; zero if absent.
    fn offset_mm(&self, key: &str, v: &Option<Vec<f64>>) -> Result<Vector3<f64>, SimError> {
        let Some(v) = v else { return Ok(Vector3::zeros()) };
        let mm = self.array3(key, v)?;
        self.finite(key, &mm)?;
        Ok(Vector3::from(mm) * 1e-3)
    }

    /// A per-joint array: one number per joint of an arm (its length is checked against the
    /// robot's arm when a run is set up).
    fn joints(&self, key: &str, v: &Option<Vec<f64>>) -> Result<Option<Vec<f64>>, SimError> {
        self.per_joint(key, v, MAX_ARM_JOINTS, "one number per joint")
    }

    /// Joint gains: one per joint of one arm (both arms alike) or of both arms (checked against
    /// the arms when the engine is built).
    fn gains(&self, key: &str, v: &Option<Vec<f64>>) -> Result<Option<Vec<f64>>, SimError> {
        self.per_joint(key, v, 2 * MAX_ARM_JOINTS, "one number per joint of one arm or of both")
    }

    fn per_joint(&self, key: &str, v: &Option<Vec<f64>>, max: usize, what: &str) -> Result<Option<Vec<f64>>, SimError> {
        let Some(v) = v else { return Ok(None) };
        if !(MIN_ARM_JOINTS..=max).contains(&v.len()) {
            return Err(self.bad(
                key,
                format!("expected {what} ({MIN_ARM_JOINTS} to {max}), got {}", v.len()),
            ));
        }
        self.finite(key, v)?;
        Ok(Some(v.clone()))
    }

    /// The `[robot]` table: the robot and the arms holding the payload's left and right side.
    #[allow(clippy::type_complexity)]
    fn robot(&self, r: &RobotFile) -> Result<(Option<RobotSpec>, Option<[String; 2]>), SimError> {
        let source = match (&r.builtin, &r.urdf) {
            (Some(b), None) => {
                if !r.arms.is_empty() {
                    return Err(self.bad(
                        "robot.arms",
                        "a built-in robot has its own arms; give arms only with urdf".into(),
                    ));
                }
                Some(RobotSource::Builtin(b.clone()))
            }
            (None, Some(u)) => {
                if r.arms.len() < 2 {
                    return Err(self.bad(
                        "robot.arms",
                        format!(
                            "a URDF robot needs at least two [robot.arms.<name>] tables, got {}",
                            r.arms.len()
                        ),
                    ));
                }
                let path = std::path::Path::new(u);
                let path = if path.is_absolute() {
                    path.to_path_buf()
                } else {
                    std::path::Path::new(self.source)
                        .parent()
                        .unwrap_or(std::path::Path::new(""))
                        .join(path)
                };
                Some(RobotSource::Urdf(path))
            }
            (None, None) => {
                if !r.arms.is_empty() {
                    return Err(self.bad("robot.arms", "arms need a robot: give robot.urdf".into()));
                }
                None
            }
            (Some(_), Some(_)) => {
                return Err(self.bad("robot", "give either builtin or urdf, not both".into()));
            }
        };
        let arms = match (&r.left_arm, &r.right_arm) {
            (Some(l), Some(r)) if l == r => {
                return Err(self.bad("robot.right_arm", format!("names the same arm as left_arm ({l:?})")));
            }
            (Some(l), Some(r)) => Some([l.clone(), r.clone()]),
            (None, None) => None,
            _ => return Err(self.bad("robot", "left_arm and right_arm go together".into())),
        };
        if let (Some(names), false) = (&arms, r.arms.is_empty()) {
            for (key, n) in [("robot.left_arm", &names[0]), ("robot.right_arm", &names[1])] {
                if !r.arms.contains_key(n) {
                    return Err(self.bad(
                        key,
                        format!(
                            "no [robot.arms.{n}] table (arms: {})",
                            r.arms.keys().cloned().collect::<Vec<_>>().join(", ")
                        ),
                    ));
                }
            }
        }
        if matches!(source, Some(RobotSource::Builtin(_)) | None)
            && !(r.locked_deg.is_empty() && r.limits_deg.is_empty())
        {
            return Err(self.bad(
                "robot",
                "locked_deg and limits_deg apply to a URDF robot (robot.urdf)".into(),
            ));
        }
        let mut overrides = bimanual_kinematics::urdf::Overrides::default();
        for (joint, deg) in &r.locked_deg {
            self.finite(&format!("robot.locked_deg.{joint}"), &[*deg])?;
            overrides.locked.push((joint.clone(), deg.to_radians()));
        }
        for (joint, v) in &r.limits_deg {
            let key = format!("robot.limits_deg.{joint}");
            let [lo, hi] = array::<2>(self.source, &key, v)?;
            if lo.is_nan() || hi.is_nan() || lo >= hi {
                return Err(self.bad(
                    &key,
                    format!("[{lo}, {hi}] is not an interval (lower < upper, degrees)"),
                ));
            }
            overrides.limits.push((joint.clone(), lo.to_radians(), hi.to_radians()));
        }
        let mut arm_specs = Vec::with_capacity(r.arms.len());
        for (name, a) in &r.arms {
            let tip_from_tool = match &a.tip_from_tool {
                Some(w) => Some(self.waypoint(&format!("robot.arms.{name}.tip_from_tool"), w)?.0),
                None => None,
            };
            arm_specs.push(ArmSpec {
                name: name.clone(),
                base_link: a.base_link.clone(),
                tip_link: a.tip_link.clone(),
                sensor_frame: a.sensor_frame.clone(),
                tip_from_tool,
            });
        }
        let spec = source.map(|source| RobotSpec {
            source,
            arms: arm_specs,
            overrides,
        });
        Ok((spec, arms))
    }

    fn finite(&self, key: &str, v: &[f64]) -> Result<(), SimError> {
        match v.iter().find(|x| !x.is_finite()) {
            Some(x) => Err(self.bad(key, format!("{x} is not a finite number"))),
            None => Ok(()),
        }
    }

    fn payload(&self, p: &PayloadFile) -> Result<Payload, SimError> {
        let size_m = self.array3("payload.size_m", &p.size_m)?;
        self.finite("payload.size_m", &size_m)?;
        if size_m.iter().any(|v| *v <= 0.0) {
            return Err(self.bad("payload.size_m", format!("sides must be positive, got {size_m:?}")));
        }
        self.finite("payload.mass_kg", &[p.mass_kg])?;
        if p.mass_kg <= 0.0 {
            return Err(self.bad("payload.mass_kg", format!("must be positive, got {}", p.mass_kg)));
        }
        let moments = self.array3("payload.inertia_kg_m2", &p.inertia_kg_m2)?;
        let products = match &p.products_of_inertia_kg_m2 {
            Some(v) => self.array3("payload.products_of_inertia_kg_m2", v)?,
            None => [0.0; 3],
        };
        self.finite("payload.inertia_kg_m2", &moments)?;
        self.finite("payload.products_of_inertia_kg_m2", &products)?;
        let [ixx, iyy, izz] = moments;
        let [ixy, ixz, iyz] = products;
        let inertia = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let eig = inertia.symmetric_eigenvalues();
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        if a <= 0.0 || b <= 0.0 || c <= 0.0 || a + b < c || a + c < b || b + c < a {
            return Err(self.bad(
                "payload.inertia_kg_m2",
                format!(
                    "principal moments {:?} are not those of a rigid body (positive, triangle inequality)",
                    [a, b, c]
                ),
            ));
        }
        Ok(Payload {
            size_m: Vector3::from(size_m),
            mass_kg: p.mass_kg,
            inertia_kg_m2: inertia,
        })
    }

    /// The motion and the hold time after it (s).
    fn trajectory(&self, t: &TrajectoryFile) -> Result<(PayloadTrajectory, f64), SimError> {
        self.finite("trajectory.hold_s", &[t.hold_s])?;
        if t.hold_s < 0.0 {
            return Err(self.bad("trajectory.hold_s", format!("must not be negative, got {}", t.hold_s)));
        }
        let (duration_s, start, end) = match (&t.waypoints, t.duration_s, &t.start, &t.end) {
            (Some(w), None, None, None) => return Ok((self.waypoints(w, &t.orientation)?, t.hold_s)),
            (None, Some(d), Some(s), Some(e)) => (d, s, e),
            (Some(_), ..) => {
                return Err(self.bad(
                    "trajectory",
                    "give either waypoints or duration_s, start and end, not both".into(),
                ));
            }
            (None, ..) => {
                return Err(self.bad(
                    "trajectory",
                    "needs duration_s, start and end (point to point) or waypoints".into(),
                ));
            }
        };
        self.finite("trajectory.duration_s", &[duration_s])?;
        if duration_s <= 0.0 {
            return Err(self.bad("trajectory.duration_s", format!("must be positive, got {duration_s}")));
        }
        let path = match t.orientation.as_str() {
            "euler_xyz" => OrientationPath::EulerXyz,
            "geodesic" => OrientationPath::Geodesic,
            other => {
                return Err(self.bad(
                    "trajectory.orientation",
                    format!("expected \"euler_xyz\" or \"geodesic\", got {other:?}"),
                ));
            }
        };
        let (start, e0) = self.waypoint("trajectory.start", start)?;
        let (end, e1) = self.waypoint("trajectory.end", end)?;
        let trajectory = QuinticPose::new(start, end, duration_s, path, Some((e0, e1)))
            .map_err(|e| self.bad("trajectory.duration_s", e.to_string()))?;
        Ok((trajectory.into(), t.hold_s))
    }

    /// `[[trajectory.waypoints]]`: the smooth path through them (x-y-z Euler angles).
    fn waypoints(&self, w: &[TimedWaypointFile], orientation: &str) -> Result<PayloadTrajectory, SimError> {
        if orientation != "euler_xyz" {
            return Err(self.bad(
                "trajectory.orientation",
                format!("waypoints interpolate x-y-z Euler angles (\"euler_xyz\"), got {orientation:?}"),
            ));
        }
        let (mut times, mut positions, mut angles) = (Vec::new(), Vec::new(), Vec::new());
        for (k, p) in w.iter().enumerate() {
            let key = format!("trajectory.waypoints[{k}]");
            self.finite(&format!("{key}.time_s"), &[p.time_s])?;
            let (pose, e) = self.waypoint(
                &key,
                &WaypointFile {
                    position_mm: p.position_mm.clone(),
                    euler_xyz_deg: Some(p.euler_xyz_deg.clone()),
                    quaternion_wxyz: None,
                },
            )?;
            times.push(p.time_s);
            positions.push(pose.translation.vector);
            angles.push(e);
        }
        let path = SplinePose::new(&times, &positions, &angles).map_err(|e| self.bad("trajectory.waypoints", e))?;
        Ok(PayloadTrajectory::Waypoints(path))
    }

    /// The waypoint's pose and its Euler angles (rad).
    fn waypoint(&self, key: &str, w: &WaypointFile) -> Result<(Pose, Vector3<f64>), SimError> {
        let position_key = format!("{key}.position_mm");
        let position_mm = self.array3(&position_key, &w.position_mm)?;
        self.finite(&position_key, &position_mm)?;
        let at = Vector3::from(position_mm) * 1e-3;
        match (&w.euler_xyz_deg, &w.quaternion_wxyz) {
            (Some(euler), None) => {
                let euler_key = format!("{key}.euler_xyz_deg");
                let euler_xyz_deg = self.array3(&euler_key, euler)?;
                self.finite(&euler_key, &euler_xyz_deg)?;
                let e = Vector3::from(euler_xyz_deg).map(f64::to_radians);
                let r: Rotation3<f64> = from_euler_xyz(e.x, e.y, e.z);
                Ok((pose(r, at), e))
            }
            (None, Some(q)) => {
                // Exact where Euler angles are not (near b = ±90°, where f64 keeps only ~1e-8 rad).
                let quat_key = format!("{key}.quaternion_wxyz");
                let [w, x, y, z] = array::<4>(self.source, &quat_key, q)?;
                self.finite(&quat_key, &[w, x, y, z])?;
                let norm = (w * w + x * x + y * y + z * z).sqrt();
                // Six printed digits are a unit quaternion to ~1e-6; it is normalised below.
                if (norm - 1.0).abs() > 1e-5 {
                    return Err(self.bad(&quat_key, format!("must be a unit quaternion, its norm is {norm}")));
                }
                let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
                    .to_rotation_matrix();
                Ok((pose(r, at), bimanual_kinematics::se3::to_euler_xyz(&r)))
            }
            _ => Err(self.bad(key, "give euler_xyz_deg or quaternion_wxyz (one of them)".into())),
        }
    }

    fn grasp(&self, f: &File, initial: &Initial) -> Result<GraspKind, SimError> {
        let g = &f.grasp;
        let given = (&g.payload_from_left_hand, &g.payload_from_right_hand);
        let kind = match g.kind.as_str() {
            "side_faces" => GraspKind::SideFaces,
            "from_hands" => {
                if !matches!(initial, Initial::Given { .. }) {
                    return Err(self.bad(
                        "grasp.kind",
                        "\"from_hands\" takes the grasp from the initial posture: give initial.q_left_deg and q_right_deg".into(),
                    ));
                }
                GraspKind::FromHands
            }
            "given" => match given {
                (Some(l), Some(r)) => GraspKind::Given([
                    self.waypoint("grasp.payload_from_left_hand", l)?.0,
                    self.waypoint("grasp.payload_from_right_hand", r)?.0,
                ]),
                _ => {
                    return Err(self.bad(
                        "grasp",
                        "kind = \"given\" needs payload_from_left_hand and payload_from_right_hand".into(),
                    ));
                }
            },
            other => {
                return Err(self.bad(
                    "grasp.kind",
                    format!("expected \"side_faces\", \"from_hands\" or \"given\", got {other:?}"),
                ));
            }
        };
        if !matches!(kind, GraspKind::Given(_)) && (given.0.is_some() || given.1.is_some()) {
            return Err(self.bad(
                "grasp",
                "payload_from_left_hand / payload_from_right_hand only apply to kind = \"given\"".into(),
            ));
        }
        Ok(kind)
    }

    fn initial(&self, f: &File) -> Result<Initial, SimError> {
        let q_left = self.joints("initial.q_left_deg", &f.initial.q_left_deg)?;
        let q_right = self.joints("initial.q_right_deg", &f.initial.q_right_deg)?;
        Ok(match (&f.initial.seed, q_left, q_right) {
            (None, None, None) => Initial::Natural,
            (Some(s), None, None) if s == "natural" => Initial::Natural,
            (Some(s), None, None) => {
                return Err(self.bad("initial.seed", format!("expected \"natural\", got {s:?}")));
            }
            (None, Some(l), Some(r)) => Initial::Given {
                left: l.into_iter().map(f64::to_radians).collect(),
                right: r.into_iter().map(f64::to_radians).collect(),
            },
            (Some(_), _, _) => {
                return Err(self.bad(
                    "initial",
                    "give either seed or q_left_deg and q_right_deg, not both".into(),
                ));
            }
            _ => {
                return Err(self.bad("initial", "q_left_deg and q_right_deg go together".into()));
            }
        })
    }

    fn control(&self, c: &ControlFile, deprecations: &mut Vec<String>) -> Result<Control, SimError> {
        let rate_hz = c.control_rate_hz.unwrap_or(1000.0);
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(self.bad("control.control_rate_hz", format!("must be positive, got {rate_hz}")));
        }
        let null_space = match &c.null_space {
            None => NullSpace::JointCentring,
            Some(s) => NullSpace::parse(s).ok_or_else(|| {
                self.bad(
                    "control.null_space",
                    format!("expected \"none\", \"joint_centring\" or \"manipulability\", got {s:?}"),
                )
            })?,
        };
        let gains_given = [
            c.velocity_kp_per_s,
            c.acceleration_kp_per_s2,
            c.acceleration_kd_per_s,
            c.null_gain,
            c.null_damping_per_s,
            c.velocity_kp,
            c.acceleration_kp,
            c.acceleration_kd,
            c.null_damping,
        ]
        .iter()
        .any(Option::is_some);
        if c.open_loop == Some(true) && gains_given {
            return Err(self.bad(
                "control.open_loop",
                "open_loop = true sets every gain to zero (the paper's pure resolution); remove the gain \
                 keys or the open_loop key"
                    .into(),
            ));
        }
        let mut gains = if c.open_loop.unwrap_or(false) {
            Gains::open_loop()
        } else {
            Gains::default()
        };
        for (key, value, old, old_value, slot) in [
            (
                "velocity_kp_per_s",
                c.velocity_kp_per_s,
                "velocity_kp",
                c.velocity_kp,
                &mut gains.velocity_kp_per_s,
            ),
            (
                "acceleration_kp_per_s2",
                c.acceleration_kp_per_s2,
                "acceleration_kp",
                c.acceleration_kp,
                &mut gains.acceleration_kp_per_s2,
            ),
            (
                "acceleration_kd_per_s",
                c.acceleration_kd_per_s,
                "acceleration_kd",
                c.acceleration_kd,
                &mut gains.acceleration_kd_per_s,
            ),
            ("null_gain", c.null_gain, "", None, &mut gains.null_gain),
            (
                "null_damping_per_s",
                c.null_damping_per_s,
                "null_damping",
                c.null_damping,
                &mut gains.null_damping_per_s,
            ),
        ] {
            let value = match (value, old_value) {
                (Some(_), Some(_)) => {
                    return Err(self.bad(
                        &format!("control.{old}"),
                        format!("is the deprecated name of control.{key}; give only {key}"),
                    ));
                }
                (None, Some(v)) => {
                    deprecations.push(format!(
                        "{}: control.{old} is deprecated, use control.{key} (same meaning and unit); \
                         the old name goes in the next release",
                        self.source
                    ));
                    Some(v)
                }
                (v, None) => v,
            };
            if let Some(v) = value {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(self.bad(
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
                return Err(self.bad(
                    "control.feedback",
                    format!("expected \"commanded\" or \"measured\", got {other:?}"),
                ));
            }
        };
        Ok(Control {
            rate_hz,
            null_space,
            gains,
            feedback,
        })
    }

    /// The joint stiffness and damping (per joint) of the `[simulation]` table, whose other
    /// settings are checked here and taken as they are.
    #[allow(clippy::type_complexity)]
    fn simulation(
        &self,
        s: &SimulationFile,
        control_rate_hz: f64,
    ) -> Result<(Option<Vec<f64>>, Option<Vec<f64>>), SimError> {
        let joint_stiffness = self.gains("simulation.joint_stiffness_nm_per_rad", &s.joint_stiffness_nm_per_rad)?;
        let joint_damping = self.gains("simulation.joint_damping_nms_per_rad", &s.joint_damping_nms_per_rad)?;
        if let Some(r) = s.physics_rate_hz
            && !(r.is_finite() && r >= control_rate_hz)
        {
            return Err(self.bad(
                "simulation.physics_rate_hz",
                format!(
                    "must be at least control.control_rate_hz ({control_rate_hz}), got {}",
                    crate::error::number(r)
                ),
            ));
        }
        if let Some(r) = s.physics_rate_hz {
            // The engine's own checks, here so that the error names the file and the key.
            let ratio = r / control_rate_hz;
            let steps = ratio.round();
            if (ratio - steps).abs() > 1e-9 || steps > crate::physics::MAX_PHYSICS_STEPS_PER_CONTROL as f64 {
                return Err(self.bad(
                    "simulation.physics_rate_hz",
                    format!(
                        "must be a whole multiple of control.control_rate_hz ({control_rate_hz} Hz), at most {} times it, got {}",
                        crate::physics::MAX_PHYSICS_STEPS_PER_CONTROL,
                        crate::error::number(r)
                    ),
                ));
            }
        }
        for (key, v, max) in [
            ("substeps", s.substeps, crate::physics::MAX_SUBSTEPS),
            ("pgs_iterations", s.pgs_iterations, crate::physics::MAX_PGS_ITERATIONS),
        ] {
            if let Some(n) = v
                && !(1..=max).contains(&n)
            {
                return Err(self.bad(&format!("simulation.{key}"), format!("must be 1 to {max}, got {n}")));
            }
        }
        for (key, v) in [
            ("joint_stiffness_nm_per_rad", &joint_stiffness),
            ("joint_damping_nms_per_rad", &joint_damping),
        ] {
            if let Some(v) = v
                && let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0))
            {
                return Err(self.bad(
                    &format!("simulation.{key}"),
                    format!("values must be non-negative numbers, got {x}"),
                ));
            }
        }
        Ok((joint_stiffness, joint_damping))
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

#[cfg(test)]
mod tests {
    use crate::scenario::Initial;
    use crate::scenario::Scenario;
    use crate::scenario::tests::{GOOD, err};

    #[test]
    fn fixed_length_arrays_check_their_length() {
        let seven = "[0, 0, 0, 0, 0, 0, 0]";
        let thirteen = "[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]";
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
                format!("{GOOD}[initial]\nq_left_deg = {seven}\nq_right_deg = {thirteen}\n"),
                "initial.q_right_deg: expected one number per joint (6 to 12), got 13",
            ),
            (
                format!("{GOOD}[simulation]\nsubsteps = 1000\n"),
                "simulation.substeps: must be 1 to 100, got 1000",
            ),
            (
                format!("{GOOD}[simulation]\npgs_iterations = 5000\n"),
                "simulation.pgs_iterations: must be 1 to 1000, got 5000",
            ),
            (
                format!("{GOOD}[simulation]\nphysics_rate_hz = 1500\n"),
                "simulation.physics_rate_hz: must be a whole multiple of control.control_rate_hz (1000 Hz), at most 100 times it, got 1500",
            ),
            (
                format!("{GOOD}[simulation]\nphysics_rate_hz = 1e9\n"),
                "simulation.physics_rate_hz: must be a whole multiple of control.control_rate_hz (1000 Hz), at most 100 times it, got 1e9",
            ),
            (
                format!("{GOOD}[simulation]\njoint_damping_nms_per_rad = [1, 2]\n"),
                "simulation.joint_damping_nms_per_rad: expected one number per joint of one arm or of both (6 to 24), got 2",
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
        assert_eq!(
            s.joint_damping_nms_per_rad,
            Some(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
        );
        let Initial::Given { right, .. } = &s.initial else {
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
            "test.toml: initial.q_left_deg: expected one number per joint (6 to 12), got 3"
        );
        assert_eq!(
            err(&GOOD.replace("size_m = [0.4, 0.4, 0.4]", "size_m = [0.4, nan, 0.4]")),
            "test.toml: payload.size_m: NaN is not a finite number"
        );
    }
}
