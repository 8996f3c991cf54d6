//! `bimanual.ArmController`: one arm's resolved-motion controller on its own (RMPC, RMRC or
//! RMAC), following a hand target the caller gives each period.

use std::sync::Mutex;

use bimanual_kinematics::arm_control::{ArmControl, arm_controller};
use bimanual_kinematics::closed_chain::HandTarget;
use bimanual_kinematics::control::{ControlSettings, Discretization, Feedback, HandTargets, Level, NullSpace};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arm::PyArm;
use crate::convert;
use crate::errors::{Kind, error, kinematics};
use crate::grasp::motion;
use crate::sim::parse_level;

fn gain(value: &Bound<'_, PyAny>, name: &str, unit: &str, slot: &mut f64) -> PyResult<()> {
    let v = convert::finite(value, name, unit)?;
    if v < 0.0 {
        return Err(error(Kind::Argument, format!("{name}: must be ≥ 0{unit}, got {v}")));
    }
    *slot = v;
    Ok(())
}

fn choice<T>(value: &Bound<'_, PyAny>, name: &str, parse: fn(&str) -> Option<T>, names: &str) -> PyResult<T> {
    let text = convert::text(value, name)?;
    parse(&text).ok_or_else(|| error(Kind::Argument, format!("{name}: expected one of {names}, got {text:?}")))
}

/// The control settings a caller may set by name (the scenario files' `[control]` keys).
pub const CONTROL_KEYS: [&str; 10] = [
    "feedback",
    "discretization",
    "null_space",
    "velocity_kp_per_s",
    "acceleration_kp_per_s2",
    "acceleration_kd_per_s",
    "null_gain",
    "null_damping_per_s",
    "null_ramp_s",
    "saturate_in_null_space",
];

/// Sets one control setting by its `[control]` key; `name` is how the caller spelled it.
pub fn set_control(s: &mut ControlSettings, key: &str, value: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
    let g = &mut s.gains;
    match key {
        "feedback" => s.feedback = choice(value, name, Feedback::parse, "\"commanded\", \"measured\"")?,
        "discretization" => s.discretization = choice(value, name, Discretization::parse, "\"midpoint\", \"euler\"")?,
        "null_space" => {
            s.null_space = choice(
                value,
                name,
                NullSpace::parse,
                "\"joint_centring\", \"manipulability\", \"none\"",
            )?
        }
        "velocity_kp_per_s" => gain(value, name, " 1/s", &mut g.velocity_kp_per_s)?,
        "acceleration_kp_per_s2" => gain(value, name, " 1/s²", &mut g.acceleration_kp_per_s2)?,
        "acceleration_kd_per_s" => gain(value, name, " 1/s", &mut g.acceleration_kd_per_s)?,
        "null_gain" => gain(value, name, "", &mut g.null_gain)?,
        "null_damping_per_s" => gain(value, name, " 1/s", &mut g.null_damping_per_s)?,
        "null_ramp_s" => gain(value, name, " s", &mut s.null_ramp_s)?,
        "saturate_in_null_space" => s.saturate_in_null_space = convert::flag(value, name)?,
        other => {
            return Err(error(
                Kind::Argument,
                format!(
                    "{name}: {other:?} is not a control setting; expected one of {}",
                    CONTROL_KEYS.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

fn command_dict<'py>(py: Python<'py>, arm: &dyn ArmControl) -> PyResult<Bound<'py, PyDict>> {
    let c = arm.command();
    let d = PyDict::new(py);
    d.set_item("q", convert::array1(py, c.q))?;
    d.set_item("qd", convert::array1(py, c.qd))?;
    d.set_item("qdd", convert::array1(py, c.qdd))?;
    Ok(d)
}

/// One arm's resolved-motion controller, for a hand target you give each period: at position
/// level (RMPC: IK to the target pose), velocity level (RMRC: q̇ = J⁺(v + K_p e)) or
/// acceleration level (RMAC: q̈ = J⁺(a − J̇q̇ + K_d ė + K_p e)), with damped least squares near
/// singularities, joint speed and position limits and (for more than 6 joints) a null-space
/// term. The same controller each arm of :class:`Controller` runs; the keyword settings are the
/// scenario files' ``[control]`` keys.
///
/// Args:
///     arm: the :class:`Arm` (6 to 12 joints).
///     q0: starting joint angles (rad, within the limits), at rest.
///     level: ``"position"``, ``"velocity"`` (default) or ``"acceleration"``.
///     feedback: ``"commanded"`` (default; errors are taken at the controller's own command)
///         or ``"measured"`` (at the ``q``/``qd`` given to :meth:`step`).
///     discretization: ``"midpoint"`` (default) or ``"euler"`` (the paper's).
///     null_space: ``"joint_centring"`` (default), ``"manipulability"`` or ``"none"``.
///     velocity_kp_per_s, acceleration_kp_per_s2, acceleration_kd_per_s, null_gain,
///         null_damping_per_s: gains (≥ 0; defaults as in a run).
///     null_ramp_s: the null-space term ramps in over this long (s).
///     saturate_in_null_space: joints at a limit leave the solve while the others can meet the
///         whole task; else the uniform slow-down (default True).
#[pyclass(frozen, module = "bimanual", name = "ArmController")]
pub struct PyArmController {
    inner: Mutex<Box<dyn ArmControl>>,
    settings: ControlSettings,
}

impl PyArmController {
    fn with<T>(&self, f: impl FnOnce(&mut Box<dyn ArmControl>) -> PyResult<T>) -> PyResult<T> {
        let mut guard = self
            .inner
            .try_lock()
            .map_err(|_| error(Kind::Simulation, "the arm controller is busy in another thread"))?;
        f(&mut guard)
    }
}

#[pymethods]
impl PyArmController {
    #[new]
    #[pyo3(signature = (arm, q0, *, level = None, feedback = None, discretization = None, null_space = None,
        velocity_kp_per_s = None, acceleration_kp_per_s2 = None, acceleration_kd_per_s = None, null_gain = None,
        null_damping_per_s = None, null_ramp_s = None, saturate_in_null_space = None),
        text_signature = "(arm, q0, *, level='velocity', feedback='commanded', discretization='midpoint', \
            null_space='joint_centring', velocity_kp_per_s=None, acceleration_kp_per_s2=None, \
            acceleration_kd_per_s=None, null_gain=None, null_damping_per_s=None, null_ramp_s=None, \
            saturate_in_null_space=True)")]
    #[allow(clippy::too_many_arguments)]
    fn new(
        arm: &Bound<'_, PyAny>,
        q0: &Bound<'_, PyAny>,
        level: Option<&Bound<'_, PyAny>>,
        feedback: Option<&Bound<'_, PyAny>>,
        discretization: Option<&Bound<'_, PyAny>>,
        null_space: Option<&Bound<'_, PyAny>>,
        velocity_kp_per_s: Option<&Bound<'_, PyAny>>,
        acceleration_kp_per_s2: Option<&Bound<'_, PyAny>>,
        acceleration_kd_per_s: Option<&Bound<'_, PyAny>>,
        null_gain: Option<&Bound<'_, PyAny>>,
        null_damping_per_s: Option<&Bound<'_, PyAny>>,
        null_ramp_s: Option<&Bound<'_, PyAny>>,
        saturate_in_null_space: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyArmController> {
        let arm = convert::instance::<PyArm>(arm, "arm", "bimanual.Arm")?;
        let chain = &arm.get().chain;
        let q0 = convert::vector(q0, "q0", " rad", chain.dof())?;
        let level = match convert::opt(level, |v| convert::text(v, "level"))? {
            Some(l) => parse_level(&l)?,
            None => Level::Velocity,
        };
        let mut s = ControlSettings::new(level);
        let given = [
            feedback,
            discretization,
            null_space,
            velocity_kp_per_s,
            acceleration_kp_per_s2,
            acceleration_kd_per_s,
            null_gain,
            null_damping_per_s,
            null_ramp_s,
            saturate_in_null_space,
        ];
        for (key, value) in CONTROL_KEYS.iter().zip(given) {
            if let Some(v) = value.filter(|v| !v.is_none()) {
                set_control(&mut s, key, v, key)?;
            }
        }
        let controller = arm_controller(chain, &q0).map_err(|e| kinematics(e, "q0"))?;
        Ok(PyArmController {
            inner: Mutex::new(controller),
            settings: s,
        })
    }

    /// Joints of the arm.
    #[getter]
    fn dof(&self) -> PyResult<usize> {
        self.with(|c| Ok(c.dof()))
    }

    /// ``"position"``, ``"velocity"`` or ``"acceleration"``.
    #[getter]
    fn level(&self) -> &'static str {
        self.settings.level.name()
    }

    /// The current command: ``{"q": (n,), "qd": (n,), "qdd": (n,)}`` (rad, rad/s, rad/s²).
    #[getter]
    fn command<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.with(|c| command_dict(py, &**c))
    }

    /// Restarts from the joint state ``q`` (rad, within the limits) and ``qd`` (rad/s,
    /// default 0); the null-space ramp starts again.
    #[pyo3(signature = (q, qd = None))]
    fn reset(&self, q: &Bound<'_, PyAny>, qd: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        self.with(|c| {
            let n = c.dof();
            let q = convert::vector(q, "q", " rad", n)?;
            let qd = convert::opt(qd, |v| convert::vector(v, "qd", " rad/s", n))?.unwrap_or_else(|| vec![0.0; n]);
            c.reset(&q, &qd).map_err(|e| kinematics(e, "reset"))
        })
    }

    /// One control period of ``dt_s`` seconds toward the hand target ``target_pose`` (4x4, the
    /// arm's base frame, at the tool origin) moving with ``target_twist`` [v; ω] and
    /// ``target_accel`` [a; α] (default 0) at the start of the period; the target is carried
    /// to the middle and end of the period at constant acceleration. ``q``/``qd`` are the
    /// measured joints (used with ``feedback="measured"``; default: the controller's own
    /// command; required with ``feedback="measured"``). Returns the command for the period,
    /// ``{"q", "qd", "qdd"}`` ((n,) arrays; q for the end of the period) with ``pose_error``
    /// ([Δp; Δθ], m and rad, target minus the hand where the feedback closes, at the start of
    /// the period), ``sigma_min``, ``damping``, ``velocity_saturated``, ``position_saturated``
    /// and ``ik_iterations``. An unreachable target is not an error at velocity and
    /// acceleration level (the arm goes as far as its limits let it; ``pose_error`` and the
    /// saturation flags say so); RMPC raises :class:`IkError` when its IK does not converge.
    #[pyo3(signature = (target_pose, q = None, qd = None, *, dt_s, target_twist = None, target_accel = None))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        target_pose: &Bound<'py, PyAny>,
        q: Option<&Bound<'py, PyAny>>,
        qd: Option<&Bound<'py, PyAny>>,
        dt_s: &Bound<'py, PyAny>,
        target_twist: Option<&Bound<'py, PyAny>>,
        target_accel: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let dt = convert::positive(dt_s, "dt_s", " s")?;
        // The bound Controller checks at its control rate, here at the period given (a review:
        // K_p Δt = 2.5 was taken and the error grew every period).
        if let Some(u) = self
            .settings
            .gains
            .unstable_at(self.settings.level, self.settings.discretization, dt)
        {
            let short = bimanual_sim::error::short;
            let remedy = if u.largest_stable > 0.0 {
                // Each bound is K Δt ≤ c: the period that meets it is Δt · largest / K.
                format!(
                    "lower it to at most {} or step with dt_s ≤ {} s",
                    short(u.largest_stable),
                    short(dt * u.largest_stable / u.value)
                )
            } else {
                String::from("it needs acceleration_kd_per_s > 0 at any period")
            };
            return Err(error(
                Kind::Argument,
                format!(
                    "dt_s = {dt} s: the gain {} = {} breaks {} at this period, so the error would grow every \
                     step; {remedy}",
                    u.gain, u.value, u.condition,
                ),
            ));
        }
        let now = motion(target_pose, target_twist, target_accel, "target_")?;
        let targets = HandTargets {
            start: HandTarget::from_motion(&now),
            mid: HandTarget::from_motion(&now.extrapolate(0.5 * dt)),
            end: HandTarget::from_motion(&now.extrapolate(dt)),
        };
        let measured = self.settings.feedback == Feedback::Measured;
        self.with(|c| {
            let n = c.dof();
            let (q, qd) = match (q.filter(|v| !v.is_none()), qd.filter(|v| !v.is_none())) {
                (None, None) if measured => {
                    return Err(error(
                        Kind::Argument,
                        "q: feedback=\"measured\" closes on the measured joints; pass q (and qd)",
                    ));
                }
                (None, None) => {
                    let own = c.command();
                    (own.q.to_vec(), own.qd.to_vec())
                }
                (Some(_), None) if measured && self.settings.level == Level::Acceleration => {
                    return Err(error(
                        Kind::Argument,
                        "qd: the acceleration level with feedback=\"measured\" needs the measured joint rates",
                    ));
                }
                (Some(q), qd) => (
                    convert::vector(q, "q", " rad", n)?,
                    convert::opt(qd, |v| convert::vector(v, "qd", " rad/s", n))?.unwrap_or_else(|| vec![0.0; n]),
                ),
                (None, Some(_)) => return Err(error(Kind::Argument, "qd: give q with it")),
            };
            // The hand where the feedback closes, against the target at the start of the period.
            let fed_back = if measured { q.clone() } else { c.command().q.to_vec() };
            let hand = c.chain().fk(&fed_back).map_err(|e| kinematics(e, "q"))?;
            let pose_error = bimanual_kinematics::pose_error(&targets.start.pose, &hand);
            let info = c
                .step(&self.settings, &targets, &q, &qd, dt)
                .map_err(|e| kinematics(e, "step"))?;
            let d = command_dict(py, &**c)?;
            d.set_item("pose_error", convert::array1(py, pose_error.as_slice()))?;
            d.set_item("sigma_min", info.sigma_min)?;
            d.set_item("damping", info.damping)?;
            d.set_item("velocity_saturated", info.velocity_saturated)?;
            d.set_item("position_saturated", info.position_saturated)?;
            d.set_item("ik_iterations", info.ik_iterations)?;
            Ok(d)
        })
    }

    fn __repr__(&self) -> PyResult<String> {
        self.with(|c| {
            Ok(format!(
                "ArmController(level='{}', dof={}, tool='{}')",
                self.settings.level.name(),
                c.dof(),
                c.chain().tool_frame()
            ))
        })
    }
}
