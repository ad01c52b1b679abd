//! Errors of the annotator domain layer.

use ksi_core::CoreError;

/// Result alias for this crate.
pub type Result<T, E = EditError> = std::result::Result<T, E>;

/// Why an edit (or a save) was refused. A refused edit leaves the document unchanged.
#[derive(Debug, thiserror::Error)]
pub enum EditError {
    /// The instance is locked; unlock it first.
    #[error("instance {0} is locked")]
    Locked(u32),
    /// No instance has this id.
    #[error("no instance with id {0}")]
    NoInstance(u32),
    /// A geometry argument is invalid for this instance (ring, vertex, part index...).
    #[error("instance {id}: {message}")]
    Geometry {
        /// Instance concerned.
        id: u32,
        /// What is wrong.
        message: String,
    },
    /// An argument is invalid (no instance concerned).
    #[error("{0}")]
    Invalid(String),
    /// The annotation file was not written: the edits are only in the recovery journal (the
    /// file is unreadable, or another program changed it since it was loaded).
    #[error("not saved to {file}: {why} (the edits are kept in the recovery journal {journal})")]
    JournalOnly {
        /// The annotation file left alone.
        file: String,
        /// The journal holding the edits.
        journal: String,
        /// Why the file is not written.
        why: String,
    },
    /// From the core crate (mask decoding, I/O, validation).
    #[error(transparent)]
    Core(#[from] CoreError),
}

impl EditError {
    pub(crate) fn geometry(id: u32, message: impl Into<String>) -> Self {
        Self::Geometry { id, message: message.into() }
    }
}
