//! Reading a bimanual log back into columns, in bulk: one pass over the file's chunks, only the
//! topics asked for decoded. This is what `bimanual.read_log` and `plot` use.

use std::collections::BTreeMap;
use std::path::Path;

use foxglove::messages::{FrameTransforms, JointStates, PoseInFrame, Quaternion, Timestamp, Vector3};
use prost::Message;

use super::LOG_EPOCH_NS;
use super::messages::{InternalForce, TrackingError, WrenchStamped};
use crate::error::SimError;

/// One channel of the file, as its summary lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// The channel's topic (`/joint_states`, ...).
    pub topic: String,
    /// Its schema's name (empty if it has none).
    pub schema: String,
    /// Its schema's encoding (`protobuf`; empty if it has none).
    pub schema_encoding: String,
    /// Its message encoding (`protobuf`, or `json` for logs before 0.2).
    pub message_encoding: String,
    /// Messages on the channel, from the file's statistics (0 if it has none).
    pub count: u64,
}

/// Samples of one topic: their times (s since the start of the run) and `width` numbers each,
/// row after row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Time of each sample (s of simulation time).
    pub time_s: Vec<f64>,
    /// Numbers per sample.
    pub width: usize,
    /// The samples' numbers, `width` per sample, one sample after the other.
    pub values: Vec<f64>,
}

impl Series {
    fn new(width: usize) -> Self {
        Series {
            width,
            ..Default::default()
        }
    }

    /// Samples in the series.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Whether the series has no samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    fn push(&mut self, t_ns: u64, row: impl IntoIterator<Item = f64>) {
        self.time_s.push(seconds(t_ns));
        let before = self.values.len();
        self.values.extend(row);
        debug_assert_eq!(self.values.len() - before, self.width);
    }
}

/// Simulation time (s) of a log time (ns since the Unix epoch).
pub fn seconds(t_ns: u64) -> f64 {
    t_ns.saturating_sub(LOG_EPOCH_NS) as f64 / 1e9
}

/// A log's contents.
#[derive(Debug, Clone, Default)]
pub struct LogColumns {
    /// `bimanual.run` and `bimanual.result` metadata (and any other record, by name).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Every channel of the file, in channel id order.
    pub topics: Vec<TopicInfo>,
    /// The robot's URDF from `/robot_description` (empty if the file has none).
    pub urdf: String,
    /// Names of the joints in `/joint_states`, in message order.
    pub joint_names: Vec<String>,
    /// `/joint_states`: per joint, position (rad), velocity (rad/s), effort (N·m; NaN without
    /// physics), as three series of one value per joint.
    pub position: Series,
    /// `/joint_states` velocities (rad/s), one value per joint.
    pub velocity: Series,
    /// `/joint_states` efforts (N·m; NaN without physics), one value per joint.
    pub effort: Series,
    /// `/payload/desired` and `/payload/actual`: torso_from_payload as position (m) then
    /// quaternion (x, y, z, w).
    pub payload_desired: Series,
    /// `/payload/actual`: torso_from_payload as position (m) then quaternion (x, y, z, w).
    pub payload_actual: Series,
    /// `/tracking_error`: position error (mm, 3) then x-y-z Euler error (deg, 3).
    pub tracking_error: Series,
    /// `/wrench/<arm>` by arm topic suffix: [f; τ] in sensor axes, then [f; τ] in torso axes.
    pub wrench: BTreeMap<String, Series>,
    /// `/internal_force`: squeeze (N), |internal force| (N), |internal moment| (N·m).
    pub internal: Series,
    /// `/tf`: the times, and the transform count of each message as its one value.
    pub tf: Series,
    /// The file holds the JSON messages of bimanual before 0.2: nothing above is filled; read it
    /// with the JSON reader.
    pub legacy_json: bool,
}

fn v3(v: &Option<Vector3>) -> [f64; 3] {
    v.map_or([f64::NAN; 3], |v| [v.x, v.y, v.z])
}

fn q4(q: &Option<Quaternion>) -> [f64; 4] {
    q.map_or([f64::NAN; 4], |q| [q.x, q.y, q.z, q.w])
}

/// Whether a message's own timestamp agrees with its log time (the log writes them equal).
fn check_stamp(ts: &Option<Timestamp>, log_time: u64, topic: &str) -> Result<(), String> {
    match ts {
        Some(ts) if ts.total_nanos() == log_time => Ok(()),
        Some(ts) => Err(format!(
            "a {topic} message is stamped {} ns but logged at {log_time} ns",
            ts.total_nanos()
        )),
        None => Err(format!("a {topic} message has no timestamp")),
    }
}

/// Reads the log at `path`. `topics` limits what is decoded (None: every topic bimanual writes);
/// metadata, the topic list and the robot description are always read.
pub fn read_log(path: &Path, topics: Option<&[&str]>) -> Result<LogColumns, SimError> {
    let fail = |what: String| SimError::Log(format!("cannot read log '{}': {what}", path.display()));
    super::file::check_readable(path).map_err(fail)?;
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    read_bytes(&bytes, topics).map_err(fail)
}

/// Checks the two CRCs that cover what the chunks' own do not: the data section's (the header,
/// metadata, schemas, channels and the chunk records as stored) and the summary section's
/// (indexes, statistics). A writer that computed none writes 0, which is not checked; a file
/// whose data-end record is not where bimanual's writer puts it is not checked either (its
/// chunks' CRCs still are).
pub fn check_section_crcs(bytes: &[u8]) -> Result<(), String> {
    const MAGIC: usize = 8;
    const FOOTER: usize = 1 + 8 + 8 + 8 + 4; // opcode, length, summary start, offsets start, CRC
    const DATA_END: usize = 1 + 8 + 4; // opcode, length, CRC
    let damaged = |what: &str| {
        format!(
            "it is damaged: {what} (its bytes changed after they were written); `bimanual recover` \
             may save its undamaged chunks into a new log"
        )
    };
    let Some(footer_at) = bytes.len().checked_sub(MAGIC + FOOTER) else {
        return Err("it is too short to be a finished MCAP file".into());
    };
    let footer = &bytes[footer_at..footer_at + FOOTER];
    let u32_at = |b: &[u8], i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let u64_at = |b: &[u8], i: usize| u64::from_le_bytes(std::array::from_fn(|k| b[i + k]));
    if footer[0] != mcap::records::op::FOOTER || u64_at(footer, 1) != 20 {
        return Err(damaged("its footer record is not one"));
    }
    let summary_start = u64_at(footer, 9);
    if summary_start == 0 {
        return Ok(()); // no summary section: the reader says so
    }
    let Some(summary_start) = usize::try_from(summary_start)
        .ok()
        .filter(|&s| (MAGIC + DATA_END..=footer_at).contains(&s))
    else {
        return Err(damaged("its footer points outside the file"));
    };
    let saved = u32_at(footer, 25);
    if saved != 0 && crc32fast::hash(&bytes[summary_start..footer_at + 25]) != saved {
        return Err(damaged("the summary section's CRC does not match"));
    }
    let data_end = &bytes[summary_start - DATA_END..summary_start];
    if data_end[0] == mcap::records::op::DATA_END && u64_at(data_end, 1) == 4 {
        let saved = u32_at(data_end, 9);
        if saved != 0 && crc32fast::hash(&bytes[..summary_start - DATA_END]) != saved {
            return Err(damaged("the data section's CRC does not match"));
        }
    }
    Ok(())
}

/// [`check_section_crcs`] of the file at `path` (what `bimanual info` checks before it shows
/// the file's metadata).
pub fn check_file(path: &Path) -> Result<(), SimError> {
    let fail = |what: String| SimError::Log(format!("cannot read log '{}': {what}", path.display()));
    super::file::check_readable(path).map_err(fail)?;
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    check_section_crcs(&bytes).map_err(fail)
}

fn read_bytes(bytes: &[u8], topics: Option<&[&str]>) -> Result<LogColumns, String> {
    check_section_crcs(bytes)?;
    let summary = mcap::Summary::read(bytes)
        .map_err(|e| e.to_string())?
        .ok_or("it has no MCAP summary section")?;
    let mut out = LogColumns::default();
    for index in &summary.metadata_indexes {
        let m = mcap::read::metadata(bytes, index).map_err(|e| e.to_string())?;
        out.metadata.insert(m.name, m.metadata);
    }
    let counts = summary
        .stats
        .as_ref()
        .map(|s| s.channel_message_counts.clone())
        .unwrap_or_default();
    let mut channels: Vec<_> = summary.channels.iter().collect();
    channels.sort_by_key(|(id, _)| **id);
    for (id, ch) in channels {
        let (schema, encoding) = ch
            .schema
            .as_ref()
            .map_or((String::new(), String::new()), |s| (s.name.clone(), s.encoding.clone()));
        out.topics.push(TopicInfo {
            topic: ch.topic.clone(),
            schema,
            schema_encoding: encoding,
            message_encoding: ch.message_encoding.clone(),
            count: counts.get(id).copied().unwrap_or(0),
        });
        if ch.message_encoding == "json" {
            out.legacy_json = true;
        }
    }
    if out.legacy_json {
        return Ok(out);
    }
    // Any one arm's wrench topic asks for all of them: the arrays hold every arm's together.
    let any_wrench = topics.is_some_and(|ts| ts.iter().any(|t| t.starts_with("/wrench/")));
    let wanted = |t: &str| {
        t == "/robot_description"
            || topics.is_none_or(|ts| ts.contains(&t))
            || (any_wrench && t.starts_with("/wrench/"))
    };
    let mut joints = (Series::new(0), Series::new(0), Series::new(0));
    out.payload_desired = Series::new(7);
    out.payload_actual = Series::new(7);
    out.tracking_error = Series::new(6);
    out.internal = Series::new(3);
    out.tf = Series::new(1);
    // With the chunk CRCs checked, a damaged chunk is an error once it is read (never wrong
    // numbers), and a garbage record length in it is an error before anything is allocated for
    // it (mcap patch 6). The CRC is known at the chunk's end, after its messages: a message that
    // does not decode is reported only if its chunk's CRC matches (else the damage is the cause).
    let checked = enumset::EnumSet::only(mcap::read::Options::ValidateChunkCrcs);
    let mut undecodable = None;
    for m in mcap::MessageStream::new_with_options(bytes, checked).map_err(|e| e.to_string())? {
        // The summary read, so what fails here is a chunk's bytes (CRC, zstd's own checks, or
        // a record cut short).
        let m = m.map_err(|e| {
            format!(
                "a chunk of it is damaged ({e}): its bytes changed after they were written; \
                 `bimanual recover` copies the undamaged chunks into a new log"
            )
        })?;
        if undecodable.is_some() || !wanted(m.channel.topic.as_str()) {
            continue;
        }
        if let Err(e) = take_message(&mut out, &mut joints, &m) {
            undecodable = Some(e);
        }
    }
    if let Some(e) = undecodable {
        return Err(e);
    }
    (out.position, out.velocity, out.effort) = joints;
    Ok(out)
}

/// Decodes one message of a wanted topic into its columns.
fn take_message(
    out: &mut LogColumns,
    joints: &mut (Series, Series, Series),
    m: &mcap::Message<'_>,
) -> Result<(), String> {
    let topic = m.channel.topic.as_str();
    let t = m.log_time;
    let bad = |e: prost::DecodeError| format!("a {topic} message does not decode ({e})");
    let data = m.data.as_ref();
    match topic {
        "/robot_description" => {
            let n = data
                .get(..4)
                .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
            let text = data.get(4..4 + n).ok_or("the robot description is cut short")?;
            out.urdf = String::from_utf8_lossy(text).into_owned();
        }
        "/joint_states" => {
            let js = JointStates::decode(data).map_err(bad)?;
            check_stamp(&js.timestamp, t, topic)?;
            if out.joint_names.is_empty() {
                out.joint_names = js.joints.iter().map(|j| j.name.clone()).collect();
                let n = out.joint_names.len();
                *joints = (Series::new(n), Series::new(n), Series::new(n));
            }
            if js.joints.len() != out.joint_names.len() {
                return Err(format!(
                    "a /joint_states message has {} joints, the first had {}",
                    js.joints.len(),
                    out.joint_names.len()
                ));
            }
            let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
            joints.0.push(t, js.joints.iter().map(|j| nan(j.position)));
            joints.1.push(t, js.joints.iter().map(|j| nan(j.velocity)));
            joints.2.push(t, js.joints.iter().map(|j| nan(j.effort)));
        }
        "/payload/desired" | "/payload/actual" => {
            let p = PoseInFrame::decode(data).map_err(bad)?;
            check_stamp(&p.timestamp, t, topic)?;
            let pose = p.pose.unwrap_or_default();
            let row = v3(&pose.position).into_iter().chain(q4(&pose.orientation));
            match topic {
                "/payload/desired" => out.payload_desired.push(t, row),
                _ => out.payload_actual.push(t, row),
            }
        }
        "/tracking_error" => {
            let e = TrackingError::decode(data).map_err(bad)?;
            check_stamp(&e.timestamp, t, topic)?;
            out.tracking_error
                .push(t, v3(&e.position_mm).into_iter().chain(v3(&e.euler_xyz_deg)));
        }
        "/internal_force" => {
            let i = InternalForce::decode(data).map_err(bad)?;
            check_stamp(&i.timestamp, t, topic)?;
            out.internal
                .push(t, [i.squeeze_n, i.internal_force_n, i.internal_moment_nm]);
        }
        "/tf" => {
            let tf = FrameTransforms::decode(data).map_err(bad)?;
            out.tf.push(t, [tf.transforms.len() as f64]);
        }
        _ => {
            if let Some(arm) = topic.strip_prefix("/wrench/") {
                let w = WrenchStamped::decode(data).map_err(bad)?;
                check_stamp(&w.timestamp, t, topic)?;
                let row = [&w.force, &w.torque, &w.force_in_torso, &w.torque_in_torso]
                    .into_iter()
                    .flat_map(v3);
                out.wrench
                    .entry(arm.to_string())
                    .or_insert_with(|| Series::new(12))
                    .push(t, row);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::test_util::{sample, scratch, write};

    #[test]
    fn every_topic_reads_back_what_was_logged_bit_for_bit() {
        let dir = scratch("read");
        let path = write(&dir.join("run.mcap"), 300);
        let log = read_log(&path, None).unwrap();
        assert!(!log.legacy_json);
        assert_eq!(log.metadata["bimanual.result"]["status"], "complete");
        assert!(
            log.urdf.starts_with("<?xml") || log.urdf.contains("<robot"),
            "{}",
            &log.urdf[..60]
        );
        assert_eq!(log.joint_names.len(), 14);
        assert_eq!(log.position.len(), 300);
        for k in [0, 17, 299] {
            let s = sample(k);
            assert_eq!(log.position.time_s[k], s.t, "times are exact to the ns");
            let row = |series: &Series| series.values[k * series.width..(k + 1) * series.width].to_vec();
            assert_eq!(row(&log.position)[..7], *s.q[0].as_slice());
            assert_eq!(row(&log.velocity)[7..], *s.qd.unwrap()[1].as_slice());
            assert_eq!(row(&log.effort)[3], s.joint_torque_nm.unwrap()[0][3]);
            let w = row(&log.wrench["left"]);
            assert_eq!(w[..6], s.wrench_sensor.unwrap()[0]);
            assert_eq!(w[6..], s.wrench_torso.unwrap()[0]);
            assert_eq!(row(&log.internal), s.internal.unwrap());
        }
        // The payload group at its default 100 Hz: every 10th sample, and the last one.
        let payload_ks: Vec<usize> = (0..300).step_by(10).chain([299]).collect();
        assert_eq!(log.payload_actual.len(), payload_ks.len());
        for (i, &k) in payload_ks.iter().enumerate() {
            let s = sample(k);
            let row = |series: &Series| series.values[i * series.width..(i + 1) * series.width].to_vec();
            assert_eq!(log.payload_actual.time_s[i], s.t);
            assert_eq!(row(&log.payload_actual)[..3], *s.actual.translation.vector.as_slice());
            let dx_mm = (s.desired.translation.vector.x - s.actual.translation.vector.x) * 1e3;
            assert_eq!(row(&log.tracking_error)[0], dx_mm);
        }
        // /tf at 50 Hz of a 1 kHz run: every 20th sample and the last, with every URDF joint
        // and both payloads.
        assert_eq!(log.tf.len(), 16);
        assert_eq!(log.tf.time_s[1], 0.02);
        assert_eq!(log.tf.time_s[15], 0.299, "the last instant is on every topic");
        let counts: BTreeMap<_, _> = log.topics.iter().map(|t| (t.topic.as_str(), t.count)).collect();
        assert_eq!(counts["/joint_states"], 300);
        assert_eq!(counts["/tf"], 16);
        assert_eq!(counts["/scene"], 16);
        assert_eq!(counts["/payload/desired"], 31);
        // Only the topics asked for are decoded.
        let some = read_log(&path, Some(&["/internal_force"])).unwrap();
        assert!(some.position.is_empty() && some.wrench.is_empty());
        assert_eq!(some.internal.len(), 300);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_damaged_file_is_an_error_naming_it() {
        let dir = scratch("read-bad");
        let path = dir.join("bad.mcap");
        std::fs::write(&path, b"\x89MCAP0\r\nnot really").unwrap();
        let e = read_log(&path, None).unwrap_err().to_string();
        assert!(e.contains("bad.mcap"), "{e}");
        let e = read_log(&dir.join("missing.mcap"), None).unwrap_err().to_string();
        assert!(e.contains("missing.mcap"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A review: bytes flipped inside a chunk were reported as a message that does not decode
    /// (the chunk's CRC is checked at its end, after its messages), and bytes changed in a
    /// metadata record were not noticed at all. Wherever the damage is, the error now says the
    /// file is damaged, and never are numbers read from it.
    #[test]
    fn bytes_changed_anywhere_are_reported_as_damage() {
        let dir = scratch("read-flipped");
        let path = write(&dir.join("log.mcap"), 3000);
        let bytes = std::fs::read(&path).unwrap();
        check_section_crcs(&bytes).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let chunk = &summary.chunk_indexes[1];
        let (start, len) = (chunk.chunk_start_offset as usize, chunk.chunk_length as usize);
        let footer_at = bytes.len() - 8 - 29;
        let summary_start = u64::from_le_bytes(bytes[footer_at + 9..footer_at + 17].try_into().unwrap()) as usize;
        let metadata = summary.metadata_indexes[0].offset as usize;
        let note = |reasons: &mut BTreeMap<String, usize>, e: String| {
            *reasons.entry(e.split(" (").next().unwrap().to_string()).or_insert(0) += 1
        };
        let mut reasons = BTreeMap::new();
        // A chunk's records (past its header: times, sizes, CRC, compression name), a metadata
        // record, the summary: the section CRCs catch each.
        let chunk_bytes = (start + 60..start + len).step_by(len / 40);
        for at in chunk_bytes
            .clone()
            .chain([metadata + 20, summary_start + 30, bytes.len() - 20])
        {
            let mut bad = bytes.clone();
            bad[at] ^= 0x5A;
            note(
                &mut reasons,
                read_bytes(&bad, None)
                    .err()
                    .unwrap_or_else(|| panic!("byte {at} flipped read back")),
            );
        }
        assert_eq!(
            reasons.keys().map(String::as_str).collect::<Vec<_>>(),
            [
                "it is damaged: the data section's CRC does not match",
                "it is damaged: the summary section's CRC does not match"
            ],
            "{reasons:?}"
        );
        // A writer that computes no section CRCs (0): the chunks' own CRCs still catch it.
        reasons.clear();
        let no_crcs = |b: &mut Vec<u8>| {
            b[summary_start - 4..summary_start].fill(0);
            b[footer_at + 25..footer_at + 29].fill(0);
        };
        for at in chunk_bytes {
            let mut bad = bytes.clone();
            no_crcs(&mut bad);
            bad[at] ^= 0x5A;
            let e = read_bytes(&bad, None)
                .err()
                .unwrap_or_else(|| panic!("byte {at} flipped read back"));
            assert!(!e.contains("does not decode"), "byte {at}: {e}");
            assert!(
                e.ends_with("`bimanual recover` copies the undamaged chunks into a new log"),
                "{e}"
            );
            note(&mut reasons, e);
        }
        assert_eq!(
            reasons.keys().collect::<Vec<_>>(),
            ["a chunk of it is damaged"],
            "{reasons:?}"
        );
        let mut whole = bytes.clone();
        no_crcs(&mut whole);
        assert_eq!(
            read_bytes(&whole, None).unwrap().position,
            read_bytes(&bytes, None).unwrap().position
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
