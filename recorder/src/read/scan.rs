//! The first pass over a file's bytes: every top-level record's declared length checked
//! against the file, every chunk's header against the memory budget, before the mcap crate
//! sees anything.

use super::ReadError;

pub(super) const MAGIC: &[u8] = b"\x89MCAP0\r\n";
pub(super) const OP_FOOTER: u8 = 0x02;
pub(super) const OP_CHUNK: u8 = 0x06;
/// The highest opcode MCAP defines (data end); 0x80 and above are private records.
pub(super) const OP_LAST: u8 = 0x0F;
/// Opcode and length in front of every record, bytes.
pub(super) const RECORD_PREFIX_BYTES: usize = 9;
/// Where a chunk record's uncompressed size is, from the record's opcode: after the opcode,
/// the length, and the start and end times.
pub(super) const CHUNK_UNCOMPRESSED_SIZE_AT: usize = RECORD_PREFIX_BYTES + 16;

/// The largest uncompressed size a chunk may declare, bytes: 256 MiB, whatever its compressed
/// size. A chunk declaring more is corrupt (checked before anything is decompressed). The
/// recorder's chunks stay far below it (see `RecorderOptions::chunk_max_bytes`). See the
/// module's memory budget.
pub const MAX_CHUNK_UNCOMPRESSED_BYTES: u64 = 256 << 20;

/// The most chunk data one read decompresses, bytes: 8 GiB, the sum of the uncompressed sizes
/// its chunks declare (checked before anything is decompressed). A read returns every message
/// in memory, so this bounds what a small file can make it decompress; a file over it is
/// [`ReadError::TooLarge`].
pub const MAX_READ_UNCOMPRESSED_BYTES: u64 = 8 << 30;

/// A chunk record's header, as checked by [`check_chunk`].
#[derive(Debug, Clone, Copy)]
pub(super) struct ChunkHeader {
    /// The declared uncompressed size of its records, bytes.
    pub(super) uncompressed_bytes: u64,
    /// The declared CRC32 of the uncompressed records (0: none).
    pub(super) crc: u32,
    /// Whether the records are compressed.
    pub(super) compressed: bool,
    /// The header's own size, bytes.
    pub(super) header_bytes: usize,
}

/// Checks a chunk record's header against its record and the budget
/// ([`MAX_CHUNK_UNCOMPRESSED_BYTES`]), before the mcap crate sees it.
pub(super) fn check_chunk(body: &[u8]) -> Result<ChunkHeader, String> {
    let u64_at = |i: usize| -> Option<u64> {
        let b = body.get(i..i + 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Some(u64::from_le_bytes(a))
    };
    let u32_at = |i: usize| -> Option<u32> {
        let b = body.get(i..i + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let too_short = || "chunk record too short for its header".to_string();
    let uncompressed = u64_at(16).ok_or_else(too_short)?;
    let crc = u32_at(24).ok_or_else(too_short)?;
    let name_len = u32_at(28).ok_or_else(too_short)? as usize;
    let name = body
        .get(32..32usize.saturating_add(name_len))
        .ok_or_else(too_short)?;
    let records = u64_at(32 + name_len).ok_or_else(too_short)?;
    let header_bytes = 40 + name_len;
    if records > (body.len() - header_bytes) as u64 {
        return Err(format!(
            "chunk declares {records} bytes of records in a record of {} bytes",
            body.len()
        ));
    }
    if uncompressed > MAX_CHUNK_UNCOMPRESSED_BYTES {
        return Err(format!(
            "chunk declares {uncompressed} bytes uncompressed from {records} bytes{} (at most \
             {MAX_CHUNK_UNCOMPRESSED_BYTES} are read)",
            if name.is_empty() { "" } else { " compressed" }
        ));
    }
    if name.is_empty() && uncompressed != records {
        return Err(format!(
            "uncompressed chunk declares {uncompressed} bytes uncompressed for {records} bytes \
             of records"
        ));
    }
    Ok(ChunkHeader {
        uncompressed_bytes: uncompressed,
        crc,
        compressed: !name.is_empty(),
        header_bytes,
    })
}

/// The opcode and declared length of the record at `pos`, if its prefix is in `bytes`.
pub(super) fn prefix_at(bytes: &[u8], pos: usize) -> Option<(u8, u64)> {
    let b = bytes.get(pos..pos.checked_add(RECORD_PREFIX_BYTES)?)?;
    let mut len = [0u8; 8];
    len.copy_from_slice(&b[1..]);
    Some((b[0], u64::from_le_bytes(len)))
}

/// Whether no complete record starts at `pos` (the file ends there, or in a record).
pub(super) fn ends_at(bytes: &[u8], pos: usize) -> bool {
    match prefix_at(bytes, pos) {
        None => true,
        Some((_, len)) => len > (bytes.len() - pos - RECORD_PREFIX_BYTES) as u64,
    }
}

/// The top-level layout of a file, as checked by [`scan`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Layout {
    /// The byte count of the complete records to read (through the footer if there is one).
    pub(super) end: usize,
    /// Whether the file ends with its footer and magic.
    pub(super) complete: bool,
    /// The record length limit inside chunks: the largest chunk's declared uncompressed size
    /// or header, bytes.
    pub(super) chunk_limit: usize,
}

/// Checks every top-level record's declared length against the file, every chunk's header
/// against the budget, and the sum of the chunks' declared sizes against
/// [`MAX_READ_UNCOMPRESSED_BYTES`].
///
/// A file without its footer may end in a partial record (a recorder killed with -9, or
/// stopped by a full disk); its last complete record may be a chunk whose header was being
/// written when the writing stopped (the header is written last, over a placeholder): such a
/// chunk ends the read too, rather than making the file corrupt.
pub(super) fn scan(name: &str, bytes: &[u8]) -> Result<Layout, ReadError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(ReadError::NotMcap(name.to_string()));
    }
    let mut pos = MAGIC.len();
    let mut chunk_limit = 0usize;
    let mut total = 0u64;
    let cut = |pos: usize, chunk_limit: usize| Layout {
        end: pos,
        complete: false,
        chunk_limit,
    };
    loop {
        let Some((op, len)) = prefix_at(bytes, pos) else {
            return Ok(cut(pos, chunk_limit));
        };
        if op == 0 || (op > OP_LAST && op < 0x80) {
            return Err(ReadError::Corrupt {
                file: name.to_string(),
                offset: pos as u64,
                message: format!("record opcode {op:#04x} is not an MCAP record"),
            });
        }
        let left = (bytes.len() - pos - RECORD_PREFIX_BYTES) as u64;
        if len > left {
            // A record that runs past the end: the file was cut off (a recorder killed with
            // -9, a full disk, a copy interrupted). Everything before it is read.
            return Ok(cut(pos, chunk_limit));
        }
        let end = pos + RECORD_PREFIX_BYTES + len as usize;
        if op == OP_CHUNK {
            match check_chunk(&bytes[pos + RECORD_PREFIX_BYTES..end]) {
                Ok(h) => {
                    total = total.saturating_add(h.uncompressed_bytes);
                    if total > MAX_READ_UNCOMPRESSED_BYTES {
                        return Err(ReadError::TooLarge {
                            file: name.to_string(),
                            offset: pos as u64,
                            limit_bytes: MAX_READ_UNCOMPRESSED_BYTES,
                        });
                    }
                    // Within the budget, so within usize.
                    let size = usize::try_from(h.uncompressed_bytes).unwrap_or(usize::MAX);
                    chunk_limit = chunk_limit.max(size).max(h.header_bytes);
                }
                // The chunk being closed when the writing stopped.
                Err(_) if ends_at(bytes, end) => return Ok(cut(pos, chunk_limit)),
                Err(message) => {
                    return Err(ReadError::Corrupt {
                        file: name.to_string(),
                        offset: pos as u64,
                        message,
                    })
                }
            }
        }
        pos = end;
        if op == OP_FOOTER {
            let complete = bytes.len() - pos == MAGIC.len() && &bytes[pos..] == MAGIC;
            return Ok(Layout {
                end: pos,
                complete,
                chunk_limit,
            });
        }
    }
}
