//! The writer thread: takes samples from a bounded channel, encodes every topic once (protobuf),
//! and hands the bytes to the MCAP file (zstd chunks cut between samples and handed to the OS as
//! each is complete) and to the live view.

use std::collections::BTreeMap;
use std::sync::mpsc::{Receiver, SyncSender};

use foxglove::Encode;
use foxglove::messages::{FrameTransforms, JointStates, PoseInFrame, SceneUpdate};
use mcap::records::{MessageHeader, Metadata};
use mcap::{McapError, WriteOptions, Writer};

use super::encode::SampleMessages;
use super::live::Live;
use super::messages::{InternalForce, TrackingError, WrenchStamped};
use super::positioned::PositionedFile;
use super::scene::Scene;
use super::tf::TfTree;
use super::topics::{self, Every, TOPIC_COUNT, Topic};
use super::{LOG_EPOCH_NS, LogCompression, LogContext, LogSample};

/// Samples with their indices among all the run pushed (see `RunLog::pushed`).
pub(super) type Batch = Vec<(u64, LogSample)>;

pub(super) enum Msg {
    /// Samples in time order. The writer hands the emptied vector back on the free channel, so
    /// batches are reused, not allocated, once a few are in flight.
    Batch(Batch),
    Finish(BTreeMap<String, String>),
}

/// The text of an mcap error, with the OS message when there is one: `McapError::Io` displays
/// only "I/O error from writing…", and "No space left on device" is what the user needs to see.
pub(super) fn describe(e: &McapError) -> String {
    match e {
        McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

/// Every topic this run logs: (topic, name, schema). The wrench topics and `/internal_force`
/// only with physics.
pub(super) fn topic_list(c: &LogContext) -> Vec<(Topic, String, foxglove::Schema)> {
    let schema = |s: Option<foxglove::Schema>| s.expect("every logged message has a schema");
    let mut list = vec![
        (
            topics::DESCRIPTION,
            "/robot_description".to_string(),
            foxglove::Schema::new("std_msgs/String", "ros1msg", b"string data".to_vec()),
        ),
        (topics::TF, "/tf".into(), schema(FrameTransforms::get_schema())),
        (
            topics::JOINTS,
            "/joint_states".into(),
            schema(JointStates::get_schema()),
        ),
    ];
    if c.physics {
        for a in 0..2 {
            list.push((
                topics::WRENCH[a],
                format!("/wrench/{}", c.arm_names[a]),
                schema(WrenchStamped::get_schema()),
            ));
        }
    }
    list.push((
        topics::DESIRED,
        "/payload/desired".into(),
        schema(PoseInFrame::get_schema()),
    ));
    list.push((
        topics::ACTUAL,
        "/payload/actual".into(),
        schema(PoseInFrame::get_schema()),
    ));
    list.push((
        topics::ERROR,
        "/tracking_error".into(),
        schema(TrackingError::get_schema()),
    ));
    if c.physics {
        list.push((
            topics::INTERNAL,
            "/internal_force".into(),
            schema(InternalForce::get_schema()),
        ));
    }
    list.push((topics::SCENE, "/scene".into(), schema(SceneUpdate::get_schema())));
    list
}

/// The ROS 1 `std_msgs/String` of the URDF: u32 little-endian length, then the UTF-8 bytes.
pub(super) fn description_message(urdf: &str) -> Vec<u8> {
    let mut bytes = (urdf.len() as u32).to_le_bytes().to_vec();
    bytes.extend_from_slice(urdf.as_bytes());
    bytes
}

/// Uncompressed bytes per chunk. Chunks are cut here rather than by the mcap writer so that each
/// one is flushed to the OS the moment it is complete: a SIGKILL then loses at most the chunk in
/// progress (about 0.2 s of a 1 kHz physics run at full rate: 1.3 kB of protobuf per sample).
pub(super) const CHUNK_BYTES: usize = 256 << 10;

/// The MCAP file being written.
pub(super) struct Out {
    w: Writer<PositionedFile>,
    channel: [Option<u16>; TOPIC_COUNT],
    seq: [u32; TOPIC_COUNT],
    /// Message bytes in the chunk being written.
    in_chunk: usize,
}

impl Out {
    fn send(&mut self, topic: Topic, t_ns: u64, data: &[u8]) -> Result<(), String> {
        let Some(channel_id) = self.channel[topic.index()] else {
            return Ok(());
        };
        let s = &mut self.seq[topic.index()];
        *s += 1;
        self.w
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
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

/// Where the encoded messages go: the file, the live view, or both.
struct Sinks {
    file: Option<Out>,
    live: Option<Live>,
}

impl Sinks {
    /// Whether anyone takes `topic`: the file always, the live view only while a client
    /// subscribes to it (so a live-only run with nobody watching encodes nothing).
    fn wants(&self, topic: Topic) -> bool {
        self.file.is_some() || self.live.as_ref().is_some_and(|l| l.wants(topic))
    }

    fn send(&mut self, topic: Topic, t_ns: u64, data: &[u8]) -> Result<(), String> {
        if let Some(live) = &self.live {
            live.send(topic, t_ns, data);
        }
        match &mut self.file {
            Some(out) => out.send(topic, t_ns, data),
            None => Ok(()),
        }
    }
}

/// zstd's level for log chunks: its fast level 3 (`zstd --fast=3`). Measured on a full-rate
/// 10 s Rapier log (callgrind, after mcap patches 1 and 2; docs/benchmarks.md): the log costs
/// +17.7 % of the run's instructions at −3, +21.4 % at −1 and +29.8 % at zstd's default 3, for
/// 12 % more bytes than at 3. The mcap CLI's `mcap compress` rewrites a log with its own
/// settings after the run.
pub const ZSTD_LEVEL: i32 = -3;

/// The options of every file bimanual writes: chunks compressed as asked (zstd at
/// [`ZSTD_LEVEL`]), all indexes, a library string naming bimanual. One compression thread
/// (0 = on the writer thread): the other core runs the sim.
pub(super) fn write_options(chunk_size: Option<u64>, compression: LogCompression) -> WriteOptions {
    WriteOptions::new()
        .compression(compression.mcap())
        .zstd_level(ZSTD_LEVEL)
        .compression_threads(0)
        .chunk_size(chunk_size)
        .library(format!(
            "bimanual/{} {}",
            env!("CARGO_PKG_VERSION"),
            mcap::LIBRARY_IDENTIFIER
        ))
}

/// Opens the MCAP file: the `bimanual.run` metadata, every schema and channel, and the robot
/// description at the first instant.
fn open_file(file: PositionedFile, compression: LogCompression, c: &LogContext) -> Result<Out, String> {
    let err = |e: McapError| format!("writing the log failed: {}", describe(&e));
    // Chunks are cut by `Out::send` (see CHUNK_BYTES), not by the mcap writer.
    let mut w = write_options(None, compression).create(file).map_err(err)?;
    // Metadata first: writing it later would cut an empty chunk.
    w.write_metadata(&Metadata {
        name: "bimanual.run".into(),
        metadata: c.metadata.clone(),
    })
    .map_err(err)?;
    let none = BTreeMap::new();
    let mut channel = [None; TOPIC_COUNT];
    for (topic, name, schema) in topic_list(c) {
        let id = w
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .map_err(err)?;
        let encoding = if topic == topics::DESCRIPTION {
            "ros1"
        } else {
            "protobuf"
        };
        channel[topic.index()] = Some(w.add_channel(id, &name, encoding, &none).map_err(err)?);
    }
    let mut out = Out {
        w,
        channel,
        seq: [0; TOPIC_COUNT],
        in_chunk: 0,
    };
    out.send(topics::DESCRIPTION, LOG_EPOCH_NS, &description_message(&c.urdf))?;
    Ok(out)
}

/// Writes the closing metadata (`bimanual.result`) and the summary, and makes the file durable.
fn close_file(mut out: Out, result: BTreeMap<String, String>) -> Result<(), String> {
    let err = |e: McapError| format!("writing the log failed: {}", describe(&e));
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
        .into_file()
        .map_err(|e| format!("writing the log failed: {e}"))?;
    // The summary is written: make the whole file durable before it is moved into place.
    file.sync_all().map_err(|e| format!("syncing the log failed: {e}"))?;
    Ok(())
}

/// The encoders of the sampled topics and the buffer they share.
struct Encoders {
    messages: SampleMessages,
    tree: TfTree,
    scene: Scene,
    buf: Vec<u8>,
    /// The index of the last sample each topic was written at.
    written_at: [Option<u64>; TOPIC_COUNT],
}

impl Encoders {
    /// Writes sample `s` (index `k`, log time `t`) to every topic `due` says, that a sink takes.
    fn write(
        &mut self,
        sinks: &mut Sinks,
        k: u64,
        s: &LogSample,
        t: u64,
        due: impl Fn(Topic) -> bool,
    ) -> Result<(), String> {
        let at = |e: String| format!("at t = {} s, {e}", s.t);
        let buf = &mut self.buf;
        let mut send = |sinks: &mut Sinks, topic: Topic, data: Option<&[u8]>| -> Result<(), String> {
            match data {
                Some(data) => {
                    self.written_at[topic.index()] = Some(k);
                    sinks.send(topic, t, data).map_err(at)
                }
                None => Ok(()),
            }
        };
        let go = |topic: Topic, sinks: &Sinks| due(topic) && sinks.wants(topic);
        if go(topics::JOINTS, sinks) {
            send(sinks, topics::JOINTS, Some(self.messages.joints(s, t, buf)))?;
        }
        for a in 0..2 {
            if go(topics::WRENCH[a], sinks) {
                send(sinks, topics::WRENCH[a], self.messages.wrench(a, s, t, buf))?;
            }
        }
        if go(topics::INTERNAL, sinks) {
            send(sinks, topics::INTERNAL, self.messages.internal(s, t, buf))?;
        }
        if go(topics::DESIRED, sinks) {
            send(sinks, topics::DESIRED, Some(self.messages.payload(&s.desired, t, buf)))?;
        }
        if go(topics::ACTUAL, sinks) {
            send(sinks, topics::ACTUAL, Some(self.messages.payload(&s.actual, t, buf)))?;
        }
        if go(topics::ERROR, sinks) {
            send(sinks, topics::ERROR, Some(self.messages.error(s, t, buf)))?;
        }
        if go(topics::TF, sinks) {
            send(sinks, topics::TF, Some(self.tree.encode(s, t, buf)))?;
        }
        if go(topics::SCENE, sinks) {
            send(sinks, topics::SCENE, Some(self.scene.encode(s, t, buf)))?;
        }
        if let Some(out) = &mut sinks.file {
            out.end_chunk_if_full().map_err(at)?;
        }
        Ok(())
    }
}

/// The writer thread's loop: every sample's topics, each group at its rate, until Finish; then
/// the last sample once more on every topic its rate skipped, so that every topic ends at the
/// run's last instant (the final pose in the 3D view, the final error).
pub(super) fn write_log(
    file: Option<(PositionedFile, LogCompression)>,
    live: Option<Live>,
    c: LogContext,
    tree: TfTree,
    every: Every,
    rx: Receiver<Msg>,
    free: SyncSender<Batch>,
) -> Result<(), String> {
    let mut sinks = Sinks {
        file: file.map(|(f, compression)| open_file(f, compression, &c)).transpose()?,
        live,
    };
    let mut encoders = Encoders {
        messages: SampleMessages::new(&c),
        scene: Scene::new(&c),
        tree,
        buf: Vec::with_capacity(16 * 1024),
        written_at: [None; TOPIC_COUNT],
    };
    let mut last_t = None;
    // The last sample taken (for the final write).
    let mut last: Option<(u64, LogSample)> = None;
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
        let mut batch = match msg {
            Msg::Batch(b) => b,
            Msg::Finish(m) => break m,
        };
        for &(k, ref s) in &batch {
            let t = super::log_time_ns(s.t);
            if last_t.is_some_and(|l| t <= l) {
                return Err(format!("log time did not increase at t = {} s", s.t));
            }
            last_t = Some(t);
            encoders.write(&mut sinks, k, s, t, |topic| k.is_multiple_of(every.of(topic) as u64))?;
        }
        if let Some(&newest) = batch.last() {
            last = Some(newest);
        }
        batch.clear();
        let _ = free.try_send(batch); // a full pool just drops it
    };
    if let Some((k, s)) = &last {
        let written_at = encoders.written_at;
        let t = super::log_time_ns(s.t);
        encoders.write(&mut sinks, *k, s, t, |topic| written_at[topic.index()] != Some(*k))?;
    }
    drop(sinks.live.take()); // the viewers see the run end before the file is closed
    match sinks.file {
        Some(out) => close_file(out, result),
        None => Ok(()),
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
            let mut log =
                crate::log::RunLog::create(&crate::log::LogOptions::new(&path), crate::log::test_util::context())
                    .unwrap();
            for k in 0..10_001 {
                log.push(crate::log::test_util::sample(k)).unwrap();
            }
            log.finish(Default::default()).unwrap();
            best = best.min(start.elapsed().as_secs_f64());
        }
        println!("writer: best of 5, {:.1} ms for 10 001 samples", best * 1e3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
