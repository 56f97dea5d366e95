//! The MCAP writer: a self-describing recording (metadata `chanmix.run`, the
//! config as a TOML attachment, one JSON Schema per channel), zstd chunks,
//! and a flush + fsync after each checkpoint so that a crash loses at most
//! one checkpoint interval. The sink is generic, so tests can write to
//! memory or to a device that fails.

use super::observer::Message;
use super::wire::{Topic, FORMAT_VERSION};
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// A file whose `flush` also fsyncs: the MCAP writer flushes its sink
/// when it ends a chunk, which we do after every checkpoint, so each
/// checkpoint is durable before the run goes on.
pub struct SyncFile(std::io::BufWriter<std::fs::File>);

impl SyncFile {
    /// Wraps an open file.
    pub fn new(f: std::fs::File) -> Self {
        SyncFile(std::io::BufWriter::with_capacity(1 << 20, f))
    }
}

impl Write for SyncFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()?;
        self.0.get_ref().sync_data()
    }
}

impl Seek for SyncFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.seek(pos)
    }
}

/// The identity of a recording, written first as metadata `chanmix.run`.
#[derive(Clone, Debug, PartialEq)]
pub struct RunMeta {
    /// All key/value pairs (tool_version, format_version, seed, dim,
    /// config_hash, target_steps, derived, ...).
    pub fields: BTreeMap<String, String>,
}

/// Writes one recording.
pub struct Recorder<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    channels: HashMap<Topic, u16>,
    failed: bool,
}

pub use crate::error::RecordError;

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording: header, metadata, config attachment, schemas and channels.
    pub fn create(sink: W, meta: &RunMeta, config_toml: &str) -> Result<Self, RecordError> {
        Self::create_with(sink, meta, &[], config_toml)
    }

    /// [`create`](Self::create) for a recording with earlier configurations
    /// (name, TOML; see [`Identity`](super::Identity)): attached before
    /// `config.toml`, so that a reader has them all when it has that.
    pub fn create_with(
        sink: W,
        meta: &RunMeta,
        era_configs: &[(String, String)],
        config_toml: &str,
    ) -> Result<Self, RecordError> {
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(8 * 1024 * 1024))
            .profile("chanmix")
            .library(format!(
                "chanmix {} (format {})",
                env!("CARGO_PKG_VERSION"),
                FORMAT_VERSION
            ));
        let mut mcap = opts.create(sink)?;
        mcap.write_metadata(&mcap::records::Metadata {
            name: "chanmix.run".into(),
            metadata: meta.fields.clone(),
        })?;
        for (name, toml) in era_configs {
            mcap.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: name.clone(),
                media_type: "application/toml".into(),
                data: std::borrow::Cow::Borrowed(toml.as_bytes()),
            })?;
        }
        mcap.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: "config.toml".into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Borrowed(config_toml.as_bytes()),
        })?;
        let mut rec = Recorder {
            mcap,
            channels: HashMap::new(),
            failed: false,
        };
        for t in Topic::RECORDED {
            rec.add_channel(t)?;
        }
        Ok(rec)
    }

    /// Adds the schema and channel of `t` (in the current chunk).
    fn add_channel(&mut self, t: Topic) -> Result<u16, RecordError> {
        let sid = self
            .mcap
            .add_schema(t.schema_name(), "jsonschema", t.schema().as_bytes())?;
        let cid = self
            .mcap
            .add_channel(sid, t.name(), t.message_encoding(), &BTreeMap::new())?;
        self.channels.insert(t, cid);
        Ok(cid)
    }

    fn guard<T>(&mut self, r: Result<T, RecordError>) -> Result<T, RecordError> {
        if r.is_err() {
            self.failed = true;
        }
        r
    }

    /// Writes one message; after a resume point (a checkpoint or a stop),
    /// ends the chunk and syncs. A channel outside [`Topic::RECORDED`] (the
    /// `/stop` of a stopped run, `/foxglove/particles` when configured) is
    /// added when its first message comes.
    pub fn write(&mut self, m: &Message) -> Result<(), RecordError> {
        if self.failed {
            return Err(RecordError::Poisoned);
        }
        let channel_id = match self.channels.get(&m.topic) {
            Some(&c) => c,
            None => {
                let r = self.add_channel(m.topic);
                self.guard(r)?
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: m.step as u32,
            log_time: m.log_time,
            publish_time: m.log_time,
        };
        let r = self
            .mcap
            .write_to_known_channel(&header, &m.data)
            .map_err(RecordError::from);
        self.guard(r)?;
        if m.topic.is_resume_point() {
            self.checkpoint_sync()?;
        }
        Ok(())
    }

    /// Ends the current chunk and makes the file durable up to here.
    pub fn checkpoint_sync(&mut self) -> Result<(), RecordError> {
        // Ends the chunk and flushes the sink (an fsync for `SyncFile`).
        let r = self.mcap.flush().map_err(RecordError::from);
        self.guard(r)
    }

    /// Finishes the file (summary, index, footer) and returns the sink, synced.
    pub fn finish(mut self) -> Result<W, RecordError> {
        if self.failed {
            return Err(RecordError::Poisoned);
        }
        self.mcap.finish()?;
        let mut w = self.mcap.into_inner();
        w.flush()?;
        Ok(w)
    }
}

/// A recorder on its own thread: the simulation hands over encoded messages
/// and goes on, while compression, writing and the fsync after each
/// checkpoint happen beside it (bounded queue, so memory stays bounded and
/// a slow disk slows the run down rather than filling RAM). Order is kept;
/// the first write error is reported by the next `write` or by `finish`.
pub struct Background<W: Write + Seek + Send + 'static> {
    tx: Option<std::sync::mpsc::SyncSender<Message>>,
    handle: Option<std::thread::JoinHandle<Result<W, RecordError>>>,
}

impl<W: Write + Seek + Send + 'static> Background<W> {
    /// Moves a recorder onto a writer thread (an error if the system
    /// cannot start one: a limit on threads is a condition to report, not
    /// a bug to panic on).
    pub fn spawn(mut rec: Recorder<W>) -> Result<Self, RecordError> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Message>(32);
        let handle = std::thread::Builder::new()
            .name("chanmix-writer".into())
            .spawn(move || {
                for m in rx {
                    rec.write(&m)?;
                }
                rec.finish()
            })
            .map_err(RecordError::Io)?;
        Ok(Background {
            tx: Some(tx),
            handle: Some(handle),
        })
    }

    fn join(&mut self) -> Result<W, RecordError> {
        self.tx.take();
        match self.handle.take() {
            Some(h) => h.join().unwrap_or(Err(RecordError::Poisoned)),
            None => Err(RecordError::Poisoned),
        }
    }

    /// Queues a message.
    pub fn write(&mut self, m: Message) -> Result<(), RecordError> {
        let sent = match &self.tx {
            Some(tx) => tx.send(m).is_ok(),
            None => false,
        };
        if sent {
            Ok(())
        } else {
            // The writer stopped: report why.
            match self.join() {
                Err(e) => Err(e),
                Ok(_) => Err(RecordError::Poisoned),
            }
        }
    }

    /// Waits for every queued message, finishes the file and returns the sink.
    pub fn finish(mut self) -> Result<W, RecordError> {
        self.join()
    }
}

impl<W: Write + Seek + Send + 'static> Drop for Background<W> {
    /// A recorder dropped without `finish` (its run failed) still writes
    /// what it was given and ends the file, before the process can exit.
    fn drop(&mut self) {
        if self.handle.is_some() {
            let _ = self.join();
        }
    }
}
