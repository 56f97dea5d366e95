//! What a recorded run is asked to do: the options of a new recording and
//! of a resume. Plain data, below both the run ([`super::recording`]) and
//! the resume plan ([`super::resume`]), which read them.

use super::stop::{Deadline, StopFlag};
use std::path::PathBuf;

/// Options of a new or resumed recording.
#[derive(Clone, Debug, Default)]
pub struct RecordOptions {
    /// Replace an existing output (and partial).
    pub overwrite: bool,
    /// Stop gracefully when this flag is set.
    pub stop: Option<StopFlag>,
    /// Stop gracefully when this deadline passes.
    pub deadline: Option<Deadline>,
    /// Run although the estimated memory exceeds what this machine has.
    pub force: bool,
}

/// Where a resumed run ends.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Until {
    /// The recording's target (`target_steps` in its metadata).
    #[default]
    Target,
    /// This step.
    Step(u64),
    /// This many simulated seconds beyond the recording's target.
    Extend(f64),
}

/// Options of a resume.
#[derive(Clone, Debug, Default)]
pub struct ResumeOptions {
    /// Continue from this checkpoint (or stop) step; default the last one.
    pub from_step: Option<u64>,
    /// Where to end.
    pub until: Until,
    /// Output; default the input without `.partial` (or the input itself).
    pub output: Option<PathBuf>,
    /// `key=value` configuration overrides (a changed config is refused unless `force`).
    pub overrides: Vec<String>,
    /// Continue although the checkpoint's format or config differs.
    pub force: bool,
    /// Output and stop options.
    pub record: RecordOptions,
}
