//! Errors of the output protocol ([`crate::output`]): defined here, below
//! every module, so that every writer (recordings, exports, figures, a
//! study's files) imports the type downward.

use super::ErrorKind;
use std::path::PathBuf;

/// Why an output cannot be claimed or committed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output exists and `overwrite` was not given.
    #[error("output {} exists; pass --overwrite to replace it", path.display())]
    Exists {
        /// The output.
        path: PathBuf,
    },
    /// An interrupted writer's partial is in the way.
    #[error("{p} exists (an interrupted recording?): continue it with `chanmix resume {p}`, or pass --overwrite to start afresh", p = partial.display())]
    PartialExists {
        /// The partial file.
        partial: PathBuf,
    },
    /// A recording's partial that holds nothing to resume from (a run
    /// aborted before its first durable checkpoint, or damaged there).
    #[error("{} exists but holds no checkpoint to resume from (a run aborted before its first checkpoint, or damaged): pass --overwrite to start afresh", partial.display())]
    PartialUnresumable {
        /// The partial.
        partial: PathBuf,
    },
    /// A partial that an earlier writer left behind (a crash, a kill).
    #[error("{} exists, left by an interrupted writer: pass --overwrite to replace it (or remove it)", partial.display())]
    Leftover {
        /// The partial.
        partial: PathBuf,
    },
    /// Another process is writing the output.
    #[error("another process is writing {} (it holds the lock)", partial.display())]
    Locked {
        /// The partial file.
        partial: PathBuf,
    },
    /// Something other than a regular file is where a file would go.
    #[error("{} is {what}, not a regular file: chanmix writes and replaces only regular files (with --overwrite too); give another path", path.display())]
    NotRegular {
        /// The path.
        path: PathBuf,
        /// What it is ("a FIFO (named pipe)", "a symbolic link", ...).
        what: &'static str,
    },
    /// Something other than a directory is where an output directory goes.
    #[error("{} exists and is {what}, not a directory: this format writes a directory of files there (--overwrite replaces the export's own files inside it, never a file in its place); give another path", path.display())]
    NotDirectory {
        /// The path.
        path: PathBuf,
        /// What it is.
        what: &'static str,
    },
    /// A directory that `--overwrite` would replace holds files that no
    /// export wrote.
    #[error("{} holds {entry}, which this export did not write: refusing to replace the directory (move it away, or give another path)", path.display())]
    NotOwned {
        /// The directory.
        path: PathBuf,
        /// The first foreign entry.
        entry: String,
    },
    /// I/O on the partial or the output.
    #[error("{what} {}: {source}", path.display())]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

impl OutputError {
    /// The kind of failure: refusals are bad input, a held lock is busy.
    pub fn kind(&self) -> ErrorKind {
        match self {
            OutputError::Exists { .. }
            | OutputError::PartialExists { .. }
            | OutputError::Leftover { .. }
            | OutputError::PartialUnresumable { .. }
            | OutputError::NotRegular { .. }
            | OutputError::NotDirectory { .. }
            | OutputError::NotOwned { .. } => ErrorKind::BadInput,
            OutputError::Locked { .. } => ErrorKind::Busy,
            OutputError::Io { source, .. } => crate::error::io_kind(source),
        }
    }
}
