//! Errors of a study ([`crate::study`]) and the stop of a study run: defined
//! here, below every module, so that the study and what reports on it
//! import the types downward.

use super::{ConfigError, ErrorKind, OutOfRange, OutputError};
use std::path::PathBuf;

/// What can be wrong with a study file or a workspace.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The study file is not valid TOML or has an unknown key.
    #[error("study file: {0}")]
    Parse(String),
    /// An error inside a named study file.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The study file.
        path: PathBuf,
        /// The error.
        source: Box<StudyError>,
    },
    /// An error of one point (its axis values named).
    #[error("point {point}: {source}")]
    InPoint {
        /// The point's axis values.
        point: String,
        /// The error.
        source: Box<StudyError>,
    },
    /// A value out of range.
    #[error(transparent)]
    Range(#[from] OutOfRange),
    /// A point's configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The directory is not a chanmix study workspace.
    #[error("{}: not a study workspace ({why}); make one with `chanmix study init STUDY.toml -w DIR`", path.display())]
    NotAWorkspace {
        /// The directory.
        path: PathBuf,
        /// What is missing.
        why: String,
    },
    /// An output directory that a command will not write into (it holds
    /// files the command did not make).
    #[error("{}: refused: {why}", path.display())]
    RefusedOutput {
        /// The directory.
        path: std::path::PathBuf,
        /// Why, and what to do.
        why: String,
    },
    /// The directory is not a point of a workspace.
    #[error("{}: not a point of a study workspace ({why})", path.display())]
    NotAPoint {
        /// The directory.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// The workspace was made from another study file.
    #[error("{}: the workspace was made from a different study (pass --force to change it; the products of changed points are then moved aside, never overwritten):\n{}", dir.display(), differences.iter().map(|d| format!("  {d}")).collect::<Vec<_>>().join("\n"))]
    OtherStudy {
        /// The workspace.
        dir: PathBuf,
        /// One line per difference.
        differences: Vec<String>,
    },
    /// A point's files disagree with each other or with the study.
    #[error("{}: refused: the point is not what its files say:\n{}\nrepair: restore the file, or run `chanmix study init STUDY.toml -w {} --force` with the study file, which rewrites the point's config.toml from the study (its products are moved into superseded-N/, never deleted)", dir.display(), problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"), root.display())]
    Inconsistent {
        /// The point's directory.
        dir: PathBuf,
        /// The workspace.
        root: PathBuf,
        /// One line per disagreement.
        problems: Vec<String>,
    },
    /// A point file is a symbolic link: never written through.
    #[error("{}: is a symbolic link; refused (a point's files must be regular files in its directory, so that nothing is written outside the workspace through a link; replace the link by the file)", path.display())]
    Link {
        /// The link.
        path: PathBuf,
    },
    /// Points that another process is running (their lock is held).
    #[error("{what}:\n{}", points.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    Busy {
        /// What could not be done, and what to do.
        what: String,
        /// The busy points.
        points: Vec<String>,
    },
    /// A workspace file could not be written by the output protocol.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// I/O on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

impl StudyError {
    /// What kind of failure this is (for the exit code).
    pub fn kind(&self) -> ErrorKind {
        match self {
            StudyError::InFile { source, .. } | StudyError::InPoint { source, .. } => source.kind(),
            StudyError::Io { source, .. } => crate::error::io_kind(source),
            StudyError::Busy { .. } => ErrorKind::Busy,
            StudyError::Output(e) => e.kind(),
            _ => ErrorKind::BadInput,
        }
    }

    /// The error placed in study file `path`.
    pub fn in_file(self, path: &std::path::Path) -> StudyError {
        StudyError::InFile {
            path: path.to_path_buf(),
            source: Box::new(self),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> StudyError {
        StudyError::Io {
            path: path.into(),
            source,
        }
    }
}

/// A study run stopped on request with points left (exit 75, resumable:
/// `chanmix study run` continues it).
#[derive(Debug, thiserror::Error)]
#[error("study stopped on request ({stopped} points stopped resumably); `chanmix study run` continues it")]
pub struct StudyStopped {
    /// Points stopped resumably.
    pub stopped: usize,
}

/// A state point's JSON that is not one (`signac_statepoint.json` of a
/// point, read by [`crate::study::StatePoint::from_json`]).
#[derive(Debug, thiserror::Error)]
pub enum StatePointError {
    /// Not JSON.
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// A number that fits neither an integer nor a float.
    #[error("a number out of range")]
    NumberOutOfRange,
    /// A null, which no state-point value is.
    #[error("null is not a state-point value")]
    Null,
    /// JSON that is not an object.
    #[error("a state point is a JSON object")]
    NotAnObject,
}

/// Why the report cannot use a complete point's `analysis.json`: said in
/// the point's row, so the reader knows what to re-run.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisFileError {
    /// The file cannot be read.
    #[error("{0}")]
    Read(std::io::Error),
    /// The file is not an analysis this chanmix reads.
    #[error("{0} (written by another chanmix? re-run `chanmix study run-point` on it)")]
    Parse(serde_json::Error),
}
