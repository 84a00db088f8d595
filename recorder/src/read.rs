//! Reading recordings back, tolerantly: a file without its summary (a recorder killed with -9,
//! or stopped by a full disk) is read up to its last complete chunk; a missing, truncated,
//! corrupt or foreign file is a clear error, never a panic. Declared record lengths are checked
//! against the file's size, and declared chunk sizes against a memory budget, before the mcap
//! crate sees them, and any panic inside it is caught at this boundary.
//!
//! # Memory budget
//!
//! - A chunk may declare at most [`MAX_CHUNK_UNCOMPRESSED_BYTES`] (256 MiB) uncompressed,
//!   whatever its compressed size (a flood of identical messages compresses past 1000:1). A
//!   chunk declaring more is corrupt; this is checked before anything is decompressed.
//! - All the chunks of one read may declare at most [`MAX_READ_UNCOMPRESSED_BYTES`] (8 GiB)
//!   in all, checked before anything is decompressed too.
//! - Decompression is streamed, one record at a time, by the mcap crate's sans-I/O reader under
//!   a record length limit (the largest chunk the file declares, at most 256 MiB): a corrupt
//!   length inside a chunk fails there, and no more than one record's worth of decompressed
//!   data is held beside the messages read.
//! - Decompression stops at the size the chunk declares. A chunk that decompresses to more or
//!   fewer bytes than it declares is corrupt (its CRC, when it has one, checks every byte; a
//!   compressed chunk without a CRC is decompressed one byte past its declared size to check
//!   that it ends there).
//! - A chunk's records are taken only once the whole chunk has been read and checked.

use std::collections::{BTreeMap, HashMap};
use std::panic::{catch_unwind, AssertUnwindSafe};

use mcap::records::{self, Record};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// A message read back.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    /// The channel's topic (the key expression).
    pub topic: String,
    /// The schema name (the message type), if the channel has one.
    pub schema: Option<String>,
    /// Receive time, ns.
    pub log_time_ns: u64,
    /// The header's stamp (typed channels) or the receive time, ns.
    pub publish_time_ns: u64,
    /// The exact payload bytes.
    pub data: Vec<u8>,
}

/// A recording read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Every message, in file order.
    pub messages: Vec<RecordedMessage>,
    /// The `auvms` metadata record.
    pub metadata: std::collections::BTreeMap<String, String>,
    /// Whether the file ended cleanly with its summary (false: cut off, read to the last chunk).
    pub complete: bool,
}

/// Why a recording could not be read (or recovered).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReadError {
    /// Not an MCAP file at all.
    #[error("{0}: not an MCAP file (no MCAP magic at its start)")]
    NotMcap(String),
    /// An MCAP file, but not an auvms recording.
    #[error("{0}: an MCAP file, but not an auvms recording (no auvms channels or metadata)")]
    Foreign(String),
    /// A record that cannot be one: an opcode MCAP does not define, a chunk over the memory
    /// budget, a chunk that does not decompress to what it declares.
    #[error("{file}: corrupt at byte {offset}: {message}")]
    Corrupt {
        /// The file.
        file: String,
        /// Where.
        offset: u64,
        /// What is wrong.
        message: String,
    },
    /// The mcap reader failed.
    #[error("{file}: {message}")]
    Mcap {
        /// The file.
        file: String,
        /// Its error.
        message: String,
    },
    /// The chunks of the file declare more than [`MAX_READ_UNCOMPRESSED_BYTES`] in all.
    #[error(
        "{file}: its chunks declare more than {limit_bytes} bytes uncompressed in all (at byte \
         {offset}); a read decompresses at most that"
    )]
    TooLarge {
        /// The file.
        file: String,
        /// Where the budget ran out (the chunk that exceeds it).
        offset: u64,
        /// The budget, [`MAX_READ_UNCOMPRESSED_BYTES`].
        limit_bytes: u64,
    },
    /// Writing a recovered file failed.
    #[error("{file}: writing the recovered recording: {message}")]
    Write {
        /// The file being recovered.
        file: String,
        /// The writer's error.
        message: String,
    },
}

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;
/// The highest opcode MCAP defines (data end); 0x80 and above are private records.
const OP_LAST: u8 = 0x0F;
/// Opcode and length in front of every record, bytes.
const RECORD_PREFIX_BYTES: usize = 9;
/// Where a chunk record's uncompressed size is, from the record's opcode: after the opcode,
/// the length, and the start and end times.
const CHUNK_UNCOMPRESSED_SIZE_AT: usize = RECORD_PREFIX_BYTES + 16;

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
struct ChunkHeader {
    /// The declared uncompressed size of its records, bytes.
    uncompressed_bytes: u64,
    /// The declared CRC32 of the uncompressed records (0: none).
    crc: u32,
    /// Whether the records are compressed.
    compressed: bool,
    /// The header's own size, bytes.
    header_bytes: usize,
}

/// Checks a chunk record's header against its record and the budget
/// ([`MAX_CHUNK_UNCOMPRESSED_BYTES`]), before the mcap crate sees it.
fn check_chunk(body: &[u8]) -> Result<ChunkHeader, String> {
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
fn prefix_at(bytes: &[u8], pos: usize) -> Option<(u8, u64)> {
    let b = bytes.get(pos..pos.checked_add(RECORD_PREFIX_BYTES)?)?;
    let mut len = [0u8; 8];
    len.copy_from_slice(&b[1..]);
    Some((b[0], u64::from_le_bytes(len)))
}

/// Whether no complete record starts at `pos` (the file ends there, or in a record).
fn ends_at(bytes: &[u8], pos: usize) -> bool {
    match prefix_at(bytes, pos) {
        None => true,
        Some((_, len)) => len > (bytes.len() - pos - RECORD_PREFIX_BYTES) as u64,
    }
}

/// The top-level layout of a file, as checked by [`scan`].
#[derive(Debug, Clone, Copy)]
struct Layout {
    /// The byte count of the complete records to read (through the footer if there is one).
    end: usize,
    /// Whether the file ends with its footer and magic.
    complete: bool,
    /// The record length limit inside chunks: the largest chunk's declared uncompressed size
    /// or header, bytes.
    chunk_limit: usize,
}

/// Checks every top-level record's declared length against the file, every chunk's header
/// against the budget, and the sum of the chunks' declared sizes against
/// [`MAX_READ_UNCOMPRESSED_BYTES`].
///
/// A file without its footer may end in a partial record (a recorder killed with -9, or
/// stopped by a full disk); its last complete record may be a chunk whose header was being
/// written when the writing stopped (the header is written last, over a placeholder): such a
/// chunk ends the read too, rather than making the file corrupt.
fn scan(name: &str, bytes: &[u8]) -> Result<Layout, ReadError> {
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

/// A schema read back.
#[derive(Debug, Clone)]
pub(crate) struct SchemaData {
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A message read back, as recorded.
#[derive(Debug, Clone)]
pub(crate) struct MessageData {
    pub header: records::MessageHeader,
    pub data: Vec<u8>,
}

/// An attachment read back.
#[derive(Debug, Clone)]
pub(crate) struct AttachmentData {
    pub header: records::AttachmentHeader,
    pub data: Vec<u8>,
}

/// Everything read from a file, as recorded: what a rewrite needs.
#[derive(Debug, Default)]
pub(crate) struct Contents {
    /// The header record (profile, library).
    pub header: Option<records::Header>,
    pub schemas: HashMap<u16, SchemaData>,
    /// Schema IDs in file order.
    pub schema_order: Vec<u16>,
    pub channels: HashMap<u16, records::Channel>,
    /// Channel IDs in file order.
    pub channel_order: Vec<u16>,
    /// Every metadata record, in file order.
    pub metadata: Vec<records::Metadata>,
    pub attachments: Vec<AttachmentData>,
    /// Every message, in file order.
    pub messages: Vec<MessageData>,
    /// Whether the file ended cleanly with its summary.
    pub complete: bool,
    /// The byte count of the file that was read (the rest is a partial or bad record).
    pub read_bytes: usize,
}

/// Where [`Contents`] stood before a chunk, to take the chunk back if it turns out bad.
#[derive(Debug, Clone, Copy)]
struct Mark {
    schemas: usize,
    channels: usize,
    metadata: usize,
    attachments: usize,
    messages: usize,
}

impl Contents {
    fn mark(&self) -> Mark {
        Mark {
            schemas: self.schema_order.len(),
            channels: self.channel_order.len(),
            metadata: self.metadata.len(),
            attachments: self.attachments.len(),
            messages: self.messages.len(),
        }
    }

    fn rollback(&mut self, m: Mark) {
        for id in self.schema_order.drain(m.schemas..) {
            self.schemas.remove(&id);
        }
        for id in self.channel_order.drain(m.channels..) {
            self.channels.remove(&id);
        }
        self.metadata.truncate(m.metadata);
        self.attachments.truncate(m.attachments);
        self.messages.truncate(m.messages);
    }

    /// Takes one record; a schema or channel ID defined again keeps its first definition.
    fn apply(&mut self, record: Record<'_>) -> Result<(), String> {
        match record {
            Record::Header(h) if self.header.is_none() => self.header = Some(h),
            Record::Schema { header, data }
                if header.id != 0 && !self.schemas.contains_key(&header.id) =>
            {
                self.schema_order.push(header.id);
                self.schemas.insert(
                    header.id,
                    SchemaData {
                        name: header.name,
                        encoding: header.encoding,
                        data: data.into_owned(),
                    },
                );
            }
            Record::Channel(c) => {
                if c.schema_id != 0 && !self.schemas.contains_key(&c.schema_id) {
                    return Err(mcap::McapError::UnknownSchema(c.topic, c.schema_id).to_string());
                }
                if !self.channels.contains_key(&c.id) {
                    self.channel_order.push(c.id);
                    self.channels.insert(c.id, c);
                }
            }
            Record::Message { header, data } => {
                if !self.channels.contains_key(&header.channel_id) {
                    return Err(mcap::McapError::UnknownChannel(
                        header.sequence,
                        header.channel_id,
                    )
                    .to_string());
                }
                self.messages.push(MessageData {
                    header,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) => self.metadata.push(m),
            Record::Attachment { header, data, .. } => self.attachments.push(AttachmentData {
                header,
                data: data.into_owned(),
            }),
            _ => {}
        }
        Ok(())
    }

    /// The last `auvms` metadata record's entries (empty if there is none).
    fn auvms_metadata(&self) -> BTreeMap<String, String> {
        self.metadata
            .iter()
            .rev()
            .find(|m| m.name == "auvms")
            .map(|m| m.metadata.clone())
            .unwrap_or_default()
    }

    /// Whether this is an auvms recording: auvms metadata, or auvms channels with messages.
    pub(crate) fn is_auvms(&self) -> bool {
        if !self.auvms_metadata().is_empty() {
            return true;
        }
        self.messages.iter().any(|m| {
            self.channels
                .get(&m.header.channel_id)
                .is_some_and(|c| c.topic.starts_with("auvms/"))
        })
    }

    fn into_recording(self) -> Recording {
        let metadata = self.auvms_metadata();
        let names: HashMap<u16, (&str, Option<&str>)> = self
            .channels
            .iter()
            .map(|(id, c)| {
                let schema = (c.schema_id != 0)
                    .then(|| self.schemas.get(&c.schema_id).map(|s| s.name.as_str()))
                    .flatten();
                (*id, (c.topic.as_str(), schema))
            })
            .collect();
        let messages = self
            .messages
            .into_iter()
            .filter_map(|m| {
                let (topic, schema) = names.get(&m.header.channel_id)?;
                Some(RecordedMessage {
                    topic: topic.to_string(),
                    schema: schema.map(str::to_string),
                    log_time_ns: m.header.log_time,
                    publish_time_ns: m.header.publish_time,
                    data: m.data,
                })
            })
            .collect();
        Recording {
            messages,
            metadata,
            complete: self.complete,
        }
    }
}

/// Feeds `record[*fed..]` to `reader` for a read request of `need` bytes; with `patch`, the
/// chunk's declared uncompressed size is replaced by that value on the way.
fn feed(
    reader: &mut LinearReader,
    record: &[u8],
    fed: &mut usize,
    need: usize,
    patch: Option<u64>,
) {
    let n = need.max(1).min(record.len() - *fed);
    let start = *fed;
    let dst = reader.insert(n);
    dst.copy_from_slice(&record[start..start + n]);
    if let Some(size) = patch {
        let size = size.to_le_bytes();
        for (i, b) in size.iter().enumerate() {
            let at = CHUNK_UNCOMPRESSED_SIZE_AT + i;
            if (start..start + n).contains(&at) {
                dst[at - start] = *b;
            }
        }
    }
    reader.notify_read(n);
    *fed += n;
}

/// Reads the chunks of a file, one at a time.
struct Chunks {
    /// For chunks with a CRC: one reader for all of them, checking each chunk's CRC (which
    /// checks that it decompresses to exactly what it declares).
    checked: Option<LinearReader>,
    /// The record length limit inside chunks.
    limit: usize,
}

impl Chunks {
    fn new(limit: usize) -> Self {
        Self {
            checked: None,
            limit,
        }
    }

    fn options(limit: usize) -> LinearReaderOptions {
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(limit)
    }

    /// Reads the chunk `record` (opcode and length included) into `c`.
    fn read(&mut self, record: &[u8], h: &ChunkHeader, c: &mut Contents) -> Result<(), String> {
        if h.compressed && h.crc == 0 {
            return Self::read_unchecked(record, h, c);
        }
        let limit = self.limit;
        let reader = self.checked.get_or_insert_with(|| {
            LinearReader::new_with_options(Self::options(limit).with_validate_chunk_crcs(true))
        });
        let declared = h.uncompressed_bytes;
        let (mut fed, mut got) = (0usize, 0u64);
        loop {
            match reader.next_event() {
                None => return Err("the chunk reader stopped inside the chunk".into()),
                Some(Err(e)) => return Err(format!("chunk: {e}")),
                Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                    if fed == record.len() {
                        // The chunk is read, CRC checked, and the reader asks for the next.
                        return if got == declared {
                            Ok(())
                        } else {
                            Err(format!(
                                "chunk records end after {got} of the {declared} bytes it declares"
                            ))
                        };
                    }
                    feed(reader, record, &mut fed, need, None);
                }
                Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                    got += (RECORD_PREFIX_BYTES + data.len()) as u64;
                    c.apply(mcap::parse_record(opcode, data).map_err(|e| e.to_string())?)?;
                }
            }
        }
    }

    /// Reads a compressed chunk without a CRC: with a reader of its own, told that the chunk
    /// holds one byte more than it declares, so that decompressing stops with no more data
    /// exactly at the declared size when the chunk is what it declares.
    fn read_unchecked(record: &[u8], h: &ChunkHeader, c: &mut Contents) -> Result<(), String> {
        let declared = h.uncompressed_bytes;
        let probe = declared + 1;
        let limit = usize::try_from(probe)
            .unwrap_or(usize::MAX)
            .max(h.header_bytes);
        let mut reader = LinearReader::new_with_options(Self::options(limit));
        let (mut fed, mut got) = (0usize, 0u64);
        loop {
            match reader.next_event() {
                None => return Err("the chunk reader stopped inside the chunk".into()),
                Some(Err(e)) => {
                    return match e {
                        mcap::McapError::DecompressionError(m)
                            if got == declared && m == "decompressor made no progress" =>
                        {
                            Ok(())
                        }
                        _ if got == declared => Err(format!(
                            "chunk decompresses to more than the {declared} bytes it declares"
                        )),
                        e => Err(format!("chunk: {e}")),
                    }
                }
                Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                    if fed == record.len() {
                        return Err("chunk records run past the chunk".into());
                    }
                    feed(&mut reader, record, &mut fed, need, Some(probe));
                }
                Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                    got += (RECORD_PREFIX_BYTES + data.len()) as u64;
                    if got > declared {
                        return Err(format!(
                            "chunk decompresses to more than the {declared} bytes it declares"
                        ));
                    }
                    c.apply(mcap::parse_record(opcode, data).map_err(|e| e.to_string())?)?;
                }
            }
        }
    }
}

/// Reads the records of `bytes[..layout.end]` into [`Contents`]. In a file that ended cleanly
/// any bad record is an error; in a cut-off file it ends the read, keeping the complete chunks
/// and records before it.
fn walk(name: &str, bytes: &[u8], layout: &Layout) -> Result<Contents, ReadError> {
    let mut c = Contents {
        complete: layout.complete,
        ..Contents::default()
    };
    let mut chunks = Chunks::new(layout.chunk_limit);
    let mut pos = MAGIC.len();
    while let Some((op, len)) = prefix_at(bytes, pos) {
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|l| (pos + RECORD_PREFIX_BYTES).checked_add(l))
            .filter(|e| *e <= layout.end)
        else {
            break;
        };
        let record = &bytes[pos..end];
        let mark = c.mark();
        let result = if op == OP_CHUNK {
            check_chunk(&record[RECORD_PREFIX_BYTES..])
                .and_then(|h| chunks.read(record, &h, &mut c))
        } else {
            mcap::parse_record(op, &record[RECORD_PREFIX_BYTES..])
                .map_err(|e| e.to_string())
                .and_then(|r| c.apply(r))
        };
        if let Err(message) = result {
            c.rollback(mark);
            if layout.complete {
                return Err(ReadError::Corrupt {
                    file: name.to_string(),
                    offset: pos as u64,
                    message,
                });
            }
            break;
        }
        pos = end;
    }
    c.read_bytes = if layout.complete { bytes.len() } else { pos };
    Ok(c)
}

/// Reads everything of a file, tolerantly (see the module's documentation).
pub(crate) fn read_contents(name: &str, bytes: &[u8]) -> Result<Contents, ReadError> {
    let layout = scan(name, bytes)?;
    match catch_unwind(AssertUnwindSafe(|| walk(name, bytes, &layout))) {
        Ok(r) => r,
        Err(_) => Err(ReadError::Mcap {
            file: name.to_string(),
            message: "the MCAP reader failed on this file (it is corrupt)".into(),
        }),
    }
}

/// Reads a recording from its bytes; `name` is used in errors.
pub fn read_recording(name: &str, bytes: &[u8]) -> Result<Recording, ReadError> {
    let contents = read_contents(name, bytes)?;
    if !contents.is_auvms() {
        return Err(ReadError::Foreign(name.to_string()));
    }
    Ok(contents.into_recording())
}
