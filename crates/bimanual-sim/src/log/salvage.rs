//! The copying side of recovery: each top-level record of the damaged file taken in turn, each
//! chunk checked whole (checksum, decompression) before its schemas, channels and messages are
//! written to the recovered file under its own ids.

use std::collections::BTreeMap;

use mcap::records::{MessageHeader, Metadata, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{McapError, Writer};

use super::positioned::PositionedFile;
use super::recover::RecoverReport;
use super::writer::describe;
use super::{LOG_EPOCH_NS, log_error};
use crate::error::SimError;

/// A chunk claiming more than this uncompressed is damaged (bimanual writes 1 MiB chunks); the
/// limit keeps a garbled size field from asking for gigabytes of memory.
const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The records inside one chunk, or None if any part of it is damaged.
///
/// `mcap::read::ChunkReader` sets no length limit, so a garbled record length inside a chunk
/// makes it allocate that many bytes (an abort, found by the garbling test). Instead the chunk is
/// fed as a one-record stream to a `LinearReader` with a limit, which also checks the chunk's
/// CRC before it yields anything.
pub(super) fn chunk_records(body: &[u8]) -> Option<Vec<Record<'static>>> {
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
pub(super) enum Flow {
    Next,
    /// The data section is over (the source was finished).
    DataEnd,
    /// The record did not parse: stop before it.
    Garbled,
}

/// The recovered file being written, and the source's schema and channel ids mapped to its own.
pub(super) struct Salvage {
    pub(super) w: Writer<PositionedFile>,
    pub(super) schemas: BTreeMap<u16, u16>,
    pub(super) channels: BTreeMap<u16, u16>,
    pub(super) report: RecoverReport,
    /// The source's `bimanual.result`, held back to be written at the end (amended if chunks
    /// were skipped: it describes the run, not what is left of its log).
    pub(super) result: Option<Metadata>,
    /// The data section's CRC as the source's data-end record gives it (0: none computed).
    pub(super) data_crc: Option<u32>,
}

impl Salvage {
    /// Takes one top-level record.
    pub(super) fn take(&mut self, opcode: u8, data: &[u8]) -> Result<Flow, SimError> {
        let write_err = |e: McapError| log_error(format!("writing the recovered log failed: {}", describe(&e)));
        let Ok(record) = mcap::parse_record(opcode, data) else {
            return Ok(Flow::Garbled);
        };
        match record {
            Record::Chunk { .. } => self.take_chunk(data)?,
            Record::Metadata(m) if m.name == "bimanual.result" => self.result = Some(m),
            Record::Metadata(m) => self.w.write_metadata(&m).map_err(write_err)?,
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
            Record::DataEnd(d) => {
                self.data_crc = Some(d.data_section_crc);
                self.report.was_complete = true;
                return Ok(Flow::DataEnd);
            }
            Record::Footer(_) => {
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
    pub(super) fn write_closing_metadata(&mut self, source: &str) -> Result<(), McapError> {
        let r = &self.report;
        let end_s = r.last_ns.saturating_sub(LOG_EPOCH_NS) as f64 * 1e-9;
        let gaps = (r.bad_chunks > 0).then(|| {
            format!(
                "{} damaged chunk(s) skipped, so their messages are missing and the times have gaps",
                r.bad_chunks
            )
        });
        let gaps = gaps.or_else(|| {
            (r.damaged_outside_chunks && r.was_complete).then(|| {
                "its data section's CRC does not match while every chunk's does, so one of its \
                 metadata, schema or channel records is damaged (the values copied from them may be wrong)"
                    .to_string()
            })
        });
        let status = match (r.was_complete, &gaps) {
            // A finished file read only up to a record that does not parse: not a killed run.
            (false, _) if r.damaged_outside_chunks => format!(
                "recovered from a damaged log: a record after t = {end_s:.3} s does not parse, so its last {} \
                 bytes are lost{}",
                r.dropped_bytes,
                gaps.as_ref().map(|g| format!(", and {g}")).unwrap_or_default()
            ),
            (true, None) => "recovered from a finished log: every chunk kept".to_string(),
            (true, Some(gaps)) => format!("recovered from a finished log: {gaps}"),
            (false, gaps) => format!(
                "recovered from a partial log: the run stopped (killed, or its disk full) after t = {end_s:.3} s; \
                 messages up to then are kept{}, the run's summary is missing",
                gaps.as_ref().map(|g| format!(" but {g}")).unwrap_or_default()
            ),
        };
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
        let result = match self.result.take() {
            // The run's own result, which describes the whole run: say what its log lacks.
            Some(mut m) => {
                if let Some(gaps) = &gaps {
                    let run = m.metadata.get("status").cloned().unwrap_or_default();
                    m.metadata
                        .insert("status".to_string(), format!("{run} (the log was recovered: {gaps})"));
                }
                m
            }
            None => {
                let mut result = BTreeMap::new();
                result.insert("status".to_string(), status);
                result.insert("end_time_s".to_string(), format!("{end_s}"));
                Metadata {
                    name: "bimanual.result".into(),
                    metadata: result,
                }
            }
        };
        self.w.write_metadata(&result)?;
        Ok(())
    }
}
