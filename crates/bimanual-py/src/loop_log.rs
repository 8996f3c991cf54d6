//! `bimanual.ControllerLog`: the MCAP log of a run written from the user's own loop, the same
//! file `bimanual.run(log=...)` writes (joints, desired and actual payload, `/tf`, the robot
//! description), opened by `Controller.open_log`.

use std::collections::BTreeMap;
use std::sync::Mutex;

use bimanual_kinematics::trajectory::PayloadTrajectory;
use bimanual_kinematics::{Chain, Pose};
use bimanual_sim::log::{JointValues, LogSample, RunLog};
use pyo3::prelude::*;

use crate::convert;
use crate::errors::{Kind, error, sim_error};

/// An MCAP log written from your own loop: call :meth:`write` once per control period with the
/// measured joints (and, if you measure it, the payload pose), then :meth:`close`; or use it as
/// a context manager, which closes it — with status ``"interrupted"`` when the block raised
/// (Ctrl-C included). The file is written to a temporary name and moved into place at the
/// end, never over an existing file unless ``overwrite=True``; an unclosed log is still
/// closed readable when the object goes away. Opens in Foxglove like a run's log;
/// :func:`bimanual.logs.read_log` reads it.
#[pyclass(module = "bimanual", name = "ControllerLog")]
pub struct PyControllerLog {
    /// The open log with its sample count and last time; None once closed.
    log: Mutex<Option<Open>>,
    /// The file (None: live view only) and the live view's port.
    path: Option<std::path::PathBuf>,
    live_port: Option<u16>,
    /// The controller whose loop this logs: its grasp and its target at each write.
    controller: Py<crate::controller::PyController>,
    chains: [Chain; 2],
    trajectory: PayloadTrajectory,
    dofs: [usize; 2],
    arm_names: [String; 2],
}

struct Open {
    log: RunLog,
    samples: usize,
    last_t: Option<f64>,
}

impl PyControllerLog {
    pub fn new(
        log: RunLog,
        controller: Py<crate::controller::PyController>,
        chains: [Chain; 2],
        trajectory: PayloadTrajectory,
        arm_names: [String; 2],
    ) -> PyControllerLog {
        PyControllerLog {
            path: log.path().map(|p| p.to_path_buf()),
            live_port: log.live_port(),
            dofs: [chains[0].dof(), chains[1].dof()],
            log: Mutex::new(Some(Open {
                log,
                samples: 0,
                last_t: None,
            })),
            controller,
            chains,
            trajectory,
            arm_names,
        }
    }

    fn finish(&self, status: &str) -> PyResult<Option<String>> {
        let open = self
            .log
            .try_lock()
            .map_err(|_| error(Kind::Log, "the log is busy in another thread"))?
            .take()
            .ok_or_else(|| error(Kind::Log, "the log is already closed"))?;
        let mut m = BTreeMap::new();
        m.insert("status".to_string(), status.to_string());
        m.insert("samples".to_string(), open.samples.to_string());
        m.insert("end_time_s".to_string(), format!("{}", open.last_t.unwrap_or(0.0)));
        open.log
            .finish(m)
            .map(|p| p.map(|p| p.display().to_string()))
            .map_err(sim_error)
    }
}

#[pymethods]
impl PyControllerLog {
    /// Where the log file will be once closed (None for a live view only).
    #[getter]
    fn path(&self) -> Option<String> {
        self.path.as_ref().map(|p| p.display().to_string())
    }

    /// The TCP port of the live view (None without one).
    #[getter]
    fn live_port(&self) -> Option<u16> {
        self.live_port
    }

    /// One sample at ``t_s`` (s, increasing): the measured joints ``q`` (rad) and ``qd`` (rad/s;
    /// without it the sample logs no velocities, which ``read_log`` gives as NaN), ``{arm: (n,)}``
    /// or (2, n), and the payload pose you measured
    /// (``payload_pose``, 4x4, root frame; default: where the hands at ``q`` hold it, through
    /// the controller's grasp now). The desired payload pose is ``payload_desired`` (4x4, root
    /// frame) if given, else the target of the controller's step at ``t_s`` (a streamed one
    /// too), else the scenario's motion at ``t_s``; in a streamed session a write at a time the
    /// controller did not step at needs ``payload_desired``.
    #[pyo3(signature = (t_s, q, qd = None, *, payload_pose = None, payload_desired = None))]
    fn write(
        &self,
        py: Python<'_>,
        t_s: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        qd: Option<&Bound<'_, PyAny>>,
        payload_pose: Option<&Bound<'_, PyAny>>,
        payload_desired: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let t = convert::finite(t_s, "t_s", " s")?;
        let q = crate::controller::per_arm(q, "q", &self.arm_names, self.dofs)?;
        // Without qd the log holds no velocities (read back as NaN), not a made-up zero.
        let qd = convert::opt(qd, |v| crate::controller::per_arm(v, "qd", &self.arm_names, self.dofs))?;
        let given_desired = convert::opt(payload_desired, |v| convert::pose(v, "payload_desired"))?;
        let (grasp, target) = self
            .controller
            .bind(py)
            .borrow()
            .with(|c| Ok((*c.grasp(), c.target().copied())))?;
        let desired = match (given_desired, target) {
            (Some(p), _) => p,
            (None, Some(target)) if target.t_s == t => target.pose,
            (None, Some(target)) if target.streamed => {
                return Err(error(
                    Kind::Argument,
                    format!(
                        "payload_desired: the controller follows a streamed target and did not step at t_s = {t} s \
                         (its last target is from {} s): give the target you stream",
                        target.t_s
                    ),
                ));
            }
            (None, _) => self.trajectory.sample(t).pose,
        };
        let actual: Pose = match convert::opt(payload_pose, |v| convert::pose(v, "payload_pose"))? {
            Some(p) => p,
            None => {
                let hand = |i: usize| {
                    self.chains[i]
                        .fk(&q[i])
                        .map_err(|e| crate::errors::kinematics(e, &format!("q[{:?}]", self.arm_names[i])))
                };
                grasp.payload_pose(&[hand(0)?, hand(1)?])
            }
        };
        let mut guard = self
            .log
            .try_lock()
            .map_err(|_| error(Kind::Log, "the log is busy in another thread"))?;
        let open = guard.as_mut().ok_or_else(|| error(Kind::Log, "the log is closed"))?;
        // A refused write changes nothing: neither the count nor the last time (a review: one
        // time out of range made every later write "go backwards" and the file's end time wrong).
        if let Some(last) = open.last_t
            && t <= last
        {
            return Err(error(
                Kind::Argument,
                format!("t_s: log samples must go forward in time, got {t:?} s after {last:?} s"),
            ));
        }
        open.log.check_time(t).map_err(sim_error)?;
        // Every sample your loop writes counts, so that a stopped log says how many it lacks.
        open.samples += 1;
        open.last_t = Some(t);
        // Your loop hears of a sample the log cannot hold when it writes it, not at close.
        if let Some(why) = open.log.stopped() {
            return Err(error(Kind::Log, format!("the log stopped earlier: {why}")));
        }
        open.log
            .push(LogSample {
                t,
                q: [JointValues::new(&q[0]), JointValues::new(&q[1])],
                qd: qd.map(|qd| [JointValues::new(&qd[0]), JointValues::new(&qd[1])]),
                joint_torque_nm: None,
                desired,
                actual,
                euler_error_deg: bimanual_sim::summary::euler_errors_deg(&desired, &actual),
                wrench_sensor: None,
                wrench_torso: None,
                internal: None,
            })
            .map_err(sim_error)?;
        if let Some(why) = open.log.stopped() {
            return Err(error(Kind::Log, format!("{why}; close() keeps what the log holds")));
        }
        // A writer that stopped (a full disk) is said at the write that finds it, and at every
        // one after (a review: 19,400 writes after ENOSPC returned None, only close raised).
        if let Some(why) = open.log.writer_failed() {
            return Err(error(
                Kind::Log,
                format!("{why}; the samples from here on are not logged"),
            ));
        }
        if self.live_port.is_some() {
            // Your loop paces itself: a live view shows each period as it is written.
            open.log.flush();
        }
        Ok(())
    }

    /// Finishes the file with ``status`` and moves it into place, and stops the live view;
    /// returns the file's path (None for a live view only).
    #[pyo3(signature = (status = None), text_signature = "(self, status='complete')")]
    fn close(&self, status: Option<&Bound<'_, PyAny>>) -> PyResult<Option<String>> {
        let status = convert::opt(status, |v| convert::text(v, "status"))?;
        // Readers show the status as one line of text (`bimanual info`, Foxglove's metadata).
        if let Some(c) = status.as_deref().and_then(|s| s.chars().find(|c| c.is_control())) {
            return Err(error(
                Kind::Argument,
                format!(
                    "status: a control character ({:?}) cannot be a log's status; give plain text",
                    c
                ),
            ));
        }
        self.finish(status.as_deref().unwrap_or("complete"))
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (kind = None, value = None, _traceback = None))]
    fn __exit__(
        &self,
        kind: Option<&Bound<'_, PyAny>>,
        value: Option<&Bound<'_, PyAny>>,
        _traceback: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        let open = self.log.try_lock().map(|g| g.is_some()).unwrap_or(false);
        if open {
            let status = match kind.filter(|k| !k.is_none()) {
                None => "complete".to_string(),
                Some(k) => {
                    let name = k.getattr("__name__").map(|n| n.to_string()).unwrap_or_default();
                    // The exception's text on one line, control characters written as escapes, as
                    // close() requires of a status (a review: a newline and an ESC went to the
                    // log, and `bimanual info` printed them raw).
                    let why: String = value
                        .map(|v| v.to_string())
                        .unwrap_or_default()
                        .chars()
                        .flat_map(|c| match c.is_control() {
                            true => c.escape_default().collect::<Vec<_>>(),
                            false => vec![c],
                        })
                        .collect();
                    if why.is_empty() {
                        format!("interrupted: {name}")
                    } else {
                        format!("interrupted: {name}: {why}")
                    }
                }
            };
            let finished = self.finish(&status);
            // With an exception on its way out of the block (Ctrl-C: the loop's own handler
            // must see it), a failure to finish the log goes on it as a note instead of
            // replacing it.
            match (finished, value.filter(|v| !v.is_none())) {
                (Err(e), Some(v)) => {
                    let py = v.py();
                    let note = format!("bimanual: closing the log failed: {}", e.value(py));
                    // `add_note` is Python 3.11's; on 3.10 the failure is a warning.
                    if v.call_method1("add_note", (note.clone(),)).is_err() {
                        let text = std::ffi::CString::new(note.replace('\0', " "))?;
                        PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyUserWarning>(), &text, 1)?;
                    }
                }
                (finished, _) => {
                    finished?;
                }
            }
        }
        Ok(false)
    }

    fn __repr__(&self) -> String {
        let open = self.log.try_lock().map(|g| g.is_some()).unwrap_or(true);
        let state = if open { "open" } else { "closed" };
        match (&self.path, self.live_port) {
            (Some(p), None) => format!("ControllerLog('{}', {state})", p.display()),
            (Some(p), Some(port)) => format!("ControllerLog('{}', live_port={port}, {state})", p.display()),
            (None, port) => format!("ControllerLog(live_port={}, {state})", port.unwrap_or(0)),
        }
    }
}
