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

mod scan;

use scan::*;
pub use scan::{MAX_CHUNK_UNCOMPRESSED_BYTES, MAX_READ_UNCOMPRESSED_BYTES};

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
            self.channels.get(&m.header.channel_id).is_some_and(|c| {
                (c.topic.strip_prefix(protocol::keys::ROOT)).is_some_and(|r| r.starts_with('/'))
            })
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
