//! Errors of the core crate. Every variant names the file, field or record at fault.

use std::path::PathBuf;

/// Result alias for the core crate.
pub type Result<T, E = CoreError> = std::result::Result<T, E>;

/// What went wrong, and where.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// Reading or writing a file failed.
    #[error("{path}: {err}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error (shown in the message, so not chained as a source).
        err: std::io::Error,
    },
    /// A JSON file is not well-formed or has the wrong shape.
    #[error("{path}: {message}")]
    Json {
        /// File concerned.
        path: PathBuf,
        /// Human-readable description, with line and column where known.
        message: String,
    },
    /// A file violates the JSON Schema of its kind.
    #[error("{path}: field `{field}`: {message}")]
    Schema {
        /// File concerned.
        path: PathBuf,
        /// JSON pointer of the offending field ("" is the document root).
        field: String,
        /// What the schema requires.
        message: String,
    },
    /// A file is well-formed but its content is inconsistent.
    #[error("{path}: {message}")]
    Invalid {
        /// File concerned.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A line of a text file (TUM trajectory, ...) could not be parsed.
    #[error("{path}:{line}: {message}")]
    Line {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An image could not be decoded or encoded.
    #[error("{path}: {message}")]
    Image {
        /// File concerned.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A mask or geometry argument is inconsistent (sizes, counts).
    #[error("mask: {0}")]
    Mask(String),
}

impl CoreError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), err: source }
    }
    /// An inconsistency in a file.
    pub fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Invalid { path: path.into(), message: message.into() }
    }
}
