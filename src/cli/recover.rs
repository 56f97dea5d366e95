//! `chanmix recover`: rewrite a truncated recording as a valid one, keeping
//! every complete chunk, the metadata and the attachments.

use super::record::{open_output, partial_path};
use crate::record::observer::Message;
use crate::record::reader::{Event, Reader};
use crate::record::writer::{Recorder, RunMeta, SyncFile};
use crate::record::{message_step, wire::topic};
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use std::path::PathBuf;

/// Options of `chanmix recover`.
#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// The damaged recording.
    pub file: PathBuf,
    /// Output.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output.
    #[arg(long)]
    pub overwrite: bool,
}

/// Runs `chanmix recover`.
pub fn run(a: RecoverArgs) -> Result<()> {
    let mut r = Reader::open(&a.file)?;
    // Without chanmix's identity records nothing can be recovered: refuse
    // before the output is created.
    crate::record::open_recording(&a.file)?;
    let mut meta = None;
    let mut config = None;
    let mut rec: Option<Recorder<SyncFile>> = None;
    let partial = partial_path(&a.output);
    let file = open_output(&a.output, &partial, a.overwrite, false)?;
    let mut file = Some(file);
    let (mut kept, mut last_step, mut last_ck) = (0u64, None, None);
    let stop = loop {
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
                    let (Some(m), Some(c)) = (&meta, &config) else {
                        bail!(
                            "{}: no chanmix.run metadata and config before the first message",
                            a.file.display()
                        );
                    };
                    rec = Some(Recorder::create(
                        SyncFile::new(file.take().expect("file")),
                        &RunMeta { fields: m.clone() },
                        c,
                    )?);
                }
                let step =
                    message_step(&data).ok_or_else(|| anyhow!("{t} message without a step"))?;
                let tp = topic::ALL
                    .into_iter()
                    .find(|x| *x == t)
                    .ok_or_else(|| anyhow!("unknown topic {t}"))?;
                rec.as_mut().expect("recorder").write(&Message {
                    topic: tp,
                    step,
                    log_time,
                    data,
                })?;
                kept += 1;
                last_step = Some(step);
                if tp == topic::CHECKPOINT {
                    last_ck = Some(step);
                }
            }
            Ok(Some(Event::DataEnd)) | Ok(None) => break "the file was complete".to_string(),
            Ok(Some(_)) => {}
            Err(e) => break format!("stopped at: {e}"),
        }
    };
    let rec = match rec {
        Some(r) => r,
        None => {
            let (Some(m), Some(c)) = (&meta, &config) else {
                bail!(
                    "{}: nothing recoverable (no metadata and config)",
                    a.file.display()
                );
            };
            Recorder::create(
                SyncFile::new(file.take().expect("file")),
                &RunMeta { fields: m.clone() },
                c,
            )?
        }
    };
    rec.finish()?;
    std::fs::rename(&partial, &a.output)
        .with_context(|| format!("cannot rename to {}", a.output.display()))?;
    println!(
        "recovered {} messages up to step {} (last checkpoint at step {}) into {}; {}",
        kept,
        last_step.map_or("-".into(), |s: u64| s.to_string()),
        last_ck.map_or("-".into(), |s: u64| s.to_string()),
        a.output.display(),
        stop
    );
    Ok(())
}
