//! Recovering a cut-off recording (a recorder killed with -9, or stopped by a full disk): read
//! tolerantly to its last complete chunk, and written again as a complete MCAP file, with a
//! summary and index, that indexed readers open.

use std::borrow::Cow;
use std::io::{Seek, Write};

use crate::read::{read_contents, ReadError};
use crate::MESSAGE_RECORD_OVERHEAD_BYTES;

/// The uncompressed size of the recovered file's chunks, bytes: 1 MiB of messages (a chunk
/// holding one larger message holds that one only).
const RECOVER_CHUNK_BYTES: u64 = 1 << 20;

/// What [`recover`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecoverReport {
    /// Messages written (every message of the input's complete chunks).
    pub messages: u64,
    /// Channels written.
    pub channels: u64,
    /// Schemas written.
    pub schemas: u64,
    /// Metadata records written.
    pub metadata: u64,
    /// Attachments written.
    pub attachments: u64,
    /// Whether the input was already complete (it ended with its summary and footer).
    pub already_complete: bool,
    /// Bytes at the end of the input that were not recovered: the partial chunk (or record)
    /// it was cut in, and anything after a bad record. 0 for a complete input.
    pub dropped_bytes: u64,
}

/// Reads the recording `bytes` tolerantly to its last complete chunk (see
/// [`crate::read_recording`]; `name` is used in errors) and writes it to `out` as a complete
/// MCAP file: the same header, metadata records, attachments, schemas and channels (same IDs,
/// names, topics, encodings, data and channel metadata), and every message with its exact log
/// time, publish time, sequence and bytes, in file order, in zstd chunks, then the summary and
/// index. A complete input is copied the same way.
pub fn recover(
    name: &str,
    bytes: &[u8],
    out: impl Write + Seek,
) -> Result<RecoverReport, ReadError> {
    let c = read_contents(name, bytes)?;
    if !c.is_auvms() {
        return Err(ReadError::Foreign(name.to_string()));
    }
    let failed = |e: mcap::McapError| ReadError::Write {
        file: name.to_string(),
        message: e.to_string(),
    };
    let (profile, library) = match &c.header {
        Some(h) => (h.profile.clone(), h.library.clone()),
        None => ("auvms".to_string(), String::new()),
    };
    let mut w = mcap::WriteOptions::new()
        .profile(profile)
        .library(library)
        .compression(Some(mcap::Compression::Zstd))
        // Chunks are closed below, by size.
        .chunk_size(None)
        .create(out)
        .map_err(failed)?;
    for m in &c.metadata {
        w.write_metadata(m).map_err(failed)?;
    }
    for a in &c.attachments {
        w.attach(&mcap::Attachment {
            log_time: a.header.log_time,
            create_time: a.header.create_time,
            name: a.header.name.clone(),
            media_type: a.header.media_type.clone(),
            data: Cow::Borrowed(&a.data),
        })
        .map_err(failed)?;
    }
    for (id, s) in c
        .schema_order
        .iter()
        .filter_map(|id| Some((*id, c.schemas.get(id)?)))
    {
        w.add_schema_with_id(id, &s.name, &s.encoding, &s.data)
            .map_err(failed)?;
    }
    for ch in c.channel_order.iter().filter_map(|id| c.channels.get(id)) {
        w.add_channel_with_id(
            ch.id,
            ch.schema_id,
            &ch.topic,
            &ch.message_encoding,
            &ch.metadata,
        )
        .map_err(failed)?;
    }
    let mut chunk_bytes = 0u64;
    for m in &c.messages {
        let record = m.data.len() as u64 + MESSAGE_RECORD_OVERHEAD_BYTES;
        if chunk_bytes > 0 && chunk_bytes + record > RECOVER_CHUNK_BYTES {
            w.flush().map_err(failed)?;
            chunk_bytes = 0;
        }
        w.write_to_known_channel(&m.header, &m.data)
            .map_err(failed)?;
        chunk_bytes += record;
    }
    w.finish().map_err(failed)?;
    w.into_inner()
        .flush()
        .map_err(|e| failed(mcap::McapError::Io(e)))?;
    Ok(RecoverReport {
        messages: c.messages.len() as u64,
        channels: c.channel_order.len() as u64,
        schemas: c.schema_order.len() as u64,
        metadata: c.metadata.len() as u64,
        attachments: c.attachments.len() as u64,
        already_complete: c.complete,
        dropped_bytes: (bytes.len() - c.read_bytes) as u64,
    })
}
