//! Rewrites a damaged recording as a valid one, keeping exactly what is
//! intact and saying what it dropped.
//!
//! The recording is read with every check a reader makes (identity records
//! that agree, chunk CRCs, the order of the messages, each message's
//! invariants, the data section's CRC and the summary); the messages before
//! the first failure are written anew with the metadata and the config, then
//! a fresh summary and footer. Reading stops at the first damage: nothing
//! after it is kept, so damage is never rewritten into a file that looks
//! clean. The output follows the `.partial` protocol; if nothing can be
//! kept, or writing fails, no output is left behind.

use super::identity::Identity;
use super::observer::Message;
use super::wire::Topic;
use super::writer::{Recorder, RunMeta, SyncFile};
use super::MessageStream;
use crate::error::{Error, Result};
use crate::output::{partial_path, Claim, Output};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What [`recover`] kept and dropped.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RecoverReport {
    /// The rewritten file.
    pub output: PathBuf,
    /// Messages kept.
    pub kept: u64,
    /// Messages kept per topic.
    pub kept_per_topic: BTreeMap<String, u64>,
    /// Step of the last message kept.
    pub last_step: Option<u64>,
    /// Step of the last checkpoint kept.
    pub last_checkpoint: Option<u64>,
    /// Where reading stopped and why, if anything was dropped: (byte
    /// offset of the chunk where the damage is, messages of that chunk
    /// kept before it, the damage).
    pub dropped: Option<(u64, u64, String)>,
    /// The input's summary or footer was damaged (its data section was whole).
    pub summary_damage: Option<String>,
}

impl RecoverReport {
    /// One paragraph for a person.
    pub fn describe(&self) -> String {
        let step = |s: Option<u64>| s.map_or("-".into(), |s: u64| s.to_string());
        let per: Vec<String> = self
            .kept_per_topic
            .iter()
            .map(|(t, n)| format!("{n} {t}"))
            .collect();
        let mut s = format!(
            "recovered {} messages ({}) up to step {} (last checkpoint at step {}) into {}; ",
            self.kept,
            per.join(", "),
            step(self.last_step),
            step(self.last_checkpoint),
            self.output.display()
        );
        match (&self.dropped, &self.summary_damage) {
            (Some((at, 0, why)), _) => {
                s += &format!("dropped everything from byte {at} on: {why}")
            }
            (Some((at, n, why)), _) => s += &format!(
                "dropped everything from byte {at} on but the {n} intact messages of that chunk before the damage: {why}"
            ),
            (None, Some(why)) => s += &format!(
                "nothing dropped: the data section was whole, only the summary and footer were rewritten ({why})"
            ),
            (None, None) => s += "nothing dropped: the file was intact",
        }
        s
    }
}

/// Rewrites the intact part of `input` into `output` (refusing an existing
/// output unless `overwrite`). Fails, leaving no output, when the identity
/// records disagree or not a single message is intact.
pub fn recover(input: &Path, output: &Path, overwrite: bool) -> Result<RecoverReport> {
    // Not a file that is being written (its writer holds the lock).
    let _lock = crate::output::lock_input(input)?;
    let (reader, id) = Identity::open(input)?;
    let out = Output::claim(
        output,
        &partial_path(output),
        Claim {
            overwrite,
            reuse_partial: false,
            disposable: true,
        },
    )?;
    match rewrite(input, output, reader, id, &out) {
        Ok(report) => {
            out.commit()?;
            Ok(report)
        }
        Err(e) => {
            out.discard();
            Err(e)
        }
    }
}

fn rewrite(
    input: &Path,
    output: &Path,
    reader: super::reader::Reader,
    id: Identity,
    out: &Output,
) -> Result<RecoverReport> {
    let mut fields = id.meta.clone();
    let earlier = super::identity::eras_meta(&id.eras, &mut fields);
    let mut rec = Recorder::create_with(
        SyncFile::new(out.file()?),
        &RunMeta { fields },
        &earlier,
        &id.config_toml,
    )?;
    let expect = id.expect.clone();
    let mut st = MessageStream::with(reader, id);
    let mut report = RecoverReport {
        output: output.to_path_buf(),
        kept: 0,
        kept_per_topic: BTreeMap::new(),
        last_step: None,
        last_checkpoint: None,
        dropped: None,
        summary_damage: None,
    };
    let (mut chunk, mut in_chunk) = (st.good_until(), 0u64);
    loop {
        let next = st.next_message().and_then(|m| match m {
            Some(m) => m.check(&expect).map(|()| Some(m)).map_err(Error::from),
            None => Ok(None),
        });
        match next {
            Ok(Some(m)) => {
                if st.good_until() != chunk {
                    (chunk, in_chunk) = (st.good_until(), 0);
                }
                in_chunk += 1;
                *report
                    .kept_per_topic
                    .entry(m.topic.name().into())
                    .or_default() += 1;
                report.kept += 1;
                report.last_step = Some(m.step);
                if m.topic == Topic::Checkpoint {
                    report.last_checkpoint = Some(m.step);
                }
                rec.write(&Message {
                    topic: m.topic,
                    step: m.step,
                    log_time: m.log_time,
                    data: m.data,
                })?;
            }
            Ok(None) => {
                report.summary_damage =
                    st.reader_mut().check_summary().err().map(|e| e.to_string());
                break;
            }
            Err(e) => {
                let n = if st.good_until() == chunk {
                    in_chunk
                } else {
                    0
                };
                report.dropped = Some((st.good_until(), n, e.to_string()));
                break;
            }
        }
    }
    if report.kept == 0 {
        return Err(Error::NotResumable {
            path: input.to_path_buf(),
            why: format!(
                "nothing recoverable: not one intact message{}",
                report
                    .dropped
                    .as_ref()
                    .map(|(at, _, why)| format!(" (damage from byte {at}: {why})"))
                    .unwrap_or_default()
            ),
        });
    }
    drop(rec.finish()?);
    Ok(report)
}
