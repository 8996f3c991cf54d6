//! MCAP logs of a run that open in Foxglove, written from Rust while the run goes.
//!
//! A writer thread on the other core formats and compresses the messages (zstd chunks), so the control and
//! physics loop only copies one fixed-size sample per step into a bounded channel (no
//! allocation, no I/O). The file is written under a temporary name next to the target and moved
//! into place when the log is finished, which happens on success, on error and on Ctrl-C alike,
//! so what was written is always a complete, indexed file. An existing file is never replaced
//! unless `overwrite` is set.
//!
//! Log time = publish time = every message's own `timestamp` = [`LOG_EPOCH_NS`] + sim time.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use bimanual_kinematics::se3::Pose;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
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
    /// Set when the writer stopped on an error mid-run.
    failed: Option<String>,
}

fn log_error(e: impl std::fmt::Display) -> SimError {
    SimError::Log(e.to_string())
}

impl McapLog {
    /// Creates the temporary file and starts the writer. Fails before anything is written if
    /// the target exists and `overwrite` is not set, or its directory does not exist.
    pub fn create(options: &LogOptions, context: LogContext) -> Result<McapLog, SimError> {
        let target = options.path.clone();
        if target.is_dir() {
            return Err(log_error(format!("log path '{}' is a directory", target.display())));
        }
        if target.exists() && !options.overwrite {
            return Err(SimError::LogExists(target.display().to_string()));
        }
        if !(options.tf_rate_hz.is_finite() && options.tf_rate_hz > 0.0) {
            return Err(SimError::Setup(format!(
                "log tf_rate_hz must be positive, got {}",
                options.tf_rate_hz
            )));
        }
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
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
        let tree = TfTree::new(&context)?;
        let tf_every = ((context.control_rate_hz / options.tf_rate_hz).round() as usize).max(1);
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
            target,
            overwrite: options.overwrite,
            failed: None,
        })
    }

    /// The file the log ends up in.
    pub fn path(&self) -> &Path {
        &self.target
    }

    /// Queues one sample (blocks only if the writer is hundreds of samples behind).
    pub fn push(&mut self, sample: LogSample) -> Result<(), SimError> {
        let Some(tx) = &self.tx else {
            return Err(log_error("the log is already finished"));
        };
        if tx.send(Msg::Sample(sample)).is_err() {
            // The writer stopped: its error says why.
            return Err(self.writer_error());
        }
        Ok(())
    }

    /// The writer stopped early: its error, and where the unfinished file is.
    fn writer_error(&mut self) -> SimError {
        self.tx = None;
        let why = match self.thread.take().map(|t| t.join()) {
            Some(Ok(Err(e))) => e,
            Some(Err(_)) => "the log writer thread panicked".to_string(),
            _ => "the log writer stopped".to_string(),
        };
        let msg = format!(
            "{why}; the unfinished log (not indexed) is at '{}'",
            self.temp.display()
        );
        self.failed = Some(msg.clone());
        log_error(msg)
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
                    "{e} (partial log kept at '{}')",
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
        self.move_into_place()?;
        Ok(self.target.clone())
    }

    fn move_into_place(&self) -> Result<(), SimError> {
        if self.overwrite {
            std::fs::rename(&self.temp, &self.target)
                .map_err(|e| log_error(format!("cannot move the log to '{}': {e}", self.target.display())))?;
            return Ok(());
        }
        // A hard link fails if the target appeared meanwhile: nothing is ever clobbered.
        match std::fs::hard_link(&self.temp, &self.target) {
            Ok(()) => {
                let _ = std::fs::remove_file(&self.temp);
                Ok(())
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(log_error(format!(
                "'{}' appeared during the run and was not replaced; the log is at '{}'",
                self.target.display(),
                self.temp.display()
            ))),
            Err(_) => {
                if self.target.exists() {
                    return Err(log_error(format!(
                        "'{}' appeared during the run; the log is at '{}'",
                        self.target.display(),
                        self.temp.display()
                    )));
                }
                std::fs::rename(&self.temp, &self.target)
                    .map_err(|e| log_error(format!("cannot move the log to '{}': {e}", self.target.display())))
            }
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
                let _ = self.move_into_place();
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

struct Out {
    w: Writer<BufWriter<File>>,
    seq: BTreeMap<u16, u32>,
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
            .map_err(|e| format!("writing the log failed: {e}"))
    }
}

fn write_log(
    file: BufWriter<File>,
    c: LogContext,
    tree: TfTree,
    tf_every: usize,
    rx: Receiver<Msg>,
) -> Result<(), String> {
    let err = |e: mcap::McapError| format!("writing the log failed: {e}");
    let mut w = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_threads(0)
        .chunk_size(Some(1 << 20))
        .library(format!(
            "bimanual/{} {}",
            env!("CARGO_PKG_VERSION"),
            mcap::LIBRARY_IDENTIFIER
        ))
        .create(file)
        .map_err(err)?;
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
        write_sample(&mut out, &mut j, &c, &ch, &s, t_ns)?;
        if k % tf_every == 0 {
            write_tf(&mut out, &mut j, &c, &tree, &ch, &s, t_ns)?;
            write_scene(&mut out, &mut j, &c, &ch, &s, t_ns)?;
        }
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
        for a in 0..2 {
            j.0.push(',');
            let frame = format!("{}_ft_sensor", c.arm_names[a]);
            entity_start(j, t, &frame, &format!("{}_wrench", c.arm_names[a]));
            j.0.push_str(r#","arrows":["#);
            arrow(
                j,
                &Vector3::new(ws[a][0], ws[a][1], ws[a][2]),
                FORCE_SCALE_M_PER_N,
                [0.9, 0.2, 0.2, 1.0],
            );
            j.0.push(',');
            arrow(
                j,
                &Vector3::new(ws[a][3], ws[a][4], ws[a][5]),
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
