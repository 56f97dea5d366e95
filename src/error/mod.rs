//! Typed errors of the library, and the kinds a caller (or the CLI's exit
//! code) branches on.
//!
//! Every library function returns [`Result`], whose [`Error`] keeps what a
//! caller needs to act on a failure: the byte offset of damage and whether it
//! is a truncation (a [`ReadError`]), the field, value and limit of a bad
//! input (an [`OutOfRange`]), the step and particle of a mismatch. Strings
//! appear only inside variants, as the human part of the message. The CLI
//! adds context with `anyhow` and maps [`Error::kind`] to its documented exit
//! codes ([`ErrorKind::exit_code`]).

//!
//! The vocabulary is the bottom layer: this folder holds the definition of
//! every error family (one file each), imports nothing of the library, and
//! every module imports its errors from here, so that all imports run
//! downward. A module's own path to its error (`config::ConfigError`) is a
//! re-export of the definition here.

mod analysis;
mod config;
mod mismatch;
mod output;
mod plot;
mod read;
mod record;
mod sim;
mod stop;
mod study;

pub use analysis::{AnalysisError, OffGrid};
pub use config::ConfigError;
pub use mismatch::Mismatch;
pub use output::OutputError;
pub use plot::PlotError;
pub use read::{FrameError, PayloadError, ReadError};
pub use record::RecordError;
pub use sim::SimError;
pub use stop::{StopReason, Stopped};
pub use study::{AnalysisFileError, StatePointError, StudyError, StudyStopped};

use std::fmt;
use std::path::PathBuf;

/// A value outside its allowed range: names the field (a config key such as
/// `material.radius` or an option such as `--ny`), the value and the limit.
/// One type for configuration and analysis options, so that every such
/// message reads the same and a caller can match on the field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} = {value} is out of range: {limit}")]
pub struct OutOfRange {
    /// Dotted key or option name.
    pub field: String,
    /// The offending value as text.
    pub value: String,
    /// The limit it violates, in words.
    pub limit: String,
}

impl OutOfRange {
    /// Builds the error from anything printable. A value printed as a
    /// number longer than any 64-bit integer (an `f64`'s plain decimal
    /// form of 1e308 or 1e-300) is shown in exponent form instead, so that
    /// no caller can print three hundred digits (see [`num`]).
    pub fn new(field: &str, value: impl fmt::Display, limit: impl Into<String>) -> Self {
        let value = value.to_string();
        let value = match value.parse::<f64>() {
            Ok(v) if value.len() > 24 => format!("{v:e}"),
            _ => value,
        };
        OutOfRange {
            field: field.to_string(),
            value,
            limit: limit.into(),
        }
    }
}

/// A number for a message ([`crate::text::message`]).
pub use crate::text::message as num;

/// A length in metres for a message, without binary noise (0.002125, not
/// 0.0021249999999999997): the geometry's messages and [`OffGrid`]'s share it.
pub fn metres(v: f64) -> String {
    let r = libm::round(v * 1e12) / 1e12;
    format!("{r}")
}

/// A message whose payload cannot be right although its chunk's CRC was:
/// undecodable, arrays of the wrong length, a checkpoint whose state does not
/// hash to its recorded hash. Names the topic and, where known, the step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{topic}{} {detail}", step.map(|s| format!(" at step {s}:")).unwrap_or_else(|| ":".into()))]
pub struct MessageError {
    /// Topic name, e.g. `/checkpoint`.
    pub topic: String,
    /// Step of the message, when it could be read.
    pub step: Option<u64>,
    /// What is wrong.
    pub detail: String,
}

impl MessageError {
    /// Builds the error.
    pub fn new(topic: impl Into<String>, step: Option<u64>, detail: impl fmt::Display) -> Self {
        MessageError {
            topic: topic.into(),
            step,
            detail: detail.to_string(),
        }
    }
}

/// An era of a recording whose configuration the recording does not hold
/// (it was resumed with `--force` by a chanmix that did not keep it): its
/// steps cannot be re-simulated, nor analysed with their own parameters.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("steps up to {until_step} were made with an earlier configuration (hash {config_hash}) that the recording does not hold (it was resumed with --force by a chanmix that did not keep it)")]
pub struct MissingEra {
    /// The era's last step.
    pub until_step: u64,
    /// Its configuration's hash.
    pub config_hash: String,
}

/// What kind of failure an [`Error`] is; the CLI's exit code follows from it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// The run or the command failed (simulation blew up, disk full, I/O).
    Failed,
    /// Bad input: a configuration or option out of range, a file that is not
    /// a chanmix recording, an existing output without `--overwrite`, a
    /// changed configuration on resume without `--force`.
    BadInput,
    /// A recording that is corrupt or truncated (damage named with its offset).
    Corrupt,
    /// Re-simulation does not reproduce the recording.
    Mismatch,
    /// Another process holds the output's lock (it is being written).
    Busy,
    /// Stopped early on request (a signal or a wall-time limit), resumable.
    Stopped,
}

impl ErrorKind {
    /// The process exit code of this kind (documented in the README).
    pub fn exit_code(self) -> i32 {
        let row = match self {
            ErrorKind::Failed => 1,
            ErrorKind::BadInput => 2,
            ErrorKind::Corrupt => 3,
            ErrorKind::Mismatch => 4,
            ErrorKind::Busy => 5,
            ErrorKind::Stopped => 6,
        };
        EXIT_CODES[row].0
    }
}

/// Exit code of a run stopped early and resumable (EX_TEMPFAIL of sysexits.h:
/// "try again later", which schedulers and workflow tools understand).
pub const EXIT_STOPPED: i32 = 75;

/// Exit code of an immediate abort by a second SIGINT (128 + SIGINT).
pub const EXIT_ABORTED: i32 = 130;

/// Every exit code of the binary with its meaning, in order: the one table
/// that `chanmix --help` prints, that [`ErrorKind::exit_code`] draws from,
/// and that the README's table is tested against, so that they cannot
/// drift apart.
pub const EXIT_CODES: [(i32, &str); 8] = [
    (0, "success"),
    (1, "the run or command failed"),
    (2, "bad input"),
    (3, "corrupt or truncated recording"),
    (4, "verification mismatch"),
    (5, "busy: another process holds the output's or the input's lock"),
    (
        EXIT_STOPPED,
        "stopped early: a run is resumable (chanmix resume continues it), another command's unfinished output is removed",
    ),
    (EXIT_ABORTED, "aborted by a SIGINT after a stop signal"),
];

/// Every error of the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration that cannot be parsed or is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// An option out of range.
    #[error(transparent)]
    OutOfRange(#[from] OutOfRange),
    /// A recording that cannot be read (keeps the offset, and whether it is a truncation).
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A readable message whose content is wrong.
    #[error(transparent)]
    Message(#[from] MessageError),
    /// Writing a recording failed.
    #[error(transparent)]
    Write(#[from] RecordError),
    /// The simulation cannot go on.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The output cannot be opened, locked or committed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// An analysis that cannot be done on this recording with these options.
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    /// A figure that cannot be drawn or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// A study file or workspace that cannot be used.
    #[error(transparent)]
    Study(#[from] StudyError),
    /// The recording's metadata, configuration and checkpoints disagree.
    #[error("{}: the recording's identity records disagree (edited or damaged):\n{}", path.display(), problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    Identity {
        /// The recording.
        path: PathBuf,
        /// One line per disagreeing field.
        problems: Vec<String>,
    },
    /// Nothing in the recording to resume from.
    #[error("{path}: {why}")]
    NotResumable {
        /// The recording.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// Steps of the recording that no configuration it holds re-simulates
    /// (made before a forced resume by a chanmix that did not keep the
    /// earlier configuration, or straddling one from a stop point): a
    /// limit of the recording, not damage.
    #[error("{}: {why}", path.display())]
    CannotResimulate {
        /// The recording.
        path: PathBuf,
        /// Which steps, and why.
        why: String,
    },
    /// The checkpoint does not belong to this configuration or format.
    #[error("the checkpoint at step {step} does not match this run:\n{}\n(pass --force to continue anyway; the result will not be bit-identical to the original run)", problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    ConfigMismatch {
        /// Step of the checkpoint.
        step: u64,
        /// One line per difference.
        problems: Vec<String>,
    },
    /// Re-simulation does not reproduce the recording: where (step,
    /// topic, particle, field) as data, and what in words.
    #[error("{0}")]
    Mismatch(Mismatch),
    /// A run stopped early on request (a signal, a wall-time limit),
    /// resumable: an outcome a caller branches on (exit 75), so it is an
    /// [`Error`] like every other and needs no downcast.
    #[error(transparent)]
    Stopped(#[from] Stopped),
    /// A study run stopped on request with points left, resumable (exit 75).
    #[error(transparent)]
    StudyStopped(#[from] StudyStopped),
    /// A call that breaks the API's contract (e.g. `finish` before the target).
    #[error("{0}")]
    Usage(String),
    /// The system would not start a thread (a limit on processes or
    /// memory): a condition to report, never a panic.
    #[error("cannot start {what} thread: {source}")]
    Thread {
        /// Which thread.
        what: &'static str,
        /// The error.
        source: std::io::Error,
    },
    /// I/O on a named file, with what was being done ("cannot read",
    /// "cannot rename", ...): the words a person needs to see which step
    /// failed, as [`OutputError::Io`] has them.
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

/// An error with its causes, each said once (a cause whose text is already
/// in the message, as thiserror's `{0}` puts it, is not repeated): what a
/// log or a status file needs, e.g. `writing the recording failed: I/O
/// error ...: No space left on device (os error 28)`.
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let s = c.to_string();
        if !out.contains(&s) {
            out += ": ";
            out += &s;
        }
        cause = c.source();
    }
    out
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path` while doing `what` ("cannot read", ...).
    pub fn io(what: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            what,
            path: path.into(),
            source,
        }
    }

    /// What kind of failure this is.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Config(_) | Error::OutOfRange(_) | Error::Analysis(_) => ErrorKind::BadInput,
            Error::ConfigMismatch { .. } | Error::Usage(_) => ErrorKind::BadInput,
            Error::CannotResimulate { .. } => ErrorKind::BadInput,
            Error::Read(e) => e.kind(),
            Error::Message(_) | Error::NotResumable { .. } | Error::Identity { .. } => {
                ErrorKind::Corrupt
            }
            Error::Write(_) | Error::Sim(_) | Error::Plot(_) | Error::Thread { .. } => {
                ErrorKind::Failed
            }
            Error::Output(e) => e.kind(),
            Error::Mismatch(_) => ErrorKind::Mismatch,
            Error::Stopped(_) | Error::StudyStopped(_) => ErrorKind::Stopped,
            Error::Study(e) => e.kind(),
            Error::Io { source, .. } => io_kind(source),
        }
    }

    /// Whether this is a truncated recording (which `recover` can rewrite).
    pub fn is_truncation(&self) -> bool {
        matches!(self, Error::Read(e) if e.is_truncation())
    }
}

/// A missing file is bad input; any other I/O failure is a failure.
pub(crate) fn io_kind(e: &std::io::Error) -> ErrorKind {
    match e.kind() {
        std::io::ErrorKind::NotFound => ErrorKind::BadInput,
        _ => ErrorKind::Failed,
    }
}

/// The kind of the first chanmix error in an `anyhow` chain (the CLI's
/// errors carry context around a library error); `Failed` if there is none.
/// A stop is an [`Error`] ([`Error::Stopped`], [`Error::StudyStopped`]),
/// found as such; the families are looked for too because the CLI may
/// return one of them bare.
pub fn kind_of(e: &anyhow::Error) -> ErrorKind {
    for cause in e.chain() {
        if let Some(x) = cause.downcast_ref::<Error>() {
            return x.kind();
        }
        if let Some(x) = cause.downcast_ref::<ReadError>() {
            return x.kind();
        }
        if cause.downcast_ref::<ConfigError>().is_some()
            || cause.downcast_ref::<OutOfRange>().is_some()
        {
            return ErrorKind::BadInput;
        }
        if let Some(x) = cause.downcast_ref::<OutputError>() {
            return x.kind();
        }
        if let Some(x) = cause.downcast_ref::<StudyError>() {
            return x.kind();
        }
        // A stop returned as itself (not inside `Error::Stopped`) is still
        // a stop: exit 75, never "failed".
        if cause.downcast_ref::<Stopped>().is_some()
            || cause.downcast_ref::<StudyStopped>().is_some()
        {
            return ErrorKind::Stopped;
        }
    }
    ErrorKind::Failed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_is_an_error_of_kind_stopped_with_exit_75_and_its_own_text() {
        let run = Stopped {
            step: 40,
            reason: StopReason::Requested,
            partial: PathBuf::from("a.mcap.partial"),
        };
        let text = run.to_string();
        let e = anyhow::Error::from(Error::from(run)).context("recording");
        assert_eq!(kind_of(&e), ErrorKind::Stopped);
        assert_eq!(kind_of(&e).exit_code(), EXIT_STOPPED);
        assert_eq!(e.root_cause().to_string(), text);
        let study = anyhow::Error::from(Error::from(StudyStopped { stopped: 2 }));
        assert_eq!(kind_of(&study).exit_code(), EXIT_STOPPED);
        assert_eq!(
            study.to_string(),
            "study stopped on request (2 points stopped resumably); `chanmix study run` continues it"
        );
        // Returned as itself, not inside `Error` (as `study run-point` once
        // did, which made a stopped point exit 1): still a stop.
        let bare = anyhow::Error::from(Stopped {
            step: 40,
            reason: StopReason::Requested,
            partial: PathBuf::from("a.mcap.partial"),
        });
        assert_eq!(kind_of(&bare).exit_code(), EXIT_STOPPED);
        let bare = anyhow::Error::from(StudyStopped { stopped: 1 });
        assert_eq!(kind_of(&bare).exit_code(), EXIT_STOPPED);
    }
}
