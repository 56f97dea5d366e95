//! Recording: wire types, the observer that turns a running simulation
//! into messages, the MCAP writer, a streaming reader, and the library API
//! of a recorded run ([`Recording`]): create or resume a `.partial`, step it,
//! stop it gracefully, finish it. The recorder observes the state and knows
//! no physics.

pub mod check;
mod framing;
pub mod identity;
pub mod observer;
pub mod output;
pub mod reader;
pub mod recording;
pub mod recover;
pub mod scan;
pub mod stop;
pub mod wire;
pub mod writer;

pub use identity::{Identity, MAX_STEPS};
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
/// and validated as recorded (a dt above t_c/10 that was forced stays
/// allowed). Its agreement with the metadata is [`Identity::check`]'s.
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

    /// Decodes the payload as `T` and checks it against its channel's
    /// invariants ([`check::Invariants`]): what every use of a message's
    /// content goes through.
    pub fn decode_checked<'a, T>(&'a self, e: &check::Expect) -> Result<T, MessageError>
    where
        T: serde::Deserialize<'a> + check::Invariants,
    {
        let m: T = self.decode()?;
        if T::TOPIC != self.topic {
            return Err(MessageError::new(
                self.topic.name(),
                Some(self.step),
                format!("decoded as {}", T::TOPIC),
            ));
        }
        m.check(e)?;
        Ok(m)
    }
}

/// A message as read, its step not yet decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    /// Topic.
    pub topic: Topic,
    /// MCAP sequence (the step mod 2^32).
    pub sequence: u32,
    /// log_time [ns].
    pub log_time: u64,
    /// MessagePack payload.
    pub data: Vec<u8>,
}

impl RawMessage {
    /// Decodes the step (every wire type starts with it) and checks it
    /// against the message header: sequence = step mod 2^32, log_time =
    /// step x dt in ns.
    pub fn with_step(self, dt: f64) -> Result<Recorded, MessageError> {
        let step = message_step(&self.data)
            .ok_or_else(|| MessageError::new(self.topic.name(), None, "message without a step"))?;
        if self.sequence != step as u32 || self.log_time != observer::log_time(step, dt) {
            return Err(MessageError::new(
                self.topic.name(),
                Some(step),
                format!(
                    "its header says sequence {} and log_time {} ns, its step {step} implies {} and {} ns",
                    self.sequence,
                    self.log_time,
                    step as u32,
                    observer::log_time(step, dt)
                ),
            ));
        }
        Ok(Recorded {
            topic: self.topic,
            step,
            log_time: self.log_time,
            data: self.data,
        })
    }
}

/// The order messages are written in: by time, and within a step by topic
/// ([`Topic::ALL`]'s order). A duplicated, dropped-in or reordered chunk
/// breaks it.
#[derive(Clone, Debug, Default)]
struct Order {
    last: Option<(u64, Topic)>,
}

impl Order {
    fn next(&mut self, t: Topic, log_time: u64) -> Result<(), MessageError> {
        if let Some((lt, lk)) = self.last {
            if (log_time, t) <= (lt, lk) {
                return Err(MessageError::new(
                    t.name(),
                    None,
                    format!(
                        "out of order: log_time {log_time} ns after a {lk} message at {lt} ns (a duplicated or reordered chunk?)"
                    ),
                ));
            }
        }
        self.last = Some((log_time, t));
        Ok(())
    }
}

/// The messages of a recording in order, streaming (one chunk in memory),
/// with its identity checked first and the order of the messages checked as
/// they come. Damage ends the stream with its error.
pub struct MessageStream {
    reader: Reader,
    id: Identity,
    order: Order,
    good_until: u64,
}

impl MessageStream {
    /// Opens a recording after its identity records (checked).
    pub fn open(path: &Path) -> Result<Self, Error> {
        let (reader, id) = Identity::open(path)?;
        Ok(MessageStream::with(reader, id))
    }

    /// A stream over an open reader of a recording of identity `id`.
    pub fn with(reader: Reader, id: Identity) -> Self {
        MessageStream {
            good_until: reader.offset(),
            reader,
            id,
            order: Order::default(),
        }
    }

    /// The recording's identity.
    pub fn identity(&self) -> &Identity {
        &self.id
    }

    /// The next message without decoding its step (cheap for a pass that
    /// skips most messages), `None` at the end of the data section. A
    /// checkpoint's config hash is checked here.
    pub fn next_raw(&mut self) -> Result<Option<RawMessage>, Error> {
        loop {
            match self.reader.next_event()? {
                Some(Event::Message {
                    topic,
                    sequence,
                    log_time,
                    data,
                }) => {
                    let t = Topic::from_name(&topic).ok_or_else(|| {
                        MessageError::new(topic.clone(), message_step(&data), "not a chanmix topic")
                    })?;
                    self.order.next(t, log_time).map_err(|e| MessageError {
                        step: message_step(&data),
                        ..e
                    })?;
                    if t == Topic::Checkpoint {
                        self.check_hash(&data)?;
                    }
                    return Ok(Some(RawMessage {
                        topic: t,
                        sequence,
                        log_time,
                        data,
                    }));
                }
                Some(Event::ChunkEnd { end }) => self.good_until = end,
                Some(Event::DataEnd) | None => return Ok(None),
                Some(_) => {}
            }
        }
    }

    /// Offset just past the last chunk read whole.
    pub fn good_until(&self) -> u64 {
        self.good_until
    }

    fn check_hash(&self, data: &[u8]) -> Result<(), MessageError> {
        #[derive(serde::Deserialize)]
        struct Head {
            step: u64,
            config_hash: String,
        }
        let h: Head =
            decode(data).map_err(|e| MessageError::new("/checkpoint", message_step(data), e))?;
        if self.id.checkpoint_hash_ok(h.step, &h.config_hash) {
            return Ok(());
        }
        Err(MessageError::new(
            "/checkpoint",
            Some(h.step),
            format!(
                "config_hash {} differs from the recording's {}",
                h.config_hash, self.id.expect.config_hash
            ),
        ))
    }

    /// The next message with its step, `None` at the end of the data section.
    pub fn next_message(&mut self) -> Result<Option<Recorded>, Error> {
        match self.next_raw()? {
            Some(m) => Ok(Some(m.with_step(self.id.expect.dt)?)),
            None => Ok(None),
        }
    }

    /// The reader underneath (offsets, chunk positions).
    pub fn reader(&self) -> &Reader {
        &self.reader
    }

    /// The reader underneath, for what follows the data section.
    pub fn reader_mut(&mut self) -> &mut Reader {
        &mut self.reader
    }
}

/// Streams the messages of a recording, step not decoded, in order, to `f`
/// (with the recording's identity) until it returns `false`; stops at the
/// first damage, returning it.
pub fn for_each_raw(
    path: &Path,
    mut f: impl FnMut(&Identity, RawMessage) -> Result<bool, Error>,
) -> Result<(), Error> {
    let mut s = MessageStream::open(path)?;
    while let Some(m) = s.next_raw()? {
        if !f(&s.id, m)? {
            break;
        }
    }
    Ok(())
}

/// Streams the messages of a recording, in order, to `f` until it returns
/// `false`; stops at the first damage, returning it. A full pass (`f`
/// never says stop) also checks the data section's CRC at its end.
pub fn for_each_message(
    path: &Path,
    mut f: impl FnMut(&Identity, Recorded) -> Result<bool, Error>,
) -> Result<(), Error> {
    let mut s = MessageStream::open(path)?;
    while let Some(m) = s.next_message()? {
        if !f(&s.id, m)? {
            break;
        }
    }
    Ok(())
}
