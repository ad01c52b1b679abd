//! Read-only file contents for the recording readers: memory-mapped (the `memmap2` crate), so a
//! multi-GB bag or MCAP is paged in by the OS as the readers walk it instead of being copied
//! into RAM first; resident memory stays bounded by what is being decoded.
//!
//! Mapping is `unsafe` because another process could truncate or rewrite the file while it is
//! mapped; recordings are not written while they are ingested, and the readers never trust a
//! length in the file without checking it against the mapped size. Empty files (which cannot
//! be mapped on every platform) are held as an empty buffer.

use std::ops::Deref;
use std::path::Path;

use crate::error::{RecordError, Result};

/// The bytes of one file.
pub enum FileBytes {
    /// A read-only memory map.
    Mapped(memmap2::Mmap),
    /// An owned buffer (empty files).
    Owned(Vec<u8>),
}

impl FileBytes {
    /// Maps `path` read-only.
    pub fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| RecordError::io(path, e))?;
        let len = file.metadata().map_err(|e| RecordError::io(path, e))?.len();
        if len == 0 {
            return Ok(Self::Owned(Vec::new()));
        }
        // SAFETY: read-only map of a file we do not modify; see the module docs.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| RecordError::io(path, e))?;
        Ok(Self::Mapped(map))
    }
}

impl Deref for FileBytes {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        match self {
            Self::Mapped(m) => m,
            Self::Owned(v) => v,
        }
    }
}
