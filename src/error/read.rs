//! Errors of reading a recording ([`crate::record::reader`]): each names
//! the file and, for damage, its byte offset. Defined here, below every
//! module, so that the reader and [`super::Error`] import it downward.

use std::path::PathBuf;

/// What can go wrong reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file does not start with the MCAP magic.
    #[error("{path}: not an MCAP file (no MCAP magic at the start)")]
    NotMcap {
        /// File.
        path: PathBuf,
    },
    /// Not a regular file (a directory, a FIFO, a device, a socket):
    /// opening a FIFO without a writer would block for ever.
    #[error("{}: {what}, not a recording", path.display())]
    NotAFile {
        /// The path.
        path: PathBuf,
        /// What it is.
        what: &'static str,
    },
    /// An MCAP file that chanmix did not write.
    #[error("{path}: an MCAP file, but not a chanmix recording ({why})")]
    Foreign {
        /// File.
        path: PathBuf,
        /// What is missing.
        why: String,
    },
    /// The file ends inside a record.
    #[error("{path}: truncated at byte {offset} of {len} (the record starting there is incomplete){readable}; run `chanmix recover {path} -o <out.mcap>` to rewrite its complete part as a valid file")]
    Truncated {
        /// File.
        path: PathBuf,
        /// Offset of the incomplete record.
        offset: u64,
        /// File length.
        len: u64,
        /// What is readable, for the message.
        readable: String,
    },
    /// A chunk whose CRC does not match.
    #[error("{path}: corrupted chunk at byte {offset}: CRC of its {size} decompressed bytes is {calculated:08x}, recorded {saved:08x}")]
    BadChunkCrc {
        /// File.
        path: PathBuf,
        /// Offset of the chunk record.
        offset: u64,
        /// Decompressed size.
        size: u64,
        /// Recorded CRC.
        saved: u32,
        /// Computed CRC.
        calculated: u32,
    },
    /// A CRC other than a chunk's (the data section, the summary section,
    /// an attachment) that does not match. chanmix always writes every CRC,
    /// so a recorded 0 is damage too.
    #[error("{path}: {what} at byte {offset}: CRC is {calculated:08x}, recorded {saved:08x}")]
    BadCrc {
        /// File.
        path: PathBuf,
        /// Which CRC.
        what: &'static str,
        /// Offset of the record holding it.
        offset: u64,
        /// Recorded CRC.
        saved: u32,
        /// Computed CRC.
        calculated: u32,
    },
    /// A length field that cannot be right.
    #[error("{path}: record at byte {offset} claims {claimed} bytes, but {limit}")]
    BadLength {
        /// File.
        path: PathBuf,
        /// Offset.
        offset: u64,
        /// Claimed length.
        claimed: u64,
        /// The limit, in words.
        limit: String,
    },
    /// A record that cannot be parsed.
    #[error("{path}: damaged record at byte {offset}: {detail}")]
    Corrupt {
        /// File.
        path: PathBuf,
        /// Offset.
        offset: u64,
        /// What the parser said.
        detail: String,
    },
    /// Plain I/O.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

impl ReadError {
    /// Whether this is a truncation (the file can be recovered).
    pub fn is_truncation(&self) -> bool {
        matches!(self, ReadError::Truncated { .. })
    }

    /// The byte offset of the damage, where there is one.
    pub fn offset(&self) -> Option<u64> {
        match self {
            ReadError::Truncated { offset, .. }
            | ReadError::BadChunkCrc { offset, .. }
            | ReadError::BadCrc { offset, .. }
            | ReadError::BadLength { offset, .. }
            | ReadError::Corrupt { offset, .. } => Some(*offset),
            _ => None,
        }
    }

    /// What kind of failure it is: a file that is not a chanmix recording
    /// (or is missing) is bad input; damage is a corrupt file.
    pub fn kind(&self) -> crate::error::ErrorKind {
        use crate::error::ErrorKind;
        match self {
            ReadError::NotMcap { .. } | ReadError::Foreign { .. } | ReadError::NotAFile { .. } => {
                ErrorKind::BadInput
            }
            ReadError::Io { source, .. } => crate::error::io_kind(source),
            _ => ErrorKind::Corrupt,
        }
    }
}

/// A record whose fields do not fit its body (the framing checks of
/// [`crate::record::framing`], made before the MCAP parser sees a record):
/// the detail of a [`ReadError::Corrupt`], as data.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// A field runs past the end of the record.
    #[error("record {opcode:#04x}: {what} needs {need} bytes at {at}, {left} are left")]
    Short {
        /// The record's opcode.
        opcode: u8,
        /// The field, in words ("a u32", "field 2 (claims 9 bytes)").
        what: String,
        /// Bytes it needs.
        need: usize,
        /// Its position in the record's body.
        at: usize,
        /// Bytes left there.
        left: usize,
    },
    /// A map field whose key or value length is cut off.
    #[error("record {opcode:#04x}: field {field}: a {part} length is cut off at {at}")]
    MapCut {
        /// The record's opcode.
        opcode: u8,
        /// The map's field index.
        field: usize,
        /// `key` or `value`.
        part: &'static str,
        /// Position in the map.
        at: usize,
    },
    /// A map field whose key or value runs past the map's end.
    #[error("record {opcode:#04x}: field {field}: a {part} claims {len} bytes at {at}, the map has {left} left")]
    MapShort {
        /// The record's opcode.
        opcode: u8,
        /// The map's field index.
        field: usize,
        /// `key` or `value`.
        part: &'static str,
        /// Its claimed length.
        len: usize,
        /// Position in the map.
        at: usize,
        /// Bytes left in the map.
        left: usize,
    },
}

/// A msgpack payload whose container headers break a limit (the checks of
/// [`crate::record::check::bounded`], made before a payload is decoded):
/// the first violation, as data, for the message that names the topic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    /// The payload ends inside a value.
    #[error("the payload ends inside a value")]
    Short,
    /// A byte that starts no msgpack value.
    #[error("byte 0xc1 at the start of a value is no msgpack")]
    NotMsgpack,
    /// An array longer than allowed.
    #[error("an array of {entries} entries, more than the {limit} allowed")]
    LongArray {
        /// Its claimed entries.
        entries: u64,
        /// The longest allowed.
        limit: usize,
    },
    /// A map with more entries than any message has fields.
    #[error("a map of {entries} entries, more than any message has fields ({limit})")]
    LongMap {
        /// Its claimed entries.
        entries: u64,
        /// The most fields of any message.
        limit: usize,
    },
    /// Containers nested deeper than in any message.
    #[error("values nested deeper than in any message ({limit} levels)")]
    Deep {
        /// The deepest nesting of any message.
        limit: usize,
    },
}
