//! The file a log goes in: the target is checked before the run starts, the log is written under
//! a unique temporary `.partial` name next to it, and moved into place only when finished, never
//! over an existing file unless asked.

use std::fs::File;
use std::path::{Path, PathBuf};

use super::log_error;
use crate::error::SimError;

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
    // `overwrite` replaces a regular file, nothing else: never a device, a FIFO or a symbolic
    // link (renaming over it would replace the link, not what it points to). Said before the
    // "exists" error, which would suggest an overwrite that cannot be done.
    if let Ok(meta) = std::fs::symlink_metadata(target) {
        if meta.file_type().is_symlink() {
            return Err(log_error(format!(
                "log path '{shown}' is a symbolic link; a log replaces regular files only"
            )));
        }
        if !meta.file_type().is_file() {
            return Err(log_error(format!(
                "log path '{shown}' is not a regular file (a device, FIFO or socket); a log is written to a file"
            )));
        }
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

/// The bytes of the target's name kept in its temporary file's name.
const TEMP_NAME_BYTES: usize = 150;

/// Creates a new, empty temporary file `.<name>.<pid>-<ns>.partial` in `dir`; the unique name
/// keeps concurrent runs writing the same target apart. `<name>` is the target's name, cut to
/// its first 150 bytes: the 40 or so added must not push a legal name past the file system's
/// 255-byte limit.
/// An error unless `path` is a regular file where it exists (a log read from a FIFO or a
/// device would wait for a writer that may never come); what does not exist, opening reports.
pub(super) fn check_readable(path: &Path) -> Result<(), String> {
    match std::fs::metadata(path) {
        Ok(meta) if meta.is_dir() => Err("it is a directory, not a log file".into()),
        Ok(meta) if !meta.is_file() => Err("it is not a regular file (a pipe, socket or device)".into()),
        _ => Ok(()),
    }
}

pub(super) fn create_temp(dir: &Path, target: &Path) -> Result<(File, PathBuf), SimError> {
    let mut name = target
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "run.mcap".into());
    if name.len() > TEMP_NAME_BYTES {
        let mut end = TEMP_NAME_BYTES;
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        name.truncate(end);
    }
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

/// Moves a finished file from `temp` to `target`. Without `overwrite`, a hard link does it,
/// which fails if the target appeared meanwhile: nothing is ever clobbered.
pub(super) fn move_into_place(temp: &Path, target: &Path, overwrite: bool) -> Result<(), SimError> {
    let cannot_move = |e: std::io::Error| log_error(format!("cannot move the log to '{}': {e}", target.display()));
    if overwrite {
        if let Ok(meta) = std::fs::symlink_metadata(target)
            && !meta.file_type().is_file()
        {
            return Err(log_error(format!(
                "'{}' became something other than a regular file during the run and was not replaced; \
                 the log is at '{}'",
                target.display(),
                temp.display()
            )));
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::test_util::{context, scratch};
    use crate::log::{LogOptions, RunLog};

    #[test]
    fn a_name_near_the_file_system_limit_still_gets_a_temporary_file() {
        // A review: a legal 230-byte name failed ("File name too long") for its temporary one.
        let dir = scratch("long-names");
        for name in ["e".repeat(250), format!("{}é.mcap", "e".repeat(148))] {
            let target = dir.join(&name);
            let (file, temp) = create_temp(&dir, &target).unwrap();
            drop(file);
            let temp_name = temp.file_name().unwrap().to_str().unwrap();
            assert!(temp_name.len() <= 255 && temp_name.ends_with(".partial"), "{temp_name}");
            move_into_place(&temp, &target, false).unwrap();
            assert!(target.is_file());
        }
        std::fs::remove_dir_all(&dir).unwrap();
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
        assert!(RunLog::create(&LogOptions::new(""), context()).is_err());
        assert!(RunLog::create(&LogOptions::new(dir.join("no/run.mcap")), context()).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
