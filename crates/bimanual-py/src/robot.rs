//! `bimanual.Robot`: named arms sharing one base frame.

use std::sync::Arc;

use bimanual_kinematics::Robot;
use pyo3::prelude::*;

use crate::arm::PyArm;
use crate::convert;
use crate::errors::{self, Kind, error};

/// A robot: named arms (serial chains) whose poses share one base frame (``root_frame``).
#[pyclass(frozen, module = "bimanual", name = "Robot")]
pub struct PyRobot {
    pub robot: Arc<Robot>,
}

fn arm_specs(arms: &Bound<'_, PyAny>) -> PyResult<Vec<(String, String, String)>> {
    let arms = convert::mapping(arms)?.ok_or_else(|| {
        error(
            Kind::ArgumentType,
            "arms: expected a dict {name: (base_link, tip_link)}",
        )
    })?;
    let mut out = Vec::new();
    for (k, v) in arms {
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

/// `{name: value}` as `(name, f64)` pairs, each value read by `read`.
fn named<T>(
    obj: Option<&Bound<'_, PyAny>>,
    what: &str,
    expect: &str,
    read: impl Fn(&Bound<'_, PyAny>, &str) -> PyResult<T>,
) -> PyResult<Vec<(String, T)>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Vec::new());
    };
    let dict =
        convert::mapping(obj)?.ok_or_else(|| error(Kind::ArgumentType, format!("{what}: expected a dict {expect}")))?;
    dict.into_iter()
        .map(|(k, v)| {
            let name = convert::text(&k, &format!("{what}: key"))?;
            let value = read(&v, &format!("{what}[{name:?}]"))?;
            Ok((name, value))
        })
        .collect()
}

/// A `UserWarning` for each change loading made to the model (joints locked because they ride
/// on an arm without being on its chain).
pub fn warn_notes(py: Python<'_>, robot: &Robot) -> PyResult<()> {
    for note in robot.notes() {
        let text = std::ffi::CString::new(format!("{}: {note}", robot.name()).replace('\0', " "))?;
        PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyUserWarning>(), &text, 2)?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn from_text(
    text: &str,
    arms: &Bound<'_, PyAny>,
    source: &str,
    tip_from_tool: Option<&Bound<'_, PyAny>>,
    locked: Option<&Bound<'_, PyAny>>,
    limits: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyRobot> {
    let mut offsets = named(tip_from_tool, "tip_from_tool", "{arm: 4x4 pose}", |v, n| {
        convert::pose(v, n)
    })?;
    let specs = arm_specs(arms)?
        .into_iter()
        .map(|(name, base_link, tip_link)| {
            let at = offsets.iter().position(|(arm, _)| *arm == name);
            bimanual_kinematics::robot::ArmSpec {
                tip_from_tool: at.map(|k| offsets.swap_remove(k).1),
                name,
                base_link,
                tip_link,
            }
        })
        .collect::<Vec<_>>();
    if let Some((arm, _)) = offsets.first() {
        return Err(error(
            Kind::Argument,
            format!("tip_from_tool: the robot has no arm {arm:?}"),
        ));
    }
    let overrides = bimanual_kinematics::urdf::Overrides {
        locked: named(locked, "locked", "{joint: angle (rad)}", |v, n| {
            convert::finite(v, n, " rad")
        })?,
        limits: named(limits, "limits", "{joint: (lower, upper) in rad}", |v, n| {
            let pair = convert::vector(v, n, " rad", 2)?;
            Ok((pair[0], pair[1]))
        })?
        .into_iter()
        .map(|(j, (lo, hi))| (j, lo, hi))
        .collect(),
    };
    let robot =
        Robot::from_urdf_with(text, &specs, &overrides).map_err(|e| error(Kind::Model, format!("{source}: {e}")))?;
    warn_notes(arms.py(), &robot)?;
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
    ///     tip_from_tool: ``{arm: 4x4}`` a tool frame on the tip link (m; e.g. a fingertip
    ///         beyond the flange); that arm's tool frame is then named ``<arm>_tool``.
    ///     locked: ``{joint: angle}`` (rad; m for prismatic joints): joints held at an angle,
    ///         which become fixed joints everywhere (chains, mass properties, physics), e.g. a
    ///         torso both arms start from.
    ///     limits: ``{joint: (lower, upper)}`` (rad) replacing the URDF's joint limits.
    #[staticmethod]
    #[pyo3(signature = (path, *, arms, tip_from_tool = None, locked = None, limits = None))]
    fn from_urdf(
        path: &Bound<'_, PyAny>,
        arms: &Bound<'_, PyAny>,
        tip_from_tool: Option<&Bound<'_, PyAny>>,
        locked: Option<&Bound<'_, PyAny>>,
        limits: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyRobot> {
        let path = convert::path(path, "path")?;
        let text = std::fs::read_to_string(&path).map_err(|e| {
            // URDF text passed as a path: say where text goes (a review: the whole text was
            // shown as a file name).
            let shown = path.display().to_string();
            if shown.trim_start().starts_with('<') {
                error(
                    Kind::Model,
                    "path: this is URDF text, not a file path; pass it to Robot.from_urdf_string",
                )
            } else {
                error(Kind::Model, format!("cannot read URDF file '{shown}': {e}"))
            }
        })?;
        from_text(
            &text,
            arms,
            &format!("URDF file '{}'", path.display()),
            tip_from_tool,
            locked,
            limits,
        )
    }

    /// Load arms from URDF text; see :meth:`from_urdf`.
    #[staticmethod]
    #[pyo3(signature = (text, *, arms, tip_from_tool = None, locked = None, limits = None))]
    fn from_urdf_string(
        text: &Bound<'_, PyAny>,
        arms: &Bound<'_, PyAny>,
        tip_from_tool: Option<&Bound<'_, PyAny>>,
        locked: Option<&Bound<'_, PyAny>>,
        limits: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyRobot> {
        let text = convert::text(text, "text")?;
        from_text(&text, arms, "URDF text", tip_from_tool, locked, limits)
    }

    /// What loading changed in the model (joints locked because they move with an arm but are
    /// on no arm's chain); each was also issued as a ``UserWarning``.
    #[getter]
    fn notes(&self) -> Vec<String> {
        self.robot.notes().to_vec()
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
