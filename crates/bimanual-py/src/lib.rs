//! `bimanual._core`: thin PyO3 bindings over the Rust crates. No algorithm lives here.

use pyo3::prelude::*;

mod arm;
mod arm_controller;
mod controller;
mod convert;
mod errors;
mod grasp;
mod logs;
mod loop_log;
mod robot;
mod sim;
mod trajectory;

/// The Foxglove layouts shipped with the package, for Rapier and for kinematic-engine logs (this
/// crate's copies of `assets/foxglove/bimanual-layout*.json`, kept byte-identical by a test).
const FOXGLOVE_LAYOUT: &str = include_str!("../assets/bimanual-layout.json");
const FOXGLOVE_LAYOUT_KINEMATIC: &str = include_str!("../assets/bimanual-layout-kinematic.json");

/// Text of a bundled asset (URDF, scenario, layout) by its path under `assets/`.
#[pyfunction]
fn asset_text(name: &str) -> PyResult<&'static str> {
    match name {
        "robots/humanoid.urdf" => Ok(bimanual_humanoid::URDF),
        "foxglove/bimanual-layout.json" => Ok(FOXGLOVE_LAYOUT),
        "foxglove/bimanual-layout-kinematic.json" => Ok(FOXGLOVE_LAYOUT_KINEMATIC),
        other if other.starts_with("scenarios/") => bimanual_sim::scenario::BUILT_IN
            .iter()
            .find(|(n, _)| other == format!("scenarios/{n}.toml"))
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                errors::error(
                    errors::Kind::Argument,
                    format!("name: no bundled asset {other:?}; see bimanual.assets.names()"),
                )
            }),
        other => Err(errors::error(
            errors::Kind::Argument,
            format!("name: no bundled asset {other:?}; see bimanual.assets.names()"),
        )),
    }
}

/// Names of the bundled assets.
#[pyfunction]
fn asset_names() -> Vec<String> {
    let mut names = vec![
        "robots/humanoid.urdf".to_string(),
        "foxglove/bimanual-layout.json".to_string(),
        "foxglove/bimanual-layout-kinematic.json".to_string(),
    ];
    names.extend(
        bimanual_sim::scenario::BUILT_IN
            .iter()
            .map(|(n, _)| format!("scenarios/{n}.toml")),
    );
    names
}

#[pymodule(gil_used = false)]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<arm::PyArm>()?;
    m.add_class::<arm::PyIkResult>()?;
    m.add_class::<robot::PyRobot>()?;
    m.add_class::<sim::PyScenario>()?;
    m.add_class::<sim::PySimulation>()?;
    m.add_class::<controller::PyController>()?;
    m.add_class::<controller::PyCommand>()?;
    m.add_class::<arm_controller::PyArmController>()?;
    m.add_class::<grasp::PyGrasp>()?;
    m.add_class::<loop_log::PyControllerLog>()?;
    m.add_class::<trajectory::PyPayloadTrajectory>()?;
    m.add_function(wrap_pyfunction!(grasp::payload_wrench, m)?)?;
    m.add_function(wrap_pyfunction!(asset_text, m)?)?;
    m.add_function(wrap_pyfunction!(asset_names, m)?)?;
    m.add_function(wrap_pyfunction!(logs::recover_log, m)?)?;
    m.add_function(wrap_pyfunction!(logs::read_log, m)?)?;
    m.add_function(wrap_pyfunction!(logs::check_log, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The IK defaults from their one source, for the test that the signatures show them.
    let ik = bimanual_kinematics::IkOptions::default();
    let defaults = pyo3::types::PyDict::new(m.py());
    defaults.set_item("tol", ik.tol_position_m)?;
    defaults.set_item("max_iters", ik.max_iterations)?;
    defaults.set_item("restarts", ik.restarts)?;
    defaults.set_item("seed", ik.seed)?;
    m.add("IK_DEFAULTS", defaults)?;
    Ok(())
}
