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
/// The highest opcode MCAP defines (data end); 0x80 and above are private records.
const OP_LAST: u8 = 0x0F;

/// Checks every top-level record's declared length against the file; returns the byte count
/// of complete records and whether the file ends with its footer and magic.
fn scan(name: &str, bytes: &[u8]) -> Result<(usize, bool), ReadError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(ReadError::NotMcap(name.to_string()));
    }
    let mut pos = MAGIC.len();
    loop {
        if bytes.len() - pos < 9 {
            return Ok((pos, false));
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
            return Ok((pos, false));
        }
        pos += 9 + len as usize;
        if op == OP_FOOTER {
            let ends = bytes.len() - pos == MAGIC.len() && &bytes[pos..] == MAGIC;
            return Ok((pos, ends));
        }
    }
}

/// Reads a recording from its bytes; `name` is used in errors.
pub fn read_recording(name: &str, bytes: &[u8]) -> Result<Recording, ReadError> {
    let (good, complete) = scan(name, bytes)?;
    let body = &bytes[..if complete { bytes.len() } else { good }];
    let mcap_err = |e: String| ReadError::Mcap {
        file: name.to_string(),
        message: e,
    };
    let result = std::panic::catch_unwind(|| -> Result<Recording, ReadError> {
        let options = if complete {
            enumset::EnumSet::empty()
        } else {
            enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic)
        };
        let mut messages = Vec::new();
        let stream = mcap::MessageStream::new_with_options(body, options)
            .map_err(|e| mcap_err(e.to_string()))?;
        for m in stream {
            match m {
                Ok(m) => messages.push(RecordedMessage {
                    topic: m.channel.topic.clone(),
                    schema: m.channel.schema.as_ref().map(|s| s.name.clone()),
                    log_time_ns: m.log_time,
                    publish_time_ns: m.publish_time,
                    data: m.data.into_owned(),
                }),
                // A cut-off file ends in a partial record: keep what came before it.
                Err(_) if !complete => break,
                Err(e) => return Err(mcap_err(e.to_string())),
            }
        }
        let mut metadata = std::collections::BTreeMap::new();
        for rec in mcap::read::LinearReader::new_with_options(body, options)
            .map_err(|e| mcap_err(e.to_string()))?
        {
            match rec {
                Ok(mcap::records::Record::Metadata(m)) if m.name == "auvms" => {
                    metadata = m.metadata
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
        Ok(Recording {
            messages,
            metadata,
            complete,
        })
    });
    let rec = match result {
        Ok(r) => r?,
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
