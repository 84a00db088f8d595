//! Reading recordings back, tolerantly: a file without its summary (a recorder killed with -9)
//! is read up to its last complete chunk; a missing, truncated, corrupt or foreign file is a
//! clear error, never a panic. Declared record lengths are checked against the file's size
//! before the mcap crate sees them, and any panic inside it is caught at this boundary.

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

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReadError {
    /// Not an MCAP file at all.
    #[error("{0}: not an MCAP file (no MCAP magic at its start)")]
    NotMcap(String),
    /// An MCAP file, but not an auvms recording.
    #[error("{0}: an MCAP file, but not an auvms recording (no auvms channels or metadata)")]
    Foreign(String),
    /// A record that cannot be one: an opcode MCAP does not define.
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
}

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const OP_FOOTER: u8 = 0x02;
const OP_CHUNK: u8 = 0x06;
/// The largest chunk this reader decompresses, bytes (the recorder writes chunks of about
/// 4 MiB or one second, whichever comes first).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;
/// The largest compression ratio believed of a chunk: a declared size beyond it is a corrupt
/// length, not data (the mcap crate allocates what a chunk declares before decompressing).
pub const MAX_CHUNK_RATIO: u64 = 1000;

/// Checks a chunk record's declared uncompressed size against its compressed size and
/// [`MAX_CHUNK_BYTES`], before the mcap crate allocates it; returns the declared size.
fn check_chunk(body: &[u8]) -> Result<u64, String> {
    let u64_at = |i: usize| -> Option<u64> {
        let b = body.get(i..i + 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Some(u64::from_le_bytes(a))
    };
    let too_short = || "chunk record too short for its header".to_string();
    let uncompressed = u64_at(16).ok_or_else(too_short)?;
    let name_len = body
        .get(28..32)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
        .ok_or_else(too_short)?;
    let name = body.get(32..32 + name_len).ok_or_else(too_short)?;
    let records = u64_at(32 + name_len).ok_or_else(too_short)?;
    if records > (body.len() - 40 - name_len) as u64 {
        return Err(format!(
            "chunk declares {records} bytes of records in a record of {} bytes",
            body.len()
        ));
    }
    let limit = if name.is_empty() {
        records
    } else {
        records
            .saturating_mul(MAX_CHUNK_RATIO)
            .saturating_add(64 << 10)
            .min(MAX_CHUNK_BYTES)
    };
    if uncompressed > limit {
        return Err(format!(
            "chunk declares {uncompressed} bytes uncompressed from {records} bytes{} (at most \
             {limit} are read)",
            if name.is_empty() { "" } else { " compressed" }
        ));
    }
    Ok(uncompressed)
}
/// The highest opcode MCAP defines (data end); 0x80 and above are private records.
const OP_LAST: u8 = 0x0F;

/// Checks every top-level record's declared length against the file, and every chunk's
/// declared uncompressed size; returns the byte count of complete records, whether the file
/// ends with its footer and magic, and the largest declared uncompressed chunk size.
fn scan(name: &str, bytes: &[u8]) -> Result<(usize, bool, u64), ReadError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(ReadError::NotMcap(name.to_string()));
    }
    let mut pos = MAGIC.len();
    let mut largest = 0u64;
    loop {
        if bytes.len() - pos < 9 {
            return Ok((pos, false, largest));
        }
        let op = bytes[pos];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&bytes[pos + 1..pos + 9]);
        let len = u64::from_le_bytes(len_bytes);
        if op == 0 || (op > OP_LAST && op < 0x80) {
            return Err(ReadError::Corrupt {
                file: name.to_string(),
                offset: pos as u64,
                message: format!("record opcode {op:#04x} is not an MCAP record"),
            });
        }
        let left = (bytes.len() - pos - 9) as u64;
        if len > left {
            // A record that runs past the end: the file was cut off (a recorder killed with
            // -9, a copy interrupted). Everything before it is read.
            return Ok((pos, false, largest));
        }
        if op == OP_CHUNK {
            let size = check_chunk(&bytes[pos + 9..pos + 9 + len as usize]).map_err(|message| {
                ReadError::Corrupt {
                    file: name.to_string(),
                    offset: pos as u64,
                    message,
                }
            })?;
            largest = largest.max(size);
        }
        pos += 9 + len as usize;
        if op == OP_FOOTER {
            let ends = bytes.len() - pos == MAGIC.len() && &bytes[pos..] == MAGIC;
            return Ok((pos, ends, largest));
        }
    }
}

/// Reads every record of `body` (the complete part of a file) with the mcap crate's sans-I/O
/// reader, under a record length limit, collecting channels, messages and the auvms metadata.
/// `complete`: whether the file ended cleanly (else an error ends the read, keeping what came
/// before it).
fn read_records(
    body: &[u8],
    complete: bool,
    record_limit: usize,
) -> Result<Recording, mcap::McapError> {
    use mcap::records::Record;
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(record_limit)
            .with_skip_end_magic(!complete),
    );
    let mut rest = body;
    let mut schemas: std::collections::HashMap<u16, String> = std::collections::HashMap::new();
    let mut channels: std::collections::HashMap<u16, (String, Option<String>)> =
        std::collections::HashMap::new();
    let mut rec = Recording {
        messages: Vec::new(),
        metadata: std::collections::BTreeMap::new(),
        complete,
    };
    let mut step = |opcode: u8, data: &[u8], rec: &mut Recording| -> Result<(), mcap::McapError> {
        match mcap::parse_record(opcode, data)? {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = (c.schema_id != 0)
                    .then(|| schemas.get(&c.schema_id).cloned())
                    .flatten();
                if c.schema_id != 0 && schema.is_none() {
                    return Err(mcap::McapError::UnknownSchema(c.topic, c.schema_id));
                }
                channels.insert(c.id, (c.topic, schema));
            }
            Record::Message { header, data } => {
                let (topic, schema) =
                    channels
                        .get(&header.channel_id)
                        .ok_or(mcap::McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        ))?;
                rec.messages.push(RecordedMessage {
                    topic: topic.clone(),
                    schema: schema.clone(),
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) if m.name == "auvms" => rec.metadata = m.metadata,
            _ => {}
        }
        Ok(())
    };
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                if let Err(e) = step(opcode, data, &mut rec) {
                    if complete {
                        return Err(e);
                    }
                    break;
                }
            }
            // A cut-off file ends in a partial record: keep what came before it.
            Err(_) if !complete => break,
            Err(e) => return Err(e),
        }
    }
    Ok(rec)
}

/// Reads a recording from its bytes; `name` is used in errors.
pub fn read_recording(name: &str, bytes: &[u8]) -> Result<Recording, ReadError> {
    let (good, complete, largest_chunk) = scan(name, bytes)?;
    let body = &bytes[..if complete { bytes.len() } else { good }];
    let mcap_err = |e: String| ReadError::Mcap {
        file: name.to_string(),
        message: e,
    };
    // No record can be longer than the file, or than the largest chunk it is in.
    let limit = body
        .len()
        .max(usize::try_from(largest_chunk).unwrap_or(usize::MAX));
    let result = std::panic::catch_unwind(|| read_records(body, complete, limit));
    let rec = match result {
        Ok(r) => r.map_err(|e| mcap_err(e.to_string()))?,
        Err(_) => {
            return Err(mcap_err(
                "the MCAP reader failed on this file (it is corrupt)".into(),
            ))
        }
    };
    if rec.metadata.is_empty() && !rec.messages.iter().any(|m| m.topic.starts_with("auvms/")) {
        return Err(ReadError::Foreign(name.to_string()));
    }
    Ok(rec)
}
