//! `bimanual.Scenario` and the run machinery behind `bimanual.run`.

use std::sync::Mutex;

use bimanual_kinematics::control::Feedback;
use bimanual_kinematics::control::Level;
use bimanual_sim::record::Record;
use bimanual_sim::{
    EngineKind, HealthLimits, PhysicsOverrides, PhysicsSettings, RecordMode, RunConfig, RunOptions, Runner, Scenario,
    SimError, Summary, Violation,
};
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{self, array1, pose_array};
use crate::errors::{Kind, error, sim_error};
use crate::robot::PyRobot;

/// A `FutureWarning` (shown by default) for each deprecated key the scenario used.
fn warn_deprecations(py: Python<'_>, scenario: &Scenario) -> PyResult<()> {
    for message in &scenario.deprecations {
        let text = std::ffi::CString::new(message.replace('\0', " "))?;
        PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyFutureWarning>(), &text, 2)?;
    }
    Ok(())
}

/// A scenario: the payload, its desired motion, the grasp, the initial posture and control
/// settings. Load one by name (``"paper-rmrc"``) or from a TOML file.
#[pyclass(frozen, module = "bimanual", name = "Scenario")]
pub struct PyScenario {
    pub scenario: Scenario,
}

#[pymethods]
impl PyScenario {
    /// A built-in scenario by name (see :meth:`builtin_names`) or a TOML file path.
    #[staticmethod]
    fn load(name_or_path: &Bound<'_, PyAny>) -> PyResult<PyScenario> {
        let s = convert::path(name_or_path, "name_or_path")?
            .to_string_lossy()
            .to_string();
        let scenario = Scenario::load(&s).map_err(sim_error)?;
        warn_deprecations(name_or_path.py(), &scenario)?;
        Ok(PyScenario { scenario })
    }

    /// A scenario from TOML text; ``source`` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, *, source = None), text_signature = "(text, *, source='<string>')")]
    fn from_string(text: &Bound<'_, PyAny>, source: Option<&Bound<'_, PyAny>>) -> PyResult<PyScenario> {
        let py = text.py();
        let text = convert::text(text, "text")?;
        let source = convert::opt(source, |s| convert::text(s, "source"))?.unwrap_or("<string>".into());
        let scenario = Scenario::parse(&text, &source).map_err(sim_error)?;
        warn_deprecations(py, &scenario)?;
        Ok(PyScenario { scenario })
    }

    /// A scenario whose grasp is where ``robot``'s hands are at the joint angles ``q``, relative
    /// to the payload's first pose: no TOML to write. :meth:`to_toml` gives the file it amounts
    /// to.
    ///
    /// Args:
    ///     robot: the :class:`Robot`.
    ///     q: ``{arm: angles}`` (rad) for the two arms holding the payload; the first key holds
    ///         its left (+y) side unless ``arms`` says otherwise.
    ///     times_s: (N,) times of the payload poses, the first 0 (s), N ≥ 2.
    ///     poses: (N, 4, 4) ``root_from_payload`` at those times; the path goes smoothly through
    ///         all of them (waypoints; a planner's samples work too), at rest at both ends.
    ///     size_m, mass_kg, inertia_kg_m2: the payload box (m), mass (kg) and principal moments
    ///         about its centre (kg·m²).
    ///     arms: the left-side and right-side arm names (default: the order of ``q``).
    ///     name: the scenario's name.
    ///     hold_s: time held at the last pose (s).
    ///     control_rate_hz: control rate (Hz).
    ///     urdf: a URDF path to name in the ``[robot]`` table (with the robot's arms), so
    ///         ``bimanual run`` can load the file alone; relative paths are read relative to the
    ///         scenario file's folder.
    #[staticmethod]
    #[pyo3(signature = (robot, q, *, times_s, poses, size_m, mass_kg, inertia_kg_m2, arms = None,
        name = None, hold_s = None, control_rate_hz = None, urdf = None),
        text_signature = "(robot, q, *, times_s, poses, size_m, mass_kg, inertia_kg_m2, arms=None, \
            name='from-hands', hold_s=0.0, control_rate_hz=1000.0, urdf=None)")]
    #[allow(clippy::too_many_arguments)]
    fn from_hands(
        robot: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        times_s: &Bound<'_, PyAny>,
        poses: &Bound<'_, PyAny>,
        size_m: &Bound<'_, PyAny>,
        mass_kg: &Bound<'_, PyAny>,
        inertia_kg_m2: &Bound<'_, PyAny>,
        arms: Option<&Bound<'_, PyAny>>,
        name: Option<&Bound<'_, PyAny>>,
        hold_s: Option<&Bound<'_, PyAny>>,
        control_rate_hz: Option<&Bound<'_, PyAny>>,
        urdf: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyScenario> {
        let robot = convert::instance::<PyRobot>(robot, "robot", "bimanual.Robot")?
            .get()
            .robot
            .clone();
        let dict = convert::mapping(q)?
            .ok_or_else(|| error(Kind::ArgumentType, "q: expected a dict {arm: joint angles (rad)}"))?;
        let mut angles: Vec<(String, Vec<f64>)> = Vec::new();
        for (k, v) in dict {
            let arm = convert::text(&k, "q: key")?;
            let n = robot
                .arm(&arm)
                .ok_or_else(|| error(Kind::Argument, format!("q: the robot has no arm {arm:?}")))?
                .dof();
            angles.push((arm.clone(), convert::vector(&v, &format!("q[{arm:?}]"), " rad", n)?));
        }
        let order = match convert::opt(arms, parse_arms)? {
            Some(a) => a,
            None if angles.len() == 2 => [angles[0].0.clone(), angles[1].0.clone()],
            None => return Err(error(Kind::Argument, "q: give the angles of exactly two arms")),
        };
        let pick = |arm: &str| -> PyResult<Vec<f64>> {
            angles
                .iter()
                .find(|(n, _)| n == arm)
                .map(|(_, q)| q.clone())
                .ok_or_else(|| error(Kind::Argument, format!("q: no angles for arm {arm:?}")))
        };
        let q = [pick(&order[0])?, pick(&order[1])?];
        let times = convert::batch(times_s, "times_s", &[])?;
        let pose_list = convert::poses(poses, "poses")?;
        let three = |obj: &Bound<'_, PyAny>, what: &str, unit: &str| -> PyResult<[f64; 3]> {
            let v = convert::vector(obj, what, unit, 3)?;
            Ok([v[0], v[1], v[2]])
        };
        let spec = bimanual_sim::scenario::compose::FromHands {
            name: convert::opt(name, |v| convert::text(v, "name"))?.unwrap_or("from-hands".into()),
            arms: order,
            q,
            size_m: three(size_m, "size_m", " m")?,
            mass_kg: convert::positive(mass_kg, "mass_kg", " kg")?,
            inertia_kg_m2: three(inertia_kg_m2, "inertia_kg_m2", " kg·m²")?,
            times_s: times.values().to_vec(),
            poses: pose_list,
            hold_s: convert::opt(hold_s, |v| convert::finite(v, "hold_s", " s"))?.unwrap_or(0.0),
            control_rate_hz: convert::opt(control_rate_hz, |v| convert::positive(v, "control_rate_hz", " Hz"))?
                .unwrap_or(1000.0),
            urdf: convert::opt(urdf, |v| convert::path(v, "urdf"))?.map(|p| p.display().to_string()),
        };
        let scenario = bimanual_sim::scenario::compose::from_hands(&robot, &spec).map_err(sim_error)?;
        Ok(PyScenario { scenario })
    }

    /// The scenario as TOML text, to save with ``open(path, "w").write(s.to_toml())``: a file's
    /// own text for a loaded scenario (comments kept), the equivalent file for a composed one.
    fn to_toml(&self) -> &str {
        &self.scenario.source_text
    }

    /// This scenario with keys set to other values, by their dotted names:
    /// ``s.with_values({"payload.mass_kg": 5.0, "payload.size_m[1]": 0.5})``. Missing tables
    /// are created; the result is validated like a file, and errors (``ScenarioError``) name
    /// the dotted key. Its :attr:`text` is the file it amounts to (comments are not kept).
    fn with_values(&self, py: Python<'_>, values: &Bound<'_, PyAny>) -> PyResult<PyScenario> {
        let Ok(dict) = values.cast::<pyo3::types::PyDict>() else {
            return Err(error(
                Kind::ArgumentType,
                format!(
                    "values: expected a dict of dotted key → value, got {}",
                    convert::type_name(values)
                ),
            ));
        };
        let mut pairs = Vec::with_capacity(dict.len());
        for (k, v) in dict.iter() {
            let key = convert::text(&k, "values (a key)")?;
            let value = convert::toml_value(&v, &format!("values[{key:?}]"))?;
            pairs.push((key, value));
        }
        let scenario = py.detach(|| self.scenario.with_values(&pairs)).map_err(sim_error)?;
        warn_deprecations(py, &scenario)?;
        Ok(PyScenario { scenario })
    }

    /// Names of the built-in scenarios.
    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        bimanual_sim::scenario::BUILT_IN.iter().map(|(n, _)| *n).collect()
    }

    #[getter]
    fn name(&self) -> &str {
        &self.scenario.name
    }

    #[getter]
    fn description(&self) -> &str {
        &self.scenario.description
    }

    /// What errors call the scenario: the file path it was read from, its built-in name, or
    /// the ``source`` given to :meth:`from_string`.
    #[getter]
    fn source(&self) -> &str {
        &self.scenario.source_name
    }

    /// The TOML text the scenario was read from.
    #[getter]
    fn text(&self) -> &str {
        &self.scenario.source_text
    }

    /// Level the file suggests (``"position"``, ``"velocity"``, ``"acceleration"``) or None.
    #[getter]
    fn default_level(&self) -> Option<&'static str> {
        self.scenario.default_level.map(Level::name)
    }

    /// Motion plus hold time (s).
    #[getter]
    fn duration_s(&self) -> f64 {
        self.scenario.duration_s()
    }

    #[getter]
    fn control_rate_hz(&self) -> f64 {
        self.scenario.control_rate_hz
    }

    /// ``"euler_xyz"`` or ``"geodesic"``.
    #[getter]
    fn orientation(&self) -> &'static str {
        match self.scenario.trajectory.path() {
            bimanual_kinematics::trajectory::OrientationPath::EulerXyz => "euler_xyz",
            bimanual_kinematics::trajectory::OrientationPath::Geodesic => "geodesic",
        }
    }

    /// ``torso_from_payload`` at the start and at the end of the motion (4x4, m).
    #[getter]
    fn start_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        pose_array(py, self.scenario.trajectory.start())
    }

    #[getter]
    fn end_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        pose_array(py, self.scenario.trajectory.end())
    }

    /// The file's ``[simulation]`` settings, None where it leaves the engine's default:
    /// ``physics_rate_hz``, ``substeps``, ``pgs_iterations``, ``feedforward``, ``gravity_m_s2``
    /// ((3,), m/s², root frame; None: 9.81 along −z), ``effort_scale``,
    /// ``joint_stiffness_nm_per_rad``, ``joint_damping_nms_per_rad``, and ``grasp_offset_m``
    /// ((2, 3), m, payload axes; zeros unless the file misplaces a grasp). A run's keywords
    /// override them; :class:`bimanual.mujoco.MujocoTwin` takes its gravity from here.
    #[getter]
    fn simulation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.scenario;
        let d = PyDict::new(py);
        d.set_item("physics_rate_hz", s.physics_rate_hz)?;
        d.set_item("substeps", s.substeps)?;
        d.set_item("pgs_iterations", s.pgs_iterations)?;
        d.set_item("feedforward", s.feedforward)?;
        d.set_item("gravity_m_s2", s.gravity_m_s2.map(|g| array1(py, &g)))?;
        d.set_item("effort_scale", s.effort_scale)?;
        let gains = |v: &Option<Vec<f64>>| v.as_ref().map(|v| array1(py, v));
        d.set_item("joint_stiffness_nm_per_rad", gains(&s.joint_stiffness_nm_per_rad))?;
        d.set_item("joint_damping_nms_per_rad", gains(&s.joint_damping_nms_per_rad))?;
        let offsets: Vec<f64> = s.grasp_offset_m.iter().flat_map(|v| v.iter().copied()).collect();
        d.set_item("grasp_offset_m", PyArray1::from_slice(py, &offsets).reshape([2, 3])?)?;
        Ok(d)
    }

    /// ``{"size_m": (3,), "mass_kg": float, "inertia_kg_m2": (3, 3)}`` (inertia about the
    /// centre, payload axes).
    #[getter]
    fn payload<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = &self.scenario.payload;
        let d = PyDict::new(py);
        d.set_item("size_m", array1(py, p.size_m.as_slice()))?;
        d.set_item("mass_kg", p.mass_kg)?;
        let i = PyArray1::from_slice(py, p.inertia_kg_m2.transpose().as_slice()).reshape([3, 3])?;
        d.set_item("inertia_kg_m2", i)?;
        Ok(d)
    }

    /// ``payload_from_hand`` of the left and right grasps, shape (2, 4, 4), as the file
    /// describes them (``side_faces`` or ``given``); None for ``from_hands``, whose grasp is the
    /// robot's FK at the initial posture (a run reports it as ``RunResult.grasp``).
    #[getter]
    fn grasp_frames<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<f64>>>> {
        self.scenario
            .grasp_frames()
            .map(|f| convert::poses_array(py, &f))
            .transpose()
    }

    /// How the hands hold the payload: ``"side_faces"``, ``"from_hands"`` or ``"given"``.
    #[getter]
    fn grasp_kind(&self) -> &'static str {
        match self.scenario.grasp {
            bimanual_sim::scenario::GraspKind::SideFaces => "side_faces",
            bimanual_sim::scenario::GraspKind::FromHands => "from_hands",
            bimanual_sim::scenario::GraspKind::Given(_) => "given",
        }
    }

    /// Arm names holding the payload's left and right side (``[robot] left_arm``/``right_arm``),
    /// or None (the arms named ``"left"`` and ``"right"``).
    #[getter]
    fn arms(&self) -> Option<(String, String)> {
        self.scenario.arms.as_ref().map(|[l, r]| (l.clone(), r.clone()))
    }

    /// The desired payload motion at times ``t_s`` (s; a number or an array of any shape S):
    /// a dict with ``pose`` (S + (4, 4)), ``velocity`` (S + (6,)) [v; ω] and ``acceleration``
    /// (S + (6,)) [a; α], torso frame.
    fn sample<'py>(&self, py: Python<'py>, t_s: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        crate::trajectory::sample_dict(py, &self.scenario.trajectory, t_s)
    }

    /// The payload's desired motion as a :class:`PayloadTrajectory` (the same as :meth:`sample`).
    #[getter]
    fn trajectory(&self) -> crate::trajectory::PyPayloadTrajectory {
        crate::trajectory::PyPayloadTrajectory {
            trajectory: self.scenario.trajectory.clone(),
        }
    }

    /// Feasibility before a run: IK along both hands' paths (warm-started from the initial
    /// posture, at the control period, at most 4000 samples). Returns a dict with ``samples``,
    /// ``feasible``, ``table`` (text) and ``arms``: per arm ``arm``, ``min_margin_rad`` (closest
    /// approach of any joint to a limit), ``min_margin_joint``, ``min_margin_at_s``,
    /// ``min_sigma`` (smallest singular value of J), ``min_sigma_at_s``, ``unreachable_at_s``
    /// (first time the hand's target cannot be reached, or None) and ``unreachable_why``.
    /// ``robot`` defaults to the one the file names, else the humanoid.
    #[pyo3(signature = (robot = None, *, arms = None), text_signature = "(self, robot=None, *, arms=None)")]
    fn check<'py>(
        &self,
        py: Python<'py>,
        robot: Option<&Bound<'py, PyAny>>,
        arms: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let robot = match robot.filter(|r| !r.is_none()) {
            None => {
                let robot = bimanual_sim::scenario_robot(&self.scenario).map_err(sim_error)?;
                crate::robot::warn_notes(py, &robot)?;
                std::sync::Arc::new(robot)
            }
            Some(r) => convert::instance::<PyRobot>(r, "robot", "bimanual.Robot")?
                .get()
                .robot
                .clone(),
        };
        let mut options = RunOptions::new(self.scenario.default_level.unwrap_or(Level::Position));
        options.arms = convert::opt(arms, parse_arms)?;
        let scenario = &self.scenario;
        let report = py
            .detach(|| bimanual_sim::check::check(&robot, scenario, &options))
            .map_err(sim_error)?;
        let d = PyDict::new(py);
        d.set_item("samples", report.samples)?;
        d.set_item("feasible", report.feasible())?;
        d.set_item("table", report.table())?;
        let arms = pyo3::types::PyList::empty(py);
        for a in &report.arms {
            let x = PyDict::new(py);
            x.set_item("arm", &a.arm)?;
            x.set_item("min_margin_rad", a.min_margin_rad)?;
            x.set_item("min_margin_joint", &a.min_margin_joint)?;
            x.set_item("min_margin_at_s", a.min_margin_at_s)?;
            x.set_item("min_sigma", a.min_sigma)?;
            x.set_item("min_sigma_at_s", a.min_sigma_at_s)?;
            x.set_item("first_limit_at_s", a.first_limit_at_s)?;
            x.set_item("max_speed_ratio", a.max_speed_ratio)?;
            x.set_item("max_speed_joint", &a.max_speed_joint)?;
            x.set_item("max_speed_at_s", a.max_speed_at_s)?;
            x.set_item("unreachable_at_s", a.unreachable_at_s)?;
            x.set_item("unreachable_why", a.unreachable_why.as_deref())?;
            arms.append(x)?;
        }
        d.set_item("arms", arms)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, duration_s={}, control_rate_hz={}, orientation={:?}, default_level={})",
            self.scenario.name,
            self.scenario.duration_s(),
            self.scenario.control_rate_hz,
            self.orientation(),
            // Python's spelling: None, or the level's name in quotes.
            self.default_level().map_or("None".to_string(), |l| format!("{l:?}"))
        )
    }
}

pub fn parse_level(text: &str) -> PyResult<Level> {
    text.parse::<Level>()
        .map_err(|why| error(Kind::Argument, format!("level: {why}")))
}

/// A run in progress. Made by :func:`bimanual.run`; ``advance`` runs steps without the GIL.
#[pyclass(frozen, module = "bimanual._core", name = "Simulation")]
pub struct PySimulation {
    runner: Mutex<Option<Runner>>,
    level: Level,
    engine: EngineKind,
    scenario: String,
    control_rate_hz: f64,
    open_loop: bool,
    arm_names: [String; 2],
    feedback: &'static str,
    physics: Option<PhysicsSettings>,
    /// The joint PD gains each arm got (physics engines).
    joint_gains: Option<[bimanual_sim::physics::JointGains; 2]>,
    /// Each arm's wrist sensor frame (physics engines).
    sensor_frames: Option<[String; 2]>,
    record: RecordMode,
}

impl PySimulation {
    fn with_runner<T>(&self, f: impl FnOnce(&mut Runner) -> PyResult<T>) -> PyResult<T> {
        // try_lock: another thread may hold the lock while it advances without the GIL; waiting
        // for it here, with the GIL held, would deadlock both.
        let mut guard = match self.runner.try_lock() {
            Ok(g) => g,
            Err(std::sync::TryLockError::WouldBlock) => {
                return Err(error(
                    Kind::Simulation,
                    "the simulation is busy: another thread is advancing it",
                ));
            }
            Err(std::sync::TryLockError::Poisoned(_)) => {
                return Err(error(
                    Kind::Simulation,
                    "simulation state is poisoned by an earlier panic",
                ));
            }
        };
        match guard.as_mut() {
            Some(r) => f(r),
            None => Err(error(Kind::Argument, "this simulation has already been finished")),
        }
    }
}

fn opt_text(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<String>> {
    convert::opt(obj, |v| convert::text(v, name))
}

fn opt_flag(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<bool>> {
    convert::opt(obj, |v| convert::flag(v, name))
}

fn parse_feedback(text: Option<String>) -> PyResult<Option<Feedback>> {
    text.map(|t| {
        t.parse::<Feedback>()
            .map_err(|why| error(Kind::Argument, format!("feedback: {why}")))
    })
    .transpose()
}

/// `health={"max_tracking_error_m": 0.05, ...}` over the defaults.
pub(crate) fn parse_health(obj: Option<&Bound<'_, PyAny>>) -> PyResult<HealthLimits> {
    let mut limits = HealthLimits::default();
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(limits);
    };
    let dict = convert::mapping(obj)?.ok_or_else(|| {
        error(
            Kind::ArgumentType,
            format!(
                "health: expected a dict of thresholds ({}), got {}",
                HealthLimits::KEYS.join(", "),
                obj.get_type().name().map(|n| n.to_string()).unwrap_or_default()
            ),
        )
    })?;
    for (k, v) in dict {
        let key = convert::text(&k, "health: key")?;
        let value = convert::real(&v, &format!("health[{key:?}]"))?;
        limits
            .set(&key, value)
            .map_err(|why| error(Kind::Argument, format!("health: {why}")))?;
    }
    Ok(limits)
}

/// A 1-D array of finite numbers, of length `n` if given (else one per joint of one arm or of
/// both, at most `2 × MAX_ARM_JOINTS`; the engine checks the count against the arms).
fn numbers(obj: &Bound<'_, PyAny>, name: &str, n: Option<usize>) -> PyResult<Vec<f64>> {
    let (values, shape) = convert::any_shape(obj, name)?;
    let max = 2 * bimanual_kinematics::arm_control::MAX_ARM_JOINTS;
    let ok = shape.len() == 1 && n.map_or(shape[0] >= 1 && shape[0] <= max, |n| shape[0] == n);
    if !ok {
        let want = n.map_or(format!("1 to {max} numbers (one per joint)"), |n| {
            format!("{n} numbers")
        });
        return Err(error(
            Kind::Shape,
            format!("{name}: expected {want}, got shape {}", convert::shape_text(&shape)),
        ));
    }
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(error(Kind::NonFinite, format!("{name}: {bad} is not a finite number")));
    }
    Ok(values)
}

/// `arms=("a", "b")`: the arms holding the payload's left and right side.
pub fn parse_arms(obj: &Bound<'_, PyAny>) -> PyResult<[String; 2]> {
    let bad = || {
        error(
            Kind::ArgumentType,
            "arms: expected two arm names (left side, right side), e.g. arms=(\"a\", \"b\")",
        )
    };
    if obj.is_instance_of::<pyo3::types::PyString>() {
        return Err(bad());
    }
    let items: Vec<Bound<'_, PyAny>> = obj.try_iter().map_err(|_| bad())?.collect::<PyResult<_>>()?;
    match items.as_slice() {
        [l, r] => Ok([convert::text(l, "arms[0]")?, convert::text(r, "arms[1]")?]),
        _ => Err(bad()),
    }
}

fn parse_record(mode: Option<String>, rate: Option<f64>) -> PyResult<RecordMode> {
    match (mode.as_deref(), rate) {
        (None | Some("full"), None) => Ok(RecordMode::Full),
        (Some("decimated"), Some(rate_hz)) => Ok(RecordMode::Decimated { rate_hz }),
        (Some("decimated"), None) => Err(error(
            Kind::Argument,
            "record_rate_hz: record=\"decimated\" needs a rate, e.g. record_rate_hz=100",
        )),
        (Some("summary"), None) => Ok(RecordMode::Summary),
        (None | Some("full" | "summary"), Some(_)) => Err(error(
            Kind::Argument,
            "record_rate_hz: only applies to record=\"decimated\"",
        )),
        (Some(other), _) => Err(error(
            Kind::Argument,
            format!("record: expected \"full\", \"decimated\" or \"summary\", got {other:?}"),
        )),
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (robot, scenario, *, level, engine = None, control_rate_hz = None, open_loop = None,
        feedback = None, feedforward = None, physics_rate_hz = None, substeps = None, pgs_iterations = None,
        log = None, overwrite = None, log_tf_rate_hz = None, log_rate_hz = None,
        log_compression = crate::logs::CompressionArg::Omitted,
        live = None, live_host = None,
        live_port = None, realtime = None, strict = None, health = None, record = None,
        record_rate_hz = None, arms = None, gravity_m_s2 = None, effort_scale = None,
        joint_stiffness_nm_per_rad = None, joint_damping_nms_per_rad = None),
        text_signature = "(robot, scenario, *, level, engine='kinematic', control_rate_hz=None, open_loop=False, \
            feedback=None, feedforward=None, physics_rate_hz=None, substeps=None, pgs_iterations=None, log=None, \
            overwrite=False, log_tf_rate_hz=None, log_rate_hz=None, log_compression='zstd', live=False, live_host=None, \
            live_port=None, realtime=False, strict=True, health=None, record='full', record_rate_hz=None, \
            arms=None, gravity_m_s2=None, effort_scale=None, joint_stiffness_nm_per_rad=None, \
            joint_damping_nms_per_rad=None)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        robot: &Bound<'_, PyAny>,
        scenario: &Bound<'_, PyAny>,
        level: &Bound<'_, PyAny>,
        engine: Option<&Bound<'_, PyAny>>,
        control_rate_hz: Option<&Bound<'_, PyAny>>,
        open_loop: Option<&Bound<'_, PyAny>>,
        feedback: Option<&Bound<'_, PyAny>>,
        feedforward: Option<&Bound<'_, PyAny>>,
        physics_rate_hz: Option<&Bound<'_, PyAny>>,
        substeps: Option<&Bound<'_, PyAny>>,
        pgs_iterations: Option<&Bound<'_, PyAny>>,
        log: Option<&Bound<'_, PyAny>>,
        overwrite: Option<&Bound<'_, PyAny>>,
        log_tf_rate_hz: Option<&Bound<'_, PyAny>>,
        log_rate_hz: Option<&Bound<'_, PyAny>>,
        log_compression: crate::logs::CompressionArg<'_>,
        live: Option<&Bound<'_, PyAny>>,
        live_host: Option<&Bound<'_, PyAny>>,
        live_port: Option<&Bound<'_, PyAny>>,
        realtime: Option<&Bound<'_, PyAny>>,
        strict: Option<&Bound<'_, PyAny>>,
        health: Option<&Bound<'_, PyAny>>,
        record: Option<&Bound<'_, PyAny>>,
        record_rate_hz: Option<&Bound<'_, PyAny>>,
        arms: Option<&Bound<'_, PyAny>>,
        gravity_m_s2: Option<&Bound<'_, PyAny>>,
        effort_scale: Option<&Bound<'_, PyAny>>,
        joint_stiffness_nm_per_rad: Option<&Bound<'_, PyAny>>,
        joint_damping_nms_per_rad: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PySimulation> {
        let scenario = convert::instance::<PyScenario>(scenario, "scenario", "bimanual.Scenario")?
            .get()
            .scenario
            .clone();
        let robot = if robot.is_none() {
            let robot = bimanual_sim::scenario_robot(&scenario).map_err(sim_error)?;
            crate::robot::warn_notes(py, &robot)?;
            std::sync::Arc::new(robot)
        } else {
            convert::instance::<PyRobot>(robot, "robot", "bimanual.Robot")?
                .get()
                .robot
                .clone()
        };
        let level = parse_level(&convert::text(level, "level")?)?;
        let engine = match opt_text(engine, "engine")? {
            None => EngineKind::Kinematic,
            Some(e) => e
                .parse::<EngineKind>()
                .map_err(|why| error(Kind::Argument, format!("engine: {why}")))?,
        };
        let mut options = RunOptions::new(level);
        options.control_rate_hz = convert::opt(control_rate_hz, |v| convert::positive(v, "control_rate_hz", " Hz"))?;
        options.open_loop = opt_flag(open_loop, "open_loop")?.unwrap_or(false);
        options.feedback = parse_feedback(opt_text(feedback, "feedback")?)?;
        options.strict = opt_flag(strict, "strict")?.unwrap_or(true);
        options.health = parse_health(health)?;
        options.record = parse_record(
            opt_text(record, "record")?,
            convert::opt(record_rate_hz, |v| convert::positive(v, "record_rate_hz", " Hz"))?,
        )?;
        options.arms = convert::opt(arms, parse_arms)?;
        let count =
            |v: Option<&Bound<'_, PyAny>>, name: &str, max: usize| convert::opt(v, |v| convert::count(v, name, 1, max));
        let physics = PhysicsOverrides {
            feedforward: opt_flag(feedforward, "feedforward")?,
            physics_rate_hz: convert::opt(physics_rate_hz, |v| convert::positive(v, "physics_rate_hz", " Hz"))?,
            substeps: count(substeps, "substeps", bimanual_sim::physics::MAX_SUBSTEPS)?,
            pgs_iterations: count(
                pgs_iterations,
                "pgs_iterations",
                bimanual_sim::physics::MAX_PGS_ITERATIONS,
            )?,
            gravity_m_s2: convert::opt(gravity_m_s2, |v| {
                let g = numbers(v, "gravity_m_s2", Some(3))?;
                Ok([g[0], g[1], g[2]])
            })?,
            effort_scale: convert::opt(effort_scale, |v| convert::positive(v, "effort_scale", ""))?,
            joint_stiffness_nm_per_rad: convert::opt(joint_stiffness_nm_per_rad, |v| {
                numbers(v, "joint_stiffness_nm_per_rad", None)
            })?,
            joint_damping_nms_per_rad: convert::opt(joint_damping_nms_per_rad, |v| {
                numbers(v, "joint_damping_nms_per_rad", None)
            })?,
        };
        let log = crate::logs::log_options(
            &crate::logs::RUN_ARGS,
            convert::opt(log, |v| convert::path(v, "log"))?,
            opt_flag(overwrite, "overwrite")?.unwrap_or(false),
            convert::opt(log_tf_rate_hz, |v| convert::positive(v, "log_tf_rate_hz", " Hz"))?,
            log_rate_hz.filter(|v| !v.is_none()),
            opt_flag(live, "live")?.unwrap_or(false),
            opt_text(live_host, "live_host")?,
            convert::opt(live_port, |v| convert::count(v, "live_port", 0, u16::MAX as usize))?.map(|p| p as u16),
            opt_flag(realtime, "realtime")?.unwrap_or(false),
            crate::logs::compression(&log_compression, "log_compression")?,
        )?;
        let config = RunConfig {
            options,
            engine,
            physics,
            log,
        };
        // Building a physics world settles it for 0.2 s: let other threads run meanwhile.
        let built = py
            .detach(|| bimanual_sim::build(&robot, &scenario, &config))
            .map_err(sim_error)?;
        for w in &built.warnings {
            let text = std::ffi::CString::new(w.replace('\0', " "))?;
            PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyUserWarning>(), &text, 3)?;
        }
        let setup = built.runner.setup();
        Ok(PySimulation {
            level,
            engine,
            scenario: scenario.name.clone(),
            control_rate_hz: setup.control_rate_hz,
            open_loop: config.options.open_loop || scenario.open_loop,
            arm_names: setup.arm_names.clone(),
            feedback: setup.settings.feedback.name(),
            physics: built.physics,
            joint_gains: built.joint_gains,
            sensor_frames: built.sensor_frames,
            record: config.options.record,
            runner: Mutex::new(Some(built.runner)),
        })
    }

    /// Runs up to ``steps`` control periods without the GIL; returns how many ran. If the run
    /// fails, a log being written is finished first and the error says where it is.
    fn advance(&self, py: Python<'_>, steps: &Bound<'_, PyAny>) -> PyResult<usize> {
        // Any count is fine: the runner stops at the end of the run (saturating arithmetic).
        let steps = convert::count(steps, "steps", 0, usize::MAX)?;
        self.with_runner(|r| match py.detach(|| r.advance(steps)) {
            Ok(n) => Ok(n),
            Err(e @ (SimError::Log(_) | SimError::Ended(_))) => Err(sim_error(e)),
            Err(e) => {
                let status = format!("failed: {e}");
                let err = sim_error(e);
                match py.detach(|| r.finish_log(&status)) {
                    Ok(Some(path)) => {
                        let value = err.value(py);
                        let msg = format!("{}; the log so far is in '{}'", value, path.display());
                        let _ = value.setattr("args", (msg,));
                        let _ = value.setattr("log_path", path.display().to_string());
                        Err(err)
                    }
                    Ok(None) => Err(err),
                    Err(log_err) => {
                        let value = err.value(py);
                        let msg = format!("{value}; and the log could not be finished: {log_err}");
                        let _ = value.setattr("args", (msg,));
                        Err(err)
                    }
                }
            }
        })
    }

    /// Finishes the log (if any) with ``status`` and returns its path (``None`` without a log).
    #[pyo3(signature = (status = None), text_signature = "(self, status='complete')")]
    fn finish_log(&self, py: Python<'_>, status: Option<&Bound<'_, PyAny>>) -> PyResult<Option<String>> {
        let status = opt_text(status, "status")?.unwrap_or("complete".into());
        self.with_runner(|r| {
            py.detach(|| r.finish_log(&status))
                .map(|p| p.map(|p| p.display().to_string()))
                .map_err(sim_error)
        })
    }

    fn __repr__(&self) -> String {
        let progress = match self.runner.try_lock() {
            Ok(g) => g
                .as_ref()
                .map(|r| format!("{}/{}", r.steps_done(), r.steps_total()))
                .unwrap_or("finished".into()),
            Err(_) => "running".into(),
        };
        format!(
            "Simulation(scenario={:?}, level={:?}, engine={:?}, steps={progress})",
            self.scenario,
            self.level.name(),
            self.engine.name()
        )
    }

    /// Time simulated so far (s).
    #[getter]
    fn time_s(&self) -> PyResult<f64> {
        self.with_runner(|r| Ok(r.time_s()))
    }

    /// The TCP port of the live view (None without one): connect Foxglove to
    /// ``ws://<live_host>:<live_port>``.
    #[getter]
    fn live_port(&self) -> PyResult<Option<u16>> {
        self.with_runner(|r| Ok(r.live_port()))
    }

    #[getter]
    fn steps_done(&self) -> PyResult<usize> {
        self.with_runner(|r| Ok(r.steps_done()))
    }

    #[getter]
    fn steps_total(&self) -> PyResult<usize> {
        self.with_runner(|r| Ok(r.steps_total()))
    }

    #[getter]
    fn done(&self) -> PyResult<bool> {
        self.with_runner(|r| Ok(r.is_done()))
    }

    /// Everything recorded as NumPy arrays plus run metadata and the summary. The recorded
    /// arrays are handed over without a copy, so this can be called once, and it ends the
    /// simulation: a later ``advance`` or ``take_result`` raises ``SimulationError``.
    /// ``finish_log`` still works.
    fn take_result<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.with_runner(|r| {
            let rec = r.take_record().map_err(sim_error)?;
            let s = r.summary();
            let d = record_dict(py, rec)?;
            d.set_item("summary", summary_dict(py, &s)?)?;
            d.set_item("summary_table", s.table())?;
            d.set_item("level", self.level.name())?;
            d.set_item("engine", self.engine.name())?;
            d.set_item("scenario", &self.scenario)?;
            d.set_item("control_rate_hz", self.control_rate_hz)?;
            d.set_item("open_loop", self.open_loop)?;
            d.set_item("arm_names", self.arm_names.to_vec())?;
            d.set_item("feedback", self.feedback)?;
            d.set_item(
                "record",
                match self.record {
                    RecordMode::Full => "full",
                    RecordMode::Decimated { .. } => "decimated",
                    RecordMode::Summary => "summary",
                },
            )?;
            let kept_rate = self
                .record
                .stride(self.control_rate_hz)
                .map(|k| self.control_rate_hz / k as f64);
            d.set_item("record_rate_hz", kept_rate)?;
            match &self.physics {
                Some(p) => {
                    let pd = PyDict::new(py);
                    pd.set_item("physics_rate_hz", p.physics_rate_hz_used(self.control_rate_hz))?;
                    pd.set_item("substeps", p.substeps)?;
                    pd.set_item("pgs_iterations", p.pgs_iterations)?;
                    pd.set_item("stabilization_iterations", p.stabilization_iterations)?;
                    pd.set_item("direct_weld_solve", p.direct_weld_solve)?;
                    pd.set_item("implicit_velocity_terms", p.implicit_velocity_terms)?;
                    pd.set_item("feedforward", p.feedforward)?;
                    pd.set_item("gravity_m_s2", p.gravity.as_slice().to_vec())?;
                    pd.set_item("effort_scale", p.effort_scale)?;
                    if let Some(gains) = &self.joint_gains {
                        let stiffness = PyDict::new(py);
                        let damping = PyDict::new(py);
                        for (name, (k, c)) in self.arm_names.iter().zip(gains) {
                            stiffness.set_item(name, k.clone())?;
                            damping.set_item(name, c.clone())?;
                        }
                        pd.set_item("joint_stiffness_nm_per_rad", stiffness)?;
                        pd.set_item("joint_damping_nms_per_rad", damping)?;
                    }
                    if let Some(frames) = &self.sensor_frames {
                        let by_arm = PyDict::new(py);
                        for (name, frame) in self.arm_names.iter().zip(frames) {
                            by_arm.set_item(name, frame)?;
                        }
                        pd.set_item("sensor_frames", by_arm)?;
                    }
                    d.set_item("physics", pd)?;
                }
                None => d.set_item("physics", py.None())?,
            }
            d.set_item("grasp", convert::poses_array(py, &r.setup().grasp.payload_from_hand)?)?;
            Ok(d)
        })
    }
}

/// The record's fields as NumPy arrays of `rows` × shape, moved without copying.
fn record_dict<'py>(py: Python<'py>, r: Record) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let Record {
        dofs,
        time_s,
        q,
        qd,
        qdd,
        q_cmd,
        qd_cmd,
        qdd_cmd,
        payload_desired,
        payload_actual,
        payload_by_arm,
        error,
        residual,
        sigma_min,
        damping,
        velocity_saturated,
        position_saturated,
        wrench_sensor,
        wrench_torso,
        on_payload,
        joint_torque,
        joint_feedforward,
        internal,
        weld_error,
        torque_saturated,
    } = r;
    d.set_item("time_s", PyArray1::from_vec(py, time_s))?;
    d.set_item("dofs", dofs.to_vec())?;
    // Per-joint fields: (K, 2, n) when both arms have n joints, else (K, n_left + n_right).
    let both = [2usize, dofs[0]];
    let joints: &[usize] = if dofs[0] == dofs[1] {
        &both
    } else {
        &[dofs[0] + dofs[1]][..]
    };
    let total = [dofs[0] + dofs[1]];
    let joints = if dofs[0] == dofs[1] { joints } else { &total[..] };
    for (name, v, shape) in [
        ("q", q, joints),
        ("qd", qd, joints),
        ("qdd", qdd, joints),
        ("q_cmd", q_cmd, joints),
        ("qd_cmd", qd_cmd, joints),
        ("qdd_cmd", qdd_cmd, joints),
        ("payload_desired", payload_desired, &[4, 4]),
        ("payload_actual", payload_actual, &[4, 4]),
        ("payload_by_arm", payload_by_arm, &[2, 4, 4]),
        ("error", error, &[6]),
        ("residual", residual, &[6]),
        ("sigma_min", sigma_min, &[2]),
        ("damping", damping, &[2]),
        ("velocity_saturated", velocity_saturated, &[2]),
        ("position_saturated", position_saturated, &[2]),
        ("wrench_sensor", wrench_sensor, &[2, 6]),
        ("wrench_torso", wrench_torso, &[2, 6]),
        ("on_payload", on_payload, &[2, 6]),
        ("joint_torque", joint_torque, joints),
        ("joint_feedforward", joint_feedforward, joints),
        ("internal", internal, &[3]),
        ("weld_error", weld_error, &[2, 2]),
        ("torque_saturated", torque_saturated, &[2]),
    ] {
        // Physics-only fields are empty on the kinematic engine: (0, ...) arrays.
        let per: usize = shape.iter().product();
        let n = if v.is_empty() { 0 } else { v.len() / per };
        let mut dims = vec![n];
        dims.extend_from_slice(shape);
        d.set_item(name, convert::from_vec(py, v, &dims)?)?;
    }
    Ok(d)
}

fn violation_dict<'py>(py: Python<'py>, v: &Violation, arm_names: &[String; 2]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("quantity", v.quantity.name())?;
    d.set_item("arm", v.arm.map(|i| arm_names[i].clone()))?;
    d.set_item("threshold", v.threshold)?;
    d.set_item("first_time_s", v.first_time_s)?;
    d.set_item("first_value", v.first_value)?;
    d.set_item("peak_value", v.peak_value)?;
    d.set_item("peak_time_s", v.peak_time_s)?;
    d.set_item("samples", v.samples)?;
    d.set_item("message", v.describe(arm_names))?;
    Ok(d)
}

fn summary_dict<'py>(py: Python<'py>, s: &Summary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("max_position_error_mm", s.max_position_error_mm.to_vec())?;
    d.set_item("mean_position_error_mm", s.mean_position_error_mm)?;
    d.set_item("max_euler_xyz_error_deg", s.max_euler_xyz_error_deg.to_vec())?;
    d.set_item("max_euler_zyx_error_deg", s.max_euler_zyx_error_deg.to_vec())?;
    d.set_item("max_attitude_error_deg", s.max_attitude_error_deg)?;
    d.set_item("max_residual_mm", s.max_residual_mm)?;
    d.set_item("max_residual_deg", s.max_residual_deg)?;
    d.set_item("velocity_saturated_steps", s.velocity_saturated_steps.to_vec())?;
    d.set_item("position_saturated_steps", s.position_saturated_steps.to_vec())?;
    d.set_item("min_sigma", s.min_sigma.to_vec())?;
    d.set_item("samples", s.samples)?;
    let violations = s
        .violations
        .iter()
        .map(|v| violation_dict(py, v, &s.arm_names))
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("violations", violations)?;
    match &s.internal {
        Some(i) => {
            let x = PyDict::new(py);
            x.set_item("peak_squeeze_n", i.peak_squeeze_n)?;
            x.set_item("rms_squeeze_n", i.rms_squeeze_n)?;
            x.set_item("peak_internal_force_n", i.peak_internal_force_n)?;
            x.set_item("rms_internal_force_n", i.rms_internal_force_n)?;
            x.set_item("peak_internal_moment_nm", i.peak_internal_moment_nm)?;
            x.set_item("rms_internal_moment_nm", i.rms_internal_moment_nm)?;
            x.set_item("max_weld_error_m", i.max_weld_error_m)?;
            x.set_item("max_weld_error_rad", i.max_weld_error_rad)?;
            x.set_item("torque_saturated_steps", i.torque_saturated_steps.to_vec())?;
            d.set_item("internal", x)?;
        }
        None => d.set_item("internal", py.None())?,
    }
    Ok(d)
}
