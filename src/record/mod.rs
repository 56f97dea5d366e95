//! The recording file: its wire types, the observer that turns a running
//! simulation into messages, the MCAP writer, a streaming reader, the
//! checks of every message, the scan and the recovery of a damaged file.
//! The recorder observes the state and knows no physics; the lifecycle of a
//! recorded run (create, stop, resume, finish) is [`crate::lifecycle`].

pub mod check;
pub mod foxglove;
mod framing;
pub mod identity;
pub mod observer;
pub mod reader;
pub mod recover;
pub mod scan;
mod stream;
pub mod wire;
pub mod writer;

pub use identity::{open_recording, recording_config, run_meta, Head};
pub use identity::{Identity, MAX_STEPS};
pub use scan::{scan, Scan, StopPoint};
pub use stream::{
    for_each_message, for_each_on, for_each_raw, MessageStream, RawMessage, Recorded,
};
pub use wire::message_step;
