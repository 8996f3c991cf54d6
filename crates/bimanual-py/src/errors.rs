//! Mapping of core errors to the Python exception classes of `bimanual._errors`: every Rust
//! error type has its one conversion here (`From<...> for PyErr` is not possible for foreign
//! types, so these are functions).
//!
//! The classes are defined in Python (they need multiple inheritance, e.g. `ShapeError` is both
//! a `BimanualError` and a `ValueError`) and looked up once.

use bimanual_kinematics::{KinematicsError, ModelError};
use bimanual_sim::SimError;
use pyo3::IntoPyObjectExt;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyType;

/// The exception classes Rust raises.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    Model,
    Argument,
    Shape,
    NonFinite,
    Limit,
    ArgumentType,
    Ik,
    Scenario,
    Simulation,
    Log,
    LogExists,
    OutOfMemory,
}

impl Kind {
    fn class_name(self) -> &'static str {
        match self {
            Kind::Model => "ModelError",
            Kind::Argument => "ArgumentError",
            Kind::Shape => "ShapeError",
            Kind::NonFinite => "NonFiniteError",
            Kind::Limit => "LimitError",
            Kind::ArgumentType => "ArgumentTypeError",
            Kind::Ik => "IkError",
            Kind::Scenario => "ScenarioError",
            Kind::Simulation => "SimulationError",
            Kind::Log => "LogError",
            Kind::LogExists => "LogExistsError",
            Kind::OutOfMemory => "OutOfMemoryError",
        }
    }

    fn cell(self) -> &'static PyOnceLock<Py<PyType>> {
        static CELLS: [PyOnceLock<Py<PyType>>; 12] = [const { PyOnceLock::new() }; 12];
        &CELLS[self as usize]
    }
}

/// An exception instance of `kind` with `message` and extra attributes.
pub fn error_with(py: Python<'_>, kind: Kind, message: String, attrs: &[(&str, Py<PyAny>)]) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let cls = kind.cell().import(py, "bimanual._errors", kind.class_name())?;
        let exc = cls.call1((message.clone(),))?;
        for (name, value) in attrs {
            exc.setattr(*name, value)?;
        }
        Ok(PyErr::from_value(exc))
    };
    // If the Python package is broken, still raise something that carries the message.
    build().unwrap_or_else(|e| {
        pyo3::exceptions::PyRuntimeError::new_err(format!("{message} (and bimanual._errors failed: {e})"))
    })
}

pub fn error(kind: Kind, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| error_with(py, kind, message, &[]))
}

fn obj<'py, T: IntoPyObjectExt<'py>>(py: Python<'py>, v: T) -> Py<PyAny> {
    v.into_py_any(py).unwrap_or_else(|_| py.None())
}

/// Converts a kinematics error; `context` (e.g. "arm 'left'") prefixes the message when given.
pub fn kinematics(e: KinematicsError, context: &str) -> PyErr {
    Python::attach(|py| {
        let text = e.to_string();
        // Some errors name their argument already ("q0: joint … outside its limits").
        let msg = if context.is_empty() || text.starts_with(&format!("{context}: ")) {
            text
        } else {
            format!("{context}: {text}")
        };
        match &e {
            KinematicsError::WrongLength { .. } => error_with(py, Kind::Shape, msg, &[]),
            KinematicsError::NonFinite { .. } => error_with(py, Kind::NonFinite, msg, &[]),
            KinematicsError::OutsideLimits {
                joint,
                value,
                lower,
                upper,
                ..
            } => error_with(
                py,
                Kind::Limit,
                msg,
                &[
                    ("joint", obj(py, joint.as_str())),
                    ("value_rad", obj(py, *value)),
                    ("lower_rad", obj(py, *lower)),
                    ("upper_rad", obj(py, *upper)),
                ],
            ),
            KinematicsError::IkNotConverged {
                iterations,
                residual_m,
                residual_rad,
                ..
            } => error_with(
                py,
                Kind::Ik,
                msg,
                &[
                    ("residual_m", obj(py, *residual_m)),
                    ("residual_rad", obj(py, *residual_rad)),
                    ("iterations", obj(py, *iterations)),
                ],
            ),
            KinematicsError::InvalidArgument { .. } | KinematicsError::CommandNotFinite { .. } => {
                error_with(py, Kind::Argument, msg, &[])
            }
            KinematicsError::UnsupportedJointCount { .. } => error_with(py, Kind::Model, msg, &[]),
        }
    })
}

pub fn model(e: ModelError) -> PyErr {
    error(Kind::Model, e.to_string())
}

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
            SimError::Infeasible(_) => error_with(py, Kind::Simulation, msg, &[("time_s", py.None())]),
            SimError::Diverged { time_s, arm, .. } => {
                let t = time_s.into_py_any(py).unwrap_or_else(|_| py.None());
                let a = arm.into_py_any(py).unwrap_or_else(|_| py.None());
                error_with(py, Kind::Simulation, msg, &[("time_s", t), ("arm", a)])
            }
            SimError::Unhealthy {
                time_s,
                arm,
                quantity,
                value,
                threshold,
                ..
            } => {
                let o = |v: Option<Py<PyAny>>| v.unwrap_or_else(|| py.None());
                error_with(
                    py,
                    Kind::Simulation,
                    msg,
                    &[
                        ("time_s", o(time_s.into_py_any(py).ok())),
                        ("arm", o(arm.clone().into_py_any(py).ok())),
                        ("quantity", o(quantity.into_py_any(py).ok())),
                        ("value", o(value.into_py_any(py).ok())),
                        ("threshold", o(threshold.into_py_any(py).ok())),
                    ],
                )
            }
            SimError::OutOfMemory(_) => error(Kind::OutOfMemory, msg),
            SimError::Model(_) => error(Kind::Model, msg),
            SimError::Kinematics(k) => kinematics(k.clone(), ""),
            SimError::Setup(_) => error(Kind::Argument, msg),
            SimError::Log(_) => error(Kind::Log, msg),
            SimError::Ended(_) => error_with(py, Kind::Simulation, msg, &[("time_s", py.None())]),
            SimError::LogExists(path) => {
                let p = path.clone().into_py_any(py).unwrap_or_else(|_| py.None());
                error_with(py, Kind::LogExists, msg, &[("path", p)])
            }
        }
    })
}
