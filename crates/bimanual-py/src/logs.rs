//! Log recovery for Python: `bimanual.logs.recover` and `bimanual recover` call this, so they
//! work without the optional `mcap` Python package.

use std::path::PathBuf;

use bimanual_sim::SimError;
use bimanual_sim::log::{LOG_EPOCH_NS, recover};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{Kind, error};

/// Recovers an unfinished log (the ``.partial`` file of a killed run) into a complete MCAP at
/// ``output``; returns what was recovered as a dict (times in s of simulation time).
#[pyfunction]
#[pyo3(signature = (partial, output, overwrite = false))]
pub fn recover_log(py: Python<'_>, partial: PathBuf, output: PathBuf, overwrite: bool) -> PyResult<Py<PyDict>> {
    let report = py
        .detach(|| recover(&partial, &output, overwrite))
        .map_err(|e| match e {
            SimError::LogExists(_) => error(Kind::LogExists, e.to_string()),
            other => error(Kind::Log, other.to_string()),
        })?;
    let seconds = |ns: u64| ns.saturating_sub(LOG_EPOCH_NS) as f64 * 1e-9;
    let d = PyDict::new(py);
    d.set_item("output", report.output.display().to_string())?;
    d.set_item("messages", report.messages)?;
    d.set_item("chunks", report.chunks)?;
    d.set_item("start_s", seconds(report.first_ns))?;
    d.set_item("end_s", seconds(report.last_ns))?;
    d.set_item("dropped_bytes", report.dropped_bytes)?;
    d.set_item("bad_chunks", report.bad_chunks)?;
    d.set_item("was_complete", report.was_complete)?;
    Ok(d.unbind())
}
