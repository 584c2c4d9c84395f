//! The error every log reader returns: the file, where in it, and what is wrong.

use std::io;
use std::path::PathBuf;

/// A line that is not a candump frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} (expected `(SECONDS.FRACTION) IFACE ID#DATA`)")]
pub struct LineError {
    /// What is wrong.
    pub what: String,
}

/// A log line that failed to parse, with where it was.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// Reading failed.
    #[error("{path}: {source}")]
    Io {
        /// File (or `-` for stdin).
        path: PathBuf,
        /// Cause.
        source: io::Error,
    },
    /// A malformed line.
    #[error("{path}:{line}: {source}")]
    Line {
        /// File.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        source: LineError,
    },
    /// A malformed record of another log format (ASC, BLF).
    #[error("{path}: {at}: {what}")]
    Record {
        /// File.
        path: PathBuf,
        /// Where: `line N`, `byte N`.
        at: String,
        /// What is wrong.
        what: String,
    },
}
