//! The writer thread: takes samples from a bounded channel, encodes every topic, and writes them
//! in zstd chunks cut between samples and handed to the OS as each is complete.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::sync::mpsc::Receiver;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, McapError, WriteOptions, Writer};

use super::encode::{Json, write_sample};
use super::scene::write_scene;
use super::schemas;
use super::tf::{TfTree, write_tf};
use super::{LOG_EPOCH_NS, LogContext, LogSample};

#[allow(clippy::large_enum_variant)] // samples travel by value: no allocation per step
pub(super) enum Msg {
    Sample(LogSample),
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

pub(super) struct Channels {
    pub(super) tf: u16,
    pub(super) joints: u16,
    pub(super) wrench: [u16; 2],
    pub(super) desired: u16,
    pub(super) actual: u16,
    pub(super) error: u16,
    pub(super) internal: u16,
    pub(super) scene: u16,
}

/// Uncompressed bytes per chunk. Chunks are cut here rather than by the mcap writer so that each
/// one is flushed to the OS the moment it is complete: a SIGKILL then loses at most the chunk in
/// progress (about 0.3 s of a 1 kHz physics run).
pub(super) const CHUNK_BYTES: usize = 1 << 20;

pub(super) struct Out {
    w: Writer<BufWriter<File>>,
    seq: BTreeMap<u16, u32>,
    /// Message bytes in the chunk being written.
    in_chunk: usize,
}

impl Out {
    pub(super) fn send(&mut self, channel: u16, t_ns: u64, data: &[u8]) -> Result<(), String> {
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
pub(super) fn write_options(chunk_size: Option<u64>) -> WriteOptions {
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

pub(super) fn write_log(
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
                crate::log::McapLog::create(&crate::log::LogOptions::new(&path), crate::log::test_util::context())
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
