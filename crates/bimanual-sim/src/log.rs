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

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use bimanual_kinematics::se3::Pose;
use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, McapError, WriteOptions, Writer};
use nalgebra::{UnitQuaternion, Vector3};

use crate::engine::DOF;
use crate::error::SimError;
use crate::log_schemas as schemas;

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
    pub joint_names: [[String; DOF]; 2],
    pub payload_size_m: Vector3<f64>,
    pub control_rate_hz: f64,
    pub physics: bool,
    /// Written as the first metadata record, `bimanual.run`.
    pub metadata: BTreeMap<String, String>,
}

/// One sample of the run, copied to the writer thread.
#[derive(Debug, Clone, Copy)]
pub struct LogSample {
    pub t: f64,
    pub q: [[f64; DOF]; 2],
    pub qd: [[f64; DOF]; 2],
    pub effort: Option<[[f64; DOF]; 2]>,
    pub desired: Pose,
    pub actual: Pose,
    /// `[f; τ]` the arm exerts on the hand at the sensor origin, sensor and torso axes.
    pub wrench_sensor: Option<[[f64; 6]; 2]>,
    pub wrench_torso: Option<[[f64; 6]; 2]>,
    /// squeeze (N), |internal force| (N), |internal moment| (N·m)
    pub internal: Option<[f64; 3]>,
}

#[allow(clippy::large_enum_variant)] // samples travel by value: no allocation per step
enum Msg {
    Sample(LogSample),
    Finish(BTreeMap<String, String>),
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
}

fn log_error(e: impl std::fmt::Display) -> SimError {
    SimError::Log(e.to_string())
}

/// The text of an mcap error, with the OS message when there is one: `McapError::Io` displays
/// only "I/O error from writing…", and "No space left on device" is what the user needs to see.
fn describe(e: &McapError) -> String {
    match e {
        McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

/// Checks that a file can be written at `target` and returns the directory it goes in. Runs
/// before the run starts, so a bad `--log` fails in a second instead of after the whole run.
pub fn check_target(target: &Path, overwrite: bool) -> Result<PathBuf, SimError> {
    let shown = target.display();
    if target.as_os_str().is_empty() {
        return Err(log_error("log path is empty"));
    }
    // `Path` drops a trailing '/', so "out/" would otherwise become a file named "out".
    if target.to_string_lossy().ends_with(std::path::MAIN_SEPARATOR) || target.is_dir() {
        return Err(log_error(format!("log path '{shown}' is a directory")));
    }
    if target.file_name().is_none() {
        return Err(log_error(format!("log path '{shown}' has no file name")));
    }
    if let Ok(meta) = std::fs::symlink_metadata(target)
        && meta.file_type().is_symlink()
        && !target.exists()
    {
        let to = std::fs::read_link(target)
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        return Err(log_error(format!(
            "log path '{shown}' is a dangling symbolic link (to '{to}')"
        )));
    }
    if target.exists() && !overwrite {
        return Err(SimError::LogExists(shown.to_string()));
    }
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.exists() {
        return Err(log_error(format!(
            "cannot create log file '{shown}': directory '{}' does not exist",
            dir.display()
        )));
    }
    if !dir.is_dir() {
        return Err(log_error(format!(
            "cannot create log file '{shown}': '{}' is not a directory",
            dir.display()
        )));
    }
    Ok(dir)
}

/// Creates a new, empty temporary file `.<name>.<pid>-<ns>.partial` in `dir`; the unique name
/// keeps concurrent runs writing the same target apart.
fn create_temp(dir: &Path, target: &Path) -> Result<(File, PathBuf), SimError> {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "run.mcap".into());
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let temp = dir.join(format!(".{name}.{}-{stamp}.partial", std::process::id()));
    let file = File::options()
        .write(true)
        .create_new(true)
        .open(&temp)
        .map_err(|e| log_error(format!("cannot create log file in '{}': {e}", dir.display())))?;
    Ok((file, temp))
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
        })
    }

    /// The file the log ends up in.
    pub fn path(&self) -> &Path {
        &self.target
    }

    /// Queues one sample (blocks only if the writer is hundreds of samples behind). If the
    /// writer has stopped on an error (a full disk), the sample is dropped and the run goes on:
    /// losing the log must not lose the run. [`McapLog::finish`] reports the error.
    pub fn push(&mut self, sample: LogSample) -> Result<(), SimError> {
        if self.failed.is_some() {
            return Ok(());
        }
        let Some(tx) = &self.tx else {
            return Err(log_error("the log is already finished"));
        };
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
    pub fn finish(mut self, result: BTreeMap<String, String>) -> Result<PathBuf, SimError> {
        if let Some(failed) = self.failed.take() {
            return Err(log_error(failed));
        }
        let tx = self.tx.take().ok_or_else(|| log_error("the log is already finished"))?;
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
        Ok(self.target.clone())
    }
}

/// Moves a finished file from `temp` to `target`. Without `overwrite`, a hard link does it,
/// which fails if the target appeared meanwhile: nothing is ever clobbered.
fn move_into_place(temp: &Path, target: &Path, overwrite: bool) -> Result<(), SimError> {
    let cannot_move = |e: std::io::Error| log_error(format!("cannot move the log to '{}': {e}", target.display()));
    if overwrite {
        return std::fs::rename(temp, target).map_err(cannot_move);
    }
    match std::fs::hard_link(temp, target) {
        Ok(()) => {
            let _ = std::fs::remove_file(temp);
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(log_error(format!(
            "'{}' appeared during the run and was not replaced; the log is at '{}'",
            target.display(),
            temp.display()
        ))),
        // Some file systems have no hard links: check, then rename (a small race, documented).
        Err(_) => {
            if target.exists() {
                return Err(log_error(format!(
                    "'{}' appeared during the run; the log is at '{}'",
                    target.display(),
                    temp.display()
                )));
            }
            std::fs::rename(temp, target).map_err(cannot_move)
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

impl LogContext {
    /// The context of a run of `setup` on `engine` (with its physics settings, if any).
    pub fn for_run(
        setup: &crate::Setup,
        robot: &bimanual_kinematics::Robot,
        engine: &str,
        physics: Option<&crate::PhysicsSettings>,
        tf_rate_hz: f64,
    ) -> Result<LogContext, SimError> {
        let urdf = robot
            .urdf()
            .ok_or_else(|| {
                SimError::Setup("logging needs a robot loaded from URDF (for /robot_description and /tf)".into())
            })?
            .to_string();
        let joint_names: [[String; DOF]; 2] =
            std::array::from_fn(|a| std::array::from_fn(|i| setup.chains[a].joints()[i].name.clone()));
        let s = &setup.settings;
        let g = &s.gains;
        let mut m = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put("package", format!("bimanual {}", env!("CARGO_PKG_VERSION")));
        put("scenario", setup.scenario.name.clone());
        put("scenario_toml", setup.scenario.source_text.clone());
        put("level", s.level.name().to_string());
        put("engine", engine.to_string());
        put("control_rate_hz", format!("{}", 1.0 / setup.dt));
        put("duration_s", format!("{}", setup.n_steps as f64 * setup.dt));
        put("feedback", format!("{:?}", s.feedback).to_lowercase());
        put("null_space", s.null_space.name().to_string());
        put("discretization", format!("{:?}", s.discretization).to_lowercase());
        put(
            "gains",
            format!(
                r#"{{"velocity_kp":{},"acceleration_kp":{},"acceleration_kd":{},"null_gain":{},"null_damping":{}}}"#,
                g.velocity_kp, g.acceleration_kp, g.acceleration_kd, g.null_gain, g.null_damping
            ),
        );
        if let Some(p) = physics {
            put(
                "physics",
                format!(
                    r#"{{"physics_rate_hz":{},"substeps":{},"pgs_iterations":{},"feedforward":{},"joint_stiffness_nm_per_rad":{:?},"joint_damping_nms_per_rad":{:?}}}"#,
                    p.physics_rate_hz.unwrap_or(1.0 / setup.dt),
                    p.substeps,
                    p.pgs_iterations,
                    p.feedforward,
                    p.stiffness,
                    p.damping
                ),
            );
        }
        put("log_epoch_ns", LOG_EPOCH_NS.to_string());
        let quoted = |v: &[String]| v.iter().map(|n| format!("{n:?}")).collect::<Vec<_>>().join(",");
        put("arm_names", format!("[{}]", quoted(&setup.arm_names)));
        put(
            "joint_names",
            format!("[[{}],[{}]]", quoted(&joint_names[0]), quoted(&joint_names[1])),
        );
        put("tf_rate_hz", format!("{tf_rate_hz}"));
        Ok(LogContext {
            urdf,
            root_frame: robot.root_link().to_string(),
            arm_names: setup.arm_names.clone(),
            joint_names,
            payload_size_m: setup.scenario.payload.size_m,
            control_rate_hz: 1.0 / setup.dt,
            physics: physics.is_some(),
            metadata: m,
        })
    }
}

/// One URDF joint as the `/tf` tree needs it.
#[derive(Debug, Clone)]
struct TfJoint {
    parent: String,
    child: String,
    origin: Pose,
    axis: Vector3<f64>,
    /// (arm, joint) whose angle turns it; None for fixed joints.
    source: Option<(usize, usize)>,
}

#[derive(Debug, Clone)]
struct TfTree {
    joints: Vec<TfJoint>,
}

impl TfTree {
    fn new(c: &LogContext) -> Result<TfTree, SimError> {
        let robot = bimanual_kinematics::urdf::parse(&c.urdf).map_err(|e| SimError::Setup(e.to_string()))?;
        let mut joints = Vec::new();
        for j in &robot.joints {
            let source = (0..2).find_map(|a| c.joint_names[a].iter().position(|n| *n == j.name).map(|k| (a, k)));
            let axis = Vector3::from(j.axis.xyz.0);
            let revolute = matches!(
                j.joint_type,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous
            );
            joints.push(TfJoint {
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                origin: bimanual_kinematics::urdf::origin_pose(&j.origin),
                axis: if revolute { axis.normalize() } else { Vector3::zeros() },
                source: if revolute { source } else { None },
            });
        }
        Ok(TfTree { joints })
    }
}

/// JSON text helpers writing into one reused buffer.
struct Json(String);

impl Json {
    fn num(&mut self, v: f64) {
        if v.is_finite() {
            let _ = write!(self.0, "{v:?}");
        } else {
            self.0.push_str("null");
        }
    }
    fn time(&mut self, ns: u64) {
        let _ = write!(
            self.0,
            r#"{{"sec":{},"nsec":{}}}"#,
            ns / 1_000_000_000,
            ns % 1_000_000_000
        );
    }
    fn vec3(&mut self, v: &[f64]) {
        self.0.push_str(r#"{"x":"#);
        self.num(v[0]);
        self.0.push_str(r#","y":"#);
        self.num(v[1]);
        self.0.push_str(r#","z":"#);
        self.num(v[2]);
        self.0.push('}');
    }
    fn quat(&mut self, q: &UnitQuaternion<f64>) {
        let c = q.coords; // (x, y, z, w)
        self.0.push_str(r#"{"x":"#);
        self.num(c.x);
        self.0.push_str(r#","y":"#);
        self.num(c.y);
        self.0.push_str(r#","z":"#);
        self.num(c.z);
        self.0.push_str(r#","w":"#);
        self.num(c.w);
        self.0.push('}');
    }
    fn pose(&mut self, p: &Pose) {
        self.0.push_str(r#"{"position":"#);
        self.vec3(p.translation.vector.as_slice());
        self.0.push_str(r#","orientation":"#);
        self.quat(&UnitQuaternion::from_rotation_matrix(&p.rotation));
        self.0.push('}');
    }
    fn string(&mut self, s: &str) {
        self.0.push('"');
        for ch in s.chars() {
            match ch {
                '"' => self.0.push_str("\\\""),
                '\\' => self.0.push_str("\\\\"),
                c if (c as u32) < 0x20 => {
                    let _ = write!(self.0, "\\u{:04x}", c as u32);
                }
                c => self.0.push(c),
            }
        }
        self.0.push('"');
    }
}

struct Channels {
    tf: u16,
    joints: u16,
    wrench: [u16; 2],
    desired: u16,
    actual: u16,
    error: u16,
    internal: u16,
    scene: u16,
}

/// Uncompressed bytes per chunk. Chunks are cut here rather than by the mcap writer so that each
/// one is flushed to the OS the moment it is complete: a SIGKILL then loses at most the chunk in
/// progress (about 0.3 s of a 1 kHz physics run).
const CHUNK_BYTES: usize = 1 << 20;

struct Out {
    w: Writer<BufWriter<File>>,
    seq: BTreeMap<u16, u32>,
    /// Message bytes in the chunk being written.
    in_chunk: usize,
}

impl Out {
    fn send(&mut self, channel: u16, t_ns: u64, data: &[u8]) -> Result<(), String> {
        let s = self.seq.entry(channel).or_insert(0);
        *s += 1;
        self.w
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence: *s,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                data,
            )
            .map_err(|e| format!("writing the log failed: {}", describe(&e)))?;
        self.in_chunk += data.len();
        Ok(())
    }

    /// Ends the chunk once it is full. Called between samples only, so every chunk holds whole
    /// samples and a recovered log has every topic up to the same time.
    fn end_chunk_if_full(&mut self) -> Result<(), String> {
        if self.in_chunk >= CHUNK_BYTES {
            self.end_chunk()?;
        }
        Ok(())
    }

    /// Closes the chunk (with its message indexes) and hands the bytes to the OS, so a killed
    /// process leaves every complete chunk in the file. No fsync: that would cost a disk
    /// round-trip per chunk; the page cache survives a killed process, not a power cut.
    fn end_chunk(&mut self) -> Result<(), String> {
        self.in_chunk = 0;
        self.w
            .flush()
            .map_err(|e| format!("writing the log failed: {}", describe(&e)))
    }
}

/// The options of every file bimanual writes: zstd chunks, all indexes, a library string naming
/// bimanual. One compression thread (0 = on the writer thread): the other core runs the sim.
fn write_options(chunk_size: Option<u64>) -> WriteOptions {
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_threads(0)
        .chunk_size(chunk_size)
        .library(format!(
            "bimanual/{} {}",
            env!("CARGO_PKG_VERSION"),
            mcap::LIBRARY_IDENTIFIER
        ))
}

fn write_log(
    file: BufWriter<File>,
    c: LogContext,
    tree: TfTree,
    tf_every: usize,
    rx: Receiver<Msg>,
) -> Result<(), String> {
    let err = |e: McapError| format!("writing the log failed: {}", describe(&e));
    // Chunks are cut by `Out::send` (see CHUNK_BYTES), not by the mcap writer.
    let mut w = write_options(None).create(file).map_err(err)?;
    // Metadata first: writing it later would cut an empty chunk.
    w.write_metadata(&Metadata {
        name: "bimanual.run".into(),
        metadata: c.metadata.clone(),
    })
    .map_err(err)?;
    let none = BTreeMap::new();
    let mut channel = |schema: &str, data: String, topic: &str| -> Result<u16, String> {
        let id = w.add_schema(schema, "jsonschema", data.as_bytes()).map_err(err)?;
        w.add_channel(id, topic, "json", &none).map_err(err)
    };
    let ch = Channels {
        tf: channel("foxglove.FrameTransforms", schemas::frame_transforms(), "/tf")?,
        joints: channel("foxglove.JointStates", schemas::joint_states(), "/joint_states")?,
        wrench: [
            if c.physics {
                channel(
                    "bimanual.WrenchStamped",
                    schemas::wrench(),
                    &format!("/wrench/{}", c.arm_names[0]),
                )?
            } else {
                0
            },
            if c.physics {
                channel(
                    "bimanual.WrenchStamped",
                    schemas::wrench(),
                    &format!("/wrench/{}", c.arm_names[1]),
                )?
            } else {
                0
            },
        ],
        desired: channel("foxglove.PoseInFrame", schemas::pose_in_frame(), "/payload/desired")?,
        actual: channel("foxglove.PoseInFrame", schemas::pose_in_frame(), "/payload/actual")?,
        error: channel("bimanual.TrackingError", schemas::tracking_error(), "/tracking_error")?,
        internal: if c.physics {
            channel("bimanual.InternalForce", schemas::internal_force(), "/internal_force")?
        } else {
            0
        },
        scene: channel("foxglove.SceneUpdate", schemas::scene_update(), "/scene")?,
    };
    let desc_schema = w
        .add_schema("std_msgs/String", "ros1msg", b"string data")
        .map_err(err)?;
    let desc = w
        .add_channel(desc_schema, "/robot_description", "ros1", &none)
        .map_err(err)?;
    let mut out = Out {
        w,
        seq: BTreeMap::new(),
        in_chunk: 0,
    };
    // ROS 1 std_msgs/String: u32 little-endian length, then the UTF-8 bytes.
    let mut bytes = (c.urdf.len() as u32).to_le_bytes().to_vec();
    bytes.extend_from_slice(c.urdf.as_bytes());
    out.send(desc, LOG_EPOCH_NS, &bytes)?;

    let mut j = Json(String::with_capacity(16 * 1024));
    let mut k = 0usize;
    let mut last_t = None;
    let result = loop {
        let msg = match rx.recv() {
            Ok(m) => m,
            Err(_) => {
                // The run side went away without finishing: close the file anyway.
                let mut m = BTreeMap::new();
                m.insert("status".to_string(), "aborted".to_string());
                break m;
            }
        };
        let s = match msg {
            Msg::Sample(s) => s,
            Msg::Finish(m) => break m,
        };
        let t_ns = LOG_EPOCH_NS + (s.t * 1e9).round() as u64;
        if last_t.is_some_and(|l| t_ns <= l) {
            return Err(format!("log time did not increase at t = {} s", s.t));
        }
        last_t = Some(t_ns);
        let at = |e: String| format!("at t = {} s, {e}", s.t);
        write_sample(&mut out, &mut j, &c, &ch, &s, t_ns).map_err(at)?;
        if k.is_multiple_of(tf_every) {
            write_tf(&mut out, &mut j, &c, &tree, &ch, &s, t_ns).map_err(at)?;
            write_scene(&mut out, &mut j, &c, &ch, &s, t_ns).map_err(at)?;
        }
        out.end_chunk_if_full().map_err(at)?;
        k += 1;
    };
    out.w
        .write_metadata(&Metadata {
            name: "bimanual.result".into(),
            metadata: result,
        })
        .map_err(err)?;
    out.w.finish().map_err(err)?;
    let file = out
        .w
        .into_inner()
        .into_inner()
        .map_err(|e| format!("writing the log failed: {}", e.error()))?;
    // The summary is written: make the whole file durable before it is moved into place.
    file.sync_all().map_err(|e| format!("syncing the log failed: {e}"))?;
    Ok(())
}

fn write_sample(
    out: &mut Out,
    j: &mut Json,
    c: &LogContext,
    ch: &Channels,
    s: &LogSample,
    t: u64,
) -> Result<(), String> {
    // /joint_states
    j.0.clear();
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","joints":["#);
    for a in 0..2 {
        for i in 0..DOF {
            if a + i > 0 {
                j.0.push(',');
            }
            j.0.push_str(r#"{"name":"#);
            j.string(&c.joint_names[a][i]);
            j.0.push_str(r#","position":"#);
            j.num(s.q[a][i]);
            j.0.push_str(r#","velocity":"#);
            j.num(s.qd[a][i]);
            if let Some(e) = &s.effort {
                j.0.push_str(r#","effort":"#);
                j.num(e[a][i]);
            }
            j.0.push('}');
        }
    }
    j.0.push_str("]}");
    out.send(ch.joints, t, j.0.as_bytes())?;
    // /wrench/<arm>
    if let (Some(ws), Some(wt)) = (&s.wrench_sensor, &s.wrench_torso) {
        for a in 0..2 {
            j.0.clear();
            j.0.push_str(r#"{"timestamp":"#);
            j.time(t);
            j.0.push_str(r#","frame_id":"#);
            j.string(&format!("{}_ft_sensor", c.arm_names[a]));
            j.0.push_str(r#","force":"#);
            j.vec3(&ws[a][0..3]);
            j.0.push_str(r#","torque":"#);
            j.vec3(&ws[a][3..6]);
            j.0.push_str(r#","torso_frame_id":"#);
            j.string(&c.root_frame);
            j.0.push_str(r#","force_in_torso":"#);
            j.vec3(&wt[a][0..3]);
            j.0.push_str(r#","torque_in_torso":"#);
            j.vec3(&wt[a][3..6]);
            j.0.push('}');
            out.send(ch.wrench[a], t, j.0.as_bytes())?;
        }
    }
    // /payload/desired, /payload/actual
    for (id, p) in [(ch.desired, &s.desired), (ch.actual, &s.actual)] {
        j.0.clear();
        j.0.push_str(r#"{"timestamp":"#);
        j.time(t);
        j.0.push_str(r#","frame_id":"#);
        j.string(&c.root_frame);
        j.0.push_str(r#","pose":"#);
        j.pose(p);
        j.0.push('}');
        out.send(id, t, j.0.as_bytes())?;
    }
    // /tracking_error
    let dp = (s.desired.translation.vector - s.actual.translation.vector) * 1e3;
    let (ex, ez) = crate::summary::euler_errors_deg(&s.desired, &s.actual);
    let angle = bimanual_kinematics::se3::so3_log(&(s.desired.rotation * s.actual.rotation.inverse()))
        .norm()
        .to_degrees();
    j.0.clear();
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","position_mm":"#);
    j.vec3(dp.as_slice());
    j.0.push_str(r#","euler_xyz_deg":"#);
    j.vec3(ex.as_slice());
    j.0.push_str(r#","euler_zyx_deg":"#);
    j.vec3(ez.as_slice());
    j.0.push_str(r#","position_norm_mm":"#);
    j.num(dp.norm());
    j.0.push_str(r#","attitude_deg":"#);
    j.num(angle);
    j.0.push('}');
    out.send(ch.error, t, j.0.as_bytes())?;
    // /internal_force
    if let Some(i) = &s.internal {
        j.0.clear();
        j.0.push_str(r#"{"timestamp":"#);
        j.time(t);
        j.0.push_str(r#","squeeze_n":"#);
        j.num(i[0]);
        j.0.push_str(r#","internal_force_n":"#);
        j.num(i[1]);
        j.0.push_str(r#","internal_moment_nm":"#);
        j.num(i[2]);
        j.0.push('}');
        out.send(ch.internal, t, j.0.as_bytes())?;
    }
    Ok(())
}

fn transform(j: &mut Json, t: u64, parent: &str, child: &str, p: &Pose) {
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","parent_frame_id":"#);
    j.string(parent);
    j.0.push_str(r#","child_frame_id":"#);
    j.string(child);
    j.0.push_str(r#","translation":"#);
    j.vec3(p.translation.vector.as_slice());
    j.0.push_str(r#","rotation":"#);
    j.quat(&UnitQuaternion::from_rotation_matrix(&p.rotation));
    j.0.push('}');
}

fn write_tf(
    out: &mut Out,
    j: &mut Json,
    c: &LogContext,
    tree: &TfTree,
    ch: &Channels,
    s: &LogSample,
    t: u64,
) -> Result<(), String> {
    j.0.clear();
    j.0.push_str(r#"{"transforms":["#);
    for (n, tj) in tree.joints.iter().enumerate() {
        if n > 0 {
            j.0.push(',');
        }
        let q = tj.source.map(|(a, i)| s.q[a][i]).unwrap_or(0.0);
        let turn = if tj.axis.norm() > 0.0 {
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(tj.axis), q)
        } else {
            nalgebra::Rotation3::identity()
        };
        let p = tj.origin * Pose::from_parts(Default::default(), turn);
        transform(j, t, &tj.parent, &tj.child, &p);
    }
    j.0.push(',');
    transform(j, t, &c.root_frame, "payload", &s.actual);
    j.0.push(',');
    transform(j, t, &c.root_frame, "payload_desired", &s.desired);
    j.0.push_str("]}");
    out.send(ch.tf, t, j.0.as_bytes())
}

/// Rotation taking +x onto `v` (for arrows, which point along +x).
fn x_onto(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), v)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI))
}

fn entity_start(j: &mut Json, t: u64, frame: &str, id: &str) {
    j.0.push_str(r#"{"timestamp":"#);
    j.time(t);
    j.0.push_str(r#","frame_id":"#);
    j.string(frame);
    j.0.push_str(r#","id":"#);
    j.string(id);
    j.0.push_str(r#","lifetime":{"sec":0,"nsec":0},"frame_locked":true,"metadata":[]"#);
}

const EMPTY_REST: &str = r#","spheres":[],"cylinders":[],"lines":[],"triangles":[],"texts":[],"models":[]}"#;

fn cube(j: &mut Json, size: &Vector3<f64>, rgba: [f64; 4]) {
    j.0.push_str(r#"{"pose":{"position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}},"size":"#);
    j.vec3(size.as_slice());
    let _ = write!(
        j.0,
        r#","color":{{"r":{},"g":{},"b":{},"a":{}}}}}"#,
        rgba[0], rgba[1], rgba[2], rgba[3]
    );
}

fn arrow(j: &mut Json, v: &Vector3<f64>, metres_per_unit: f64, rgba: [f64; 4]) {
    let len = v.norm() * metres_per_unit;
    j.0.push_str(r#"{"pose":{"position":{"x":0,"y":0,"z":0},"orientation":"#);
    j.quat(&x_onto(v));
    j.0.push_str(r#"},"shaft_length":"#);
    j.num(len);
    let _ = write!(
        j.0,
        r#","shaft_diameter":0.01,"head_length":0.03,"head_diameter":0.025,"color":{{"r":{},"g":{},"b":{},"a":{}}}}}"#,
        rgba[0], rgba[1], rgba[2], rgba[3]
    );
}

/// Force arrows: 5 mm per N; torque arrows: 20 mm per N·m.
const FORCE_SCALE_M_PER_N: f64 = 0.005;
const TORQUE_SCALE_M_PER_NM: f64 = 0.02;

fn write_scene(
    out: &mut Out,
    j: &mut Json,
    c: &LogContext,
    ch: &Channels,
    s: &LogSample,
    t: u64,
) -> Result<(), String> {
    j.0.clear();
    j.0.push_str(r#"{"deletions":[],"entities":["#);
    entity_start(j, t, "payload", "payload");
    j.0.push_str(r#","arrows":[],"cubes":["#);
    cube(j, &c.payload_size_m, [0.85, 0.65, 0.2, 0.9]);
    j.0.push(']');
    j.0.push_str(EMPTY_REST);
    j.0.push(',');
    entity_start(j, t, "payload_desired", "payload_desired");
    j.0.push_str(r#","arrows":[],"cubes":["#);
    cube(j, &c.payload_size_m, [0.3, 0.8, 0.3, 0.25]);
    j.0.push(']');
    j.0.push_str(EMPTY_REST);
    if let Some(ws) = &s.wrench_sensor {
        for (w, arm) in ws.iter().zip(&c.arm_names) {
            j.0.push(',');
            let frame = format!("{arm}_ft_sensor");
            entity_start(j, t, &frame, &format!("{arm}_wrench"));
            j.0.push_str(r#","arrows":["#);
            arrow(
                j,
                &Vector3::new(w[0], w[1], w[2]),
                FORCE_SCALE_M_PER_N,
                [0.9, 0.2, 0.2, 1.0],
            );
            j.0.push(',');
            arrow(
                j,
                &Vector3::new(w[3], w[4], w[5]),
                TORQUE_SCALE_M_PER_NM,
                [0.2, 0.4, 0.95, 1.0],
            );
            j.0.push_str(r#"],"cubes":[]"#);
            j.0.push_str(EMPTY_REST);
        }
    }
    j.0.push_str("]}");
    out.send(ch.scene, t, j.0.as_bytes())
}

// ---------------------------------------------------------------------------------------------
// Recovery of a log whose writer never finished (SIGKILL, power loss, a full disk).

/// What [`recover`] found in the unfinished file and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverReport {
    /// The complete log written.
    pub output: PathBuf,
    pub messages: u64,
    /// Complete chunks read (each holds the messages of a fraction of a second).
    pub chunks: u64,
    /// Log time (ns) of the first and last message recovered.
    pub first_ns: u64,
    pub last_ns: u64,
    /// Bytes at the end that did not form a complete record: the chunk the run was writing.
    pub dropped_bytes: u64,
    /// Chunks skipped because their checksum or compression was damaged.
    pub bad_chunks: u64,
    /// The file already had its data end record (it was finished, only not moved into place).
    pub was_complete: bool,
}

/// A chunk claiming more than this uncompressed is damaged (bimanual writes 1 MiB chunks); the
/// limit keeps a garbled size field from asking for gigabytes of memory.
const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// Reads `partial` (a `.partial` file of a killed run, or any MCAP file) up to its last complete
/// chunk and writes what it holds as a complete, indexed MCAP at `out`, with a `bimanual.recovery`
/// metadata record (and a `bimanual.result` saying it was recovered, if the run wrote none).
/// `out` is never replaced unless `overwrite` is set.
pub fn recover(partial: &Path, out: &Path, overwrite: bool) -> Result<RecoverReport, SimError> {
    let source = partial.display();
    if partial.is_dir() {
        return Err(log_error(format!("'{source}' is a directory, not a log file")));
    }
    let mut file = File::open(partial).map_err(|e| log_error(format!("cannot open '{source}': {e}")))?;
    let len = file
        .metadata()
        .map_err(|e| log_error(format!("cannot read '{source}': {e}")))?
        .len();
    let dir = check_target(out, overwrite)?;
    let (temp_file, temp) = create_temp(&dir, out)?;
    let outcome = salvage(&mut file, len, partial, BufWriter::with_capacity(1 << 20, temp_file));
    match outcome {
        Ok(mut report) => match move_into_place(&temp, out, overwrite) {
            Ok(()) => {
                report.output = out.to_path_buf();
                Ok(report)
            }
            Err(e) => {
                let _ = std::fs::remove_file(&temp);
                Err(e)
            }
        },
        Err(e) => {
            let _ = std::fs::remove_file(&temp);
            Err(e)
        }
    }
}

/// Copies every complete record of `src` into a new MCAP written to `dst`, then finishes and
/// syncs it.
fn salvage(src: &mut File, len: u64, name: &Path, dst: BufWriter<File>) -> Result<RecoverReport, SimError> {
    let shown = name.display().to_string();
    let write_err = |e: McapError| log_error(format!("writing the recovered log failed: {}", describe(&e)));
    let w = write_options(Some(CHUNK_BYTES as u64)).create(dst).map_err(write_err)?;
    let mut s = Salvage {
        w,
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        report: RecoverReport {
            output: PathBuf::new(),
            messages: 0,
            chunks: 0,
            first_ns: u64::MAX,
            last_ns: 0,
            dropped_bytes: 0,
            bad_chunks: 0,
            was_complete: false,
        },
        has_result: false,
    };
    let read_to = read_records(src, len, &shown, &mut s)?;
    if s.report.messages == 0 {
        return Err(log_error(format!(
            "'{shown}' holds no complete chunk of messages (the run stopped before its first \
             chunk was written); nothing to recover"
        )));
    }
    s.report.dropped_bytes = if s.report.was_complete {
        0
    } else {
        len.saturating_sub(read_to)
    };
    s.write_closing_metadata(&shown).map_err(write_err)?;
    s.w.finish().map_err(write_err)?;
    let file =
        s.w.into_inner()
            .into_inner()
            .map_err(|e| log_error(format!("writing the recovered log failed: {}", e.error())))?;
    file.sync_all()
        .map_err(|e| log_error(format!("syncing the recovered log failed: {e}")))?;
    Ok(s.report)
}

/// Streams the records of `src` into `s` until the data section ends or a record is torn or
/// garbled. Returns the offset just past the last good record.
fn read_records(src: &mut File, len: u64, shown: &str, s: &mut Salvage) -> Result<u64, SimError> {
    let limit = usize::try_from(len).unwrap_or(usize::MAX);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_emit_chunks(true)
            .with_record_length_limit(limit),
    );
    let mut read_to = mcap::MAGIC.len() as u64;
    let mut records = 0u64;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = reader.insert(need);
                let n = src
                    .read(buf)
                    .map_err(|e| log_error(format!("reading '{shown}' failed: {e}")))?;
                reader.notify_read(n);
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                let size = 9 + data.len() as u64; // opcode (1 byte), length (8 bytes), body
                match s.take(opcode, data)? {
                    Flow::Next => {}
                    Flow::DataEnd => break,
                    // A garbled body in an intact frame: the bytes after it are suspect too.
                    Flow::Garbled => break,
                }
                records += 1;
                read_to += size;
            }
            Err(McapError::BadMagic) if records == 0 => {
                return Err(log_error(format!(
                    "'{shown}' is not an MCAP file (no MCAP magic at its start)"
                )));
            }
            // The torn tail: everything before it is kept.
            Err(_) => break,
        }
    }
    if records == 0 {
        return Err(log_error(format!(
            "'{shown}' is empty or holds no complete MCAP record"
        )));
    }
    Ok(read_to)
}

/// The records inside one chunk, or None if any part of it is damaged.
///
/// `mcap::read::ChunkReader` sets no length limit, so a garbled record length inside a chunk
/// makes it allocate that many bytes (an abort, found by the garbling test). Instead the chunk is
/// fed as a one-record stream to a `LinearReader` with a limit, which also checks the chunk's
/// CRC before it yields anything.
fn chunk_records(body: &[u8]) -> Option<Vec<Record<'static>>> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(MAX_CHUNK_BYTES as usize),
    );
    let mut record = Vec::with_capacity(9 + body.len());
    record.push(mcap::records::op::CHUNK);
    record.extend_from_slice(&(body.len() as u64).to_le_bytes());
    record.extend_from_slice(body);
    let mut input = &record[..];
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            LinearReadEvent::Record { opcode, data } => {
                out.push(mcap::parse_record(opcode, data).ok()?.into_owned());
            }
        }
    }
    Some(out)
}

/// What to do after a top-level record.
enum Flow {
    Next,
    /// The data section is over (the source was finished).
    DataEnd,
    /// The record did not parse: stop before it.
    Garbled,
}

/// The recovered file being written, and the source's schema and channel ids mapped to its own.
struct Salvage {
    w: Writer<BufWriter<File>>,
    schemas: BTreeMap<u16, u16>,
    channels: BTreeMap<u16, u16>,
    report: RecoverReport,
    has_result: bool,
}

impl Salvage {
    /// Takes one top-level record.
    fn take(&mut self, opcode: u8, data: &[u8]) -> Result<Flow, SimError> {
        let write_err = |e: McapError| log_error(format!("writing the recovered log failed: {}", describe(&e)));
        let Ok(record) = mcap::parse_record(opcode, data) else {
            return Ok(Flow::Garbled);
        };
        match record {
            Record::Chunk { .. } => self.take_chunk(data)?,
            Record::Metadata(m) => {
                self.has_result |= m.name == "bimanual.result";
                self.w.write_metadata(&m).map_err(write_err)?;
            }
            Record::Attachment { header, data, .. } => {
                let a = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                };
                self.w.attach(&a).map_err(write_err)?;
            }
            Record::DataEnd(_) | Record::Footer(_) => {
                self.report.was_complete = true;
                return Ok(Flow::DataEnd);
            }
            other => self.take_plain(other)?,
        }
        Ok(Flow::Next)
    }

    /// A chunk counts only if all of it decompresses and its checksum matches. `body` is the
    /// chunk record without its opcode and length.
    fn take_chunk(&mut self, body: &[u8]) -> Result<(), SimError> {
        match chunk_records(body) {
            Some(records) => {
                self.report.chunks += 1;
                for r in records {
                    self.take_plain(r)?;
                }
            }
            None => self.report.bad_chunks += 1,
        }
        Ok(())
    }

    /// Schemas, channels and messages (in a chunk or not); other records are dropped (indexes
    /// and statistics are rebuilt by the writer).
    fn take_plain(&mut self, record: Record<'_>) -> Result<(), SimError> {
        let write_err = |e: McapError| log_error(format!("writing the recovered log failed: {}", describe(&e)));
        match record {
            Record::Schema { header, data } if header.id != 0 => {
                let id = self
                    .w
                    .add_schema(&header.name, &header.encoding, &data)
                    .map_err(write_err)?;
                self.schemas.insert(header.id, id);
            }
            Record::Channel(c) => {
                // A channel whose schema never arrived cannot be written faithfully: skip it.
                let schema = match c.schema_id {
                    0 => Some(0),
                    id => self.schemas.get(&id).copied(),
                };
                if let Some(schema) = schema {
                    let id = self
                        .w
                        .add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)
                        .map_err(write_err)?;
                    self.channels.insert(c.id, id);
                }
            }
            Record::Message { header, data } => {
                if let Some(&channel_id) = self.channels.get(&header.channel_id) {
                    let h = MessageHeader { channel_id, ..header };
                    self.w.write_to_known_channel(&h, &data).map_err(write_err)?;
                    let r = &mut self.report;
                    r.messages += 1;
                    r.first_ns = r.first_ns.min(header.log_time);
                    r.last_ns = r.last_ns.max(header.log_time);
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// `bimanual.recovery` (always) and `bimanual.result` (if the run never wrote one), so every
    /// reader sees that this file was recovered, not finished.
    fn write_closing_metadata(&mut self, source: &str) -> Result<(), McapError> {
        let r = &self.report;
        let end_s = r.last_ns.saturating_sub(LOG_EPOCH_NS) as f64 * 1e-9;
        let status = format!(
            "recovered from a partial log: the run stopped (killed, or its disk full) after t = {end_s:.3} s; \
             messages up to then are kept, the run's summary is missing"
        );
        let mut recovery = BTreeMap::new();
        recovery.insert("source".to_string(), source.to_string());
        recovery.insert("status".to_string(), status.clone());
        recovery.insert("messages".to_string(), r.messages.to_string());
        recovery.insert("chunks".to_string(), r.chunks.to_string());
        recovery.insert("bad_chunks".to_string(), r.bad_chunks.to_string());
        recovery.insert("dropped_bytes".to_string(), r.dropped_bytes.to_string());
        recovery.insert("end_time_s".to_string(), format!("{end_s}"));
        self.w.write_metadata(&Metadata {
            name: "bimanual.recovery".into(),
            metadata: recovery,
        })?;
        if !self.has_result {
            let mut result = BTreeMap::new();
            result.insert("status".to_string(), status);
            result.insert("end_time_s".to_string(), format!("{end_s}"));
            self.w.write_metadata(&Metadata {
                name: "bimanual.result".into(),
                metadata: result,
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh directory under the system temp dir (no tempfile crate in this workspace).
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("bimanual-log-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    pub(super) fn context() -> LogContext {
        let names = |arm: &str| std::array::from_fn(|i| format!("{arm}_j{}", i + 1));
        LogContext {
            urdf: bimanual_humanoid::URDF.to_string(),
            root_frame: "torso".into(),
            arm_names: ["left".into(), "right".into()],
            joint_names: [names("left"), names("right")],
            payload_size_m: Vector3::new(0.3, 0.2, 0.1),
            control_rate_hz: 1000.0,
            physics: true,
            metadata: BTreeMap::from([("scenario".to_string(), "test".to_string())]),
        }
    }

    pub(super) fn sample(k: usize) -> LogSample {
        let x = k as f64 * 1e-3;
        LogSample {
            t: x,
            q: [[x; DOF]; 2],
            qd: [[1.0; DOF]; 2],
            effort: Some([[2.0; DOF]; 2]),
            desired: Pose::identity(),
            actual: Pose::translation(x, 0.0, 0.0),
            wrench_sensor: Some([[x; 6]; 2]),
            wrench_torso: Some([[x; 6]; 2]),
            internal: Some([1.0, 2.0, 3.0]),
        }
    }

    /// A finished log of `n` samples at 1 kHz.
    fn write(path: &Path, n: usize) -> PathBuf {
        let mut log = McapLog::create(&LogOptions::new(path), context()).unwrap();
        for k in 0..n {
            log.push(sample(k)).unwrap();
        }
        log.finish(BTreeMap::from([("status".to_string(), "complete".to_string())]))
            .unwrap()
    }

    /// (channel topic, log time) of every message, in file order.
    fn messages(bytes: &[u8]) -> Vec<(String, u64)> {
        mcap::MessageStream::new(bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time)
            })
            .collect()
    }

    fn metadata(bytes: &[u8], name: &str) -> BTreeMap<String, String> {
        let summary = mcap::Summary::read(bytes).unwrap().unwrap();
        let index = summary.metadata_indexes.iter().find(|i| i.name == name).unwrap();
        mcap::read::metadata(bytes, index).unwrap().metadata
    }

    #[test]
    fn a_truncated_log_recovers_every_complete_chunk_and_only_those() {
        let dir = scratch("truncated");
        let full = write(&dir.join("full.mcap"), 1500);
        let bytes = std::fs::read(&full).unwrap();
        let all = messages(&bytes);
        let cut = dir.join("cut.partial");
        let out = dir.join("out.mcap");
        let mut last = 0;
        for frac in [0.3, 0.5, 0.7, 0.9] {
            let n = (bytes.len() as f64 * frac) as usize;
            std::fs::write(&cut, &bytes[..n]).unwrap();
            let report = recover(&cut, &out, true).unwrap();
            let got = std::fs::read(&out).unwrap();
            let kept = messages(&got);
            // A prefix of the original, growing with the cut, each chunk whole.
            assert_eq!(kept[..], all[..kept.len()], "cut at {frac}");
            assert!(
                kept.len() as u64 == report.messages && kept.len() >= last,
                "cut at {frac}"
            );
            if frac == 0.3 {
                assert!(kept.len() < all.len(), "a cut through the data loses the torn chunk");
            }
            assert!(report.chunks >= 1 && report.dropped_bytes > 0 && !report.was_complete);
            assert_eq!(report.last_ns, kept.last().unwrap().1);
            last = kept.len();
            let result = metadata(&got, "bimanual.result");
            assert!(
                result["status"].starts_with("recovered from a partial log"),
                "{result:?}"
            );
            assert_eq!(metadata(&got, "bimanual.run")["scenario"], "test");
        }
        // A finished file loses nothing and keeps its own result.
        let report = recover(&full, &out, true).unwrap();
        assert!(report.was_complete && report.dropped_bytes == 0);
        let got = std::fs::read(&out).unwrap();
        assert_eq!(messages(&got), all);
        assert_eq!(metadata(&got, "bimanual.result")["status"], "complete");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A tiny xorshift generator: reproducible garbage without a rand dependency.
    fn xorshift(state: &mut u64) -> u64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        *state
    }

    #[test]
    fn recovery_never_panics_on_truncated_or_garbled_bytes() {
        let dir = scratch("garbled");
        let full = write(&dir.join("full.mcap"), 800);
        let bytes = std::fs::read(&full).unwrap();
        let bad = dir.join("bad.partial");
        let out = dir.join("out.mcap");
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut recovered = 0;
        for round in 0..400 {
            let mut b = bytes.clone();
            match round % 4 {
                // truncated anywhere, including inside the magic and the header
                0 => b.truncate((xorshift(&mut rng) % bytes.len() as u64) as usize),
                // bytes flipped
                1 => {
                    for _ in 0..1 + xorshift(&mut rng) % 16 {
                        let i = (xorshift(&mut rng) % b.len() as u64) as usize;
                        b[i] ^= 1 + (xorshift(&mut rng) % 255) as u8;
                    }
                }
                // a run of 0xff (a record length of 2^64 - 1) or zeros
                2 => {
                    let i = (xorshift(&mut rng) % b.len() as u64) as usize;
                    let fill = if round % 8 == 2 { 0xff } else { 0 };
                    let end = (i + 64).min(b.len());
                    b[i..end].fill(fill);
                }
                // the magic followed by noise
                _ => {
                    b.truncate(8 + (xorshift(&mut rng) % 4096) as usize);
                    for x in &mut b[8..] {
                        *x = xorshift(&mut rng) as u8;
                    }
                }
            }
            std::fs::write(&bad, &b).unwrap();
            if recover(&bad, &out, true).is_ok() {
                recovered += 1;
                // Whatever was recovered reads back as a valid MCAP.
                let got = std::fs::read(&out).unwrap();
                assert!(mcap::Summary::read(&got).unwrap().is_some());
                for m in mcap::MessageStream::new(&got).unwrap() {
                    m.unwrap();
                }
            }
        }
        assert!(recovered > 0);
        for junk in [&b""[..], b"\x89MCAP0\r\n", b"not an mcap file at all"] {
            std::fs::write(&bad, junk).unwrap();
            let e = recover(&bad, &out, true).unwrap_err().to_string();
            assert!(e.contains("bad.partial"), "{e}");
        }
        std::fs::write(&bad, b"not an mcap file at all").unwrap();
        let e = recover(&bad, &out, true).unwrap_err().to_string();
        assert!(e.contains("not an MCAP file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn recovery_never_replaces_its_output_unless_asked() {
        let dir = scratch("noclobber");
        let full = write(&dir.join("full.mcap"), 300);
        let out = dir.join("out.mcap");
        std::fs::write(&out, b"precious").unwrap();
        let e = recover(&full, &out, false).unwrap_err();
        assert!(matches!(e, SimError::LogExists(_)), "{e}");
        assert_eq!(std::fs::read(&out).unwrap(), b"precious");
        let e = recover(&dir.join("missing.partial"), &dir.join("x.mcap"), false).unwrap_err();
        assert!(e.to_string().contains("cannot open") && e.to_string().contains("missing.partial"));
        let e = recover(&dir, &dir.join("x.mcap"), false).unwrap_err();
        assert!(e.to_string().contains("is a directory"), "{e}");
        // No temporary files left behind by the failures.
        let mut names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        names.sort();
        assert_eq!(names, ["full.mcap", "out.mcap"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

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
    fn bad_log_targets_fail_before_the_run_and_say_what_is_wrong() {
        let dir = scratch("targets");
        let err = |p: &Path, overwrite: bool| check_target(p, overwrite).unwrap_err().to_string();
        assert_eq!(err(Path::new(""), false), "log path is empty");
        assert!(err(&dir, true).contains("is a directory"));
        let slash = PathBuf::from(format!("{}/new/", dir.display()));
        assert!(err(&slash, false).contains("is a directory"));
        let e = err(&dir.join("no/such/run.mcap"), false);
        assert!(
            e.contains("cannot create log file") && e.contains("does not exist"),
            "{e}"
        );
        std::fs::write(dir.join("file"), b"").unwrap();
        assert!(err(&dir.join("file/run.mcap"), false).contains("is not a directory"));
        assert!(matches!(
            check_target(&dir.join("file"), false),
            Err(SimError::LogExists(_))
        ));
        assert!(check_target(&dir.join("file"), true).is_ok());
        #[cfg(unix)]
        {
            let link = dir.join("link.mcap");
            std::os::unix::fs::symlink(dir.join("gone.mcap"), &link).unwrap();
            let e = err(&link, true);
            assert!(e.contains("dangling symbolic link") && e.contains("gone.mcap"), "{e}");
        }
        // create() checks too, and leaves nothing behind.
        assert!(McapLog::create(&LogOptions::new(""), context()).is_err());
        assert!(McapLog::create(&LogOptions::new(dir.join("no/run.mcap")), context()).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[cfg(test)]
mod throughput {
    /// `cargo test --release -p bimanual-sim writer_throughput -- --ignored --nocapture`: the
    /// writer's time for 10 s of a 1 kHz physics run (compare chunking policies with it).
    #[test]
    #[ignore]
    fn writer_throughput() {
        let dir = std::env::temp_dir().join(format!("bimanual-log-throughput-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let path = dir.join("t.mcap");
            let _ = std::fs::remove_file(&path);
            let start = std::time::Instant::now();
            let mut log = super::McapLog::create(&super::LogOptions::new(&path), super::tests::context()).unwrap();
            for k in 0..10_001 {
                log.push(super::tests::sample(k)).unwrap();
            }
            log.finish(Default::default()).unwrap();
            best = best.min(start.elapsed().as_secs_f64());
        }
        println!("writer: best of 5, {:.1} ms for 10 001 samples", best * 1e3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
