//! Recovery of a log whose writer never finished (SIGKILL, power loss, a full disk): every
//! complete chunk of the `.partial` file is copied into a new, complete, indexed MCAP.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::McapError;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::file::{check_target, create_temp, move_into_place};
use super::positioned::{FILE_BUFFER_BYTES, PositionedFile};
use super::salvage::{Flow, Salvage};
use super::writer::{CHUNK_BYTES, describe, write_options};
use super::{LogCompression, log_error};
use crate::error::SimError;

/// What [`recover`] found in the unfinished file and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverReport {
    /// The complete log written.
    pub output: PathBuf,
    /// Messages copied into the new log.
    pub messages: u64,
    /// Complete chunks read (each holds the messages of a fraction of a second).
    pub chunks: u64,
    /// Log time (ns) of the first and last message recovered.
    pub first_ns: u64,
    /// Log time (ns) of the last message recovered.
    pub last_ns: u64,
    /// Bytes at the end that did not form a complete record: the chunk the run was writing.
    pub dropped_bytes: u64,
    /// Chunks skipped because their checksum or compression was damaged.
    pub bad_chunks: u64,
    /// The file already had its data end record (it was finished, only not moved into place).
    pub was_complete: bool,
    /// A finished source damaged where no chunk CRC looks: its data section CRC does not match
    /// although every chunk's does (a metadata, schema or channel record was copied as it is),
    /// or a record before its data end does not parse (what follows is lost: `dropped_bytes`).
    pub damaged_outside_chunks: bool,
}

/// Reads `partial` (a `.partial` file of a killed run, or any MCAP file) up to its last complete
/// chunk and writes what it holds as a complete, indexed MCAP at `out`, with a `bimanual.recovery`
/// metadata record (and a `bimanual.result` saying it was recovered, if the run wrote none).
/// `out` is never replaced unless `overwrite` is set.
pub fn recover(partial: &Path, out: &Path, overwrite: bool) -> Result<RecoverReport, SimError> {
    let source = partial.display();
    if partial.is_dir() {
        return Err(log_error(format!("'{source}' is a directory, not a log file")));
    }
    if let Err(why) = super::file::check_readable(partial) {
        return Err(log_error(format!("'{source}': {why}")));
    }
    let mut file = File::open(partial).map_err(|e| log_error(format!("cannot open '{source}': {e}")))?;
    let len = file
        .metadata()
        .map_err(|e| log_error(format!("cannot read '{source}': {e}")))?
        .len();
    let dir = check_target(out, overwrite)?;
    let (temp_file, temp) = create_temp(&dir, out)?;
    let outcome = PositionedFile::new(temp_file, FILE_BUFFER_BYTES)
        .map_err(|e| log_error(format!("cannot write '{}': {e}", temp.display())))
        .and_then(|dst| salvage(&mut file, len, partial, dst));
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
fn salvage(src: &mut File, len: u64, name: &Path, dst: PositionedFile) -> Result<RecoverReport, SimError> {
    let shown = name.display().to_string();
    let write_err = |e: McapError| log_error(format!("writing the recovered log failed: {}", describe(&e)));
    let w = write_options(Some(CHUNK_BYTES as u64), LogCompression::default())
        .create(dst)
        .map_err(write_err)?;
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
            damaged_outside_chunks: false,
        },
        result: None,
        data_crc: None,
    };
    let read_to = read_records(src, len, &shown, &mut s)?;
    if let (Some(saved), 0) = (s.data_crc.filter(|&c| c != 0), s.report.bad_chunks) {
        s.report.damaged_outside_chunks = crc_of_first(src, read_to, &shown)? != saved;
    }
    // A file that ends with the magic was finished: stopping short of its data end is damage.
    if !s.report.was_complete && ends_with_magic(src, len) {
        s.report.damaged_outside_chunks = true;
    }
    if s.report.messages == 0 {
        let why = if s.report.bad_chunks > 0 {
            // Messages only come from damaged files this way: the first chunk declares the
            // channels, so without it no later message can be placed.
            format!(
                "{} damaged chunk(s), the first among them, and it declares the channels",
                s.report.bad_chunks
            )
        } else if s.report.damaged_outside_chunks {
            // A finished file read only up to a damaged record: not a run that stopped early.
            format!("its record at byte {read_to} is damaged, and the records after it cannot be found")
        } else {
            "the run stopped before its first chunk was written".to_string()
        };
        return Err(log_error(format!(
            "'{shown}' holds no complete chunk of messages ({why}); nothing to recover"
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
            .into_file()
            .map_err(|e| log_error(format!("writing the recovered log failed: {e}")))?;
    file.sync_all()
        .map_err(|e| log_error(format!("syncing the recovered log failed: {e}")))?;
    Ok(s.report)
}

/// The CRC-32 of the first `n` bytes of `src` (the data section of a finished source).
fn crc_of_first(src: &mut File, n: u64, shown: &str) -> Result<u32, SimError> {
    let fail = |e: std::io::Error| log_error(format!("reading '{shown}' failed: {e}"));
    src.seek(SeekFrom::Start(0)).map_err(fail)?;
    let mut hasher = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut left = n;
    while left > 0 {
        let want = buf.len().min(usize::try_from(left).unwrap_or(usize::MAX));
        let got = src.read(&mut buf[..want]).map_err(fail)?;
        if got == 0 {
            break;
        }
        hasher.update(&buf[..got]);
        left -= got as u64;
    }
    Ok(hasher.finalize())
}

/// Whether `src` ends with the MCAP magic (a finished file, whatever happened inside it).
fn ends_with_magic(src: &mut File, len: u64) -> bool {
    let mut tail = [0u8; 8];
    len >= 16 && src.seek(SeekFrom::Start(len - 8)).is_ok() && src.read_exact(&mut tail).is_ok() && tail == *mcap::MAGIC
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
            // Opcode 0 is reserved: zeros where records should be (a file extended but never
            // written, as a power loss leaves it) end the log there, as a torn tail does (a
            // review: a zero-filled 20 GB tail was walked record by record for minutes).
            Ok(LinearReadEvent::Record { opcode: 0, .. }) => break,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::test_util::{messages, metadata, scratch, write};

    #[test]
    fn a_zero_filled_tail_ends_the_log_where_the_zeros_start() {
        // A review: zeros after a cut (a file extended but never written) were read as records
        // of reserved opcode 0, the whole tail reported as 5 dropped bytes; 20 GB took minutes.
        let dir = scratch("zeros");
        let full = write(&dir.join("full.mcap"), 6000);
        let bytes = std::fs::read(&full).unwrap();
        let n = bytes.len() / 2;
        let mut cut = bytes[..n].to_vec();
        let zeros = 1 << 20;
        cut.resize(n + zeros, 0);
        let partial = dir.join("zeros.partial");
        std::fs::write(&partial, &cut).unwrap();
        let out = dir.join("out.mcap");
        let report = recover(&partial, &out, true).unwrap();
        assert!(report.messages > 0 && !report.was_complete);
        // The chunk torn by the cut may claim some of the zeros as its body (it is skipped as
        // damaged); the rest end the log.
        assert!(report.dropped_bytes as usize > zeros / 2, "{}", report.dropped_bytes);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_truncated_log_recovers_every_complete_chunk_and_only_those() {
        let dir = scratch("truncated");
        let full = write(&dir.join("full.mcap"), 6000);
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

    /// A review: one changed byte in a finished log's header or metadata made recovery say "the
    /// run stopped before its first chunk was written", and a changed metadata value was copied
    /// into a recovered file that then read as sound. Both are now said.
    #[test]
    fn damage_outside_the_chunks_of_a_finished_log_is_named() {
        let dir = scratch("outside");
        let full = write(&dir.join("full.mcap"), 3000);
        let bytes = std::fs::read(&full).unwrap();
        let (bad, out) = (dir.join("bad.mcap"), dir.join("out.mcap"));
        let report = recover(&full, &out, true).unwrap();
        assert!(report.was_complete && !report.damaged_outside_chunks && report.bad_chunks == 0);
        // A value changed in the result record (same length, still parses).
        let at = bytes.windows(8).rposition(|w| w == b"complete").unwrap();
        let mut edited = bytes.clone();
        edited[at..at + 8].copy_from_slice(b"COMPLETE");
        std::fs::write(&bad, &edited).unwrap();
        let report = recover(&bad, &out, true).unwrap();
        assert!(report.damaged_outside_chunks && report.bad_chunks == 0 && report.messages > 0);
        let got = std::fs::read(&out).unwrap();
        let status = &metadata(&got, "bimanual.recovery")["status"];
        assert!(
            status.starts_with("recovered from a finished log: its data section's CRC does not match"),
            "{status}"
        );
        assert!(metadata(&got, "bimanual.result")["status"].starts_with("COMPLETE (the log was recovered: its data"));
        // Every byte of the header and the records before the first chunk: an error naming the
        // damage, or a recovery that says something outside the chunks is damaged.
        for at in 8..300 {
            let mut flipped = bytes.clone();
            flipped[at] ^= 0x5A;
            std::fs::write(&bad, &flipped).unwrap();
            match recover(&bad, &out, true) {
                Ok(r) => assert!(r.damaged_outside_chunks || r.bad_chunks > 0, "byte {at}: {r:?}"),
                Err(e) => {
                    let e = e.to_string();
                    assert!(!e.contains("the run stopped"), "byte {at}: {e}");
                    assert!(
                        ["is damaged", "damaged chunk", "no complete MCAP record"]
                            .iter()
                            .any(|w| e.contains(w)),
                        "byte {at}: {e}"
                    );
                }
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
