//! The lifecycle of a recorded run, as a library object: create it, step
//! it, stop it gracefully on a signal or a deadline, suspend it into a
//! resumable `.partial`, resume it (from any checkpoint or stop point,
//! byte-identical to the uninterrupted run) and finish it. A driver that
//! composes the simulation ([`crate::sim`]) with the recording file
//! ([`crate::record`]), beside [`crate::replay`], which re-simulates one.

pub mod options;
pub mod recording;
mod resume;
pub mod stop;

pub use options::{RecordOptions, ResumeOptions, Until};
pub use recording::{Recording, RunOutcome, Stopped, Summary};
pub use stop::{parse_duration, Deadline, StopFlag, StopReason};
