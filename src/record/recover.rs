//! Rewrites a damaged recording as a valid one: every message of every
//! complete chunk, the metadata and the config, then a fresh summary and
//! footer. The identity records are required; the output follows the
//! `.partial` protocol like any other.

use super::message_step;
use super::observer::Message;
use super::output::{partial_path, Claim, Output};
use super::reader::{Event, Reader};
use super::scan::open_recording;
use super::wire::Topic;
use super::writer::{Recorder, RunMeta, SyncFile};
use crate::error::{Error, MessageError, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What [`recover`] kept.
#[derive(Clone, Debug, PartialEq)]
pub struct RecoverReport {
    /// The rewritten file.
    pub output: PathBuf,
    /// Messages kept.
    pub kept: u64,
    /// Step of the last message kept.
    pub last_step: Option<u64>,
    /// Step of the last checkpoint kept.
    pub last_checkpoint: Option<u64>,
    /// Why reading stopped: the end of the data, or the damage it met.
    pub stopped_at: String,
}

/// Rewrites the readable part of `input` into `output` (refusing an
/// existing output unless `overwrite`).
pub fn recover(input: &Path, output: &Path, overwrite: bool) -> Result<RecoverReport> {
    let mut r = Reader::open(input)?;
    // Without chanmix's identity records nothing can be recovered: refuse
    // before the output is created.
    open_recording(input)?;
    let out = Output::claim(
        output,
        &partial_path(output),
        Claim {
            overwrite,
            reuse_partial: false,
        },
    )?;
    let mut meta: Option<BTreeMap<String, String>> = None;
    let mut config: Option<String> = None;
    let mut rec: Option<Recorder<SyncFile>> = None;
    let mut report = RecoverReport {
        output: output.to_path_buf(),
        kept: 0,
        last_step: None,
        last_checkpoint: None,
        stopped_at: String::new(),
    };
    let start = |meta: &Option<BTreeMap<String, String>>, config: &Option<String>| {
        let (Some(m), Some(c)) = (meta, config) else {
            return Err(Error::NotResumable {
                path: input.to_path_buf(),
                why: "nothing recoverable (no chanmix.run metadata and config.toml before the first message)".into(),
            });
        };
        Ok(Recorder::create(
            SyncFile::new(out.file()?),
            &RunMeta { fields: m.clone() },
            c,
        )?)
    };
    report.stopped_at = loop {
        match r.next_event() {
            Ok(Some(Event::Metadata { name, fields })) if name == "chanmix.run" => {
                meta = Some(fields)
            }
            Ok(Some(Event::Attachment { name, data, .. })) if name == "config.toml" => {
                config = Some(String::from_utf8_lossy(&data).into_owned())
            }
            Ok(Some(Event::Message {
                topic: t,
                log_time,
                data,
                ..
            })) => {
                if rec.is_none() {
                    rec = Some(start(&meta, &config)?);
                }
                let step = message_step(&data)
                    .ok_or_else(|| MessageError::new(t.clone(), None, "message without a step"))?;
                let topic = Topic::from_name(&t).ok_or_else(|| {
                    MessageError::new(t.clone(), Some(step), "not a chanmix topic")
                })?;
                rec.as_mut().expect("started").write(&Message {
                    topic,
                    step,
                    log_time,
                    data,
                })?;
                report.kept += 1;
                report.last_step = Some(step);
                if topic == Topic::Checkpoint {
                    report.last_checkpoint = Some(step);
                }
            }
            Ok(Some(Event::DataEnd)) | Ok(None) => break "the file was complete".to_string(),
            Ok(Some(_)) => {}
            Err(e) => break format!("stopped at: {e}"),
        }
    };
    let rec = match rec {
        Some(r) => r,
        None => start(&meta, &config)?,
    };
    drop(rec.finish()?);
    out.commit()?;
    Ok(report)
}
