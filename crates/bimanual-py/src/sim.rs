//! `bimanual.Scenario` and the run machinery behind `bimanual.run`.

use std::sync::Mutex;

use bimanual_kinematics::control::Feedback;
use bimanual_kinematics::control::Level;
use bimanual_sim::log::{LogContext, LogOptions, McapLog};
use bimanual_sim::record::Record;
use bimanual_sim::{
    KinematicEngine, PhysicsSettings, RapierEngine, RunOptions, Runner, Scenario, Setup, SimError, Summary,
};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::IntoPyObjectExt;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{array1, pose_array};
use crate::errors::{Kind, error, error_with};
use crate::robot::PyRobot;

/// Converts a run error into the matching Python exception.
pub fn sim_error(e: SimError) -> PyErr {
    Python::attach(|py| {
        let msg = e.to_string();
        match &e {
            SimError::Scenario { key, .. } => {
                let key = key.clone().into_py_any(py).unwrap_or_else(|_| py.None());
                error_with(py, Kind::Scenario, msg, &[("key", key)])
            }
            SimError::Control { time_s, arm, .. } => {
                let t = time_s.into_py_any(py).unwrap_or_else(|_| py.None());
                let a = arm.into_py_any(py).unwrap_or_else(|_| py.None());
                error_with(py, Kind::Simulation, msg, &[("time_s", t), ("arm", a)])
            }
            SimError::Diverged { time_s, .. } => {
                let t = time_s.into_py_any(py).unwrap_or_else(|_| py.None());
                error_with(py, Kind::Simulation, msg, &[("time_s", t)])
            }
            SimError::Setup(_) => error(Kind::Argument, msg),
            SimError::Log(_) => error(Kind::Log, msg),
            SimError::LogExists(path) => {
                let p = path.clone().into_py_any(py).unwrap_or_else(|_| py.None());
                error_with(py, Kind::LogExists, msg, &[("path", p)])
            }
        }
    })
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
    fn load(name_or_path: std::path::PathBuf) -> PyResult<PyScenario> {
        let s = name_or_path.to_string_lossy().to_string();
        Ok(PyScenario {
            scenario: Scenario::load(&s).map_err(sim_error)?,
        })
    }

    /// A scenario from TOML text; ``source`` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, *, source = "<string>"))]
    fn from_string(text: &str, source: &str) -> PyResult<PyScenario> {
        Ok(PyScenario {
            scenario: Scenario::parse(text, source).map_err(sim_error)?,
        })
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
    fn start_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        pose_array(py, self.scenario.trajectory.start())
    }

    #[getter]
    fn end_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        pose_array(py, self.scenario.trajectory.end())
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

    /// ``payload_from_hand`` of the left and right grasps, shape (2, 4, 4).
    #[getter]
    fn grasp_frames<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray3<f64>> {
        let a = crate::convert::zeros3(py, 2, 4, 4);
        let s = crate::convert::fresh_slice(&a);
        for (i, f) in self.scenario.grasp_frames().iter().enumerate() {
            crate::convert::write_pose(f, &mut s[16 * i..16 * i + 16]);
        }
        a
    }

    /// The desired payload motion at times ``t_s`` (s), shape (N,): a dict with ``pose``
    /// (N, 4, 4), ``velocity`` (N, 6) [v; ω] and ``acceleration`` (N, 6) [a; α], torso frame.
    fn sample<'py>(&self, py: Python<'py>, t_s: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let a = crate::convert::float_array(t_s, "t_s")?;
        let times: Vec<f64> = a.to_vec().map_err(|e| error(Kind::Argument, format!("t_s: {e}")))?;
        let n = times.len();
        let poses = crate::convert::zeros3(py, n, 4, 4);
        let vel = crate::convert::zeros2(py, n, 6);
        let acc = crate::convert::zeros2(py, n, 6);
        {
            let (ps, vs, as_) = (
                crate::convert::fresh_slice(&poses),
                crate::convert::fresh_slice(&vel),
                crate::convert::fresh_slice(&acc),
            );
            for (k, &t) in times.iter().enumerate() {
                if !t.is_finite() {
                    return Err(error(
                        Kind::NonFinite,
                        format!("t_s[{k}] is {t}, which is not a finite number"),
                    ));
                }
                let m = self.scenario.trajectory.sample(t);
                crate::convert::write_pose(&m.pose, &mut ps[16 * k..16 * k + 16]);
                vs[6 * k..6 * k + 3].copy_from_slice(m.linear_velocity.as_slice());
                vs[6 * k + 3..6 * k + 6].copy_from_slice(m.angular_velocity.as_slice());
                as_[6 * k..6 * k + 3].copy_from_slice(m.linear_acceleration.as_slice());
                as_[6 * k + 3..6 * k + 6].copy_from_slice(m.angular_acceleration.as_slice());
            }
        }
        let d = PyDict::new(py);
        d.set_item("pose", poses)?;
        d.set_item("velocity", vel)?;
        d.set_item("acceleration", acc)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, duration_s={}, control_rate_hz={}, orientation={:?}, default_level={:?})",
            self.scenario.name,
            self.scenario.duration_s(),
            self.scenario.control_rate_hz,
            self.orientation(),
            self.default_level()
        )
    }
}

pub fn parse_level(text: &str) -> PyResult<Level> {
    Level::parse(text).ok_or_else(|| {
        error(
            Kind::Argument,
            format!(
                "level: expected \"position\", \"velocity\" or \"acceleration\" (or RMPC, RMRC, RMAC), got {text:?}"
            ),
        )
    })
}

/// A run in progress. Made by :func:`bimanual.run`; ``advance`` runs steps without the GIL.
#[pyclass(frozen, module = "bimanual._core", name = "Simulation")]
pub struct PySimulation {
    runner: Mutex<Option<Runner>>,
    level: Level,
    engine: String,
    scenario: String,
    control_rate_hz: f64,
    open_loop: bool,
    arm_names: [String; 2],
    feedback: &'static str,
    physics: Option<PhysicsSettings>,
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

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (robot, scenario, *, level, engine = "kinematic", control_rate_hz = None, open_loop = false,
        feedback = None, feedforward = None, physics_rate_hz = None, substeps = None, pgs_iterations = None,
        log = None, overwrite = false, log_tf_rate_hz = 50.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        robot: &PyRobot,
        scenario: &PyScenario,
        level: &str,
        engine: &str,
        control_rate_hz: Option<f64>,
        open_loop: bool,
        feedback: Option<&str>,
        feedforward: Option<bool>,
        physics_rate_hz: Option<f64>,
        substeps: Option<usize>,
        pgs_iterations: Option<usize>,
        log: Option<std::path::PathBuf>,
        overwrite: bool,
        log_tf_rate_hz: f64,
    ) -> PyResult<PySimulation> {
        let level = parse_level(level)?;
        let feedback = match feedback {
            None => None,
            Some("commanded") => Some(Feedback::Commanded),
            Some("measured") => Some(Feedback::Measured),
            Some(other) => {
                return Err(error(
                    Kind::Argument,
                    format!("feedback: expected \"commanded\" or \"measured\", got {other:?}"),
                ));
            }
        };
        let options = RunOptions {
            level,
            control_rate_hz,
            open_loop,
            feedback,
        };
        let setup = Setup::new(&robot.robot, &scenario.scenario, &options).map_err(sim_error)?;
        let control_rate_hz = 1.0 / setup.dt;
        let arm_names = setup.arm_names.clone();
        let mut physics = PhysicsSettings::for_scenario(&scenario.scenario);
        let engine_box: Box<dyn bimanual_sim::Engine> = match engine {
            "kinematic" => {
                for (name, given) in [
                    ("feedforward", feedforward.is_some()),
                    ("physics_rate_hz", physics_rate_hz.is_some()),
                    ("substeps", substeps.is_some()),
                    ("pgs_iterations", pgs_iterations.is_some()),
                ] {
                    if given {
                        return Err(error(
                            Kind::Argument,
                            format!("{name}: only applies to engine=\"rapier\"; the kinematic engine has no dynamics"),
                        ));
                    }
                }
                Box::new(KinematicEngine::new(setup.q0))
            }
            "rapier" => {
                if let Some(f) = feedforward {
                    physics.feedforward = f;
                }
                if physics_rate_hz.is_some() {
                    physics.physics_rate_hz = physics_rate_hz;
                }
                if let Some(n) = substeps {
                    physics.substeps = n;
                }
                if let Some(n) = pgs_iterations {
                    physics.pgs_iterations = n;
                }
                Box::new(RapierEngine::from_robot(&setup, &robot.robot, physics.clone()).map_err(sim_error)?)
            }
            other => {
                return Err(error(
                    Kind::Argument,
                    format!("engine: expected \"kinematic\" or \"rapier\", got {other:?}"),
                ));
            }
        };
        let settings = setup.settings;
        let log = match log {
            Some(path) => {
                let options = LogOptions {
                    path,
                    overwrite,
                    tf_rate_hz: log_tf_rate_hz,
                };
                let physics_used = (engine == "rapier").then_some(&physics);
                let context = LogContext::for_run(&setup, &robot.robot, engine, physics_used, log_tf_rate_hz)
                    .map_err(sim_error)?;
                Some(McapLog::create(&options, context).map_err(sim_error)?)
            }
            None => None,
        };
        let runner = Runner::with_log(setup, engine_box, log).map_err(sim_error)?;
        Ok(PySimulation {
            runner: Mutex::new(Some(runner)),
            level,
            engine: engine.to_string(),
            scenario: scenario.scenario.name.clone(),
            control_rate_hz,
            open_loop: open_loop || scenario.scenario.open_loop,
            arm_names,
            feedback: match settings.feedback {
                Feedback::Commanded => "commanded",
                Feedback::Measured => "measured",
            },
            physics: (engine == "rapier").then_some(physics),
        })
    }

    /// Runs up to ``steps`` control periods without the GIL; returns how many ran. If the run
    /// fails, a log being written is finished first and the error says where it is.
    fn advance(&self, py: Python<'_>, steps: usize) -> PyResult<usize> {
        self.with_runner(|r| match py.detach(|| r.advance(steps)) {
            Ok(n) => Ok(n),
            Err(e @ SimError::Log(_)) => Err(sim_error(e)),
            Err(e) => {
                let status = format!("failed: {e}");
                let err = sim_error(e);
                match py.detach(|| r.finish_log(&status)) {
                    Ok(Some(path)) => {
                        let value = err.value(py);
                        let msg = format!("{}; the log so far is in '{}'", value, path.display());
                        let new = error_with(py, Kind::Simulation, msg, &[]);
                        for attr in ["time_s", "arm"] {
                            if let Ok(v) = value.getattr(attr) {
                                let _ = new.value(py).setattr(attr, v);
                            }
                        }
                        let _ = new.value(py).setattr("log_path", path.display().to_string());
                        Err(new)
                    }
                    Ok(None) => Err(err),
                    Err(log_err) => Err(error(
                        Kind::Simulation,
                        format!("{err}; and the log could not be finished: {log_err}"),
                    )),
                }
            }
        })
    }

    /// Finishes the log (if any) with ``status`` and returns its path (``None`` without a log).
    #[pyo3(signature = (status = "complete"))]
    fn finish_log(&self, py: Python<'_>, status: &str) -> PyResult<Option<String>> {
        self.with_runner(|r| {
            py.detach(|| r.finish_log(status))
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
            self.engine
        )
    }

    /// Time simulated so far (s).
    #[getter]
    fn time_s(&self) -> PyResult<f64> {
        self.with_runner(|r| Ok(r.record().time_s.last().copied().unwrap_or(0.0)))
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

    /// Everything recorded so far as NumPy arrays plus run metadata and the summary.
    fn result<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.with_runner(|r| {
            let rec = r.record();
            let d = record_dict(py, rec)?;
            let s = Summary::of(rec);
            d.set_item("summary", summary_dict(py, &s)?)?;
            d.set_item("summary_table", s.table())?;
            d.set_item("level", self.level.name())?;
            d.set_item("engine", &self.engine)?;
            d.set_item("scenario", &self.scenario)?;
            d.set_item("control_rate_hz", self.control_rate_hz)?;
            d.set_item("open_loop", self.open_loop)?;
            d.set_item("arm_names", self.arm_names.to_vec())?;
            d.set_item("feedback", self.feedback)?;
            match &self.physics {
                Some(p) => {
                    let pd = PyDict::new(py);
                    pd.set_item("physics_rate_hz", p.physics_rate_hz.unwrap_or(self.control_rate_hz))?;
                    pd.set_item("substeps", p.substeps)?;
                    pd.set_item("pgs_iterations", p.pgs_iterations)?;
                    pd.set_item("feedforward", p.feedforward)?;
                    pd.set_item("joint_stiffness_nm_per_rad", p.stiffness.to_vec())?;
                    pd.set_item("joint_damping_nms_per_rad", p.damping.to_vec())?;
                    d.set_item("physics", pd)?;
                }
                None => d.set_item("physics", py.None())?,
            }
            d.set_item("grasp", {
                let a = crate::convert::zeros3(py, 2, 4, 4);
                let sl = crate::convert::fresh_slice(&a);
                for (i, f) in r.setup().grasp.payload_from_hand.iter().enumerate() {
                    crate::convert::write_pose(f, &mut sl[16 * i..16 * i + 16]);
                }
                a
            })?;
            Ok(d)
        })
    }
}

/// A float array of `rows` × `shape` from a flat record field.
fn reshaped<'py>(py: Python<'py>, v: &[f64], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    let a = PyArray1::from_slice(py, v);
    let rows = if shape.iter().product::<usize>() == 0 {
        0
    } else {
        v.len() / shape.iter().product::<usize>()
    };
    let mut dims = vec![rows];
    dims.extend_from_slice(shape);
    Ok(a.reshape(dims)?.into_any())
}

fn record_dict<'py>(py: Python<'py>, r: &Record) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time_s", PyArray1::from_slice(py, &r.time_s))?;
    for (name, v, shape) in [
        ("q", &r.q, &[2usize, 7][..]),
        ("qd", &r.qd, &[2, 7]),
        ("qdd", &r.qdd, &[2, 7]),
        ("q_cmd", &r.q_cmd, &[2, 7]),
        ("qd_cmd", &r.qd_cmd, &[2, 7]),
        ("qdd_cmd", &r.qdd_cmd, &[2, 7]),
        ("payload_desired", &r.payload_desired, &[4, 4]),
        ("payload_actual", &r.payload_actual, &[4, 4]),
        ("payload_by_arm", &r.payload_by_arm, &[2, 4, 4]),
        ("error", &r.error, &[6]),
        ("residual", &r.residual, &[6]),
        ("sigma_min", &r.sigma_min, &[2]),
        ("damping", &r.damping, &[2]),
        ("velocity_saturated", &r.velocity_saturated, &[2]),
        ("position_saturated", &r.position_saturated, &[2]),
        ("wrench_sensor", &r.wrench_sensor, &[2, 6]),
        ("wrench_torso", &r.wrench_torso, &[2, 6]),
        ("on_payload", &r.on_payload, &[2, 6]),
        ("joint_torque", &r.joint_torque, &[2, 7]),
        ("joint_feedforward", &r.joint_feedforward, &[2, 7]),
        ("internal", &r.internal, &[3]),
        ("weld_error", &r.weld_error, &[2, 2]),
        ("torque_saturated", &r.torque_saturated, &[2]),
    ] {
        d.set_item(name, reshaped(py, v, shape)?)?;
    }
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
