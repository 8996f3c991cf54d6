//! Log recovery for Python: `bimanual.logs.recover` and `bimanual recover` call this, so they
//! work without the optional `mcap` Python package.

use bimanual_sim::log::{LiveOptions, LogCompression, LogOptions, LogRates, RATE_GROUPS, recover};
use numpy::PyArrayMethods;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors::{Kind, error, sim_error};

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
    let seconds = bimanual_sim::log::read::seconds;
    let d = PyDict::new(py);
    d.set_item("output", report.output.display().to_string())?;
    d.set_item("messages", report.messages)?;
    d.set_item("chunks", report.chunks)?;
    d.set_item("start_s", seconds(report.first_ns))?;
    d.set_item("end_s", seconds(report.last_ns))?;
    d.set_item("dropped_bytes", report.dropped_bytes)?;
    d.set_item("bad_chunks", report.bad_chunks)?;
    d.set_item("was_complete", report.was_complete)?;
    d.set_item("damaged_outside_chunks", report.damaged_outside_chunks)?;
    Ok(d.unbind())
}

/// How the caller names the log's arguments, for the messages: `run()` and the CLI, or
/// `Controller.open_log`.
pub struct LogArgNames {
    pub path: &'static str,
    pub overwrite_compression: &'static str,
    pub rates: &'static str,
    pub tf_rate: &'static str,
    pub live: &'static str,
    pub live_options: &'static str,
}

/// `run()`'s keywords, with the CLI's flags.
pub const RUN_ARGS: LogArgNames = LogArgNames {
    path: "a log path (log=, --log)",
    overwrite_compression: "overwrite and a log_compression other than zstd (--overwrite, --log-compression)",
    rates: "log rates (log_rate_hz, log_tf_rate_hz; --log-rate, --tf-rate)",
    tf_rate: "log_tf_rate_hz",
    live: "live=True (--live)",
    live_options: "live_host, live_port and realtime (--live-host, --live-port, --realtime)",
};

/// `Controller.open_log`'s keywords.
pub const OPEN_LOG_ARGS: LogArgNames = LogArgNames {
    path: "a path",
    overwrite_compression: "overwrite and a compression other than zstd",
    rates: "log rates (log_rate_hz, tf_rate_hz)",
    tf_rate: "tf_rate_hz",
    live: "live=True",
    live_options: "live_host and live_port",
};

/// The log (file and/or live view) a run or a loop asked for, or None. `rates` is a mapping of
/// group name ("joints", "wrenches", "payload", "tf") to Hz, or None for every control step;
/// `tf_rate_hz` is the older spelling of its "tf" entry.
#[allow(clippy::too_many_arguments)]
pub fn log_options(
    names: &LogArgNames,
    path: Option<std::path::PathBuf>,
    overwrite: bool,
    tf_rate_hz: Option<f64>,
    rates: Option<&Bound<'_, PyAny>>,
    live: bool,
    live_host: Option<String>,
    live_port: Option<u16>,
    realtime: bool,
    compression: LogCompression,
) -> PyResult<Option<LogOptions>> {
    let mut r = LogRates::default();
    let mut tf_in_rates = false;
    if let Some(tf) = tf_rate_hz {
        r.set("tf", Some(tf)).map_err(|e| error(Kind::Argument, e))?;
    }
    if let Some(rates) = rates {
        let dict = convert::mapping(rates)?.ok_or_else(|| {
            error(
                Kind::ArgumentType,
                format!(
                    "log_rate_hz: expected a dict of group to Hz (groups: {}), got {}",
                    RATE_GROUPS.join(", "),
                    crate::convert::type_name(rates)
                ),
            )
        })?;
        for (k, v) in dict {
            let name = convert::text(&k, "log_rate_hz key")?;
            tf_in_rates |= name == "tf";
            let hz = if v.is_none() {
                None
            } else {
                Some(convert::positive(&v, &format!("log_rate_hz[{name:?}]"), " Hz")?)
            };
            r.set(&name, hz)
                .map_err(|e| error(Kind::Argument, format!("log_rate_hz: {e}")))?;
        }
    }
    if tf_rate_hz.is_some() && tf_in_rates {
        return Err(error(
            Kind::Argument,
            format!(
                "the /tf rate is given twice ({} and log_rate_hz[\"tf\"]): give one",
                names.tf_rate
            ),
        ));
    }
    if path.is_none() && !live && (tf_rate_hz.is_some() || rates.is_some()) {
        return Err(error(
            Kind::Argument,
            format!(
                "{} apply to a log file or the live view: give {}, or pass {} as well",
                names.rates, names.path, names.live
            ),
        ));
    }
    if path.is_none() && (overwrite || compression != LogCompression::default()) {
        return Err(error(
            Kind::Argument,
            format!(
                "{} apply to a log file: give {} as well",
                names.overwrite_compression, names.path
            ),
        ));
    }
    if !live && (live_host.is_some() || live_port.is_some() || realtime) {
        return Err(error(
            Kind::Argument,
            format!(
                "{} apply to the live view: pass {} as well",
                names.live_options, names.live
            ),
        ));
    }
    if let Some(host) = &live_host {
        bimanual_sim::log::check_live_host(host).map_err(|why| error(Kind::Argument, format!("live_host: {why}")))?;
        if live && !bimanual_sim::log::is_loopback_host(host) {
            Python::attach(|py| {
                let text = std::ffi::CString::new(format!(
                    "live_host {host:?}: the live view is served to anyone who can reach this machine on that \
                     address (Foxglove's WebSocket protocol has no authentication)"
                ))
                .unwrap_or_default();
                PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyUserWarning>(), &text, 2)
            })?;
        }
    }
    let live = live.then(|| {
        let d = LiveOptions::default();
        LiveOptions {
            host: live_host.unwrap_or(d.host),
            port: live_port.unwrap_or(d.port),
            realtime,
        }
    });
    if path.is_none() && live.is_none() {
        return Ok(None);
    }
    Ok(Some(LogOptions {
        path,
        overwrite,
        rates: r,
        compression,
        live,
    }))
}

/// The log file's chunk compression from argument `name` (omitted: the default, zstd; None
/// refused).
pub fn compression(v: &CompressionArg<'_>, name: &str) -> PyResult<LogCompression> {
    match v {
        CompressionArg::Omitted => Ok(LogCompression::default()),
        CompressionArg::Given(v) if v.is_none() => Err(error(
            Kind::Argument,
            format!(
                "{name}=None: give \"zstd\" (the default), \"lz4\" or \"none\" for no compression (None could \
                 mean either, so it is not taken)"
            ),
        )),
        CompressionArg::Given(v) => convert::text(v, name)?
            .parse()
            .map_err(|why| error(Kind::Argument, format!("{name}: {why}"))),
    }
}

/// A compression argument, omitted or given. Unlike the other options, whose None means their
/// default, None is refused here: pandas and h5py read `compression=None` as no compression,
/// where the default is zstd.
pub enum CompressionArg<'py> {
    Omitted,
    Given(Bound<'py, PyAny>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for CompressionArg<'py> {
    type Error = std::convert::Infallible;
    fn extract(obj: pyo3::Borrowed<'a, 'py, PyAny>) -> Result<Self, Self::Error> {
        Ok(CompressionArg::Given(obj.to_owned()))
    }
}

/// Checks a finished log's data and summary CRCs (a LogError if they do not match).
#[pyfunction]
pub fn check_log(py: Python<'_>, path: &Bound<'_, PyAny>) -> PyResult<()> {
    let path = convert::path(path, "path")?;
    py.detach(|| bimanual_sim::log::read::check_file(&path))
        .map_err(sim_error)
}

/// Reads a bimanual log into a dict of NumPy arrays (see `bimanual.logs.read_log`); `topics`
/// limits what is decoded. A JSON log of an older release comes back with only
/// ``legacy_json=True`` and the metadata, for the JSON reader.
#[pyfunction]
#[pyo3(signature = (path, topics = None))]
pub fn read_log<'py>(
    py: Python<'py>,
    path: &Bound<'py, PyAny>,
    topics: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyDict>> {
    let path = convert::path(path, "path")?;
    let wanted: Option<Vec<&str>> = topics.as_ref().map(|t| t.iter().map(String::as_str).collect());
    let log = py
        .detach(|| bimanual_sim::log::read::read_log(&path, wanted.as_deref()))
        .map_err(sim_error)?;
    let d = PyDict::new(py);
    d.set_item("metadata", log.metadata.into_pyobject(py)?)?;
    let topics: Vec<_> = log
        .topics
        .iter()
        .map(|t| {
            (
                t.topic.clone(),
                t.schema.clone(),
                t.schema_encoding.clone(),
                t.message_encoding.clone(),
                t.count,
            )
        })
        .collect();
    d.set_item("topics", topics)?;
    d.set_item("legacy_json", log.legacy_json)?;
    d.set_item("urdf", log.urdf)?;
    d.set_item("joint_names", log.joint_names)?;
    let series = |s: bimanual_sim::log::read::Series| -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let rows = s.time_s.len();
        let t = numpy::PyArray1::from_vec(py, s.time_s).into_any();
        let v = numpy::PyArray1::from_vec(py, s.values)
            .reshape([rows, s.width])?
            .into_any();
        Ok((t, v))
    };
    for (name, s) in [
        ("position", log.position),
        ("velocity", log.velocity),
        ("effort", log.effort),
        ("payload_desired", log.payload_desired),
        ("payload_actual", log.payload_actual),
        ("tracking_error", log.tracking_error),
        ("internal", log.internal),
        ("tf", log.tf),
    ] {
        d.set_item(name, series(s)?)?;
    }
    let wrench = PyDict::new(py);
    for (arm, s) in log.wrench {
        wrench.set_item(arm, series(s)?)?;
    }
    d.set_item("wrench", wrench)?;
    Ok(d)
}
