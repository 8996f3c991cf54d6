//! `bimanual.Robot`: named arms sharing one base frame.

use std::sync::Arc;

use bimanual_kinematics::Robot;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arm::PyArm;
use crate::convert;
use crate::errors::{self, Kind, error};

/// A robot: named arms (serial chains) whose poses share one base frame (``root_frame``).
#[pyclass(frozen, module = "bimanual", name = "Robot")]
pub struct PyRobot {
    pub robot: Arc<Robot>,
}

fn arm_specs(arms: &Bound<'_, PyAny>) -> PyResult<Vec<(String, String, String)>> {
    let arms = arms.cast::<PyDict>().map_err(|_| {
        error(
            Kind::ArgumentType,
            "arms: expected a dict {name: (base_link, tip_link)}",
        )
    })?;
    let mut out = Vec::new();
    for (k, v) in arms.iter() {
        let name = convert::text(&k, "arms: key")?;
        let pair = v.extract::<(Bound<'_, PyAny>, Bound<'_, PyAny>)>().map_err(|_| {
            error(
                Kind::ArgumentType,
                format!("arms[{name:?}]: expected a (base_link, tip_link) pair of str"),
            )
        })?;
        let base = convert::text(&pair.0, &format!("arms[{name:?}][0]"))?;
        let tip = convert::text(&pair.1, &format!("arms[{name:?}][1]"))?;
        out.push((name, base, tip));
    }
    if out.is_empty() {
        return Err(error(
            Kind::Argument,
            "arms: give at least one arm, e.g. {\"left\": (\"torso\", \"left_tool\")}",
        ));
    }
    Ok(out)
}

fn from_text(text: &str, arms: &Bound<'_, PyAny>, source: &str) -> PyResult<PyRobot> {
    let specs = arm_specs(arms)?;
    let refs: Vec<(&str, &str, &str)> = specs
        .iter()
        .map(|(a, b, c)| (a.as_str(), b.as_str(), c.as_str()))
        .collect();
    let robot = Robot::from_urdf_str(text, &refs).map_err(|e| error(Kind::Model, format!("{source}: {e}")))?;
    Ok(PyRobot { robot: Arc::new(robot) })
}

#[pymethods]
impl PyRobot {
    /// The paper's humanoid: arms ``"left"`` and ``"right"``, each from ``torso`` to
    /// ``<side>_tool``, loaded from the bundled URDF.
    #[staticmethod]
    fn humanoid() -> PyResult<PyRobot> {
        Ok(PyRobot {
            robot: Arc::new(bimanual_humanoid::robot().map_err(errors::model)?),
        })
    }

    /// Load arms from a URDF file.
    ///
    /// Args:
    ///     path: URDF file.
    ///     arms: ``{name: (base_link, tip_link)}``; every arm must start at the same base link.
    #[staticmethod]
    #[pyo3(signature = (path, *, arms))]
    fn from_urdf(path: &Bound<'_, PyAny>, arms: &Bound<'_, PyAny>) -> PyResult<PyRobot> {
        let path = convert::path(path, "path")?;
        let text = std::fs::read_to_string(&path)
            .map_err(|e| error(Kind::Model, format!("cannot read URDF file '{}': {e}", path.display())))?;
        from_text(&text, arms, &format!("URDF file '{}'", path.display()))
    }

    /// Load arms from URDF text; see :meth:`from_urdf`.
    #[staticmethod]
    #[pyo3(signature = (text, *, arms))]
    fn from_urdf_string(text: &Bound<'_, PyAny>, arms: &Bound<'_, PyAny>) -> PyResult<PyRobot> {
        let text = convert::text(text, "text")?;
        from_text(&text, arms, "URDF text")
    }

    /// The arm of that name.
    fn arm(&self, name: &Bound<'_, PyAny>) -> PyResult<PyArm> {
        let name = convert::text(name, "name")?;
        let name = name.as_str();
        match self.robot.arm(name) {
            Some(chain) => Ok(PyArm::new(chain.clone(), Some(name.to_string()))),
            None => Err(error(
                Kind::Argument,
                format!(
                    "name: robot has no arm {name:?}; it has {}",
                    self.arm_names().join(", ")
                ),
            )),
        }
    }

    fn __getitem__(&self, name: &Bound<'_, PyAny>) -> PyResult<PyArm> {
        self.arm(name)
    }

    /// Arm names, in the order given.
    #[getter]
    fn arm_names(&self) -> Vec<String> {
        self.robot.arm_names().map(str::to_string).collect()
    }

    /// The robot's name (from the URDF).
    #[getter]
    fn name(&self) -> &str {
        self.robot.name()
    }

    /// The frame all arm poses are expressed in.
    #[getter]
    fn root_frame(&self) -> &str {
        self.robot.root_link()
    }

    /// The URDF text the robot was loaded from (``None`` if it was built otherwise).
    #[getter]
    fn urdf(&self) -> Option<&str> {
        self.robot.urdf()
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot(name={:?}, arms={:?}, root_frame={:?})",
            self.robot.name(),
            self.arm_names(),
            self.robot.root_link()
        )
    }
}
