//! A streaming reader of chanmix recordings with bounded memory: one
//! top-level record (at most one chunk) in memory at a time. Every chunk's
//! CRC is checked before any of its messages is handed out, every length is
//! checked against the file's size and a hard limit before anything is
//! allocated, and every failure names the byte offset.

use super::framing;
use mcap::records::Record;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// MCAP magic bytes.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Largest record or decompressed chunk we accept (1 GiB).
pub const RECORD_LIMIT: u64 = 1 << 30;

pub use crate::error::ReadError;
pub use crate::output::check_regular;

/// One event of the stream.
#[derive(Debug, Clone)]
pub enum Event {
    /// A metadata record.
    Metadata {
        /// Name (`chanmix.run`).
        name: String,
        /// Key/value pairs.
        fields: BTreeMap<String, String>,
    },
    /// An attachment.
    Attachment {
        /// Name (`config.toml`).
        name: String,
        /// Media type.
        media_type: String,
        /// Content.
        data: Vec<u8>,
    },
    /// A message.
    Message {
        /// Topic.
        topic: String,
        /// Sequence (step mod 2^32).
        sequence: u32,
        /// Simulated time [ns].
        log_time: u64,
        /// Payload.
        data: Vec<u8>,
    },
    /// The end of a chunk that was fully read (byte offset after it).
    ChunkEnd {
        /// Offset just past the chunk record.
        end: u64,
    },
    /// The data section ended cleanly (the file is complete).
    DataEnd,
}

/// A streaming reader over one file.
pub struct Reader {
    path: PathBuf,
    file: BufReader<File>,
    len: u64,
    offset: u64,
    channels: HashMap<u16, String>,
    queue: VecDeque<Event>,
    done: bool,
    /// Offset of the chunk whose messages are being handed out.
    chunk_at: u64,
    /// CRC of every byte read from the start of the file (none after a seek).
    crc: Option<crc32fast::Hasher>,
    /// That CRC just before the data end record.
    data_crc: Option<u32>,
    /// Largest decompressed chunk accepted ([`RECORD_LIMIT`] unless
    /// [`Reader::limit_chunks`] narrowed it).
    chunk_limit: u64,
    /// Profile string from the header.
    pub profile: String,
    /// Library string from the header.
    pub library: String,
}

impl Reader {
    /// Opens a file and checks the magic and the header's profile.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let io = |source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        };
        check_regular(path)?;
        let f = File::open(path).map_err(io)?;
        let len = f.metadata().map_err(io)?.len();
        let mut file = BufReader::with_capacity(1 << 20, f);
        let mut magic = [0u8; 8];
        if len < 8 || file.read_exact(&mut magic).is_err() || &magic != MAGIC {
            return Err(ReadError::NotMcap {
                path: path.to_path_buf(),
            });
        }
        let mut crc = crc32fast::Hasher::new();
        crc.update(&magic);
        let mut r = Reader {
            path: path.to_path_buf(),
            file,
            len,
            offset: 8,
            channels: HashMap::new(),
            queue: VecDeque::new(),
            done: false,
            chunk_at: 0,
            crc: Some(crc),
            data_crc: None,
            chunk_limit: RECORD_LIMIT,
            profile: String::new(),
            library: String::new(),
        };
        match r.next_record()? {
            Some((_, Record::Header(h))) => {
                r.profile = h.profile;
                r.library = h.library;
            }
            _ => {
                return Err(ReadError::Foreign {
                    path: path.to_path_buf(),
                    why: "no header record".into(),
                })
            }
        }
        if r.profile != "chanmix" {
            return Err(ReadError::Foreign {
                path: path.to_path_buf(),
                why: format!("profile '{}', library '{}'", r.profile, r.library),
            });
        }
        Ok(r)
    }

    /// The file's length in bytes.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether the file is empty (never, once opened).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes consumed so far.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// The path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Offset of the chunk record whose messages `next_event` is handing
    /// out (where a reader must seek to read them again).
    pub fn chunk_offset(&self) -> u64 {
        self.chunk_at
    }

    /// Refuses, from here on, a chunk whose decompressed size is above
    /// `limit` (at most [`RECORD_LIMIT`]) before decompressing it: a
    /// reader that knows the recording's configuration knows how large its
    /// chunks can be (see `check::Expect::chunk_limit`), so a few hundred
    /// kB that decompress to a GB are refused at the chunk's header.
    pub fn limit_chunks(&mut self, limit: u64) {
        self.chunk_limit = limit.min(RECORD_LIMIT);
    }

    /// The channels seen so far (id to topic).
    pub fn channels(&self) -> &HashMap<u16, String> {
        &self.channels
    }

    /// Continues reading at the record at `offset` (a chunk offset from
    /// [`Reader::chunk_offset`] of an earlier pass), knowing `channels`
    /// (which were defined before it).
    pub fn seek_to(
        &mut self,
        offset: u64,
        channels: &HashMap<u16, String>,
    ) -> Result<(), ReadError> {
        use std::io::{Seek, SeekFrom};
        if offset < 8 || offset > self.len {
            return Err(ReadError::BadLength {
                path: self.path.clone(),
                offset,
                claimed: offset,
                limit: format!("the file has {} bytes", self.len),
            });
        }
        self.file
            .seek(SeekFrom::Start(offset))
            .map_err(|source| ReadError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.offset = offset;
        self.queue.clear();
        self.done = false;
        self.channels.clone_from(channels);
        // The data section's CRC covers the file from its start: not
        // checkable after a seek.
        self.crc = None;
        Ok(())
    }

    fn truncated(&self, at: u64) -> ReadError {
        ReadError::Truncated {
            path: self.path.clone(),
            offset: at,
            len: self.len,
            readable: String::new(),
        }
    }

    fn corrupt(&self, offset: u64, detail: impl Into<String>) -> ReadError {
        ReadError::Corrupt {
            path: self.path.clone(),
            offset,
            detail: detail.into(),
        }
    }

    /// Reads the next top-level record's opcode, header bytes and body,
    /// with every length checked against the file and the hard limit
    /// before anything is allocated.
    fn read_raw(&mut self) -> Result<(u64, u8, [u8; 9], Vec<u8>), ReadError> {
        let at = self.offset;
        if at == self.len {
            return Err(self.truncated(at));
        }
        let mut head = [0u8; 9];
        if self.file.read_exact(&mut head).is_err() {
            return Err(self.truncated(at));
        }
        let op = head[0];
        let n = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        let remaining = self.len - at - 9;
        if op == mcap::records::op::CHUNK && n == u64::MAX {
            // The placeholder header of a chunk the writer never finished
            // (it patches the length in when the chunk ends): the file was
            // cut while that chunk was being written.
            return Err(ReadError::Truncated {
                path: self.path.clone(),
                offset: at,
                len: self.len,
                readable: ", a chunk whose writing was interrupted".into(),
            });
        }
        if n > RECORD_LIMIT {
            return Err(ReadError::BadLength {
                path: self.path.clone(),
                offset: at,
                claimed: n,
                limit: format!("the limit is {RECORD_LIMIT} bytes"),
            });
        }
        if n > remaining {
            return Err(self.truncated(at));
        }
        let mut body = vec![0u8; n as usize];
        if self.file.read_exact(&mut body).is_err() {
            return Err(self.truncated(at));
        }
        self.offset = at + 9 + n;
        Ok((at, op, head, body))
    }

    /// Reads the next top-level record with its offset: its framing (every
    /// inner length) checked before it is parsed, an attachment's CRC
    /// checked, the running CRC of the data section kept.
    fn next_record(&mut self) -> Result<Option<(u64, Record<'static>)>, ReadError> {
        let (at, op, head, body) = self.read_raw()?;
        if let Some(h) = self.crc.as_mut() {
            if op == mcap::records::op::DATA_END {
                self.data_crc = Some(h.clone().finalize());
            }
            h.update(&head);
            h.update(&body);
        }
        framing::check(op, &body).map_err(|e| self.corrupt(at, e.to_string()))?;
        if op == mcap::records::op::ATTACHMENT {
            let k = body.len() - 4;
            let saved = u32::from_le_bytes(body[k..].try_into().expect("4 bytes"));
            let calculated = crc32fast::hash(&body[..k]);
            if saved != calculated {
                return Err(ReadError::BadCrc {
                    path: self.path.clone(),
                    what: "attachment",
                    offset: at,
                    saved,
                    calculated,
                });
            }
        }
        let rec = mcap::parse_record(op, &body)
            .map_err(|e| self.corrupt(at, e.to_string()))?
            .into_owned();
        Ok(Some((at, rec)))
    }

    /// After the data end record: reads the summary section and the footer,
    /// checking each record's framing, the summary CRC, the footer's
    /// offsets and the closing magic at the very end of the file.
    pub fn check_summary(&mut self) -> Result<(), ReadError> {
        use mcap::records::op;
        let start = self.offset;
        let mut h = crc32fast::Hasher::new();
        loop {
            let (at, opc, head, body) = self.read_raw()?;
            if opc == op::FOOTER {
                if body.len() != 20 {
                    return Err(self.corrupt(at, format!("footer of {} bytes, not 20", body.len())));
                }
                h.update(&head);
                h.update(&body[..16]);
                let summary_start = u64::from_le_bytes(body[0..8].try_into().expect("8 bytes"));
                let offsets_start = u64::from_le_bytes(body[8..16].try_into().expect("8 bytes"));
                let saved = u32::from_le_bytes(body[16..20].try_into().expect("4 bytes"));
                let expected_start = if at > start { start } else { 0 };
                if summary_start != expected_start {
                    return Err(self.corrupt(
                        at,
                        format!("the footer says the summary starts at byte {summary_start}, it starts at byte {expected_start}"),
                    ));
                }
                if offsets_start != 0 && !(start..at).contains(&offsets_start) {
                    return Err(self.corrupt(
                        at,
                        format!("the footer's summary offsets start at byte {offsets_start}, outside the summary"),
                    ));
                }
                let calculated = h.finalize();
                if saved != calculated {
                    return Err(ReadError::BadCrc {
                        path: self.path.clone(),
                        what: "summary section",
                        offset: at,
                        saved,
                        calculated,
                    });
                }
                let mut magic = [0u8; 8];
                if self.file.read_exact(&mut magic).is_err() || &magic != MAGIC {
                    return Err(self.truncated(self.offset));
                }
                self.offset += 8;
                if self.offset != self.len {
                    return Err(self.corrupt(
                        self.offset,
                        format!("{} bytes after the closing magic", self.len - self.offset),
                    ));
                }
                return Ok(());
            }
            h.update(&head);
            h.update(&body);
            let summary_record = matches!(
                opc,
                op::SCHEMA
                    | op::CHANNEL
                    | op::CHUNK_INDEX
                    | op::ATTACHMENT_INDEX
                    | op::METADATA_INDEX
                    | op::STATISTICS
                    | op::SUMMARY_OFFSET
            );
            if !summary_record {
                return Err(self.corrupt(at, format!("record {opc:#04x} in the summary section")));
            }
            framing::check(opc, &body).map_err(|e| self.corrupt(at, e.to_string()))?;
            mcap::parse_record(opc, &body).map_err(|e| self.corrupt(at, e.to_string()))?;
        }
    }

    fn unpack_chunk(
        &mut self,
        at: u64,
        h: mcap::records::ChunkHeader,
        data: &[u8],
    ) -> Result<(), ReadError> {
        let corrupt = |detail: String| ReadError::Corrupt {
            path: self.path.clone(),
            offset: at,
            detail,
        };
        if h.uncompressed_size > self.chunk_limit {
            let why = if self.chunk_limit < RECORD_LIMIT {
                " (for this recording's configuration: the writer's 8 MiB chunks plus its largest possible message, twice)"
            } else {
                ""
            };
            return Err(ReadError::BadLength {
                path: self.path.clone(),
                offset: at,
                claimed: h.uncompressed_size,
                limit: format!(
                    "the limit for a decompressed chunk is {} bytes{why}",
                    self.chunk_limit
                ),
            });
        }
        let raw: Vec<u8> = match h.compression.as_str() {
            "" => data.to_vec(),
            "zstd" => {
                // Streamed, so memory follows what the data really holds,
                // not the size the (unchecked) header claims.
                let mut out = Vec::with_capacity(
                    (h.uncompressed_size as usize).min(data.len().saturating_mul(8)),
                );
                zstd::stream::read::Decoder::with_buffer(data)
                    .and_then(|d| d.take(h.uncompressed_size + 1).read_to_end(&mut out))
                    .map_err(|e| corrupt(format!("zstd: {e}")))?;
                out
            }
            other => return Err(corrupt(format!("unsupported compression '{other}'"))),
        };
        if raw.len() as u64 != h.uncompressed_size {
            return Err(corrupt(format!(
                "chunk decompresses to {} bytes, header says {}",
                raw.len(),
                h.uncompressed_size
            )));
        }
        // chanmix always writes the CRC, so a 0 is damage, not "unset".
        let c = crc32fast::hash(&raw);
        if c != h.uncompressed_crc {
            return Err(ReadError::BadChunkCrc {
                path: self.path.clone(),
                offset: at,
                size: h.uncompressed_size,
                saved: h.uncompressed_crc,
                calculated: c,
            });
        }
        let mut p = 0usize;
        let mut events = Vec::new();
        while p < raw.len() {
            if raw.len() - p < 9 {
                return Err(corrupt("chunk ends inside a record header".into()));
            }
            let op = raw[p];
            let n = u64::from_le_bytes(raw[p + 1..p + 9].try_into().expect("8 bytes"));
            if n > (raw.len() - p - 9) as u64 {
                return Err(corrupt(format!(
                    "record in chunk claims {n} bytes, chunk has {}",
                    raw.len() - p - 9
                )));
            }
            let body = &raw[p + 9..p + 9 + n as usize];
            p += 9 + n as usize;
            framing::check(op, body).map_err(|e| corrupt(e.to_string()))?;
            match mcap::parse_record(op, body).map_err(|e| corrupt(e.to_string()))? {
                Record::Channel(c) => {
                    self.channels.insert(c.id, c.topic.clone());
                }
                Record::Message { header, data } => {
                    let topic =
                        self.channels
                            .get(&header.channel_id)
                            .cloned()
                            .ok_or_else(|| {
                                corrupt(format!("message on unknown channel {}", header.channel_id))
                            })?;
                    events.push(Event::Message {
                        topic,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        data: data.into_owned(),
                    });
                }
                _ => {}
            }
        }
        self.queue.extend(events);
        self.queue.push_back(Event::ChunkEnd { end: self.offset });
        Ok(())
    }

    /// The next event, `None` after the data section ended.
    pub fn next_event(&mut self) -> Result<Option<Event>, ReadError> {
        loop {
            if let Some(e) = self.queue.pop_front() {
                return Ok(Some(e));
            }
            if self.done {
                return Ok(None);
            }
            let Some((at, rec)) = self.next_record()? else {
                return Ok(None);
            };
            match rec {
                Record::Chunk { header, data } => {
                    self.unpack_chunk(at, header, &data)?;
                    self.chunk_at = at;
                }
                Record::Metadata(m) => {
                    return Ok(Some(Event::Metadata {
                        name: m.name,
                        fields: m.metadata,
                    }))
                }
                Record::Attachment { header, data, .. } => {
                    return Ok(Some(Event::Attachment {
                        name: header.name,
                        media_type: header.media_type,
                        data: data.into_owned(),
                    }))
                }
                Record::Channel(_) | Record::Schema { .. } | Record::Message { .. } => {
                    return Err(self.corrupt(
                        at,
                        "a schema, channel or message record outside a chunk (chanmix writes them in chunks)",
                    ));
                }
                Record::Footer(_) => {
                    return Err(self.corrupt(at, "a footer before the data end record"));
                }
                Record::DataEnd(d) => {
                    if let Some(calculated) = self.data_crc {
                        if d.data_section_crc != calculated {
                            return Err(ReadError::BadCrc {
                                path: self.path.clone(),
                                what: "data section",
                                offset: at,
                                saved: d.data_section_crc,
                                calculated,
                            });
                        }
                    }
                    self.done = true;
                    return Ok(Some(Event::DataEnd));
                }
                _ => {}
            }
        }
    }
}
