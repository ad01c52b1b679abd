//! Errors of the recording crate. Every variant names the file, topic, frame or field at fault.

use std::path::PathBuf;

/// Result alias for the recording crate.
pub type Result<T, E = RecordError> = std::result::Result<T, E>;

/// What went wrong, and where.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Reading, writing or renaming a file failed.
    #[error("{path}: {err}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        err: std::io::Error,
    },
    /// The `mcap` crate rejected a file (reading) or a record (writing).
    #[error("{path}: {context}: {err}")]
    Mcap {
        /// File concerned.
        path: PathBuf,
        /// Where in the file or which record (the mcap crate reports no byte offsets).
        context: String,
        /// Underlying error.
        err: mcap::McapError,
    },
    /// A ROS message could not be CDR-encoded or decoded.
    #[error("{what}: CDR: {message}")]
    Cdr {
        /// Message type and, when reading, topic and log time.
        what: String,
        /// What went wrong (for decoding, with the byte offset in the message).
        message: String,
    },
    /// A message decoded but a field holds an unusable value.
    #[error("{what}: field `{field}`: {message}")]
    Field {
        /// Message type or record concerned.
        what: String,
        /// Field name (ROS spelling).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A frame handed to the writer is inconsistent with the camera or the options.
    #[error("{path}: frame {index}: {message}")]
    Frame {
        /// Output file.
        path: PathBuf,
        /// 0-based index of the frame in the session.
        index: u64,
        /// What is wrong.
        message: String,
    },
    /// Writer options are invalid.
    #[error("{path}: option `{option}`: {message}")]
    Options {
        /// Output file.
        path: PathBuf,
        /// Option name.
        option: String,
        /// What is wrong.
        message: String,
    },
    /// JPEG encoding of a frame failed.
    #[error("{path}: frame {index}: JPEG: {err}")]
    Jpeg {
        /// Output file.
        path: PathBuf,
        /// 0-based frame index.
        index: u64,
        /// Underlying error.
        err: image::ImageError,
    },
    /// A topic is missing or carries a different type or encoding than asked for.
    #[error("{path}: topic `{topic}`: {message}")]
    Topic {
        /// File concerned.
        path: PathBuf,
        /// Topic name.
        topic: String,
        /// What is wrong.
        message: String,
    },
    /// A ROS 1 bag is malformed or truncated.
    #[error("{path}: byte {offset}: {message}")]
    Bag {
        /// File concerned.
        path: PathBuf,
        /// Byte offset of the record (or of its chunk) in the file.
        offset: u64,
        /// What is wrong.
        message: String,
    },
    /// A ROS 1 message could not be decoded.
    #[error("{what}: ROS1: {message}")]
    Ros1 {
        /// Message type, topic and position.
        what: String,
        /// What is wrong.
        message: String,
    },
    /// Writing the session failed.
    #[error("{context}: {err}")]
    Core {
        /// What was being written.
        context: String,
        /// Underlying error.
        err: ksi_core::CoreError,
    },
    /// Ingest could not proceed (no usable topic, no frame kept, ...).
    #[error("{path}: {message}")]
    Ingest {
        /// Recording concerned.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl RecordError {
    /// Wraps an I/O error with the file it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), err: source }
    }

    /// Wraps an mcap error with the file and the place in it.
    pub fn mcap(path: impl Into<PathBuf>, context: impl Into<String>, source: mcap::McapError) -> Self {
        Self::Mcap { path: path.into(), context: context.into(), err: source }
    }
}
