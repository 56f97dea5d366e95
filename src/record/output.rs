//! The output protocol of every file chanmix writes: the file is written as
//! `out.partial` under an exclusive lock and renamed to `out` only when it
//! is finished, so a reader (or a workflow tool waiting for a product) never
//! sees a half-written `out`, and two writers of one output cannot both run.

use crate::error::ErrorKind;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};

/// Why an output cannot be claimed or committed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output exists and `overwrite` was not given.
    #[error("output {} exists; pass --overwrite to replace it", path.display())]
    Exists {
        /// The output.
        path: PathBuf,
    },
    /// An interrupted recording's partial is in the way.
    #[error("{p} exists (an interrupted recording?): continue it with `chanmix resume {p}`, or pass --overwrite to start afresh", p = partial.display())]
    PartialExists {
        /// The partial file.
        partial: PathBuf,
    },
    /// Another process is writing the output.
    #[error("another process is writing {} (it holds the lock)", partial.display())]
    Locked {
        /// The partial file.
        partial: PathBuf,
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
            OutputError::Exists { .. } | OutputError::PartialExists { .. } => ErrorKind::BadInput,
            OutputError::Locked { .. } => ErrorKind::Busy,
            OutputError::Io { source, .. } => crate::error::io_kind(source),
        }
    }
}

/// The `.partial` path of an output.
pub fn partial_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

/// Takes a shared lock on an input that is about to be resumed or
/// recovered, refusing one whose writer holds the exclusive lock (it is
/// still being recorded or resumed); the lock is held while the file is used.
pub fn lock_input(input: &Path) -> Result<File, crate::Error> {
    super::reader::check_regular(input)?;
    let f = File::open(input).map_err(|e| crate::Error::io(input, e))?;
    match f.try_lock_shared() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(OutputError::Locked {
            partial: input.to_path_buf(),
        }
        .into()),
        // A file system without locks: go on unprotected, as before.
        Err(std::fs::TryLockError::Error(_)) => Ok(f),
    }
}

/// How an existing file at the output is treated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Claim {
    /// Replace an existing output (and partial).
    pub overwrite: bool,
    /// Reuse an existing partial without `overwrite` (a resume that
    /// continues it writes a new one in its place).
    pub reuse_partial: bool,
}

/// An output being written: the locked `.partial` and its final name.
#[derive(Debug)]
pub struct Output {
    out: PathBuf,
    partial: PathBuf,
    /// Holds the lock until the rename (the writer's handle is a clone of
    /// this one and shares the lock; the lock ends when both are closed).
    lock: File,
}

impl Output {
    /// Opens `partial` for writing under an exclusive lock (released when
    /// the process ends, even by SIGKILL). Refuses an existing `out` unless
    /// `overwrite`, a partial that another process holds, and an existing
    /// partial unless `overwrite` or `reuse_partial`.
    pub fn claim(out: &Path, partial: &Path, c: Claim) -> Result<Output, OutputError> {
        let io = |what, source| OutputError::Io {
            what,
            path: partial.to_path_buf(),
            source,
        };
        if out.exists() && !c.overwrite {
            return Err(OutputError::Exists {
                path: out.to_path_buf(),
            });
        }
        let existed = partial.exists();
        let f = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .read(true)
            .open(partial)
            .map_err(|e| io("cannot open", e))?;
        match f.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(OutputError::Locked {
                    partial: partial.to_path_buf(),
                })
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io("cannot lock", e)),
        }
        if existed && !c.overwrite && !c.reuse_partial {
            return Err(OutputError::PartialExists {
                partial: partial.to_path_buf(),
            });
        }
        f.set_len(0).map_err(|e| io("cannot truncate", e))?;
        Ok(Output {
            out: out.to_path_buf(),
            partial: partial.to_path_buf(),
            lock: f,
        })
    }

    /// A handle for the writer (sharing the lock).
    pub fn file(&self) -> Result<File, OutputError> {
        self.lock.try_clone().map_err(|source| OutputError::Io {
            what: "cannot reopen",
            path: self.partial.clone(),
            source,
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.out
    }

    /// The partial being written.
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    /// Gives up: removes the partial (nothing of it is worth keeping, e.g.
    /// a recover or resume that failed before writing anything of use).
    pub fn discard(self) {
        let _ = std::fs::remove_file(&self.partial);
    }

    /// Renames the finished partial to the output (and syncs the directory,
    /// so the rename survives a crash); the lock ends with it.
    pub fn commit(self) -> Result<PathBuf, OutputError> {
        std::fs::rename(&self.partial, &self.out).map_err(|source| OutputError::Io {
            what: "cannot rename to",
            path: self.out.clone(),
            source,
        })?;
        if let Some(dir) = self.out.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(self.out)
    }
}
