//! MCAP logs of a run that open in Foxglove, written from Rust while the run goes.
//!
//! A writer thread on the other core formats and compresses the messages (zstd chunks), so the control and
//! physics loop only copies one fixed-size sample per step into a bounded channel (no
//! allocation, no I/O). The file is written under a temporary name next to the target and moved
//! into place when the log is finished, which happens on success, on error and on Ctrl-C alike,
//! so what was written is always a complete, indexed file. An existing file is never replaced
//! unless `overwrite` is set; the target is checked before the run starts.
//!
//! What cannot be finished (SIGKILL, power loss) is recoverable: every chunk is handed to the OS
//! as soon as it is complete, and [`recover`] turns the temporary `.partial` file into a complete,
//! indexed log of everything up to the last complete chunk. A write error mid-run (a full disk)
//! stops the log, not the run: the error is reported by [`McapLog::finish`].
//!
//! Log time = publish time = every message's own `timestamp` = [`LOG_EPOCH_NS`] + sim time.

mod encode;
mod file;
mod metadata;
mod recover;
mod salvage;
mod sample;
mod scene;
mod schemas;
#[cfg(test)]
mod test_util;
mod tf;
mod writer;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

use nalgebra::Vector3;

use crate::error::SimError;
use file::{create_temp, move_into_place};
use tf::TfTree;
use writer::{Msg, write_log};

pub use file::check_target;
pub use recover::{RecoverReport, recover};
pub use sample::{JointValues, LogSample, MAX_LOGGED_MAGNITUDE};

/// Log times start here: 2026-01-01T00:00:00Z, in ns since the Unix epoch (Foxglove shows
/// dates; simulation time 0 maps to this instant).
pub const LOG_EPOCH_NS: u64 = 1_767_225_600_000_000_000;

/// Where and how to log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogOptions {
    pub path: PathBuf,
    /// Replace an existing file (otherwise that is an error before the run starts).
    pub overwrite: bool,
    /// Rate of `/tf` and `/scene` (Hz); joints, wrenches and poses go at the control rate.
    pub tf_rate_hz: f64,
}

impl LogOptions {
    pub fn new(path: impl Into<PathBuf>) -> Self {
        LogOptions {
            path: path.into(),
            overwrite: false,
            tf_rate_hz: 50.0,
        }
    }
}

/// What the log needs to know about the run, once.
#[derive(Debug, Clone)]
pub struct LogContext {
    pub urdf: String,
    pub root_frame: String,
    pub arm_names: [String; 2],
    /// Joint names of each arm, in chain order.
    pub joint_names: [Vec<String>; 2],
    pub payload_size_m: Vector3<f64>,
    pub control_rate_hz: f64,
    pub physics: bool,
    /// Written as the first metadata record, `bimanual.run`.
    pub metadata: BTreeMap<String, String>,
}

/// A log being written.
pub struct McapLog {
    tx: Option<SyncSender<Msg>>,
    thread: Option<JoinHandle<Result<(), String>>>,
    temp: PathBuf,
    target: PathBuf,
    overwrite: bool,
    /// Set when the writer stopped on an error mid-run: what happened and where the file is.
    failed: Option<String>,
    /// Set at the first sample holding a value that cannot be logged (see [`LogSample::unloggable`]):
    /// the log ends at the sample before it, complete.
    stopped: Option<String>,
}

fn log_error(e: impl std::fmt::Display) -> SimError {
    SimError::Log(e.to_string())
}

impl McapLog {
    /// Checks the target ([`check_target`]), creates the temporary file and starts the writer.
    /// Fails before anything is written if the target cannot be written.
    pub fn create(options: &LogOptions, context: LogContext) -> Result<McapLog, SimError> {
        if !(options.tf_rate_hz.is_finite() && options.tf_rate_hz > 0.0) {
            return Err(SimError::Setup(format!(
                "log tf_rate_hz must be positive, got {}",
                options.tf_rate_hz
            )));
        }
        let dir = check_target(&options.path, options.overwrite)?;
        let tree = TfTree::new(&context)?;
        let (file, temp) = create_temp(&dir, &options.path)?;
        let tf_every = ((context.control_rate_hz / options.tf_rate_hz).round() as usize).max(1);
        McapLog::start(file, temp, options, context, tree, tf_every)
    }

    /// Starts the writer thread on an open file (tests hand it `/dev/full`).
    fn start(
        file: File,
        temp: PathBuf,
        options: &LogOptions,
        context: LogContext,
        tree: TfTree,
        tf_every: usize,
    ) -> Result<McapLog, SimError> {
        // Room for a few hundred samples: a slow disk stalls the run briefly, never loses data.
        let (tx, rx) = sync_channel::<Msg>(512);
        let thread = std::thread::Builder::new()
            .name("bimanual-mcap".into())
            .spawn(move || write_log(BufWriter::with_capacity(1 << 20, file), context, tree, tf_every, rx))
            .map_err(log_error)?;
        Ok(McapLog {
            tx: Some(tx),
            thread: Some(thread),
            temp,
            target: options.path.clone(),
            overwrite: options.overwrite,
            failed: None,
            stopped: None,
        })
    }

    /// The file the log ends up in.
    pub fn path(&self) -> &Path {
        &self.target
    }

    /// Queues one sample (blocks only if the writer is hundreds of samples behind). If the
    /// writer has stopped on an error (a full disk), the sample is dropped and the run goes on:
    /// losing the log must not lose the run. [`McapLog::finish`] reports the error.
    ///
    /// A sample holding a non-finite value (a diverging run) is not written, nor is any after it:
    /// the log ends, complete and indexed, at the last sample it can hold faithfully, rather than
    /// carrying `null` into `/tf` and every other topic (JSON has no NaN). The run goes on (the
    /// run-health policy, not the log, decides whether it should); [`McapLog::finish`] reports
    /// where the log stopped, and `bimanual.result` records it under `log_stopped`.
    pub fn push(&mut self, sample: LogSample) -> Result<(), SimError> {
        if self.failed.is_some() || self.stopped.is_some() {
            return Ok(());
        }
        let Some(tx) = &self.tx else {
            return Err(log_error("the log is already finished"));
        };
        if let Some(what) = sample.unloggable() {
            self.stopped = Some(format!(
                "at t = {} s the {what} cannot be logged (not finite, or beyond ±{MAX_LOGGED_MAGNITUDE:e}); \
                 the log stops at the sample before",
                sample.t
            ));
            return Ok(());
        }
        if tx.send(Msg::Sample(sample)).is_err() {
            self.failed = Some(self.writer_error());
        }
        Ok(())
    }

    /// The writer stopped early: its error, and where the unfinished file is.
    fn writer_error(&mut self) -> String {
        self.tx = None;
        let why = match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => "the log writer thread panicked".to_string(),
            _ => "the log writer stopped".to_string(),
        };
        format!(
            "{why}; the run went on without its log; what was written is at '{}' \
             (recover it with: bimanual recover '{}' -o OUT.mcap)",
            self.temp.display(),
            self.temp.display()
        )
    }

    /// Writes the closing metadata (`bimanual.result`), finishes the MCAP (summary, indexes),
    /// syncs it and moves it into place. Returns where it is.
    ///
    /// A log that stopped at a non-finite value is finished and moved into place all the same;
    /// the error then says so and where it is.
    pub fn finish(mut self, mut result: BTreeMap<String, String>) -> Result<PathBuf, SimError> {
        if let Some(failed) = self.failed.take() {
            return Err(log_error(failed));
        }
        let tx = self.tx.take().ok_or_else(|| log_error("the log is already finished"))?;
        let stopped = self.stopped.take();
        if let Some(why) = &stopped {
            result.insert("log_stopped".to_string(), why.clone());
        }
        let _ = tx.send(Msg::Finish(result));
        drop(tx);
        let outcome = self.thread.take().map(|t| t.join());
        match outcome {
            Some(Ok(Ok(_))) => {}
            Some(Ok(Err(e))) => {
                return Err(log_error(format!(
                    "{e}; the unfinished log is at '{}' (recover it with: bimanual recover '{}' -o OUT.mcap)",
                    self.temp.display(),
                    self.temp.display()
                )));
            }
            _ => {
                return Err(log_error(format!(
                    "the log writer thread panicked (partial log kept at '{}')",
                    self.temp.display()
                )));
            }
        }
        move_into_place(&self.temp, &self.target, self.overwrite)?;
        match stopped {
            Some(why) => Err(log_error(format!(
                "{why}; the log up to then is complete at '{}'",
                self.target.display()
            ))),
            None => Ok(self.target.clone()),
        }
    }
}

impl Drop for McapLog {
    fn drop(&mut self) {
        // Dropped without finish (a panic upstream): still close the file properly.
        if let Some(tx) = self.tx.take() {
            let mut meta = BTreeMap::new();
            meta.insert("status".to_string(), "aborted".to_string());
            let _ = tx.send(Msg::Finish(meta));
            drop(tx);
            if let Some(t) = self.thread.take()
                && let Ok(Ok(_)) = t.join()
            {
                let _ = move_into_place(&self.temp, &self.target, self.overwrite);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::test_util::{context, metadata, sample, scratch};

    #[test]
    fn a_full_disk_stops_the_log_not_the_run_and_finish_says_why_and_where() {
        // /dev/full fails every write with ENOSPC: a full disk without root or a mount.
        let Ok(file) = File::options().write(true).open("/dev/full") else {
            return; // not Linux
        };
        let options = LogOptions::new("/nonexistent/run.mcap");
        let c = context();
        let tree = TfTree::new(&c).unwrap();
        let mut log = McapLog::start(file, PathBuf::from("/dev/full"), &options, c, tree, 20).unwrap();
        for k in 0..3000 {
            log.push(sample(k)).expect("a failing log must not stop the run");
        }
        let e = log.finish(BTreeMap::new()).unwrap_err().to_string();
        assert!(e.contains("No space left on device"), "{e}");
        assert!(e.contains("/dev/full") && e.contains("bimanual recover"), "{e}");
    }

    #[test]
    fn a_diverging_value_ends_the_log_complete_and_never_writes_null() {
        let dir = scratch("nonfinite");
        let path = dir.join("run.mcap");
        let mut log = McapLog::create(&LogOptions::new(&path), context()).unwrap();
        for k in 0..100 {
            log.push(sample(k)).unwrap();
        }
        let mut nan = sample(100);
        nan.actual.translation.vector.x = f64::NAN;
        log.push(nan).expect("a diverging value must not stop the run");
        let mut inf = sample(101);
        inf.wrench_sensor.as_mut().unwrap()[1][4] = f64::INFINITY;
        log.push(inf).unwrap();
        for k in 102..200 {
            log.push(sample(k)).unwrap(); // finite again: still not logged, the log has ended
        }
        let result = BTreeMap::from([("status".to_string(), "complete".to_string())]);
        let e = log.finish(result).unwrap_err().to_string();
        assert!(
            e.contains("t = 0.1 s") && e.contains("actual payload position [0] (= NaN)"),
            "{e}"
        );
        assert!(e.contains(&path.display().to_string()), "{e}");
        let bytes = std::fs::read(&path).expect("the log is moved into place");
        let mut last = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let text = String::from_utf8_lossy(&m.data);
            assert!(
                !text.contains("null") && !text.contains("NaN") && !text.contains("inf"),
                "{text}"
            );
            last = last.max(m.log_time);
        }
        assert_eq!(
            last,
            LOG_EPOCH_NS + 99_000_000,
            "the log ends at the last finite sample"
        );
        let result = metadata(&bytes, "bimanual.result");
        assert_eq!(result["status"], "complete");
        assert!(result["log_stopped"].contains("actual payload position"), "{result:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_field_of_a_sample_is_checked_before_it_is_logged() {
        assert_eq!(sample(3).unloggable(), None);
        let huge = 2.0 * MAX_LOGGED_MAGNITUDE;
        type Set = fn(&mut LogSample, f64);
        let cases: [(&str, Set); 9] = [
            ("time", |s, v| s.t = v),
            ("joint position of arm 1 [2]", |s, v| s.q[1][2] = v),
            ("joint velocity of arm 0 [0]", |s, v| s.qd[0][0] = v),
            ("joint effort of arm 1 [6]", |s, v| {
                s.joint_torque_nm.as_mut().unwrap()[1][6] = v
            }),
            ("desired payload rotation", |s, v| {
                s.desired.rotation = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_element(v))
            }),
            ("actual payload position [2]", |s, v| s.actual.translation.vector.z = v),
            ("wrist wrench (sensor axes) of arm 0 [5]", |s, v| {
                s.wrench_sensor.as_mut().unwrap()[0][5] = v
            }),
            ("wrist wrench (torso axes) of arm 1 [1]", |s, v| {
                s.wrench_torso.as_mut().unwrap()[1][1] = v
            }),
            ("internal force [2]", |s, v| s.internal.as_mut().unwrap()[2] = v),
        ];
        for (what, set) in cases {
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, huge, -huge] {
                let mut s = sample(3);
                set(&mut s, v);
                let got = s.unloggable().unwrap_or_default();
                assert!(got.starts_with(what), "{what} = {v}: {got}");
            }
        }
        // A value at the bound is still logged.
        let mut s = sample(3);
        s.internal = Some([MAX_LOGGED_MAGNITUDE, -MAX_LOGGED_MAGNITUDE, 0.0]);
        assert_eq!(s.unloggable(), None);
    }
}
