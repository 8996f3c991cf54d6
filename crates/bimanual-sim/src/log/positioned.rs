//! A buffered file that knows its own position. The mcap writer asks for the stream position
//! about 16 times per chunk; `std::io::BufWriter` answers each by writing out its buffer and an
//! `lseek` system call (about 1000 of each per 10 s log at full rate), this answers from memory.
//! Any other seek writes the buffer out first, as `BufWriter` does.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};

/// The buffer a log file is written through: mcap's small records (chunk headers, message
/// indexes, the summary) gather here; a compressed chunk, larger than this, goes straight to
/// the file.
pub(crate) const FILE_BUFFER_BYTES: usize = 64 << 10;

pub(crate) struct PositionedFile {
    file: Option<File>,
    buf: Vec<u8>,
    /// The position of the OS file (where `buf` goes when written out).
    file_pos: u64,
}

impl PositionedFile {
    /// `file` at its current position, with a buffer of `capacity` bytes.
    pub(crate) fn new(mut file: File, capacity: usize) -> io::Result<Self> {
        let file_pos = file.stream_position()?;
        Ok(PositionedFile {
            file: Some(file),
            buf: Vec::with_capacity(capacity),
            file_pos,
        })
    }

    /// Writes the buffer out and hands the file back.
    pub(crate) fn into_file(mut self) -> io::Result<File> {
        self.write_out()?;
        Ok(self.file.take().expect("the file is only taken here"))
    }

    fn file(&mut self) -> &mut File {
        self.file.as_mut().expect("the file is only taken by into_file")
    }

    /// Writes the buffer to the file. On an error the bytes not yet written stay buffered.
    fn write_out(&mut self) -> io::Result<()> {
        let mut written = 0;
        let mut result = Ok(());
        while written < self.buf.len() {
            let file = self.file.as_mut().expect("the file is only taken by into_file");
            match file.write(&self.buf[written..]) {
                Ok(0) => {
                    result = Err(io::Error::from(io::ErrorKind::WriteZero));
                    break;
                }
                Ok(n) => written += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        self.file_pos += written as u64;
        self.buf.drain(..written);
        result
    }

    fn position(&self) -> u64 {
        self.file_pos + self.buf.len() as u64
    }
}

impl Write for PositionedFile {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        if self.buf.len() + data.len() > self.buf.capacity() {
            self.write_out()?;
        }
        // Large writes (a compressed chunk) go straight to the file, as with `BufWriter`.
        if data.len() >= self.buf.capacity() {
            let n = self.file().write(data)?;
            self.file_pos += n as u64;
            return Ok(n);
        }
        self.buf.extend_from_slice(data);
        Ok(data.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.write_out()?;
        self.file().flush()
    }
}

impl Seek for PositionedFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        if to == SeekFrom::Current(0) {
            return Ok(self.position());
        }
        self.write_out()?;
        self.file_pos = self.file().seek(to)?;
        Ok(self.file_pos)
    }

    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.position())
    }
}

impl Drop for PositionedFile {
    /// Like `BufWriter`: what is buffered is written out, errors ignored (a run that fails
    /// keeps as much of its `.partial` file as reached the buffer).
    fn drop(&mut self) {
        if self.file.is_some() {
            let _ = self.write_out();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn temp_file(name: &str) -> (File, std::path::PathBuf) {
        let path = std::env::temp_dir().join(format!("bimanual-positioned-{}-{name}", std::process::id()));
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(true)
            .read(true)
            .write(true)
            .open(&path)
            .unwrap();
        (file, path)
    }

    #[test]
    fn positions_seeks_and_contents_match_a_plain_file() {
        let (file, path) = temp_file("match");
        let mut w = PositionedFile::new(file, 16).unwrap();
        let mut expected: Vec<u8> = Vec::new();
        // Small writes that stay buffered, one that fills the buffer and a large one that
        // bypasses it, with the position checked after each.
        for (i, len) in [3usize, 5, 8, 1, 40, 2, 15, 16, 0, 7].into_iter().enumerate() {
            let data: Vec<u8> = (0..len).map(|k| (i * 31 + k) as u8).collect();
            w.write_all(&data).unwrap();
            expected.extend_from_slice(&data);
            assert_eq!(w.stream_position().unwrap(), expected.len() as u64);
            #[allow(clippy::seek_from_current)] // another way to ask for the position
            let at = w.seek(SeekFrom::Current(0)).unwrap();
            assert_eq!(at, expected.len() as u64);
        }
        // Overwrite a placeholder in the middle, then go back to the end (what mcap does with
        // a chunk's header).
        assert_eq!(w.seek(SeekFrom::Start(4)).unwrap(), 4);
        w.write_all(&[0xAA, 0xBB, 0xCC]).unwrap();
        expected[4..7].copy_from_slice(&[0xAA, 0xBB, 0xCC]);
        assert_eq!(w.stream_position().unwrap(), 7);
        let end = w.seek(SeekFrom::End(0)).unwrap();
        assert_eq!(end, expected.len() as u64);
        w.write_all(b"tail").unwrap();
        expected.extend_from_slice(b"tail");
        let mut file = w.into_file().unwrap();
        file.seek(SeekFrom::Start(0)).unwrap();
        let mut got = Vec::new();
        file.read_to_end(&mut got).unwrap();
        assert_eq!(got, expected);
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn dropping_writes_the_buffer_out() {
        let (file, path) = temp_file("drop");
        let mut w = PositionedFile::new(file, 1024).unwrap();
        w.write_all(b"kept").unwrap();
        drop(w);
        assert_eq!(std::fs::read(&path).unwrap(), b"kept");
        std::fs::remove_file(path).unwrap();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_disk_is_an_error_not_a_silent_loss() {
        let file = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let mut w = PositionedFile::new(file, 8).unwrap();
        w.write_all(b"1234").unwrap();
        assert!(w.flush().is_err());
        assert!(w.write_all(&[0u8; 64]).is_err());
        assert!(w.into_file().is_err());
    }
}

#[cfg(all(test, target_os = "linux"))]
#[path = "positioned_process_tests.rs"]
mod process_tests;
