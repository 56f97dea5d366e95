//! Recording: wire types, the observer that turns a running simulation
//! into messages, the MCAP writer, a streaming reader, and the library API
//! of a recorded run ([`Recording`]): create or resume a `.partial`, step it,
//! stop it gracefully, finish it. The recorder observes the state and knows
//! no physics.

pub mod observer;
pub mod output;
pub mod reader;
pub mod recording;
pub mod recover;
pub mod scan;
pub mod stop;
pub mod wire;
pub mod writer;

pub use recording::{RecordOptions, Recording, ResumeOptions, RunOutcome, Stopped, Summary, Until};
pub use scan::{open_recording, scan, Scan, StopPoint};
pub use stop::{parse_duration, Deadline, StopFlag, StopReason};

use crate::config::{ConfigError, RunConfig};
use crate::error::{Error, MessageError};
use reader::{Event, Reader};
use std::collections::BTreeMap;
use std::path::Path;
use wire::{decode, Topic, FORMAT_VERSION};
use writer::RunMeta;

/// The metadata of a new recording. Cadences given in time or transits
/// add `cadence_steps`, the step counts they were resolved to (a recording
/// whose cadences are all in steps has no such key, as before it existed).
pub fn run_meta(cfg: &RunConfig, target_steps: u64) -> Result<RunMeta, ConfigError> {
    let mut f = BTreeMap::new();
    f.insert("tool".into(), "chanmix".into());
    f.insert("tool_version".into(), env!("CARGO_PKG_VERSION").into());
    f.insert("format_version".into(), FORMAT_VERSION.to_string());
    f.insert(
        "state_version".into(),
        crate::sim::state::STATE_FORMAT_VERSION.to_string(),
    );
    f.insert("seed".into(), cfg.seed.to_string());
    f.insert("dim".into(), cfg.dim().to_string());
    f.insert("dt".into(), format!("{:e}", cfg.numerics.dt));
    f.insert("config_hash".into(), cfg.hash_hex());
    f.insert("target_steps".into(), target_steps.to_string());
    f.insert(
        "derived".into(),
        serde_json::to_string(&cfg.derived()).expect("derived parameters serialise"),
    );
    if !cfg.record.all_in_steps() {
        f.insert(
            "cadence_steps".into(),
            serde_json::to_string(&cfg.cadences()?).expect("cadences serialise"),
        );
    }
    Ok(RunMeta { fields: f })
}

/// Step of a message from its payload (every wire type starts with `step`).
pub fn message_step(data: &[u8]) -> Option<u64> {
    #[derive(serde::Deserialize)]
    struct S {
        step: u64,
    }
    decode::<S>(data).ok().map(|s| s.step)
}

/// The configuration of a recording (its `config.toml` attachment), parsed
/// and validated as recorded (a dt above t_c/10 that was forced stays allowed).
pub fn recording_config(toml: &str) -> Result<RunConfig, ConfigError> {
    let cfg = RunConfig::from_toml_with(toml, &[])?;
    cfg.validate(true)?;
    Ok(cfg)
}

/// One message of a recording, as read.
#[derive(Clone, Debug, PartialEq)]
pub struct Recorded {
    /// Topic.
    pub topic: Topic,
    /// Step (from the payload; every wire type starts with it).
    pub step: u64,
    /// log_time [ns].
    pub log_time: u64,
    /// MessagePack payload.
    pub data: Vec<u8>,
}

impl Recorded {
    /// Decodes the payload as `T`, naming the topic and step on failure.
    pub fn decode<'a, T: serde::Deserialize<'a>>(&'a self) -> Result<T, MessageError> {
        decode(&self.data).map_err(|e| MessageError::new(self.topic.name(), Some(self.step), e))
    }
}

/// A message as read, its step not yet decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    /// Topic.
    pub topic: Topic,
    /// log_time [ns].
    pub log_time: u64,
    /// MessagePack payload.
    pub data: Vec<u8>,
}

impl RawMessage {
    /// Decodes the step (every wire type starts with it).
    pub fn with_step(self) -> Result<Recorded, MessageError> {
        let step = message_step(&self.data)
            .ok_or_else(|| MessageError::new(self.topic.name(), None, "message without a step"))?;
        Ok(Recorded {
            topic: self.topic,
            step,
            log_time: self.log_time,
            data: self.data,
        })
    }
}

/// The messages of a recording in order, streaming (one chunk in memory).
/// Damage ends the stream with its [`ReadError`](reader::ReadError).
pub struct MessageStream {
    reader: Reader,
}

impl MessageStream {
    /// Opens a recording after its identity records.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let (reader, _, _) = open_recording(path)?;
        Ok(MessageStream { reader })
    }

    /// A stream over an open reader.
    pub fn new(reader: Reader) -> Self {
        MessageStream { reader }
    }

    /// The next message without decoding its step (cheap for a pass that
    /// skips most messages), `None` at the end of the data section.
    pub fn next_raw(&mut self) -> Result<Option<RawMessage>, Error> {
        loop {
            match self.reader.next_event()? {
                Some(Event::Message {
                    topic,
                    log_time,
                    data,
                    ..
                }) => {
                    let t = Topic::from_name(&topic).ok_or_else(|| {
                        MessageError::new(topic.clone(), message_step(&data), "not a chanmix topic")
                    })?;
                    return Ok(Some(RawMessage {
                        topic: t,
                        log_time,
                        data,
                    }));
                }
                Some(Event::DataEnd) | None => return Ok(None),
                Some(_) => {}
            }
        }
    }

    /// The next message with its step, `None` at the end of the data section.
    pub fn next_message(&mut self) -> Result<Option<Recorded>, Error> {
        match self.next_raw()? {
            Some(m) => Ok(Some(m.with_step()?)),
            None => Ok(None),
        }
    }

    /// The reader underneath (offsets, chunk positions).
    pub fn reader(&self) -> &Reader {
        &self.reader
    }
}

/// Streams the messages of a recording, step not decoded, in order, to `f`
/// until it returns `false`; stops at the first damage, returning it.
pub fn for_each_raw(
    path: &Path,
    mut f: impl FnMut(RawMessage) -> Result<bool, Error>,
) -> Result<(), Error> {
    let mut s = MessageStream::open(path)?;
    while let Some(m) = s.next_raw()? {
        if !f(m)? {
            break;
        }
    }
    Ok(())
}

/// Streams the messages of a recording, in order, to `f` until it returns
/// `false`; stops at the first damage, returning it.
pub fn for_each_message(
    path: &Path,
    mut f: impl FnMut(Recorded) -> Result<bool, Error>,
) -> Result<(), Error> {
    let mut s = MessageStream::open(path)?;
    while let Some(m) = s.next_message()? {
        if !f(m)? {
            break;
        }
    }
    Ok(())
}
