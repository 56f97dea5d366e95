//! One streaming pass over a recording that finds everything a command
//! needs before it acts: the identity records, messages per channel, the
//! checkpoints and where each lies, a stop point, and where (and why) the
//! readable part ends. Resume, recover and info read the file once for it;
//! a checkpoint is then read by seeking to its chunk.

use super::check::Expect;
use super::identity::Identity;
use super::reader::Reader;
use super::wire::{CheckpointMsg, DiagnosticsMsg, StopMsg, Topic};
use super::{MessageStream, RawMessage, Recorded};
use crate::error::{Error, MessageError};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Where a run stopped early on request (a `/stop` message).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StopPoint {
    /// The step it stopped at.
    pub step: u64,
    /// Why (e.g. `SIGTERM`).
    pub reason: String,
    /// Offset of its chunk.
    #[serde(skip)]
    chunk: u64,
}

/// What a scan of a recording found.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Scan {
    /// The `chanmix.run` metadata.
    pub meta: BTreeMap<String, String>,
    /// The configuration TOML (attachment `config.toml`).
    pub config_toml: String,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Bytes of payload per topic.
    pub bytes: BTreeMap<String, u64>,
    /// Steps of the checkpoints, in order.
    pub checkpoints: Vec<u64>,
    /// First and last step seen in any message.
    pub first_step: Option<u64>,
    /// Last step seen.
    pub last_step: Option<u64>,
    /// Whether the file is a complete recording: every CRC matches (chunks,
    /// data section, summary), the summary and footer are whole, every
    /// message is in order (from the checkpoint at step 0, nothing after a
    /// stop) and keeps its channel's invariants (a checkpoint's and a
    /// stop's state its hash), the run was not stopped early, and its
    /// checkpoints reach the target step of its metadata.
    pub complete: bool,
    /// What keeps it from being complete (empty if it is).
    pub missing: Vec<String>,
    /// Where the run stopped early on request, if it did (a resumable `.partial`).
    pub stopped: Option<StopPoint>,
    /// Offset just past the last complete chunk.
    pub good_until: u64,
    /// File length.
    pub len: u64,
    /// Why the scan stopped early, if it did.
    pub error: Option<String>,
    /// Whether that error was a truncation.
    pub truncated: bool,
    /// The last `/diagnostics` message, decoded.
    pub last_diagnostics: Option<DiagnosticsMsg>,
    /// The file.
    #[serde(skip)]
    path: PathBuf,
    /// Offset of the chunk holding each checkpoint (parallel to `checkpoints`).
    #[serde(skip)]
    checkpoint_chunks: Vec<u64>,
    /// The channels, for readers that seek.
    #[serde(skip)]
    channels: HashMap<u16, String>,
    /// The checked identity (kept, so that later reads need not check it again).
    #[serde(skip)]
    identity: Option<Identity>,
}

/// Scans a whole recording (streaming). Its identity records must agree
/// (else an error); damage after them is reported in `Scan::error`, and what
/// keeps the file from being complete in `Scan::missing`.
pub fn scan(path: &Path) -> Result<Scan, Error> {
    let (r, id) = Identity::open(path)?;
    let mut s = Scan {
        meta: id.meta.clone(),
        config_toml: id.config_toml.clone(),
        len: r.len(),
        path: path.to_path_buf(),
        good_until: r.offset(),
        ..Default::default()
    };
    let target = id.target;
    s.identity = Some(id.clone());
    let mut st = MessageStream::with(r, id);
    let mut data_end = false;
    loop {
        let next = st.next_raw().and_then(|m| match m {
            Some(raw) => {
                s.count(&raw);
                let chunk = st.reader().chunk_offset();
                let m = raw.with_step(st.identity().expect.dt)?;
                s.message(m, chunk, &st.identity().expect)?;
                Ok(true)
            }
            None => Ok(false),
        });
        s.good_until = st.good_until();
        match next {
            Ok(true) => {}
            Ok(false) => {
                data_end = true;
                break;
            }
            Err(e) => {
                s.truncated = e.is_truncation();
                s.error = Some(e.to_string());
                break;
            }
        }
    }
    if data_end {
        if let Err(e) = st.reader_mut().check_summary() {
            s.truncated = e.is_truncation();
            s.error = Some(format!(
                "the data section is whole (its CRC matches), but the summary and footer after byte {} are not: {e}; run `chanmix recover {} -o <out.mcap>` to rewrite the file",
                s.good_until,
                path.display()
            ));
        }
    }
    s.channels = st.reader().channels().clone();
    s.missing = s.what_is_missing(target);
    s.complete = s.missing.is_empty();
    Ok(s)
}

impl Scan {
    fn count(&mut self, m: &RawMessage) {
        *self.counts.entry(m.topic.name().to_string()).or_default() += 1;
        *self.bytes.entry(m.topic.name().to_string()).or_default() += m.data.len() as u64;
    }

    fn message(&mut self, m: Recorded, chunk: u64, e: &Expect) -> Result<(), Error> {
        let st = m.step;
        self.first_step = Some(self.first_step.map_or(st, |f| f.min(st)));
        self.last_step = Some(self.last_step.map_or(st, |l| l.max(st)));
        match m.topic {
            Topic::Diagnostics => self.last_diagnostics = Some(m.decode_checked(e)?),
            Topic::Stop => {
                let h: StopMsg = m.decode_checked(e)?;
                self.stopped = Some(StopPoint {
                    step: h.step,
                    reason: h.reason,
                    chunk,
                });
            }
            _ => {}
        }
        // Every message's content, so that "complete" covers it (the
        // diagnostics and the stop were checked as they were decoded).
        if !matches!(m.topic, Topic::Diagnostics | Topic::Stop) {
            m.check(e)?;
        }
        if m.topic == Topic::Checkpoint {
            self.checkpoints.push(st);
            self.checkpoint_chunks.push(chunk);
        }
        Ok(())
    }

    /// What keeps the file from being a complete recording ([`incomplete`]).
    fn what_is_missing(&self, target: u64) -> Vec<String> {
        let damage = self
            .error
            .as_ref()
            .map(|e| format!("readable only up to byte {} ({e})", self.good_until));
        let stop = self
            .stopped
            .as_ref()
            .map(|sp| (sp.step, Some(sp.reason.as_str())));
        incomplete(damage, stop, self.checkpoints.last().copied(), target)
    }

    /// The recording.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The run's target step from the metadata.
    pub fn target_steps(&self) -> Option<u64> {
        self.meta.get("target_steps").and_then(|t| t.parse().ok())
    }

    /// The recording's checked identity (of a Scan made by [`scan`]).
    pub fn identity(&self) -> Result<&Identity, Error> {
        self.identity
            .as_ref()
            .ok_or_else(|| Error::Usage("a Scan made without scan() has no identity".into()))
    }

    /// The step a resume continues from by default: the stop point if the
    /// run was stopped after its last checkpoint, else the last checkpoint.
    pub fn last_resume_point(&self) -> Option<u64> {
        let ck = self.checkpoints.last().copied();
        match (&self.stopped, ck) {
            (Some(sp), Some(c)) if sp.step > c => Some(sp.step),
            (Some(sp), None) => Some(sp.step),
            (_, c) => c,
        }
    }

    /// Reads the checkpoint at `step` by seeking to its chunk.
    pub fn read_checkpoint(&self, step: u64) -> Result<CheckpointMsg, Error> {
        let k = self
            .checkpoints
            .iter()
            .position(|&s| s == step)
            .ok_or_else(|| Error::NotResumable {
                path: self.path.clone(),
                why: format!("no checkpoint at step {step}"),
            })?;
        let m = self.find_at(self.checkpoint_chunks[k], Topic::Checkpoint, step)?;
        Ok(m.decode_checked(&self.identity()?.expect)?)
    }

    /// Reads the `/stop` message, if the run was stopped.
    pub fn read_stop(&self) -> Result<Option<StopMsg>, Error> {
        let Some(sp) = &self.stopped else {
            return Ok(None);
        };
        let m = self.find_at(sp.chunk, Topic::Stop, sp.step)?;
        Ok(Some(m.decode_checked(&self.identity()?.expect)?))
    }

    /// The message of `topic` at `step` in the chunk at `chunk`.
    fn find_at(&self, chunk: u64, topic: Topic, step: u64) -> Result<Recorded, Error> {
        let mut r = Reader::open(&self.path)?;
        r.seek_to(chunk, &self.channels)?;
        let mut s = MessageStream::after_seek(r, self.identity()?.clone());
        while let Some(m) = s.next_message()? {
            if m.topic == topic && m.step == step {
                return Ok(m);
            }
            if s.reader().chunk_offset() != chunk {
                break;
            }
        }
        Err(MessageError::new(
            topic.name(),
            Some(step),
            format!("not found in the chunk at byte {chunk} where the scan saw it"),
        )
        .into())
    }
}

/// The one rule of what makes a recording complete (the README's "complete"):
/// read whole with an intact summary (`damage` is `None`), not stopped early
/// (`stop` is `None`), and checkpointed at its target step. Returns what is
/// missing, in words, empty if complete. Every reader that says whether a
/// recording is complete (`info` and the scan behind `study status` and
/// `run-point`, `replay --verify`, `analyze`) asks this function, so that
/// they give one answer in one wording: a file without any checkpoint is
/// never complete, whatever its target.
pub fn incomplete(
    damage: Option<String>,
    stop: Option<(u64, Option<&str>)>,
    last_checkpoint: Option<u64>,
    target: u64,
) -> Vec<String> {
    let mut missing = Vec::new();
    missing.extend(damage);
    if let Some((step, reason)) = stop {
        missing.push(format!(
            "stopped early at step {step}{}; `chanmix resume` continues it",
            reason.map(|r| format!(" ({r})")).unwrap_or_default()
        ));
    }
    match last_checkpoint {
        Some(c) if c == target => {}
        Some(c) => missing.push(format!(
            "the checkpoints reach step {c}, the target is step {target}"
        )),
        None => missing.push(format!("no checkpoint (the target is step {target})")),
    }
    missing
}

#[cfg(test)]
mod tests {
    use super::incomplete;

    #[test]
    fn complete_needs_an_intact_file_no_stop_and_a_checkpoint_at_the_target() {
        assert!(incomplete(None, None, Some(100), 100).is_empty());
        // No checkpoint is never complete, whatever the target (one reader
        // once took a missing checkpoint for step 0).
        let m = incomplete(None, None, None, 0);
        assert_eq!(m, ["no checkpoint (the target is step 0)"]);
        let m = incomplete(None, None, Some(40), 100);
        assert_eq!(m, ["the checkpoints reach step 40, the target is step 100"]);
        let m = incomplete(
            Some("the summary or footer is damaged (x)".into()),
            Some((40, Some("SIGTERM"))),
            Some(40),
            100,
        );
        assert_eq!(m.len(), 3, "{m:?}");
        assert_eq!(
            m[1],
            "stopped early at step 40 (SIGTERM); `chanmix resume` continues it"
        );
        let m = incomplete(None, Some((40, None)), Some(40), 40);
        assert_eq!(
            m,
            ["stopped early at step 40; `chanmix resume` continues it"]
        );
    }
}
