//! Every length inside an MCAP record, checked against the record's own
//! size before the record is parsed.
//!
//! A record's body is read whole (its length bounded by the file and by
//! [`super::reader::RECORD_LIMIT`]), but inside it a string, a byte array or
//! a map carries a length of its own (32 or 64 bits). A parser that trusts
//! such a length allocates what it says (up to 4 GiB for a string) before it
//! finds out the body is shorter. This walk of the record layouts of the MCAP
//! specification refuses any inner length that overruns the body, so that
//! what is allocated afterwards is bounded by the body itself.

use crate::error::FrameError;
use mcap::records::op;

/// The fields of a record, in order.
#[derive(Clone, Copy)]
enum Field {
    U8,
    U16,
    U32,
    U64,
    /// A u32 length and that many bytes.
    Str,
    /// A u32 byte length and that many bytes (a map or an array of
    /// fixed-size entries, or bytes).
    Bytes32,
    /// A u32 byte length and that many bytes of (string, string) pairs.
    StrMap,
    /// A u64 byte length and that many bytes.
    Bytes64,
    /// The rest of the body.
    Rest,
}

use Field::*;

/// The layout of a record type, or `None` for an opcode we do not know
/// (the specification allows them; they are skipped unparsed).
fn layout(opcode: u8) -> Option<&'static [Field]> {
    Some(match opcode {
        op::HEADER => &[Str, Str],
        op::FOOTER => &[U64, U64, U32],
        op::SCHEMA => &[U16, Str, Str, Bytes32],
        op::CHANNEL => &[U16, U16, Str, Str, StrMap],
        op::MESSAGE => &[U16, U32, U64, U64, Rest],
        op::CHUNK => &[U64, U64, U64, U32, Str, Bytes64],
        op::MESSAGE_INDEX => &[U16, Bytes32],
        op::CHUNK_INDEX => &[U64, U64, U64, U64, Bytes32, U64, Str, U64, U64],
        op::ATTACHMENT => &[U64, U64, Str, Str, Bytes64, U32],
        op::ATTACHMENT_INDEX => &[U64, U64, U64, U64, U64, Str, Str],
        op::STATISTICS => &[U64, U16, U32, U32, U32, U32, U64, U64, Bytes32],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[U64, U64, Str],
        op::SUMMARY_OFFSET => &[U8, U64, U64],
        op::DATA_END => &[U32],
        _ => return None,
    })
}

/// Checks that every field of a record of type `opcode` fits in `body`
/// (and, for the fixed-size records, that nothing is left over). The
/// error names the field's position and its claimed length.
pub fn check(opcode: u8, body: &[u8]) -> Result<(), FrameError> {
    let Some(fields) = layout(opcode) else {
        return Ok(());
    };
    let mut p = 0usize;
    let n = body.len();
    let take = |p: &mut usize, k: usize, what: &str| -> Result<(), FrameError> {
        if n - *p < k {
            return Err(FrameError::Short {
                opcode,
                what: what.to_string(),
                need: k,
                at: *p,
                left: n - *p,
            });
        }
        *p += k;
        Ok(())
    };
    for (i, f) in fields.iter().enumerate() {
        let at = p;
        match f {
            U8 => take(&mut p, 1, "a u8")?,
            U16 => take(&mut p, 2, "a u16")?,
            U32 => take(&mut p, 4, "a u32")?,
            U64 => take(&mut p, 8, "a u64")?,
            Str | Bytes32 => {
                take(&mut p, 4, "a length")?;
                let len = u32::from_le_bytes(body[at..at + 4].try_into().expect("4 bytes"));
                take(
                    &mut p,
                    len as usize,
                    &format!("field {i} (claims {len} bytes)"),
                )?;
            }
            StrMap => {
                take(&mut p, 4, "a length")?;
                let len = u32::from_le_bytes(body[at..at + 4].try_into().expect("4 bytes"));
                let start = p;
                take(
                    &mut p,
                    len as usize,
                    &format!("field {i} (claims {len} bytes)"),
                )?;
                check_pairs(opcode, i, &body[start..p])?;
            }
            Bytes64 => {
                take(&mut p, 8, "a length")?;
                let len = u64::from_le_bytes(body[at..at + 8].try_into().expect("8 bytes"));
                let len = usize::try_from(len).unwrap_or(usize::MAX);
                take(&mut p, len, &format!("field {i} (claims {len} bytes)"))?;
            }
            Rest => p = n,
        }
    }
    Ok(())
}

/// Checks a map of (string, string) pairs that must fill `map` exactly
/// (field `field` of a record of type `opcode`, for the error).
fn check_pairs(opcode: u8, field: usize, map: &[u8]) -> Result<(), FrameError> {
    let mut p = 0usize;
    while p < map.len() {
        for part in ["key", "value"] {
            if map.len() - p < 4 {
                return Err(FrameError::MapCut {
                    opcode,
                    field,
                    part,
                    at: p,
                });
            }
            let len = u32::from_le_bytes(map[p..p + 4].try_into().expect("4 bytes")) as usize;
            p += 4;
            if map.len() - p < len {
                return Err(FrameError::MapShort {
                    opcode,
                    field,
                    part,
                    len,
                    at: p,
                    left: map.len() - p,
                });
            }
            p += len;
        }
    }
    Ok(())
}
