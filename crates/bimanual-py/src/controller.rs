//! `bimanual.Controller` and its `Command`: the coordinated controller stepped from the user's
//! own loop. Argument conversion and error mapping only; the controller is
//! `bimanual_sim::Controller`.

use std::sync::Mutex;

use bimanual_kinematics::control::{Feedback, Level, StepInfo};
use bimanual_kinematics::coordination::JointState;
use bimanual_sim::{Controller, RunOptions, Setup};
use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors::{Kind, error, sim_error};
use crate::robot::PyRobot;
use crate::sim::{PyScenario, parse_level};

/// Joint values of both arms from `{arm: (n,)}` or a (2, n) array in `names` order.
pub fn per_arm(obj: &Bound<'_, PyAny>, what: &str, names: &[String; 2], dofs: [usize; 2]) -> PyResult<[Vec<f64>; 2]> {
    if let Some(d) = convert::mapping(obj)? {
        let mut out: [Option<Vec<f64>>; 2] = [None, None];
        for (k, v) in d {
            let arm = convert::text(&k, &format!("{what}: key"))?;
            let i = names.iter().position(|n| *n == arm).ok_or_else(|| {
                error(
                    Kind::Argument,
                    format!("{what}: the controller's arms are {names:?}, not {arm:?}"),
                )
            })?;
            out[i] = Some(convert::vector(&v, &format!("{what}[{arm:?}]"), "", dofs[i])?);
        }
        let [a, b] = out;
        return match (a, b) {
            (Some(a), Some(b)) => Ok([a, b]),
            _ => Err(error(Kind::Argument, format!("{what}: give both arms {names:?}"))),
        };
    }
    if dofs[0] != dofs[1] {
        return Err(error(
            Kind::ArgumentType,
            format!(
                "{what}: the arms have {} and {} joints; give a dict {{arm: values}}",
                dofs[0], dofs[1]
            ),
        ));
    }
    // Name the shape expected, (2, n), not the batch converter's (N, n), whatever was given (a
    // review: a Python float got the batch message).
    let shape = convert::float_array(obj, what)?.shape().to_vec();
    if shape != [2, dofs[0]] {
        return Err(error(
            Kind::Shape,
            format!(
                "{what}: expected shape (2, {}) (arms {names:?}), got {}",
                dofs[0],
                convert::shape_text(&shape)
            ),
        ));
    }
    let v = convert::batch(obj, what, &[dofs[0]])?;
    if v.rows != 2 {
        return Err(error(
            Kind::Shape,
            format!(
                "{what}: expected shape (2, {}) (arms {names:?}), got {} rows",
                dofs[0], v.rows
            ),
        ));
    }
    let n = dofs[0];
    Ok([v.values()[..n].to_vec(), v.values()[n..].to_vec()])
}

/// What one `Controller.step` commands, per arm: joint angles ``q`` (rad), rates ``qd`` (rad/s)
/// and accelerations ``qdd`` (rad/s²) for the coming control period, with ``sigma_min``,
/// ``damping`` and which limits were active. ``arm(name)`` gives one arm's values; ``q`` etc.
/// are (2, n) arrays when both arms have n joints.
#[pyclass(frozen, module = "bimanual", name = "Command")]
pub struct PyCommand {
    t_s: f64,
    arm_names: [String; 2],
    q: [Vec<f64>; 2],
    qd: [Vec<f64>; 2],
    qdd: [Vec<f64>; 2],
    info: [StepInfo; 2],
    /// Each hand's resolved target at `t_s` (root frame).
    targets: [bimanual_kinematics::closed_chain::HandTarget; 2],
    /// Each hand's pose error `[Δp; Δθ]` at `t_s` (m, rad, root frame): the measured hand (or
    /// the commanded one, without measurements) against its target.
    pose_error: [nalgebra::Vector6<f64>; 2],
    /// Joints whose measured angle was outside its limits, per arm (reported, not clamped).
    outside_limits: [Vec<String>; 2],
    /// Joints whose measured rate was above its speed limit, per arm (reported, not clamped).
    over_speed_limit: [Vec<String>; 2],
}

impl PyCommand {
    fn stacked<'py>(&self, py: Python<'py>, v: &[Vec<f64>; 2], what: &str) -> PyResult<Bound<'py, PyAny>> {
        if v[0].len() != v[1].len() {
            return Err(error(
                Kind::Shape,
                format!(
                    "{what}: the arms have {} and {} joints; use command.arm(name)",
                    v[0].len(),
                    v[1].len()
                ),
            ));
        }
        let mut all = v[0].clone();
        all.extend_from_slice(&v[1]);
        convert::from_vec(py, all, &[2, v[0].len()])
    }
}

#[pymethods]
impl PyCommand {
    /// The start of the control period this command is for (s).
    #[getter]
    fn t_s(&self) -> f64 {
        self.t_s
    }

    #[getter]
    fn arm_names(&self) -> Vec<String> {
        self.arm_names.to_vec()
    }

    /// (2, n) commanded joint angles (rad): where each joint should be at the END of the
    /// period, ``t_s + period_s`` (send it as the servo set-point for that instant; a servo that
    /// tracks its set-point at the start of the period wants the previous command's ``q``).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.stacked(py, &self.q, "q")
    }

    /// (2, n) commanded joint rates (rad/s): RMRC holds it over the period, RMAC and RMPC give it
    /// at the end (for velocity feed-forward).
    #[getter]
    fn qd<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.stacked(py, &self.qd, "qd")
    }

    /// (2, n) commanded joint accelerations (rad/s²).
    #[getter]
    fn qdd<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.stacked(py, &self.qdd, "qdd")
    }

    /// One arm's command: ``q``, ``qd``, ``qdd`` ((n,) arrays), ``sigma_min`` (smallest singular
    /// value of the Jacobian inverted), ``damping`` (the DLS λ), ``velocity_saturated`` and
    /// ``position_saturated`` (a joint limit shaped the command), ``ik_iterations`` (RMPC),
    /// ``slowdown`` (what the arm's motion over the period was divided by for the speed limits,
    /// both arms alike; 1: nothing), and
    /// ``measured_outside_limits`` and ``measured_over_speed_limit``: the joints whose measured
    /// angle was outside its limits, or whose measured rate was above its speed limit (facts
    /// about the robot, reported rather than clamped). ``target_pose`` (4x4),
    /// ``target_twist`` [v; ω] and ``target_accel`` [a; α] are the hand's desired motion at
    /// ``t_s`` as the grasp resolved it (root frame, at the tool origin); ``pose_error`` is
    /// ``[Δp; Δθ]`` (m, rad, root frame) of the measured hand (the commanded one when ``step``
    /// was given no joints) against that target.
    fn arm<'py>(&self, py: Python<'py>, name: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let name = convert::text(name, "name")?;
        let i = self.arm_names.iter().position(|n| *n == name).ok_or_else(|| {
            error(
                Kind::Argument,
                format!("name: the command has arms {:?}, not {name:?}", self.arm_names),
            )
        })?;
        let d = PyDict::new(py);
        d.set_item("q", convert::array1(py, &self.q[i]))?;
        d.set_item("qd", convert::array1(py, &self.qd[i]))?;
        d.set_item("qdd", convert::array1(py, &self.qdd[i]))?;
        let info = &self.info[i];
        d.set_item("sigma_min", info.sigma_min)?;
        d.set_item("damping", info.damping)?;
        d.set_item("velocity_saturated", info.velocity_saturated)?;
        d.set_item("position_saturated", info.position_saturated)?;
        d.set_item("ik_iterations", info.ik_iterations)?;
        d.set_item("slowdown", info.slowdown)?;
        d.set_item("measured_outside_limits", self.outside_limits[i].clone())?;
        d.set_item("measured_over_speed_limit", self.over_speed_limit[i].clone())?;
        let target = &self.targets[i];
        d.set_item("target_pose", convert::pose_array(py, &target.pose)?)?;
        d.set_item("target_twist", convert::array1(py, target.twist.as_slice()))?;
        d.set_item("target_accel", convert::array1(py, target.acceleration.as_slice()))?;
        d.set_item("pose_error", convert::array1(py, self.pose_error[i].as_slice()))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Command(t_s={}, arms=('{}', '{}'), sigma_min=({:.4}, {:.4}))",
            self.t_s, self.arm_names[0], self.arm_names[1], self.info[0].sigma_min, self.info[1].sigma_min
        )
    }
}

/// A caller's float64 array of `shape`, C-contiguous, for reading without a copy.
fn read_into(obj: &Bound<'_, PyAny>, name: &str, shape: &[usize], out: &mut [f64]) -> PyResult<()> {
    let a = obj.cast::<PyArrayDyn<f64>>().map_err(|_| {
        error(
            Kind::ArgumentType,
            format!(
                "{name}: step_into takes float64 NumPy arrays of shape {}",
                convert::shape_text(shape)
            ),
        )
    })?;
    if a.shape() != shape {
        return Err(error(
            Kind::Shape,
            format!(
                "{name}: expected shape {}, got {}",
                convert::shape_text(shape),
                convert::shape_text(a.shape())
            ),
        ));
    }
    let ro = a
        .try_readonly()
        .map_err(|e| error(Kind::Argument, format!("{name}: {e}")))?;
    // By logical index whatever the strides: a slice only for C order (an F-ordered array's
    // memory order is not its logical order).
    match ro.as_slice() {
        Ok(s) if a.is_c_contiguous() => out.copy_from_slice(s),
        _ => out.iter_mut().zip(ro.as_array().iter()).for_each(|(o, v)| *o = *v),
    }
    if let Some(k) = out.iter().position(|v| !v.is_finite()) {
        return Err(error(
            Kind::NonFinite,
            format!("{name}: entry {k} is {}, not a finite number", out[k]),
        ));
    }
    Ok(())
}

/// `obj` as an output `step_into` can write: a float64 array of `shape`, C-contiguous and
/// writable. Checked before the controller steps, so a bad output never costs a period.
fn output<'py>(obj: &Bound<'py, PyAny>, name: &str, shape: &[usize]) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a = obj.cast::<PyArrayDyn<f64>>().map_err(|_| {
        error(
            Kind::ArgumentType,
            format!(
                "{name}: step_into writes into float64 NumPy arrays of shape {}",
                convert::shape_text(shape)
            ),
        )
    })?;
    if a.shape() != shape {
        return Err(error(
            Kind::Shape,
            format!(
                "{name}: expected shape {}, got {}",
                convert::shape_text(shape),
                convert::shape_text(a.shape())
            ),
        ));
    }
    if !a.is_c_contiguous() {
        return Err(error(
            Kind::Argument,
            format!(
                "{name}: must be C-contiguous (row-major, no gaps; np.ascontiguousarray makes one), got a Fortran-order or strided array"
            ),
        ));
    }
    // A read-only array (or one borrowed elsewhere) cannot be written: said now, in words.
    a.try_readwrite().map_err(|_| {
        error(
            Kind::Argument,
            format!("{name}: must be writable (it is read-only or in use)"),
        )
    })?;
    Ok(a.clone())
}

/// Writes both arms' `values` into an array [`output`] accepted.
fn write_into(a: &Bound<'_, PyArrayDyn<f64>>, name: &str, values: [&[f64]; 2]) -> PyResult<()> {
    let mut rw = a.try_readwrite().map_err(|_| {
        error(
            Kind::Argument,
            format!("{name}: must be writable (it is read-only or in use)"),
        )
    })?;
    let out = rw.as_slice_mut().map_err(|_| {
        error(
            Kind::Argument,
            format!("{name}: must be C-contiguous (row-major, no gaps)"),
        )
    })?;
    let n = values[0].len();
    out[..n].copy_from_slice(values[0]);
    out[n..].copy_from_slice(values[1]);
    Ok(())
}

/// The bytes `obj` covers if it is a float64 array (`write_into` checks the rest).
fn span(obj: &Bound<'_, PyAny>) -> Option<std::ops::Range<usize>> {
    let a = obj.cast::<PyArrayDyn<f64>>().ok()?;
    let start = a.data() as usize;
    Some(start..start + a.len() * std::mem::size_of::<f64>())
}

/// An error if two of the named output arrays share memory: the later write would replace
/// the earlier one's values without a word.
fn check_disjoint(outs: &[Option<(&str, &Bound<'_, PyAny>)>]) -> PyResult<()> {
    for (i, (a, x)) in outs.iter().flatten().enumerate() {
        for (b, y) in outs.iter().flatten().skip(i + 1) {
            if let (Some(x), Some(y)) = (span(x), span(y))
                && x.start < y.end
                && y.start < x.end
            {
                return Err(error(
                    Kind::Argument,
                    format!("{a} and {b}: share memory; step_into needs a separate array for each"),
                ));
            }
        }
    }
    Ok(())
}

/// The coordinated dual-arm controller, for your own control loop (a real robot, another
/// simulator, a teleoperation device). Built from a scenario (the payload motion, the grasp, the
/// control settings) and a robot, at one level; call :meth:`reset` with the measured joints,
/// then :meth:`step` once per control period (``period_s``). :func:`bimanual.run` drives this
/// same controller against its own engines.
#[pyclass(frozen, module = "bimanual", name = "Controller")]
pub struct PyController {
    inner: Mutex<Controller>,
    /// Measured-state buffers for `step_into` (sized once).
    measured: Mutex<[JointState; 2]>,
    ready: std::sync::atomic::AtomicBool,
    arm_names: [String; 2],
    dofs: [usize; 2],
    level: Level,
    /// The robot, for a log's robot description.
    robot: std::sync::Arc<bimanual_kinematics::Robot>,
}

impl PyController {
    /// An error unless the controller can do without measured joint rates (given joints but no
    /// `qd`): at the acceleration level with measured feedback it closes on them, and zeros
    /// would be wrong numbers (a review: taken silently; ArmController already refused).
    fn rates_not_needed(&self) -> PyResult<()> {
        self.with(|c| {
            let s = &c.setup().settings;
            if s.level == Level::Acceleration && s.feedback == Feedback::Measured {
                return Err(error(
                    Kind::Argument,
                    "qd: the acceleration level with feedback=\"measured\" needs the measured joint rates",
                ));
            }
            Ok(())
        })
    }

    pub(crate) fn with<T>(&self, f: impl FnOnce(&mut Controller) -> PyResult<T>) -> PyResult<T> {
        let mut guard = self
            .inner
            .try_lock()
            .map_err(|_| error(Kind::Simulation, "the controller is busy in another thread"))?;
        f(&mut guard)
    }

    fn command(
        &self,
        c: &Controller,
        t_s: f64,
        info: [StepInfo; 2],
        measured: Option<[&JointState; 2]>,
        hands: [bimanual_kinematics::Pose; 2],
    ) -> PyCommand {
        // The names of arm i's joints whose measured (angle, rate) `off` says is off its limits.
        let joints_where = |i: usize, off: fn(&bimanual_kinematics::JointSpec, f64, f64) -> bool| -> Vec<String> {
            let Some(m) = measured else { return Vec::new() };
            c.setup().chains[i]
                .joints()
                .iter()
                .zip(m[i].q.iter().zip(m[i].qd.iter()))
                .filter(|(j, (q, qd))| off(j, **q, **qd))
                .map(|(j, _)| j.name.clone())
                .collect()
        };
        let outside = |i| joints_where(i, |j, q, _| q < j.lower_rad || q > j.upper_rad);
        let too_fast = |i| joints_where(i, |j, _, qd| qd.abs() > j.velocity_limit_rad_s);
        let take = |f: fn(bimanual_kinematics::arm_control::CommandView<'_>) -> &[f64]| {
            [f(c.command(0)).to_vec(), f(c.command(1)).to_vec()]
        };
        PyCommand {
            t_s,
            arm_names: self.arm_names.clone(),
            q: take(|v| v.q),
            qd: take(|v| v.qd),
            qdd: take(|v| v.qdd),
            info,
            targets: [c.targets(0).start, c.targets(1).start],
            pose_error: [0, 1].map(|i| bimanual_kinematics::pose_error(&c.targets(i).start.pose, &hands[i])),
            outside_limits: [outside(0), outside(1)],
            over_speed_limit: [too_fast(0), too_fast(1)],
        }
    }
}

#[pymethods]
impl PyController {
    /// Args:
    ///     scenario: a :class:`Scenario` (or a built-in name or TOML path).
    ///     robot: default: the one the scenario names, else the humanoid.
    ///     level: ``"position"``, ``"velocity"`` or ``"acceleration"`` (RMPC/RMRC/RMAC);
    ///         default: the scenario's, else position.
    ///     arms: the arms holding the payload's left and right side (default: the scenario's,
    ///         else ``"left"`` and ``"right"``).
    ///     feedback: ``"commanded"`` (default) or ``"measured"``: which joint state the Cartesian
    ///         feedback closes on when ``step`` is given measured joints.
    ///     control_rate_hz: overrides the scenario's control rate.
    ///     health: thresholds over the defaults, as for :func:`bimanual.run`: each step given
    ///         measured joints checks the payload as each hand carries it against the target
    ///         (``max_tracking_error_m``/``_rad``) and the hands against their grasp
    ///         (``max_residual_m``/``_rad``), and raises :class:`SimulationError` naming the arm
    ///         when a hand is that far off (``float("inf")`` turns a check off).
    ///     control: settings over the scenario's, by their ``[control]`` keys
    ///         (``{"velocity_kp_per_s": 30.0, "null_space": "none", "discretization": "euler",
    ///         ...}``; :class:`ArmController` takes the same keys).
    #[new]
    #[pyo3(signature = (scenario, *, robot = None, level = None, arms = None, feedback = None, control_rate_hz = None, health = None, control = None),
        text_signature = "(scenario, *, robot=None, level=None, arms=None, feedback=None, control_rate_hz=None, health=None, control=None)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        robot: Option<&Bound<'_, PyAny>>,
        level: Option<&Bound<'_, PyAny>>,
        arms: Option<&Bound<'_, PyAny>>,
        feedback: Option<&Bound<'_, PyAny>>,
        control_rate_hz: Option<&Bound<'_, PyAny>>,
        health: Option<&Bound<'_, PyAny>>,
        control: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyController> {
        let scenario = match scenario.cast::<PyScenario>() {
            Ok(s) => s.get().scenario.clone(),
            Err(_) => {
                let path = convert::path(scenario, "scenario")?;
                bimanual_sim::Scenario::load(&path.to_string_lossy()).map_err(sim_error)?
            }
        };
        let robot = match robot.filter(|r| !r.is_none()) {
            None => {
                let r = bimanual_sim::scenario_robot(&scenario).map_err(sim_error)?;
                crate::robot::warn_notes(py, &r)?;
                std::sync::Arc::new(r)
            }
            Some(r) => convert::instance::<PyRobot>(r, "robot", "bimanual.Robot")?
                .get()
                .robot
                .clone(),
        };
        let level = match convert::opt(level, |v| convert::text(v, "level"))? {
            Some(l) => parse_level(&l)?,
            None => scenario.default_level.unwrap_or(Level::Position),
        };
        let mut options = RunOptions::new(level);
        options.arms = convert::opt(arms, crate::sim::parse_arms)?;
        options.control_rate_hz = convert::opt(control_rate_hz, |v| convert::positive(v, "control_rate_hz", " Hz"))?;
        options.feedback = convert::opt(feedback, |v| {
            convert::text(v, "feedback")?
                .parse()
                .map_err(|why: String| error(Kind::Argument, format!("feedback: {why}")))
        })?;
        options.health = crate::sim::parse_health(health)?;
        let mut setup = Setup::new(&robot, &scenario, &options).map_err(sim_error)?;
        if let Some(c) = control.filter(|c| !c.is_none()) {
            let d = convert::mapping(c)?.ok_or_else(|| {
                error(
                    Kind::ArgumentType,
                    format!(
                        "control: expected a dict of [control] settings, got {}",
                        convert::type_name(c)
                    ),
                )
            })?;
            for (k, v) in d {
                let key = convert::text(&k, "control: key")?;
                if key == "feedback" {
                    return Err(error(Kind::Argument, "control: give feedback= as its own argument"));
                }
                crate::arm_controller::set_control(&mut setup.settings, &key, &v, &format!("control[{key:?}]"))?;
            }
        }
        let arm_names = setup.arm_names.clone();
        let dofs = [setup.chains[0].dof(), setup.chains[1].dof()];
        Ok(PyController {
            measured: Mutex::new([JointState::at_rest(&setup.q0[0]), JointState::at_rest(&setup.q0[1])]),
            inner: Mutex::new(Controller::new(setup).map_err(sim_error)?),
            ready: std::sync::atomic::AtomicBool::new(false),
            arm_names,
            dofs,
            level,
            robot,
        })
    }

    /// Arm names, left side first.
    #[getter]
    fn arm_names(&self) -> Vec<String> {
        self.arm_names.to_vec()
    }

    /// Joints of each arm.
    #[getter]
    fn dofs(&self) -> (usize, usize) {
        (self.dofs[0], self.dofs[1])
    }

    /// ``"position"``, ``"velocity"`` or ``"acceleration"``.
    #[getter]
    fn level(&self) -> &'static str {
        self.level.name()
    }

    /// The control period (s): each :meth:`step` commands one period.
    #[getter]
    fn period_s(&self) -> PyResult<f64> {
        self.with(|c| Ok(c.period_s()))
    }

    /// The scenario's initial posture, ``{arm: (n,)}`` (rad): where a run starts.
    #[getter]
    fn initial_q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.with(|c| {
            let d = PyDict::new(py);
            for (name, q) in self.arm_names.iter().zip(&c.setup().q0) {
                d.set_item(name, convert::array1(py, q))?;
            }
            Ok(d)
        })
    }

    /// The scenario the controller follows (its payload, motion and settings).
    #[getter]
    fn scenario(&self) -> PyResult<PyScenario> {
        self.with(|c| {
            Ok(PyScenario {
                scenario: c.setup().scenario.clone(),
            })
        })
    }

    /// The payload's desired motion (the scenario's), for the desired pose at any time.
    #[getter]
    fn trajectory(&self) -> PyResult<crate::trajectory::PyPayloadTrajectory> {
        self.with(|c| {
            Ok(crate::trajectory::PyPayloadTrajectory {
                trajectory: c.setup().scenario.trajectory.clone(),
            })
        })
    }

    /// ``payload_from_hand`` of both hands, (2, 4, 4) (wrap it in :class:`Grasp` for the
    /// closed-chain and grasp-matrix functions).
    #[getter]
    fn grasp<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        self.with(|c| convert::poses_array(py, &c.grasp().payload_from_hand))
    }

    /// Starts (or restarts) from the measured joints ``q`` (rad; ``{arm: (n,)}`` or (2, n)) and
    /// ``qd`` (rad/s, default 0) at time ``t_s``. The hands must hold the scenario's grasp (1 mm,
    /// 0.1°) unless ``regrasp=True`` takes the grasp from where they are. The payload is where
    /// the scenario's motion has it at ``t_s``, or at ``payload_pose`` (4x4, root frame) when
    /// given (a streamed target's start).
    #[pyo3(signature = (q, qd = None, t_s = None, *, regrasp = None, payload_pose = None),
        text_signature = "(self, q, qd=None, t_s=0.0, *, regrasp=False, payload_pose=None)")]
    fn reset(
        &self,
        q: &Bound<'_, PyAny>,
        qd: Option<&Bound<'_, PyAny>>,
        t_s: Option<&Bound<'_, PyAny>>,
        regrasp: Option<&Bound<'_, PyAny>>,
        payload_pose: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let q = per_arm(q, "q", &self.arm_names, self.dofs)?;
        let qd = match qd.filter(|v| !v.is_none()) {
            Some(v) => per_arm(v, "qd", &self.arm_names, self.dofs)?,
            None => [vec![0.0; self.dofs[0]], vec![0.0; self.dofs[1]]],
        };
        let t = convert::opt(t_s, |v| convert::finite(v, "t_s", " s"))?.unwrap_or(0.0);
        let regrasp = convert::opt(regrasp, |v| convert::flag(v, "regrasp"))?.unwrap_or(false);
        let payload = convert::opt(payload_pose, |v| convert::pose(v, "payload_pose"))?;
        self.with(|c| {
            c.reset([&q[0], &q[1]], [&qd[0], &qd[1]], t, regrasp, payload.as_ref())
                .map_err(sim_error)
        })?;
        self.ready.store(true, std::sync::atomic::Ordering::SeqCst);
        Ok(())
    }

    /// One control period from ``t_s`` (s; after the last step's, or at the reset's): the
    /// :class:`Command` for ``[t_s, t_s + period_s]``. Each call commands one period ahead, so
    /// the same ``t_s`` twice is an error; call it once per period. With ``q`` (and ``qd``) the
    /// measured joints are fed back (with ``feedback="measured"``; the default commanded
    /// feedback closes on the controller's own state); without, the controller's own command
    /// state. By default the payload follows
    /// the scenario's motion; ``payload_pose`` (4x4, root frame) with ``payload_twist``
    /// ``[v; ω]`` and ``payload_accel`` ``[a; α]`` (default 0) stream an online target instead.
    #[pyo3(signature = (t_s, q = None, qd = None, *, payload_pose = None, payload_twist = None, payload_accel = None),
        text_signature = "(self, t_s, q=None, qd=None, *, payload_pose=None, payload_twist=None, payload_accel=None)")]
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        t_s: &Bound<'_, PyAny>,
        q: Option<&Bound<'_, PyAny>>,
        qd: Option<&Bound<'_, PyAny>>,
        payload_pose: Option<&Bound<'_, PyAny>>,
        payload_twist: Option<&Bound<'_, PyAny>>,
        payload_accel: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyCommand> {
        if !self.ready.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(error(
                Kind::Argument,
                "step: call reset(q) with the measured joints first (controller.initial_q is the scenario's start)",
            ));
        }
        let t = convert::finite(t_s, "t_s", " s")?;
        let measured = match (q.filter(|v| !v.is_none()), qd.filter(|v| !v.is_none())) {
            (None, None) => None,
            (Some(q), qd) => {
                let q = per_arm(q, "q", &self.arm_names, self.dofs)?;
                let qd = match qd {
                    Some(v) => per_arm(v, "qd", &self.arm_names, self.dofs)?,
                    None => {
                        self.rates_not_needed()?;
                        [vec![0.0; self.dofs[0]], vec![0.0; self.dofs[1]]]
                    }
                };
                Some([0, 1].map(|i| JointState {
                    q: nalgebra::DVector::from_column_slice(&q[i]),
                    qd: nalgebra::DVector::from_column_slice(&qd[i]),
                }))
            }
            (None, Some(_)) => return Err(error(Kind::Argument, "qd: give q with it")),
        };
        let target = match payload_pose.filter(|v| !v.is_none()) {
            None => {
                if payload_twist.is_some_and(|v| !v.is_none()) || payload_accel.is_some_and(|v| !v.is_none()) {
                    return Err(error(
                        Kind::Argument,
                        "payload_twist/payload_accel: give payload_pose with them",
                    ));
                }
                None
            }
            Some(p) => Some(crate::grasp::motion(p, payload_twist, payload_accel, "payload_")?),
        };
        self.with(|c| {
            let m = measured.as_ref().map(|s| [&s[0], &s[1]]);
            // The hands at the start of the period: measured, else as last commanded.
            let hand = |i: usize| {
                let q = m.map_or(c.command(i).q, |m| m[i].q.as_slice());
                c.setup().chains[i]
                    .fk(q)
                    .map_err(|e| error(Kind::Argument, format!("q: {e}")))
            };
            let hands = [hand(0)?, hand(1)?];
            let info = match &target {
                None => c.step(t, m),
                Some(target) => c.step_toward(t, target, m),
            }
            .map_err(sim_error)?;
            Ok(self.command(c, t, info, m, hands))
        })
    }

    /// :meth:`step` for loops that must not allocate: writes the command into the caller's
    /// (2, n) float64 C-contiguous arrays ``q_out`` (rad), ``qd_out`` (rad/s) and, if given,
    /// ``qdd_out`` (rad/s²), reading measured ``q``/``qd`` ((2, n) float64) the same way. Both
    /// arms must have n joints. Returns nothing; :meth:`step` gives the per-arm details.
    #[pyo3(signature = (t_s, q_out, qd_out, qdd_out = None, *, q = None, qd = None),
        text_signature = "(self, t_s, q_out, qd_out, qdd_out=None, *, q=None, qd=None)")]
    #[allow(clippy::too_many_arguments)]
    fn step_into(
        &self,
        t_s: &Bound<'_, PyAny>,
        q_out: &Bound<'_, PyAny>,
        qd_out: &Bound<'_, PyAny>,
        qdd_out: Option<&Bound<'_, PyAny>>,
        q: Option<&Bound<'_, PyAny>>,
        qd: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        if !self.ready.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(error(
                Kind::Argument,
                "step_into: call reset(q) with the measured joints first",
            ));
        }
        if self.dofs[0] != self.dofs[1] {
            return Err(error(
                Kind::Shape,
                format!(
                    "step_into: the arms have {} and {} joints; use step()",
                    self.dofs[0], self.dofs[1]
                ),
            ));
        }
        let t = convert::finite(t_s, "t_s", " s")?;
        let qdd_out = qdd_out.filter(|v| !v.is_none());
        check_disjoint(&[
            Some(("q_out", q_out)),
            Some(("qd_out", qd_out)),
            qdd_out.map(|o| ("qdd_out", o)),
        ])?;
        let shape = [2, self.dofs[0]];
        let n = self.dofs[0];
        let q_out = output(q_out, "q_out", &shape)?;
        let qd_out = output(qd_out, "qd_out", &shape)?;
        let qdd_out = qdd_out.map(|o| output(o, "qdd_out", &shape)).transpose()?;
        let mut buffers = self
            .measured
            .try_lock()
            .map_err(|_| error(Kind::Simulation, "the controller is busy in another thread"))?;
        let given = match q.filter(|v| !v.is_none()) {
            Some(q) => {
                let mut flat = [0.0; 2 * bimanual_kinematics::arm_control::MAX_ARM_JOINTS];
                read_into(q, "q", &shape, &mut flat[..2 * n])?;
                buffers[0].q.copy_from_slice(&flat[..n]);
                buffers[1].q.copy_from_slice(&flat[n..2 * n]);
                match qd.filter(|v| !v.is_none()) {
                    Some(qd) => {
                        read_into(qd, "qd", &shape, &mut flat[..2 * n])?;
                        buffers[0].qd.copy_from_slice(&flat[..n]);
                        buffers[1].qd.copy_from_slice(&flat[n..2 * n]);
                    }
                    None => {
                        self.rates_not_needed()?;
                        buffers.iter_mut().for_each(|b| b.qd.fill(0.0))
                    }
                }
                true
            }
            None if qd.is_some_and(|v| !v.is_none()) => return Err(error(Kind::Argument, "qd: give q with it")),
            None => false,
        };
        self.with(|c| {
            let measured = given.then(|| [&buffers[0], &buffers[1]]);
            c.step(t, measured).map_err(sim_error)?;
            write_into(&q_out, "q_out", [c.command(0).q, c.command(1).q])?;
            write_into(&qd_out, "qd_out", [c.command(0).qd, c.command(1).qd])?;
            if let Some(out) = &qdd_out {
                write_into(out, "qdd_out", [c.command(0).qdd, c.command(1).qdd])?;
            }
            Ok(())
        })
    }

    /// An MCAP log of this loop at ``path`` (the file :func:`bimanual.run` writes: joints,
    /// desired and actual payload, ``/tf``, the robot description; opens in Foxglove): a
    /// :class:`ControllerLog` to :meth:`~ControllerLog.write` once per period, as a context
    /// manager or closed by hand. Open it after :meth:`reset`; it follows the controller's
    /// grasp and target as they are at each write. An existing file is an error unless
    /// ``overwrite=True``.
    ///
    /// ``path=None`` with ``live=True`` serves the loop live only. ``log_rate_hz`` sets the rate
    /// of each topic group (``{"joints": 100, "tf": 30}``; None = every period) by keeping every
    /// round(control rate / rate)-th write, so it assumes one write per period (the defaults are
    /// :func:`bimanual.run`'s, and every group takes the last write); ``live=True``
    /// serves the same topics to the Foxglove app on ``ws://live_host:live_port`` while the loop
    /// runs (see :func:`bimanual.run`). ``compression`` is the file's chunk compression:
    /// ``"zstd"``, ``"lz4"`` or ``"none"``.
    #[pyo3(signature = (path = None, *, overwrite = None, tf_rate_hz = None, log_rate_hz = None, live = None,
        live_host = None, live_port = None, compression = crate::logs::CompressionArg::Omitted),
        text_signature = "(self, path=None, *, overwrite=False, tf_rate_hz=None, log_rate_hz=None, live=False, \
            live_host=None, live_port=None, compression='zstd')")]
    #[allow(clippy::too_many_arguments)]
    fn open_log(
        slf: &Bound<'_, Self>,
        path: Option<&Bound<'_, PyAny>>,
        overwrite: Option<&Bound<'_, PyAny>>,
        tf_rate_hz: Option<&Bound<'_, PyAny>>,
        log_rate_hz: Option<&Bound<'_, PyAny>>,
        live: Option<&Bound<'_, PyAny>>,
        live_host: Option<&Bound<'_, PyAny>>,
        live_port: Option<&Bound<'_, PyAny>>,
        compression: crate::logs::CompressionArg<'_>,
    ) -> PyResult<crate::loop_log::PyControllerLog> {
        let this = slf.borrow();
        if !this.ready.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(error(
                Kind::Argument,
                "open_log: call reset(q) with the measured joints first (the log records the grasp it sets)",
            ));
        }
        // The same converters as run(): one message per mistake, naming the argument.
        let flag = |v: Option<&Bound<'_, PyAny>>, name: &str| convert::opt(v, |v| convert::flag(v, name));
        let path = convert::opt(path, |v| convert::path(v, "path"))?;
        let options = crate::logs::log_options(
            &crate::logs::OPEN_LOG_ARGS,
            path,
            flag(overwrite, "overwrite")?.unwrap_or(false),
            convert::opt(tf_rate_hz, |v| convert::positive(v, "tf_rate_hz", " Hz"))?,
            log_rate_hz.filter(|v| !v.is_none()),
            flag(live, "live")?.unwrap_or(false),
            convert::opt(live_host, |v| convert::text(v, "live_host"))?,
            convert::opt(live_port, |v| convert::count(v, "live_port", 0, u16::MAX as usize))?.map(|p| p as u16),
            false,
            crate::logs::compression(&compression, "compression")?,
        )?
        .ok_or_else(|| error(Kind::Argument, "open_log: give a path, live=True, or both"))?;
        this.with(|c| {
            let context =
                bimanual_sim::log::LogContext::for_run(c.setup(), &this.robot, "your loop", None, &options.rates)
                    .map_err(sim_error)?;
            let log = bimanual_sim::log::RunLog::create(&options, context).map_err(sim_error)?;
            Ok(crate::loop_log::PyControllerLog::new(
                log,
                slf.clone().unbind(),
                c.setup().chains.clone(),
                c.setup().scenario.trajectory.clone(),
                this.arm_names.clone(),
            ))
        })
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller(level='{}', arms=('{}', '{}'), dofs=({}, {}))",
            self.level.name(),
            self.arm_names[0],
            self.arm_names[1],
            self.dofs[0],
            self.dofs[1]
        )
    }
}
