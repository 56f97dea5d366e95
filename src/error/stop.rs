//! A run stopped early on request, and why ([`crate::lifecycle`] makes
//! them): defined here, below every module, because a stop is one of the
//! library's outcomes that a caller branches on (exit code 75), and
//! [`super::kind_of`] must recognise it without importing the lifecycle.

use std::path::PathBuf;

/// Why a run stopped early.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// A signal (its number).
    Signal(i32),
    /// A wall-time limit (where it came from).
    WallTime(String),
    /// Asked for through [`crate::lifecycle::StopFlag::request`].
    Requested,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::Signal(s) => match signal_hook::low_level::signal_name(*s) {
                Some(name) => f.write_str(name),
                None => write!(f, "signal {s}"),
            },
            StopReason::WallTime(src) => write!(f, "wall-time limit ({src})"),
            StopReason::Requested => f.write_str("stop requested"),
        }
    }
}

/// A recording stopped early, resumable.
#[derive(Clone, Debug)]
pub struct Stopped {
    /// The step it stopped at (a `/stop` resume point there).
    pub step: u64,
    /// Why.
    pub reason: StopReason,
    /// The `.partial` to resume.
    pub partial: PathBuf,
}

impl Stopped {
    /// The command that continues it.
    pub fn resume_command(&self) -> String {
        format!("chanmix resume {}", self.partial.display())
    }
}

impl std::error::Error for Stopped {}

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "stopped at step {} ({}); {} is resumable: {}",
            self.step,
            self.reason,
            self.partial.display(),
            self.resume_command()
        )
    }
}
