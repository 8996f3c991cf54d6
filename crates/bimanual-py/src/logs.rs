//! Log recovery for Python: `bimanual.logs.recover` and `bimanual recover` call this, so they
//! work without the optional `mcap` Python package.

use bimanual_sim::log::{LOG_EPOCH_NS, recover};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors::sim_error;

/// Recovers an unfinished log (the ``.partial`` file of a killed run) into a complete MCAP at
/// ``output``; returns what was recovered as a dict (times in s of simulation time).
#[pyfunction]
#[pyo3(signature = (partial, output, overwrite = None), text_signature = "(partial, output, overwrite=False)")]
pub fn recover_log(
    py: Python<'_>,
    partial: &Bound<'_, PyAny>,
    output: &Bound<'_, PyAny>,
    overwrite: Option<&Bound<'_, PyAny>>,
) -> PyResult<Py<PyDict>> {
    let partial = convert::path(partial, "partial")?;
    let output = convert::path(output, "output")?;
    let overwrite = convert::opt(overwrite, |v| convert::flag(v, "overwrite"))?.unwrap_or(false);
    let report = py.detach(|| recover(&partial, &output, overwrite)).map_err(sim_error)?;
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
