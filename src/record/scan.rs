//! One streaming pass over a recording that finds everything a command
//! needs before it acts: the identity records, messages per channel, the
//! checkpoints and where each lies, a stop point, and where (and why) the
//! readable part ends. Resume, recover and info read the file once for it;
//! a checkpoint is then read by seeking to its chunk.

use super::reader::{Event, ReadError, Reader, MAGIC};
use super::wire::{decode, CheckpointMsg, DiagnosticsMsg, StopMsg, Topic};
use super::{message_step, MessageStream, Recorded};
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
    /// Whether the file is a finished recording: the data section ended
    /// cleanly (summary and footer follow) and the run was not stopped early.
    pub complete: bool,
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
}

/// Opens a recording and reads its metadata and config (the first records).
pub fn open_recording(
    path: &Path,
) -> Result<(Reader, BTreeMap<String, String>, String), ReadError> {
    let mut r = Reader::open(path)?;
    let mut meta = None;
    let mut config = None;
    while meta.is_none() || config.is_none() {
        match r.next_event()? {
            Some(Event::Metadata { name, fields }) if name == "chanmix.run" => meta = Some(fields),
            Some(Event::Attachment { name, data, .. }) if name == "config.toml" => {
                config = Some(String::from_utf8_lossy(&data).into_owned())
            }
            Some(Event::Message { .. }) | Some(Event::DataEnd) | None => break,
            _ => {}
        }
    }
    match (meta, config) {
        (Some(m), Some(c)) => Ok((r, m, c)),
        _ => Err(ReadError::Foreign {
            path: path.to_path_buf(),
            why: "no chanmix.run metadata or config.toml attachment before the first message"
                .into(),
        }),
    }
}

/// Scans a whole recording (streaming), never failing on damage after the
/// identity records: damage is reported in `Scan::error`.
pub fn scan(path: &Path) -> Result<Scan, ReadError> {
    let (mut r, meta, config_toml) = open_recording(path)?;
    let mut s = Scan {
        meta,
        config_toml,
        len: r.len(),
        path: path.to_path_buf(),
        ..Default::default()
    };
    s.good_until = r.offset();
    loop {
        match r.next_event() {
            Ok(Some(Event::Message { topic: t, data, .. })) => s.message(&t, &data, &r),
            Ok(Some(Event::ChunkEnd { end })) => s.good_until = end,
            Ok(Some(Event::DataEnd)) => {
                // Complete only with the summary and footer: the file must
                // end with the closing magic.
                if ends_with_magic(path) {
                    s.complete = s.stopped.is_none();
                } else {
                    s.good_until = r.offset();
                    s.truncated = true;
                    s.error = Some(format!(
                        "{p}: the data section is complete, but the summary and footer after byte {o} are cut off; run `chanmix recover {p} -o <out.mcap>` to rewrite it as a valid file",
                        p = path.display(),
                        o = r.offset()
                    ));
                }
                break;
            }
            Ok(Some(_)) => {}
            Ok(None) => break,
            Err(e) => {
                s.truncated = e.is_truncation();
                s.error = Some(e.to_string());
                break;
            }
        }
    }
    s.channels = r.channels().clone();
    Ok(s)
}

impl Scan {
    fn message(&mut self, t: &str, data: &[u8], r: &Reader) {
        *self.counts.entry(t.to_string()).or_default() += 1;
        *self.bytes.entry(t.to_string()).or_default() += data.len() as u64;
        let Some(st) = message_step(data) else {
            return;
        };
        self.first_step = Some(self.first_step.map_or(st, |f| f.min(st)));
        self.last_step = Some(self.last_step.map_or(st, |l| l.max(st)));
        match Topic::from_name(t) {
            Some(Topic::Checkpoint) => {
                self.checkpoints.push(st);
                self.checkpoint_chunks.push(r.chunk_offset());
            }
            Some(Topic::Diagnostics) => self.last_diagnostics = decode(data).ok(),
            Some(Topic::Stop) => {
                #[derive(serde::Deserialize)]
                struct Head {
                    step: u64,
                    reason: String,
                }
                if let Ok(h) = decode::<Head>(data) {
                    self.stopped = Some(StopPoint {
                        step: h.step,
                        reason: h.reason,
                        chunk: r.chunk_offset(),
                    });
                }
            }
            _ => {}
        }
    }

    /// The recording.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The run's target step from the metadata.
    pub fn target_steps(&self) -> Option<u64> {
        self.meta.get("target_steps").and_then(|t| t.parse().ok())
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
        Ok(m.decode()?)
    }

    /// Reads the `/stop` message, if the run was stopped.
    pub fn read_stop(&self) -> Result<Option<StopMsg>, Error> {
        let Some(sp) = &self.stopped else {
            return Ok(None);
        };
        let m = self.find_at(sp.chunk, Topic::Stop, sp.step)?;
        Ok(Some(m.decode()?))
    }

    /// The message of `topic` at `step` in the chunk at `chunk`.
    fn find_at(&self, chunk: u64, topic: Topic, step: u64) -> Result<Recorded, Error> {
        let mut r = Reader::open(&self.path)?;
        r.seek_to(chunk, &self.channels)?;
        let mut s = MessageStream::new(r);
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

/// Whether the file ends with the MCAP magic (a written footer).
fn ends_with_magic(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let mut tail = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| {
            f.seek(SeekFrom::End(-8))?;
            f.read_exact(&mut tail)
        })
        .is_ok()
        && &tail == MAGIC
}
