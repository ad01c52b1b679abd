//! Export output folders: refuse to mix a new dataset into an old one, and replace a dataset
//! atomically.
//!
//! In: the requested `--out` folder and whether it may be replaced. Out: a staging folder beside
//! it (`.<name>.partial-<pid>`) that the exporter fills and validates; [`Staging::commit`] moves
//! it into place with renames, so a killed export leaves either the old dataset or the new one
//! (plus, at worst, a `.partial` or `.old` folder beside it), never a complete-looking mix.

use std::path::{Path, PathBuf};

use crate::error::{DatasetError, Result};

/// A dataset being written beside its final place.
#[derive(Debug)]
pub(crate) struct Staging {
    target: PathBuf,
    tmp: PathBuf,
    done: bool,
}

fn sibling(target: &Path, tag: &str) -> PathBuf {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "dataset".into());
    target.with_file_name(format!(".{name}.{tag}-{}", std::process::id()))
}

/// Whether `dir` exists and holds anything.
pub(crate) fn non_empty(dir: &Path) -> Result<bool> {
    match std::fs::read_dir(dir) {
        Ok(mut rd) => Ok(rd.next().is_some()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(DatasetError::io(dir, e)),
    }
}

impl Staging {
    /// Checks `target` (a non-empty folder needs `overwrite`) and creates the staging folder.
    pub(crate) fn begin(target: &Path, overwrite: bool) -> Result<Self> {
        if target.exists() && !target.is_dir() {
            return Err(DatasetError::Usage(format!("{}: exists and is not a folder", target.display())));
        }
        if non_empty(target)? && !overwrite {
            return Err(DatasetError::Usage(format!(
                "{}: the output folder is not empty; choose a new folder or pass --overwrite to replace it",
                target.display()
            )));
        }
        let target = std::path::absolute(target).map_err(|e| DatasetError::io(target, e))?;
        if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| DatasetError::io(parent, e))?;
        }
        let tmp = sibling(&target, "partial");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| DatasetError::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| DatasetError::io(&tmp, e))?;
        Ok(Self { target, tmp, done: false })
    }

    /// The folder to write into.
    pub(crate) fn dir(&self) -> &Path {
        &self.tmp
    }

    /// Rewrites a staging path in a message to the final one.
    pub(crate) fn rename_in(&self, text: &str) -> String {
        text.replace(&self.tmp.display().to_string(), &self.target.display().to_string())
    }

    /// Moves the staged dataset to its final place, replacing what was there.
    pub(crate) fn commit(mut self) -> Result<()> {
        let old = sibling(&self.target, "old");
        ksi_core::io::replace_dir(&self.tmp, &self.target, &old).map_err(|(p, e)| DatasetError::io(&p, e))?;
        self.done = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}
