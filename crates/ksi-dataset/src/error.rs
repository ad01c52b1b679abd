//! Errors of the dataset crate. Every variant names the file and, where there is one, the record
//! (image, annotation, label line) at fault.

use std::path::PathBuf;

use ksi_core::CoreError;

/// Result alias for the dataset crate.
pub type Result<T, E = DatasetError> = std::result::Result<T, E>;

/// What went wrong, and where.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// An error from the session layer (session.json, annotation files, images).
    #[error(transparent)]
    Core(#[from] CoreError),
    /// Reading, writing, linking or listing a file failed.
    #[error("{path}: {err}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error (shown in the message, so not chained as a source: anyhow's `{:#}`
        /// would print it twice).
        err: std::io::Error,
    },
    /// A JSON file is not well-formed or has the wrong shape.
    #[error("{path}:{line}:{column}: malformed JSON: {message}")]
    Json {
        /// File concerned.
        path: PathBuf,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// What serde_json said.
        message: String,
    },
    /// A record of a dataset file is inconsistent or unsupported.
    #[error("{path}: {record}: {message}")]
    Invalid {
        /// File concerned.
        path: PathBuf,
        /// Record at fault, e.g. `annotations[3] (id 17)` or `images[0]`.
        record: String,
        /// What is wrong.
        message: String,
    },
    /// A line of a text file (YOLO label, data.yaml) is wrong.
    #[error("{path}:{line}: {message}")]
    Line {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Input frames failed the export's input checks (each line: `session/image: reason`).
    #[error("{count} invalid input frames (fix them, or pass --skip-invalid to leave them out):\n  {}", .frames.join("\n  "))]
    InvalidInput {
        /// Number of frames refused.
        count: usize,
        /// One line per frame.
        frames: Vec<String>,
    },
    /// The written dataset failed its validator (the output was not put in place).
    #[error("the exported dataset does not validate, nothing was written to {out}:\n{report}")]
    InvalidOutput {
        /// Output folder requested.
        out: PathBuf,
        /// The validator's report.
        report: String,
    },
    /// The caller asked for something impossible (unknown format, existing output, ...).
    #[error("{0}")]
    Usage(String),
}

impl DatasetError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), err: source }
    }

    /// An inconsistency in record `record` of file `path`.
    pub fn invalid(path: impl Into<PathBuf>, record: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Invalid { path: path.into(), record: record.into(), message: message.into() }
    }

    /// A serde_json error with its line and column.
    pub fn json(path: impl Into<PathBuf>, e: &serde_json::Error) -> Self {
        Self::Json { path: path.into(), line: e.line(), column: e.column(), message: e.to_string() }
    }
}
