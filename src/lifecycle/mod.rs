//! The lifecycle of a recorded run, as a library object: create it, step
//! it, stop it gracefully on a signal or a deadline, suspend it into a
//! resumable `.partial`, resume it (from any checkpoint or stop point,
//! byte-identical to the uninterrupted run) and finish it. A driver that
//! composes the simulation ([`crate::sim`]) with the recording file
//! ([`crate::record`]), beside [`crate::replay`], which re-simulates one.

pub mod recording;
mod resume;
pub mod stop;

pub use recording::{RecordOptions, Recording, ResumeOptions, RunOutcome, Stopped, Summary, Until};
pub use stop::{parse_duration, Deadline, StopFlag, StopReason};
