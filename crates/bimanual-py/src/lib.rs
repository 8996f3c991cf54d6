//! `bimanual._core`: thin PyO3 bindings over the Rust crates. No algorithm lives here.

use pyo3::prelude::*;

mod arm;
mod convert;
mod errors;
mod robot;

/// Text of a bundled asset (URDF, scenario, layout) by its path under `assets/`.
#[pyfunction]
fn asset_text(name: &str) -> PyResult<&'static str> {
    match name {
        "robots/humanoid.urdf" => Ok(bimanual_kinematics::humanoid::URDF),
        other => Err(errors::error(
            errors::Kind::Argument,
            format!("name: no bundled asset {other:?}; see bimanual.assets.names()"),
        )),
    }
}

/// Names of the bundled assets.
#[pyfunction]
fn asset_names() -> Vec<&'static str> {
    vec!["robots/humanoid.urdf"]
}

#[pymodule(gil_used = false)]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<arm::PyArm>()?;
    m.add_class::<arm::PyIkResult>()?;
    m.add_class::<robot::PyRobot>()?;
    m.add_function(wrap_pyfunction!(asset_text, m)?)?;
    m.add_function(wrap_pyfunction!(asset_names, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
