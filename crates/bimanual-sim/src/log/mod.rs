//! MCAP logs of a run that open in Foxglove, written from Rust while the run goes, and the live
//! view that serves the same topics to the Foxglove app while it runs.
//!
//! A writer thread on the other core encodes the messages (protobuf, Foxglove's own schemas where
//! Foxglove has one, [`messages`] for bimanual's) and compresses them (zstd chunks), so the
//! control and physics loop only copies one fixed-size sample per step into a bounded channel (no
//! allocation, no I/O). The file is written under a temporary name next to the target and moved
//! into place when the log is finished, which happens on success, on error and on Ctrl-C alike,
//! so what was written is always a complete, indexed file. An existing file is never replaced
//! unless `overwrite` is set; the target is checked before the run starts.
//!
//! What cannot be finished (SIGKILL, power loss) is recoverable: every chunk is handed to the OS
//! as soon as it is complete, and [`recover`] turns the temporary `.partial` file into a complete,
//! indexed log of everything up to the last complete chunk. A write error mid-run (a full disk)
//! stops the log, not the run: the error is reported by [`RunLog::finish`].
//!
//! Log time = publish time = every message's own `timestamp` = [`LOG_EPOCH_NS`] + sim time.

mod encode;
mod file;
mod live;
pub mod messages;
mod metadata;
mod positioned;
pub use metadata::PhysicsLog;
use positioned::{FILE_BUFFER_BYTES, PositionedFile};
pub mod read;
mod recover;
mod salvage;
mod sample;
mod scene;
#[cfg(test)]
mod test_util;
mod tf;
mod topics;
mod writer;

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;

use crate::error::SimError;
use file::{create_temp, move_into_place};
use live::Live;
use tf::TfTree;
use writer::{Batch, Msg, write_log};

pub use file::check_target;
pub use live::{LiveOptions, check_live_host, is_loopback_host};
pub use recover::{RecoverReport, recover};
pub use sample::{JointValues, LogSample, MAX_LOGGED_MAGNITUDE, SampleNames};
pub use topics::{LogRates, RATE_GROUPS};
pub use writer::ZSTD_LEVEL;

/// Log times start here: 2026-01-01T00:00:00Z, in ns since the Unix epoch (Foxglove shows
/// dates; simulation time 0 maps to this instant).
pub const LOG_EPOCH_NS: u64 = 1_767_225_600_000_000_000;

/// The latest simulation time a log holds (s): about 31 years, well inside the u32 seconds of
/// Foxglove's timestamps counted from [`LOG_EPOCH_NS`].
pub const MAX_LOG_TIME_S: f64 = 1e9;

/// The log time (ns since the Unix epoch) of simulation time `t` (s), as every message is
/// stamped.
pub fn log_time_ns(t: f64) -> u64 {
    LOG_EPOCH_NS + (t * 1e9).round() as u64
}

/// How the file's chunks are compressed. All three are MCAP's own and read by Foxglove, the
/// `mcap` tools and `read_log`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LogCompression {
    /// zstd at its fast level −3 ([`ZSTD_LEVEL`]): the smallest files of the three, and fewer
    /// instructions to write than LZ4 (measured in docs/benchmarks.md).
    #[default]
    Zstd,
    /// LZ4: faster to read, larger files.
    Lz4,
    /// No compression: the least CPU, the largest files.
    None,
}

impl LogCompression {
    /// Every choice, in the order the messages list them.
    pub const ALL: [LogCompression; 3] = [LogCompression::Zstd, LogCompression::Lz4, LogCompression::None];

    /// The name `FromStr` takes.
    pub fn name(self) -> &'static str {
        match self {
            LogCompression::Zstd => "zstd",
            LogCompression::Lz4 => "lz4",
            LogCompression::None => "none",
        }
    }

    pub(crate) fn mcap(self) -> Option<mcap::Compression> {
        match self {
            LogCompression::Zstd => Some(mcap::Compression::Zstd),
            LogCompression::Lz4 => Some(mcap::Compression::Lz4),
            LogCompression::None => None,
        }
    }
}

impl std::fmt::Display for LogCompression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for LogCompression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        // The names come from `name` alone, so parsing and printing cannot drift apart.
        Self::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| format!("expected \"zstd\", \"lz4\" or \"none\", got {s:?}"))
    }
}

/// Where and how to log: an MCAP file, a live view, or both.
#[derive(Debug, Clone, PartialEq)]
pub struct LogOptions {
    /// The MCAP file (None: live view only).
    pub path: Option<PathBuf>,
    /// Replace an existing file (otherwise that is an error before the run starts).
    pub overwrite: bool,
    /// How often each group of topics is logged.
    pub rates: LogRates,
    /// How the file's chunks are compressed.
    pub compression: LogCompression,
    /// Serve the topics live over Foxglove's WebSocket protocol as well.
    pub live: Option<LiveOptions>,
}

impl LogOptions {
    /// A log file at `path`, default rates, no live view.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        LogOptions {
            path: Some(path.into()),
            overwrite: false,
            rates: LogRates::default(),
            compression: LogCompression::default(),
            live: None,
        }
    }

    /// A live view only, no file.
    pub fn live_only(live: LiveOptions) -> Self {
        LogOptions {
            path: None,
            overwrite: false,
            rates: LogRates::default(),
            compression: LogCompression::default(),
            live: Some(live),
        }
    }
}

impl LogContext {
    /// The arms' and joints' names, as messages about a sample's values use them.
    fn sample_names(&self) -> SampleNames {
        SampleNames {
            arms: self.arm_names.clone(),
            joints: self.joint_names.clone(),
        }
    }
}

/// What the log needs to know about the run, once.
#[derive(Debug, Clone)]
pub struct LogContext {
    /// The robot's URDF text (for `/robot_description`).
    pub urdf: String,
    /// `urdf` parsed (for the `/tf` tree).
    pub model: std::sync::Arc<urdf_rs::Robot>,
    /// Name of the robot's root link: the frame of the payload poses and of the torso-axes
    /// wrenches.
    pub root_frame: String,
    /// Names of the left-side (0) and right-side (1) arm, as the `/wrench/<arm>` topics use them.
    pub arm_names: [String; 2],
    /// Each arm's wrist sensor frame (a URDF link): the `frame_id` of `/wrench/<arm>`.
    pub sensor_frames: [String; 2],
    /// Joint names of each arm, in chain order.
    pub joint_names: [Vec<String>; 2],
    /// The payload box's edge lengths along its x, y, z axes (m).
    pub payload_size_m: Vector3<f64>,
    /// The run's control rate (Hz): the log takes one sample per control period.
    pub control_rate_hz: f64,
    /// Whether the engine simulates physics (then joint efforts, wrenches and the internal force
    /// are logged).
    pub physics: bool,
    /// Written as the first metadata record, `bimanual.run`.
    pub metadata: BTreeMap<String, String>,
}

/// Samples handed to the writer at once: one thread wake-up per batch rather than per step
/// (the wake-ups cost more CPU than the encoding at 1 kHz).
const BATCH_SAMPLES: usize = 64;
/// A batch is sent sooner once it spans this much simulated time, so a live view lags the run
/// by at most about this much (and by one control period at slow rates).
const BATCH_SPAN_S: f64 = 0.05;
/// Batches in flight: about 512 samples, so a slow disk stalls the run briefly, never loses data.
const BATCHES_IN_FLIGHT: usize = 8;

/// Sends `msg`, waiting while the channel is full (the writer is behind: a slow disk) by polling
/// every 100 µs rather than in `send`, whose first wait allocates its waiter list on this
/// thread; false if the writer has gone.
fn send_polling(tx: &SyncSender<Msg>, mut msg: Msg) -> bool {
    loop {
        match tx.try_send(msg) {
            Ok(()) => return true,
            Err(TrySendError::Full(m)) => {
                msg = m;
                std::thread::sleep(Duration::from_micros(100));
            }
            Err(TrySendError::Disconnected(_)) => return false,
        }
    }
}

/// A log being written (to a file, a live view, or both).
pub struct RunLog {
    tx: Option<SyncSender<Msg>>,
    /// The samples not yet sent, and emptied batches coming back from the writer.
    batch: Batch,
    free: Receiver<Batch>,
    /// Samples pushed so far, the unwatched ones included: each sample travels with its
    /// index, so the decimated topics keep the file's phase when a live view skips samples.
    pushed: u64,
    thread: Option<JoinHandle<Result<(), String>>>,
    /// (temporary file, target) of the file log.
    file: Option<(PathBuf, PathBuf)>,
    overwrite: bool,
    live_port: Option<u16>,
    /// Real-time pacing: the wall-clock instant and sim time of the first sample.
    pace: Option<Option<(Instant, f64)>>,
    /// Log time (ns) of the last sample taken: times must increase by at least 1 ns.
    last_ns: Option<u64>,
    /// Set when the writer stopped on an error mid-run: what happened and where the file is.
    failed: Option<String>,
    /// Set at the first sample holding a value that cannot be logged (see [`LogSample::unloggable`]):
    /// the log ends at the sample before it, complete.
    stopped: Option<String>,
    /// A live view with no file: who is watching (samples nobody watches are not sent).
    watchers: Option<live::Watchers>,
    /// The arms' and joints' names, for saying which value could not be logged.
    names: SampleNames,
    /// The last sample if nobody watched it (a live view alone): sent at the end all the same,
    /// so that a viewer there at the end sees the run's last instant, not an older one.
    unwatched_last: Option<(u64, LogSample)>,
}

fn log_error(e: impl std::fmt::Display) -> SimError {
    SimError::Log(e.to_string())
}

impl RunLog {
    /// Checks the target ([`check_target`]) and the rates, binds the live view's port, creates
    /// the temporary file and starts the writer. Fails before anything is written if the target
    /// cannot be written or the port cannot be bound.
    pub fn create(options: &LogOptions, mut context: LogContext) -> Result<RunLog, SimError> {
        options.rates.validate().map_err(SimError::Setup)?;
        if options.path.is_none() && options.live.is_none() {
            return Err(SimError::Setup("a log needs a file, a live view, or both".into()));
        }
        let target = match &options.path {
            Some(path) => Some((check_target(path, options.overwrite)?, path)),
            None => None,
        };
        let tree = TfTree::new(&context);
        let live = match &options.live {
            Some(l) => Some(Live::start(
                l,
                &context,
                &writer::topic_list(&context),
                writer::description_message(&context.urdf),
            )?),
            None => None,
        };
        if target.is_some() {
            context
                .metadata
                .insert("log_compression".into(), options.compression.to_string());
        }
        let file = match target {
            Some((dir, path)) => {
                let (file, temp) = create_temp(&dir, path)?;
                Some((file, temp, path.clone()))
            }
            None => None,
        };
        RunLog::start(file, live, options, context, tree)
    }

    /// Starts the writer thread on an open file (tests hand it `/dev/full`).
    fn start(
        file: Option<(File, PathBuf, PathBuf)>,
        live: Option<Live>,
        options: &LogOptions,
        context: LogContext,
        tree: TfTree,
    ) -> Result<RunLog, SimError> {
        let names = context.sample_names();
        let every = options.rates.every(context.control_rate_hz);
        let live_port = live.as_ref().map(Live::port);
        let watchers = if file.is_none() {
            live.as_ref().map(Live::watchers)
        } else {
            None
        };
        let (file, paths) = match file {
            Some((f, temp, target)) => (
                Some((
                    PositionedFile::new(f, FILE_BUFFER_BYTES)
                        .map_err(|e| log_error(format!("cannot write the log file: {e}")))?,
                    options.compression,
                )),
                Some((temp, target)),
            ),
            None => (None, None),
        };
        let (tx, rx) = sync_channel::<Msg>(BATCHES_IN_FLIGHT);
        // Every batch the run can need is made now, so no step allocates one: the one being
        // filled, those in flight, the one the writer is on, and a spare the writer hands back
        // while the run waits on a full channel.
        let (free_tx, free) = sync_channel::<Batch>(BATCHES_IN_FLIGHT + 2);
        for _ in 0..BATCHES_IN_FLIGHT + 2 {
            let _ = free_tx.try_send(Vec::with_capacity(BATCH_SAMPLES));
        }
        let thread = std::thread::Builder::new()
            .name("bimanual-log".into())
            .spawn(move || write_log(file, live, context, tree, every, rx, free_tx))
            .map_err(log_error)?;
        Ok(RunLog {
            tx: Some(tx),
            batch: Vec::with_capacity(BATCH_SAMPLES),
            free,
            pushed: 0,
            thread: Some(thread),
            file: paths,
            overwrite: options.overwrite,
            live_port,
            pace: options.live.as_ref().filter(|l| l.realtime).map(|_| None),
            last_ns: None,
            failed: None,
            stopped: None,
            watchers,
            names,
            unwatched_last: None,
        })
    }

    /// The file the log ends up in (None for a live view only).
    pub fn path(&self) -> Option<&Path> {
        self.file.as_ref().map(|(_, target)| target.as_path())
    }

    /// The port the live view listens on (None without one).
    pub fn live_port(&self) -> Option<u16> {
        self.live_port
    }

    /// Where the unfinished file is (for messages).
    fn temp_display(&self) -> String {
        self.file
            .as_ref()
            .map_or_else(String::new, |(temp, _)| temp.display().to_string())
    }

    /// With real-time pacing, waits until the wall clock has caught up with `t` (s).
    fn keep_pace(&mut self, t: f64) {
        let Some(pace) = &mut self.pace else { return };
        let (start, t0) = *pace.get_or_insert((Instant::now(), t));
        let due = start + Duration::from_secs_f64((t - t0).max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }

    /// Why the log stopped taking samples (a value it cannot hold), if it did.
    pub fn stopped(&self) -> Option<&str> {
        self.stopped.as_deref()
    }

    /// Why the writer stopped (a full disk), once a sample handed to it found it gone; the
    /// samples after that are dropped, and [`RunLog::finish`] reports it too.
    pub fn writer_failed(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    /// The log time (ns) of a sample at `t` (s), or why [`Self::push`] would refuse that time: a
    /// time the log cannot stamp, or one not at least 1 ns after the last sample's. Changes
    /// nothing, so a caller can check before it counts the sample.
    pub fn check_time(&self, t: f64) -> Result<u64, SimError> {
        // A time the log cannot stamp is the caller's mistake: refused here, not by the writer
        // (which would end the log).
        if !(0.0..=MAX_LOG_TIME_S).contains(&t) {
            return Err(SimError::Setup(format!(
                "t_s: a log sample's time must be between 0 and {MAX_LOG_TIME_S:e} s, got {} s",
                crate::error::number(t)
            )));
        }
        let ns = log_time_ns(t);
        if let Some(last) = self.last_ns
            && ns <= last
        {
            return Err(SimError::Setup(format!(
                "t_s: log samples must go forward in time by at least 1 ns, got {} s after {} s",
                crate::error::number(t),
                crate::error::number((last - LOG_EPOCH_NS) as f64 / 1e9)
            )));
        }
        Ok(ns)
    }

    /// Queues one sample (blocks only if the writer is hundreds of samples behind). If the
    /// writer has stopped on an error (a full disk), the sample is dropped and the run goes on:
    /// losing the log must not lose the run. [`RunLog::finish`] reports the error.
    ///
    /// A sample holding a non-finite value (a diverging run) is not written, nor is any after it:
    /// the log ends, complete and indexed, at the last sample it can hold faithfully. The run goes
    /// on (the run-health policy, not the log, decides whether it should); [`RunLog::finish`]
    /// reports where the log stopped, and `bimanual.result` records it under `log_stopped`.
    pub fn push(&mut self, sample: LogSample) -> Result<(), SimError> {
        if self.failed.is_some() || self.stopped.is_some() {
            return Ok(());
        }
        if self.tx.is_none() {
            return Err(log_error("the log is already finished"));
        }
        let ns = self.check_time(sample.t)?;
        self.last_ns = Some(ns);
        self.keep_pace(sample.t);
        // Checked before the unwatched live view drops the sample, so that a value that cannot
        // be logged stops the view (and is reported) whether or not anyone watches just then.
        if let Some(what) = sample.unloggable(&self.names) {
            self.stopped = Some(format!(
                "at t = {} s the {what} cannot be logged (not finite, or beyond ±{MAX_LOGGED_MAGNITUDE:e}); \
                 the log stops at the sample before",
                sample.t
            ));
            return Ok(());
        }
        let index = self.pushed;
        self.pushed += 1;
        if self.watchers.as_ref().is_some_and(|w| !w.anyone()) {
            self.unwatched_last = Some((index, sample));
            return Ok(());
        }
        self.unwatched_last = None;
        self.batch.push((index, sample));
        let span = sample.t - self.batch[0].1.t;
        if self.batch.len() >= BATCH_SAMPLES || span >= BATCH_SPAN_S || self.pace.is_some() {
            self.send_batch();
        }
        Ok(())
    }

    /// Hands every sample pushed so far to the writer now (the file and the live view get them
    /// without waiting for a full batch). Call it when the run pauses.
    pub fn flush(&mut self) {
        if self.failed.is_none() && self.tx.is_some() {
            self.send_batch();
        }
    }

    /// Hands the writer every sample still to send, the run's last one included even if nobody
    /// watched it: the log is about to end.
    fn flush_last(&mut self) {
        if let Some(last) = self.unwatched_last.take() {
            self.batch.push(last);
        }
        self.flush();
    }

    /// Hands the samples so far to the writer, going on in an emptied batch from the pool made
    /// at the start (a new one only if the pool were ever empty).
    fn send_batch(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let next = self
            .free
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(BATCH_SAMPLES));
        let batch = std::mem::replace(&mut self.batch, next);
        let sent = self.tx.as_ref().is_some_and(|tx| send_polling(tx, Msg::Batch(batch)));
        if !sent {
            self.failed = Some(self.writer_error());
        }
    }

    /// The writer stopped early: its error, and where the unfinished file is.
    fn writer_error(&mut self) -> String {
        self.tx = None;
        let why = match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => "the log writer thread panicked".to_string(),
            _ => "the log writer stopped".to_string(),
        };
        let temp = self.temp_display();
        format!(
            "{why}; the run went on without its log; what was written is at '{temp}' \
             (recover it with: bimanual recover '{temp}' -o OUT.mcap)"
        )
    }

    /// Writes the closing metadata (`bimanual.result`), finishes the MCAP (summary, indexes),
    /// syncs it and moves it into place, and stops the live view. Returns where the file is
    /// (None for a live view only).
    ///
    /// A log that stopped at a non-finite value is finished and moved into place all the same;
    /// the error then says so and where it is.
    pub fn finish(mut self, mut result: BTreeMap<String, String>) -> Result<Option<PathBuf>, SimError> {
        self.flush_last();
        if let Some(failed) = self.failed.take() {
            return Err(log_error(failed));
        }
        let tx = self.tx.take().ok_or_else(|| log_error("the log is already finished"))?;
        let stopped = self.stopped.take();
        if let Some(why) = &stopped {
            result.insert("log_stopped".to_string(), why.clone());
            // `samples` counts the run's (or loop's) samples; the file holds fewer.
            result.insert("samples_logged".to_string(), self.pushed.to_string());
        }
        let _ = tx.send(Msg::Finish(result));
        drop(tx);
        let outcome = self.thread.take().map(|t| t.join());
        let temp = self.temp_display();
        match outcome {
            Some(Ok(Ok(_))) => {}
            Some(Ok(Err(e))) => {
                return Err(log_error(format!(
                    "{e}; the unfinished log is at '{temp}' (recover it with: bimanual recover '{temp}' -o OUT.mcap)"
                )));
            }
            _ => {
                return Err(log_error(format!(
                    "the log writer thread panicked (partial log kept at '{temp}')"
                )));
            }
        }
        let Some((temp, target)) = self.file.take() else {
            // A live view only: what stopped it is an error all the same.
            return match stopped {
                Some(why) => Err(log_error(format!("{why}; the live view stopped there"))),
                None => Ok(None),
            };
        };
        move_into_place(&temp, &target, self.overwrite)?;
        match stopped {
            Some(why) => Err(log_error(format!(
                "{why}; the log up to then is complete at '{}'",
                target.display()
            ))),
            None => Ok(Some(target)),
        }
    }
}

impl Drop for RunLog {
    fn drop(&mut self) {
        // Dropped without finish (a panic upstream): still close the file properly.
        self.flush_last();
        if let Some(tx) = self.tx.take() {
            let mut meta = BTreeMap::new();
            meta.insert("status".to_string(), "aborted".to_string());
            let _ = tx.send(Msg::Finish(meta));
            drop(tx);
            if let Some(t) = self.thread.take()
                && let Ok(Ok(_)) = t.join()
                && let Some((temp, target)) = &self.file
            {
                let _ = move_into_place(temp, target, self.overwrite);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::test_util::{context, messages, metadata, sample, scratch};

    #[test]
    fn every_compression_writes_chunks_of_its_kind_that_read_back_whole() {
        let dir = scratch("compression");
        for compression in LogCompression::ALL {
            let name = compression.name();
            assert_eq!(name.parse::<LogCompression>(), Ok(compression));
            let path = dir.join(format!("{name}.mcap"));
            let mut log = RunLog::create(
                &LogOptions {
                    compression,
                    ..LogOptions::new(&path)
                },
                context(),
            )
            .unwrap();
            for k in 0..2000 {
                log.push(sample(k)).unwrap();
            }
            log.finish(BTreeMap::new()).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
            let kinds: std::collections::BTreeSet<&str> =
                summary.chunk_indexes.iter().map(|c| c.compression.as_str()).collect();
            let expected = if name == "none" { "" } else { name };
            assert_eq!(kinds, [expected].into(), "{name}");
            let joints = messages(&bytes).iter().filter(|(t, _)| t == "/joint_states").count();
            assert_eq!(joints, 2000, "{name}");
        }
        assert!("gzip".parse::<LogCompression>().unwrap_err().contains("\"gzip\""));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_full_disk_stops_the_log_not_the_run_and_finish_says_why_and_where() {
        // /dev/full fails every write with ENOSPC: a full disk without root or a mount.
        let Ok(file) = File::options().write(true).open("/dev/full") else {
            return; // not Linux
        };
        let options = LogOptions::new("/nonexistent/run.mcap");
        let c = context();
        let tree = TfTree::new(&c);
        let paths = (PathBuf::from("/dev/full"), PathBuf::from("/nonexistent/run.mcap"));
        let mut log = RunLog::start(Some((file, paths.0, paths.1)), None, &options, c, tree).unwrap();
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
        let mut log = RunLog::create(&LogOptions::new(&path), context()).unwrap();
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
        let last = messages(&bytes).iter().map(|(_, t)| *t).max().unwrap();
        assert_eq!(
            last,
            LOG_EPOCH_NS + 99_000_000,
            "the log ends at the last finite sample"
        );
        let read = read::read_log(&path, None).unwrap();
        for s in [&read.position, &read.wrench["right"], &read.internal] {
            assert_eq!(s.len(), 100);
            assert!(s.values.iter().all(|v| v.is_finite()), "every logged number is finite");
        }
        // The payload group (100 Hz) ends at the last finite sample too.
        assert_eq!(read.payload_actual.len(), 11);
        assert_eq!(read.payload_actual.time_s[10], 0.099);
        assert!(read.payload_actual.values.iter().all(|v| v.is_finite()));
        let result = metadata(&bytes, "bimanual.result");
        assert_eq!(result["status"], "complete");
        assert!(result["log_stopped"].contains("actual payload position"), "{result:?}");
        assert_eq!(result["samples_logged"], "100", "the file holds the 100 finite samples");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_live_view_binds_before_the_run_and_a_taken_port_is_a_clear_error() {
        let live = LiveOptions {
            port: 0,
            ..LiveOptions::default()
        };
        let mut log = RunLog::create(&LogOptions::live_only(live.clone()), context()).unwrap();
        let port = log.live_port().expect("a live view has a port");
        assert_ne!(port, 0);
        assert_eq!(log.path(), None);
        let taken = LiveOptions { port, ..live };
        let e = RunLog::create(&LogOptions::live_only(taken), context())
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains(&format!("cannot listen on 127.0.0.1:{port}")) && e.contains("the port is taken"),
            "{e}"
        );
        for k in 0..50 {
            log.push(sample(k)).unwrap(); // nobody connected: nothing is encoded, nothing waits
        }
        assert!(log.batch.is_empty(), "samples nobody watches are not even batched");
        // Times are still checked.
        assert!(log.push(sample(49)).is_err());
        assert_eq!(log.finish(BTreeMap::new()).unwrap(), None);
        let nothing = LogOptions {
            path: None,
            ..LogOptions::new("unused")
        };
        let e = RunLog::create(&nothing, context()).err().unwrap().to_string();
        assert!(e.contains("a file, a live view, or both"), "{e}");
    }

    #[test]
    fn times_the_log_cannot_stamp_are_refused_and_the_log_goes_on() {
        let dir = scratch("times");
        let path = dir.join("run.mcap");
        let mut log = RunLog::create(&LogOptions::new(&path), context()).unwrap();
        log.push(sample(0)).unwrap();
        for bad in [1e-10, -1.0, 2e9, f64::NAN] {
            let mut s = sample(1);
            s.t = bad;
            let e = log.push(s).unwrap_err().to_string();
            assert!(e.contains("t_s:"), "{bad}: {e}");
        }
        log.push(sample(1)).unwrap();
        let done = log.finish(BTreeMap::new()).unwrap().unwrap();
        assert_eq!(read::read_log(&done, None).unwrap().position.len(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn realtime_pacing_keeps_the_run_behind_the_wall_clock() {
        let live = LiveOptions {
            port: 0,
            realtime: true,
            ..LiveOptions::default()
        };
        let mut log = RunLog::create(&LogOptions::live_only(live), context()).unwrap();
        let start = Instant::now();
        for k in 0..=100 {
            log.push(sample(k)).unwrap(); // 0.1 s of samples at 1 kHz
        }
        // Not a timing test: sleeping can only make it later, never earlier.
        assert!(start.elapsed() >= Duration::from_millis(100), "{:?}", start.elapsed());
        log.finish(BTreeMap::new()).unwrap();
    }

    #[test]
    fn every_field_of_a_sample_is_checked_before_it_is_logged() {
        let names = context().sample_names();
        assert_eq!(sample(3).unloggable(&names), None);
        let huge = 2.0 * MAX_LOGGED_MAGNITUDE;
        type Set = fn(&mut LogSample, f64);
        let cases: [(&str, Set); 9] = [
            ("time", |s, v| s.t = v),
            ("position of joint 'right_j3' of the right arm", |s, v| s.q[1][2] = v),
            ("velocity of joint 'left_j1' of the left arm", |s, v| {
                s.qd.as_mut().unwrap()[0][0] = v
            }),
            ("effort of joint 'right_j7' of the right arm", |s, v| {
                s.joint_torque_nm.as_mut().unwrap()[1][6] = v
            }),
            ("desired payload rotation [0]", |s, v| {
                s.desired.rotation = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_element(v))
            }),
            ("actual payload position [2]", |s, v| s.actual.translation.vector.z = v),
            ("wrist wrench (sensor axes) of the left arm [5]", |s, v| {
                s.wrench_sensor.as_mut().unwrap()[0][5] = v
            }),
            ("wrist wrench (torso axes) of the right arm [1]", |s, v| {
                s.wrench_torso.as_mut().unwrap()[1][1] = v
            }),
            ("internal force [2]", |s, v| s.internal.as_mut().unwrap()[2] = v),
        ];
        for (what, set) in cases {
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, huge, -huge] {
                let mut s = sample(3);
                set(&mut s, v);
                let got = s.unloggable(&names).unwrap_or_default();
                assert_eq!(got, format!("{what} (= {v:?})"));
            }
        }
        // A value at the bound is still logged.
        let mut s = sample(3);
        s.internal = Some([MAX_LOGGED_MAGNITUDE, -MAX_LOGGED_MAGNITUDE, 0.0]);
        assert_eq!(s.unloggable(&names), None);
    }
}
