//! Recording: wire types, the observer that turns a running simulation
//! into messages, the MCAP writer, and a streaming reader. The recorder
//! observes the state and knows no physics.

pub mod observer;
pub mod reader;
pub mod wire;
pub mod writer;

use crate::config::RunConfig;
use observer::{Message, Observer};
use reader::{Event, ReadError, Reader};
use std::collections::BTreeMap;
use std::path::Path;
use wire::{decode, topic, CheckpointMsg, FORMAT_VERSION};
use writer::{Recorder, RunMeta};

/// The metadata of a new recording.
pub fn run_meta(cfg: &RunConfig, target_steps: u64) -> RunMeta {
    let mut f = BTreeMap::new();
    f.insert("tool".into(), "chanmix".into());
    f.insert("tool_version".into(), env!("CARGO_PKG_VERSION").into());
    f.insert("format_version".into(), FORMAT_VERSION.to_string());
    f.insert(
        "state_version".into(),
        crate::sim::state::STATE_FORMAT_VERSION.to_string(),
    );
    f.insert("seed".into(), cfg.seed.to_string());
    f.insert("dim".into(), cfg.dim.to_string());
    f.insert("dt".into(), format!("{:e}", cfg.numerics.dt));
    f.insert("config_hash".into(), cfg.hash_hex());
    f.insert("target_steps".into(), target_steps.to_string());
    f.insert(
        "derived".into(),
        serde_json::to_string(&cfg.derived()).expect("derived parameters serialise"),
    );
    RunMeta { fields: f }
}

/// Writes messages, reporting the first write error.
pub fn write_all<W: std::io::Write + std::io::Seek>(
    rec: &mut Recorder<W>,
    msgs: &[Message],
) -> Result<(), writer::RecordError> {
    for m in msgs {
        rec.write(m)?;
    }
    Ok(())
}

/// What a scan of a recording found.
#[derive(Debug, Clone, Default, serde::Serialize)]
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
    /// Whether the data section ended cleanly (summary and footer follow).
    pub complete: bool,
    /// Offset just past the last complete chunk.
    pub good_until: u64,
    /// File length.
    pub len: u64,
    /// Why the scan stopped early, if it did.
    pub error: Option<String>,
    /// Whether that error was a truncation.
    pub truncated: bool,
    /// The last `/diagnostics` message, decoded.
    pub last_diagnostics: Option<wire::DiagnosticsMsg>,
}

/// Step of a message from its payload (every wire type starts with `step`).
pub fn message_step(data: &[u8]) -> Option<u64> {
    #[derive(serde::Deserialize)]
    struct S {
        step: u64,
    }
    decode::<S>(data).ok().map(|s| s.step)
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
        ..Default::default()
    };
    s.good_until = r.offset();
    loop {
        match r.next_event() {
            Ok(Some(Event::Message { topic: t, data, .. })) => {
                *s.counts.entry(t.clone()).or_default() += 1;
                *s.bytes.entry(t.clone()).or_default() += data.len() as u64;
                if let Some(st) = message_step(&data) {
                    s.first_step = Some(s.first_step.map_or(st, |f| f.min(st)));
                    s.last_step = Some(s.last_step.map_or(st, |l| l.max(st)));
                    if t == topic::CHECKPOINT {
                        s.checkpoints.push(st);
                    }
                    if t == topic::DIAGNOSTICS {
                        s.last_diagnostics = decode(&data).ok();
                    }
                }
            }
            Ok(Some(Event::ChunkEnd { end })) => s.good_until = end,
            Ok(Some(Event::DataEnd)) => {
                // Complete only with the summary and footer: the file must
                // end with the closing magic.
                if ends_with_magic(path) {
                    s.complete = true;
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
    Ok(s)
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
        && &tail == reader::MAGIC
}

/// Streams the checkpoint at `step` out of a recording.
pub fn read_checkpoint(path: &Path, step: u64) -> Result<CheckpointMsg, String> {
    let (mut r, _, _) = open_recording(path).map_err(|e| e.to_string())?;
    loop {
        match r.next_event().map_err(|e| e.to_string())? {
            Some(Event::Message { topic: t, data, .. }) if t == topic::CHECKPOINT => {
                if message_step(&data) == Some(step) {
                    return decode::<CheckpointMsg>(&data)
                        .map_err(|e| format!("checkpoint at step {step}: {e}"));
                }
            }
            Some(_) => {}
            None => {
                return Err(format!(
                    "no checkpoint at step {step} in {}",
                    path.display()
                ))
            }
        }
    }
}

/// Streams the messages of a recording, in order, to `f` (stops at the
/// first damage, returning it).
pub fn for_each_message(
    path: &Path,
    mut f: impl FnMut(&str, u32, u64, Vec<u8>) -> Result<bool, String>,
) -> Result<(), String> {
    let (mut r, _, _) = open_recording(path).map_err(|e| e.to_string())?;
    loop {
        match r.next_event().map_err(|e| e.to_string())? {
            Some(Event::Message {
                topic: t,
                sequence,
                log_time,
                data,
            }) => {
                if !f(&t, sequence, log_time, data)? {
                    return Ok(());
                }
            }
            Some(Event::DataEnd) | None => return Ok(()),
            Some(_) => {}
        }
    }
}

/// Which `Observer` a recording's config implies.
pub fn observer_for(cfg: &RunConfig) -> Observer {
    Observer::new(&cfg.record, cfg.dim, &cfg.hash_hex())
}
