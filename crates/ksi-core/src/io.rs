//! Atomic file writes: data already on disk is never replaced by a half-written file.
//!
//! Every writer in the suite goes through [`write_atomic`]: the bytes go to a temporary file in the
//! same directory, are flushed and fsynced, then renamed over the target. A crash at any point leaves
//! either the old or the new content.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{CoreError, Result};

/// Writes `bytes` to `path` atomically (temp file + fsync + rename), creating parent directories.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(|e| CoreError::io(dir, e))?;
    let tmp = temp_path(path);
    let result = (|| -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(CoreError::io(path, e));
    }
    Ok(())
}

/// Serialises `value` as pretty JSON (with a trailing newline) and writes it atomically.
pub fn write_json_atomic<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| CoreError::Json { path: path.to_path_buf(), message: e.to_string() })?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

/// The temporary sibling used while writing `path`: hidden, unique per process.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Reads a whole file, naming it in the error.
pub fn read(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).map_err(|e| CoreError::io(path, e))
}

/// Puts the finished folder `staged` in place of `target` (written beside it, then renamed): an
/// existing `target` is first renamed to `old` (a stale `old` is removed), restored if the swap
/// fails, and removed after it. Shared by the dataset export and the recording ingest. On failure
/// returns the path concerned with the I/O error, for the caller's own error type.
pub fn replace_dir(staged: &Path, target: &Path, old: &Path) -> std::result::Result<(), (PathBuf, std::io::Error)> {
    let had_old = target.exists();
    if had_old {
        if old.exists() {
            fs::remove_dir_all(old).map_err(|e| (old.to_path_buf(), e))?;
        }
        fs::rename(target, old).map_err(|e| (target.to_path_buf(), e))?;
    }
    if let Err(e) = fs::rename(staged, target) {
        if had_old {
            let _ = fs::rename(old, target);
        }
        return Err((target.to_path_buf(), e));
    }
    if had_old {
        fs::remove_dir_all(old).map_err(|e| (old.to_path_buf(), e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("sub/a.json");
        write_atomic(&p, b"old").expect("write");
        write_atomic(&p, b"new").expect("write");
        assert_eq!(fs::read(&p).expect("read"), b"new");
        let names: Vec<_> = fs::read_dir(p.parent().expect("parent")).expect("ls").collect();
        assert_eq!(names.len(), 1, "temp file left behind");
    }
}
