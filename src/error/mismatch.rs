//! Where a re-simulation first differs from its recording: the data a
//! caller branches on (step, topic, particle, field) beside the words for
//! a person. Defined here, below every module, so that the replay that
//! finds a mismatch and every caller that reports one import it downward.

use std::fmt;

/// The first difference between a recording and its re-simulation. The
/// step, topic, particle and field are data, so that a caller (a test, a
/// bisecting tool) can act on them without parsing `what`, which stays the
/// human message, as it always read.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Mismatch {
    /// Step of the first difference.
    pub step: u64,
    /// Topic of the differing message (`/particles`, `/checkpoint`,
    /// `/stop`, ...); `None` when no message is at fault (the
    /// re-simulation itself failed).
    pub topic: Option<&'static str>,
    /// Id of the particle whose row differs, when the difference is in one.
    pub particle: Option<u64>,
    /// The differing field (`pos[1]`, `state_hash`, `log_time`, ...), when
    /// one field is at fault rather than the message as a whole.
    pub field: Option<String>,
    /// What differs, in words (topic, particle and field included).
    pub what: String,
}

impl Mismatch {
    /// A mismatch at `step` of no one message (`topic`, `particle` and
    /// `field` to be filled in where they are known).
    pub fn new(step: u64, what: impl Into<String>) -> Self {
        Mismatch {
            step,
            topic: None,
            particle: None,
            field: None,
            what: what.into(),
        }
    }

    /// The same mismatch, in a message of `topic`.
    pub fn in_topic(mut self, topic: &'static str) -> Self {
        self.topic = Some(topic);
        self
    }

    /// The same mismatch, in `field`.
    pub fn in_field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "MISMATCH at step {}: {}", self.step, self.what)
    }
}
