//! A recording read as a stream of messages in order: [`MessageStream`]
//! checks the identity first and the order of every message as it comes
//! ([`Order`], the one place the order and the shape of a run are checked),
//! and the `for_each_*` passes are built on it.

use super::reader::{Event, Reader};
use super::wire::{decode, log_time, message_step, Topic};
use super::Identity;
use super::{check, identity};
use crate::error::{Error, MessageError};
use std::path::Path;

/// One message of a recording, as read.
#[derive(Clone, Debug, PartialEq)]
pub struct Recorded {
    /// Topic.
    pub topic: Topic,
    /// Step (from the payload; every wire type starts with it).
    pub step: u64,
    /// log_time [ns].
    pub log_time: u64,
    /// Payload (MessagePack; JSON for [`Topic::Foxglove`]).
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
        if T::TOPIC != self.topic {
            return Err(MessageError::new(
                self.topic.name(),
                Some(self.step),
                format!("decoded as {}", T::TOPIC),
            ));
        }
        // Every array's length against what the channel may hold, before
        // the decoder allocates it.
        check::bounded(&self.data, e.array_limit(T::TOPIC)).map_err(|d| {
            MessageError::new(
                self.topic.name(),
                Some(self.step),
                format!("{d} (no array of this channel can be longer in this recording: the most particles a state of its box may hold, or its tracer pool, times D, or its base grid's boxes); refused before decoding"),
            )
        })?;
        let m: T = self.decode()?;
        m.check(e)?;
        Ok(m)
    }

    /// Checks the content against the channel's invariants
    /// ([`check::check_message`]), whatever the channel.
    pub fn check(&self, e: &check::Expect) -> Result<(), MessageError> {
        check::check_message(self, e)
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
    /// Decodes the step (every message carries it) and checks it against
    /// the message header: sequence = step mod 2^32, log_time = step x dt
    /// in ns.
    pub fn with_step(self, dt: f64) -> Result<Recorded, MessageError> {
        let step = self
            .topic
            .step_of(&self.data)
            .ok_or_else(|| MessageError::new(self.topic.name(), None, "message without a step"))?;
        if self.sequence != step as u32 || self.log_time != log_time(step, dt) {
            return Err(MessageError::new(
                self.topic.name(),
                Some(step),
                format!(
                    "its header says sequence {} and log_time {} ns, its step {step} implies {} and {} ns",
                    self.sequence,
                    self.log_time,
                    step as u32,
                    log_time(step, dt)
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
/// ([`Topic::ALL`]'s order); and no channel skips more than its cadence.
/// A duplicated, dropped, dropped-in or reordered chunk breaks it. Checked
/// on the message headers (log_time in ns), so a pass that skips most
/// payloads still checks every message.
///
/// And the shape of a run, so that every message lies in a part that can be
/// re-simulated: a recording starts with step 0, whose last message is the
/// checkpoint there (nothing after step 0 comes before a checkpoint: such
/// steps have no state to re-simulate them from), and a `/stop` is its last
/// message (a resume drops it, so nothing may follow it).
#[derive(Clone, Debug)]
struct Order {
    last: Option<(u64, Topic)>,
    /// Whether a checkpoint was read (or the stream starts after a seek,
    /// which goes to a checkpoint's chunk).
    checkpointed: bool,
    /// Per topic: the last log_time (unknown after a seek) and the largest
    /// gap allowed [ns].
    per_topic: Vec<(Topic, Option<u64>, u64)>,
    /// The last log_time a message may have (the target step's) [ns].
    end: u64,
    /// Gaps are not checked up to this log_time (before a forced resume
    /// with other cadences) [ns].
    relaxed_until: Option<u64>,
}

impl Order {
    /// The order of a stream that starts at the start (`from_start`: every
    /// channel's previous message is at time 0) or after a seek.
    fn new(id: &Identity, from_start: bool) -> Self {
        let c = &id.expect.cadences;
        let dt = id.expect.dt;
        let gap = |steps: u64| log_time(steps, dt) + 1;
        let t0 = from_start.then_some(0);
        let mut per_topic = vec![
            (Topic::Particles, t0, gap(c.frame_every)),
            (Topic::Tracers, t0, gap(c.tracer_frame_every)),
            (Topic::Slices, t0, gap(c.slice_window)),
            (Topic::Diagnostics, t0, gap(c.slice_window)),
            (Topic::Checkpoint, t0, gap(c.checkpoint_every)),
        ];
        if let Some(f) = c.foxglove_every {
            per_topic.push((Topic::Foxglove, t0, gap(f)));
        }
        Order {
            last: None,
            checkpointed: !from_start,
            per_topic,
            end: log_time(id.target, dt) + 1,
            relaxed_until: id
                .meta
                .get(identity::FORCED_FROM_STEP)
                .and_then(|s| s.parse().ok())
                .map(|s| log_time(s, dt)),
        }
    }

    fn next(&mut self, t: Topic, log_time: u64) -> Result<(), MessageError> {
        let err = |detail: String| Err(MessageError::new(t.name(), None, detail));
        if let Some((lt, Topic::Stop)) = self.last {
            return err(format!(
                "a message after the /stop at log_time {lt} ns: a stop is a run's last message (a resume drops it), so nothing may follow it but the file's end; the messages after it were appended and cannot be verified"
            ));
        }
        if !self.checkpointed && log_time > 0 {
            return err(
                "comes before any checkpoint: a recording starts with its checkpoint at step 0, and without it the steps from 0 up to its first checkpoint have no state to re-simulate them from, so nothing can verify them"
                    .into(),
            );
        }
        if t == Topic::Checkpoint {
            self.checkpointed = true;
        }
        if let Some((lt, lk)) = self.last {
            if (log_time, t) <= (lt, lk) {
                return err(format!(
                    "out of order: log_time {log_time} ns after a {lk} message at {lt} ns (a duplicated or reordered chunk?)"
                ));
            }
        }
        if log_time > self.end {
            return err(format!(
                "out of order: log_time {log_time} ns is beyond the run's target at {} ns",
                self.end - 1
            ));
        }
        let relaxed = self.relaxed_until.is_some_and(|r| log_time <= r);
        let entry = self.per_topic.iter_mut().find(|e| e.0 == t);
        if entry.is_none() && t == Topic::Foxglove && !relaxed {
            return err(
                "a message on a channel the recording's config does not record (record.foxglove is off)"
                    .into(),
            );
        }
        if let Some(e) = entry {
            // After a forced resume with other cadences, a channel's gap
            // counts from the resume point at the earliest (a channel it
            // switched on has no message before it).
            if let (Some(prev), Some(r)) = (e.1.as_mut(), self.relaxed_until) {
                *prev = (*prev).max(r.min(log_time));
            }
            if let Some(prev) = e.1 {
                if !relaxed && log_time - prev.min(log_time) > e.2 {
                    return err(format!(
                        "out of order or missing: log_time {log_time} ns comes {} ns after the last {t} message, more than its cadence allows ({} ns; a dropped, duplicated or reordered chunk?)",
                        log_time - prev,
                        e.2 - 1
                    ));
                }
            }
            e.1 = Some(log_time);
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

    /// A stream over a reader of a recording of identity `id`, opened at
    /// the start of its data (after its identity records).
    pub fn with(mut reader: Reader, id: Identity) -> Self {
        reader.limit_chunks(id.expect.chunk_limit());
        MessageStream {
            good_until: reader.offset(),
            order: Order::new(&id, true),
            reader,
            id,
        }
    }

    /// A stream over a reader that was moved to a chunk further on
    /// ([`Reader::seek_to`]): the order is checked from there on.
    pub fn after_seek(mut reader: Reader, id: Identity) -> Self {
        reader.limit_chunks(id.expect.chunk_limit());
        MessageStream {
            good_until: reader.offset(),
            order: Order::new(&id, false),
            reader,
            id,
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
                        step: t.step_of(&data),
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

/// Streams the messages of one `topic` with a step up to `until`, in order,
/// to `f` until it returns `false`; reading ends at the first message of
/// the topic past `until` (steps never decrease within a topic). The one
/// filtered read behind every pass over one channel (the analyser's slices
/// and frames, the export's recorded frames).
pub fn for_each_on(
    path: &Path,
    topic: Topic,
    until: u64,
    mut f: impl FnMut(&Identity, Recorded) -> Result<bool, Error>,
) -> Result<(), Error> {
    for_each_raw(path, |id, raw| {
        if raw.topic != topic {
            return Ok(true);
        }
        let msg = raw.with_step(id.expect.dt)?;
        if msg.step > until {
            return Ok(false);
        }
        f(id, msg)
    })
}

/// Streams the messages of a recording, in order, to `f` until it returns
/// `false`; stops at the first damage, returning it. A full pass (`f`
/// never says stop) also checks the data section's CRC at its end.
pub fn for_each_message(
    path: &Path,
    mut f: impl FnMut(&Identity, Recorded) -> Result<bool, Error>,
) -> Result<(), Error> {
    for_each_raw(path, |id, raw| f(id, raw.with_step(id.expect.dt)?))
}
