//! Errors of the map database; every one names the map file.

use std::path::PathBuf;

/// Result with [`MapError`].
pub type Result<T, E = MapError> = std::result::Result<T, E>;

/// What went wrong, always naming the file.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a KSI map (not SQLite at all, or SQLite without the map schema).
    #[error("{}: not a KSI map database: {reason}", path.display())]
    NotAMap {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The file is a KSI map of another schema version.
    #[error(
        "{}: KSI map schema version {found}, but this ksi-mapdb reads version {expected} (rebuild the map with this version of `ksi-map build`)",
        path.display()
    )]
    Version {
        /// The file.
        path: PathBuf,
        /// `PRAGMA user_version` of the file.
        found: i64,
        /// The version this crate reads and writes.
        expected: i64,
    },
    /// SQLite reports the file damaged, or the map's contents contradict themselves.
    #[error("{}: the map database is corrupt: {message} (run `ksi-map check` or rebuild the map)", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What SQLite or the reader found.
        message: String,
    },
    /// A record given to a write call is invalid (sizes disagree, unknown image, ...).
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with the record.
        message: String,
    },
    /// Any other SQLite error, with what was being done.
    #[error("{}: {what}: {source}", path.display())]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: String,
        /// SQLite's error.
        source: rusqlite::Error,
    },
    /// An error from ksi-core (e.g. an atomic export write).
    #[error(transparent)]
    Core(#[from] ksi_core::CoreError),
}

impl MapError {
    /// Wraps a SQLite error; SQLite's "corrupt" and "not a database" become [`MapError::Corrupt`].
    pub(crate) fn sqlite(path: &std::path::Path, what: impl Into<String>, e: rusqlite::Error) -> Self {
        let what = what.into();
        if let rusqlite::Error::SqliteFailure(f, _) = &e
            && matches!(f.code, rusqlite::ErrorCode::DatabaseCorrupt | rusqlite::ErrorCode::NotADatabase)
        {
            return MapError::Corrupt { path: path.to_path_buf(), message: format!("{what}: {e}") };
        }
        MapError::Sqlite { path: path.to_path_buf(), what, source: e }
    }

    pub(crate) fn invalid(path: &std::path::Path, message: impl Into<String>) -> Self {
        MapError::Invalid { path: path.to_path_buf(), message: message.into() }
    }

    pub(crate) fn corrupt(path: &std::path::Path, message: impl Into<String>) -> Self {
        MapError::Corrupt { path: path.to_path_buf(), message: message.into() }
    }
}
