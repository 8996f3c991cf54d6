//! `PositionedFile` and the log writer over it under what the kernel does to a real file:
//! every kind of seek, short writes and EFBIG past `ulimit -f`, and a run killed mid-way.
//! (Written by a hostile review of the positioned file; Linux: `ulimit`, signals, errno.)
//!
//! The short-write and kill tests run a copy of this test binary as a child process (the
//! `child_*` tests are `#[ignore]`d and do nothing unless `BIMANUAL_TEST_CHILD` is set): one
//! under `ulimit -f` (RLIMIT_FSIZE, with SIGXFSZ ignored), where the kernel makes a write that
//! crosses the limit a short write and every later one fail with EFBIG; one killed with
//! SIGKILL or SIGINT mid-run.

use super::*;
use std::collections::BTreeMap;
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::log::test_util::{context, sample, scratch};
use crate::log::{LOG_EPOCH_NS, LogOptions, RunLog, recover};

fn open_rw(path: &Path) -> File {
    std::fs::OpenOptions::new()
        .create(true)
        .truncate(true)
        .read(true)
        .write(true)
        .open(path)
        .unwrap()
}

/// This test's name as the test harness knows it.
fn test_name(f: &str) -> String {
    let module = module_path!();
    let module = module.split_once("::").map_or(module, |(_, rest)| rest);
    format!("{module}::{f}")
}

/// Runs the ignored test `f` in a child process, under `ulimit -f blocks` (1 KiB blocks) if
/// given.
fn child(f: &str, fsize_blocks: Option<u64>, env: &[(&str, String)]) -> Command {
    let exe = std::env::current_exe().unwrap();
    let mut c = match fsize_blocks {
        Some(b) => {
            let mut c = Command::new("bash");
            c.arg("-c")
                .arg(format!("trap '' XFSZ; ulimit -f {b}; exec \"$@\""))
                .arg("bash")
                .arg(exe);
            c
        }
        None => Command::new(exe),
    };
    c.args(["--exact", &test_name(f), "--ignored", "--nocapture", "--test-threads=1"])
        .env("BIMANUAL_TEST_CHILD", "1");
    for (k, v) in env {
        c.env(k, v);
    }
    c
}

/// Kills the child if this test fails before it does (the child would otherwise sleep on,
/// holding the test run's stderr open).
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn is_child() -> bool {
    std::env::var_os("BIMANUAL_TEST_CHILD").is_some()
}

/// Seeks to Current(±n) and End(±n), past the end (a hole) and back, against a plain `File`
/// doing the same: the same positions and the same bytes.
#[test]
fn every_seek_kind_matches_a_plain_file() {
    let dir = scratch("positioned-seeks");
    let mut plain = open_rw(&dir.join("plain"));
    let mut w = PositionedFile::new(open_rw(&dir.join("positioned")), 16).unwrap();
    let ops: Vec<(&str, Vec<u8>, Option<SeekFrom>)> = vec![
        ("w", b"0123456789".to_vec(), None),
        ("s", vec![], Some(SeekFrom::Current(-3))),
        ("w", b"ab".to_vec(), None),
        ("s", vec![], Some(SeekFrom::Current(5))), // past the end: a hole
        ("w", b"HOLE".to_vec(), None),
        ("s", vec![], Some(SeekFrom::End(-6))),
        ("w", vec![0xEE; 40], None), // bypasses the buffer mid-file, extends it
        ("s", vec![], Some(SeekFrom::Start(1))),
        ("w", b"x".to_vec(), None),
        ("s", vec![], Some(SeekFrom::End(3))),
        ("w", b"tail".to_vec(), None),
        ("s", vec![], Some(SeekFrom::Current(0))),
        ("s", vec![], Some(SeekFrom::Start(0))),
        ("s", vec![], Some(SeekFrom::End(0))),
    ];
    for (i, (kind, data, to)) in ops.into_iter().enumerate() {
        if kind == "w" {
            plain.write_all(&data).unwrap();
            w.write_all(&data).unwrap();
        } else {
            let to = to.unwrap();
            assert_eq!(w.seek(to).unwrap(), plain.seek(to).unwrap(), "op {i} {to:?}");
        }
        assert_eq!(w.stream_position().unwrap(), plain.stream_position().unwrap(), "op {i}");
    }
    // A seek before the start fails and moves nothing.
    let at = w.stream_position().unwrap();
    w.write_all(b"buffered").unwrap();
    plain.write_all(b"buffered").unwrap();
    assert!(w.seek(SeekFrom::Current(-1_000_000)).is_err());
    assert!(plain.seek(SeekFrom::Current(-1_000_000)).is_err());
    assert_eq!(w.stream_position().unwrap(), at + 8);
    drop(w.into_file().unwrap());
    assert_eq!(
        std::fs::read(dir.join("positioned")).unwrap(),
        std::fs::read(dir.join("plain")).unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Short writes and errors from the kernel itself (RLIMIT_FSIZE): after every write, Ok or
/// not, the position is the count of bytes accepted; what reached the disk is a prefix of
/// them; nothing is written twice or skipped; errors stay errors (flush, seek, into_file).
#[test]
fn short_writes_and_errors_keep_the_position_true() {
    let out = child("child_short_writes", Some(64), &[]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("CHILD-OK"), "{text}");
}

#[test]
#[ignore]
fn child_short_writes() {
    if !is_child() {
        return;
    }
    const LIMIT: usize = 64 << 10;
    let dir = scratch("positioned-fsize");
    let path = dir.join("f");
    let mut w = PositionedFile::new(open_rw(&path), 4096).unwrap();
    let mut accepted: Vec<u8> = Vec::new();
    let mut short = 0;
    let mut errors = 0;
    let sizes = [3usize, 5000, 100, 4096, 4095, 9000, 1, 20_000, 17];
    let mut k = 0;
    while errors < 6 {
        let n = sizes[k % sizes.len()];
        let data: Vec<u8> = (0..n).map(|j| (k * 7 + j) as u8).collect();
        match w.write(&data) {
            Ok(got) => {
                assert!(got <= n);
                if got < n {
                    short += 1;
                }
                accepted.extend_from_slice(&data[..got]);
            }
            Err(e) => {
                assert_eq!(e.raw_os_error(), Some(27), "EFBIG: {e}");
                errors += 1;
            }
        }
        assert_eq!(w.stream_position().unwrap(), accepted.len() as u64, "write {k}");
        let on_disk = std::fs::read(&path).unwrap();
        assert!(on_disk.len() <= LIMIT);
        assert!(accepted.starts_with(&on_disk), "write {k}: disk is a prefix");
        assert_eq!(w.file_pos, on_disk.len() as u64, "write {k}");
        assert_eq!(
            &accepted[on_disk.len()..],
            &w.buf[..],
            "write {k}: the rest is buffered"
        );
        k += 1;
    }
    assert!(short >= 1, "the limit made a short write");
    let at = accepted.len() as u64;
    assert!(at > LIMIT as u64, "bytes over the limit were accepted into the buffer");
    assert!(w.flush().is_err());
    assert!(
        w.seek(SeekFrom::Start(0)).is_err(),
        "a seek writes the buffer out first"
    );
    assert_eq!(w.stream_position().unwrap(), at);
    assert!(w.into_file().is_err());
    assert_eq!(std::fs::read(&path).unwrap().len(), LIMIT);
    std::fs::remove_dir_all(&dir).unwrap();
    println!("CHILD-OK");
}

/// A run whose log hits the file-size limit: the run goes on, finish() reports the OS error
/// and the `.partial` file; `bimanual recover` gets every complete chunk out of it.
#[test]
fn a_log_cut_by_the_file_size_limit_recovers() {
    let dir = scratch("positioned-fsize-log");
    let out = child(
        "child_log_under_fsize",
        Some(1024),
        &[("BIMANUAL_TEST_DIR", dir.display().to_string())],
    )
    .output()
    .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    let partial = text
        .lines()
        .find_map(|l| l.split_once("PARTIAL ").map(|(_, p)| p.trim()))
        .unwrap_or_else(|| panic!("{text}"));
    let report = recover(Path::new(partial), &dir.join("recovered.mcap"), true).unwrap();
    assert!(report.chunks >= 3 && report.messages > 1000, "{report:?}");
    eprintln!("fsize: {report:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[ignore]
fn child_log_under_fsize() {
    if !is_child() {
        return;
    }
    let dir = PathBuf::from(std::env::var("BIMANUAL_TEST_DIR").unwrap());
    let mut log = RunLog::create(&LogOptions::new(dir.join("run.mcap")), context()).unwrap();
    for k in 0..20_000 {
        log.push(sample(k)).expect("a failing log must not stop the run");
    }
    let e = log.finish(BTreeMap::new()).unwrap_err().to_string();
    assert!(e.contains("File too large"), "{e}");
    let partial = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "partial"))
        .unwrap();
    assert_eq!(std::fs::metadata(&partial).unwrap().len(), 1 << 20);
    println!("PARTIAL {}", partial.display());
}

/// A run killed mid-run (SIGKILL, or SIGINT without a handler, as Ctrl-C): every chunk the
/// writer had ended is in the `.partial` file, so recovery loses at most the chunk being
/// filled (under 0.3 s of samples here).
#[test]
fn a_killed_run_keeps_every_complete_chunk() {
    for signal in ["KILL", "INT"] {
        let dir = scratch(&format!("positioned-kill-{signal}"));
        let mut c = child(
            "child_killed_run",
            None,
            &[("BIMANUAL_TEST_DIR", dir.display().to_string())],
        );
        let mut proc = KillOnDrop(c.stdout(Stdio::piped()).stderr(Stdio::inherit()).spawn().unwrap());
        let mut lines = std::io::BufReader::new(proc.0.stdout.take().unwrap()).lines();
        let pushed: u64 = loop {
            let line = lines.next().expect("the child reports").unwrap();
            if let Some((_, n)) = line.split_once("PUSHED ") {
                break n.trim().parse().unwrap();
            }
        };
        let partial = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "partial"))
            .unwrap();
        // Wait for the writer thread to go idle (the file stops growing).
        let mut last = 0;
        let mut stable = Instant::now();
        let start = Instant::now();
        while stable.elapsed() < Duration::from_millis(700) && start.elapsed() < Duration::from_secs(60) {
            let len = std::fs::metadata(&partial).unwrap().len();
            if len != last {
                last = len;
                stable = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let status = Command::new("kill")
            .args([format!("-{signal}"), proc.0.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        let exit = proc.0.wait().unwrap();
        assert!(!exit.success());
        let mut bytes = Vec::new();
        File::open(&partial).unwrap().read_to_end(&mut bytes).unwrap();
        let report = recover(&partial, &dir.join("recovered.mcap"), true).unwrap();
        let last_pushed = LOG_EPOCH_NS + (pushed - 1) * 1_000_000;
        assert!(
            report.last_ns + 300_000_000 >= last_pushed,
            "SIG{signal}: recovered up to {} ns, pushed up to {last_pushed}: {report:?}",
            report.last_ns
        );
        assert!(report.chunks >= 10, "{report:?}");
        eprintln!(
            "SIG{signal}: {} bytes on disk, {} chunks, {} messages, lost {} ms of {pushed}, dropped {} B",
            bytes.len(),
            report.chunks,
            report.messages,
            (last_pushed - report.last_ns) / 1_000_000,
            report.dropped_bytes
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
#[ignore]
fn child_killed_run() {
    if !is_child() {
        return;
    }
    let dir = PathBuf::from(std::env::var("BIMANUAL_TEST_DIR").unwrap());
    let mut log = RunLog::create(&LogOptions::new(dir.join("run.mcap")), context()).unwrap();
    let n = 8_000;
    for k in 0..n {
        log.push(sample(k)).unwrap();
    }
    log.flush();
    println!("PUSHED {n}");
    std::io::stdout().flush().unwrap();
    std::thread::sleep(Duration::from_secs(120));
    drop(log);
}
