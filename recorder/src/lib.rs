//! The auvms recording core: samples received on auvms key expressions written to MCAP with
//! their exact payload bytes. No network I/O: it writes to any `Write + Seek`.
//!
//! - One channel per key expression, message encoding `json`, with the JSON Schema of its
//!   message type (schema encoding `jsonschema`), so that Foxglove can plot any field.
//! - A payload that does not decode as its key's type (or a key outside the protocol) is kept
//!   too, on a schemaless channel of its own for that key (metadata `auvms.raw = true`), so
//!   that nothing received is lost and the typed channels stay valid.
//! - Log time is the receive time; publish time is the header's stamp when the payload decodes.
//! - zstd-compressed chunks, closed when their messages reach `chunk_max_bytes` (1 MiB by
//!   default) and at least once every `chunk_interval_ns` of log time, so a process killed
//!   with -9 loses at most that much.
//! - After the first failed write (a full disk), nothing more is written: the file stays
//!   readable to its last closed chunk, and [`recover`] rewrites it as a complete file.

use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};
use std::sync::Arc;

pub mod frames;
pub mod live;
#[cfg(feature = "node")]
pub mod node;
mod output;
mod play;
mod read;
mod recover;
pub use frames::frames_of;
pub use play::{plan, PlayItem, PlayWindow, Remap};
pub use protocol::foxglove::{FrameTransform, FRAME_TRANSFORM as FRAMES_SCHEMA};
pub use read::{
    read_recording, ReadError, RecordedMessage, Recording, MAX_CHUNK_UNCOMPRESSED_BYTES,
    MAX_READ_UNCOMPRESSED_BYTES,
};
pub use recover::{recover, RecoverReport};

/// The default of [`RecorderOptions::chunk_max_bytes`]: 1 MiB.
pub const DEFAULT_CHUNK_MAX_BYTES: u64 = 1 << 20;

/// The most [`RecorderOptions::chunk_max_bytes`] can be: 128 MiB (a larger value is taken as
/// this), so that a chunk, at most this plus one message, stays within
/// [`MAX_CHUNK_UNCOMPRESSED_BYTES`] and every recording can be read back.
pub const MAX_CHUNK_MAX_BYTES: u64 = MAX_CHUNK_UNCOMPRESSED_BYTES / 2;

/// The largest payload recorded: 64 MiB ([`RecorderError::MessageTooLarge`] above it).
pub const MAX_MESSAGE_BYTES: u64 = MAX_CHUNK_UNCOMPRESSED_BYTES / 4;

/// The bytes of a message record besides its payload: opcode and length (9), channel ID (2),
/// sequence (4), log and publish times (16).
pub const MESSAGE_RECORD_OVERHEAD_BYTES: u64 = 31;

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The MCAP writer failed (format; I/O failures are [`RecorderError::WriteFailed`]).
    #[error("writing MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// Writing to the output failed: the disk is full, or another I/O error. Nothing was
    /// written after it, and every later call returns this error again: the output holds
    /// every chunk closed before the failure, then at most one partial record, so that it is
    /// read to its last closed chunk ([`read_recording`]) and [`recover`] makes it complete.
    #[error(
        "writing the recording failed after {bytes_written} bytes{}: {message}; nothing more is \
         written, and the file is readable to its last closed chunk",
        if *.disk_full { " (the disk is full)" } else { "" }
    )]
    WriteFailed {
        /// The recording's bytes on the output when the write failed.
        bytes_written: u64,
        /// Whether the disk (or the quota) is full.
        disk_full: bool,
        /// The I/O error's kind.
        kind: std::io::ErrorKind,
        /// The I/O error's message.
        message: String,
    },
    /// A payload larger than [`MAX_MESSAGE_BYTES`]: not recorded.
    #[error(
        "a payload of {bytes} bytes on {key} is over the {max_bytes} bytes a message may have"
    )]
    MessageTooLarge {
        /// The key (or topic) it came on.
        key: String,
        /// Its size, bytes.
        bytes: u64,
        /// [`MAX_MESSAGE_BYTES`].
        max_bytes: u64,
    },
}

impl RecorderError {
    fn write_failed(f: &output::Failure) -> Self {
        Self::WriteFailed {
            bytes_written: f.bytes_written,
            disk_full: f.disk_full(),
            kind: f.kind,
            message: f.message.clone(),
        }
    }
}

/// Options of a recording.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// Written as the `auvms` metadata record (configuration, version, commit, ...).
    pub metadata: BTreeMap<String, String>,
    /// Close the open chunk once this much log time has passed since the last close, ns.
    pub chunk_interval_ns: u64,
    /// Close the open chunk once its messages reach this many uncompressed bytes (payloads
    /// plus [`MESSAGE_RECORD_OVERHEAD_BYTES`] each), bytes; default
    /// [`DEFAULT_CHUNK_MAX_BYTES`] (1 MiB), at most [`MAX_CHUNK_MAX_BYTES`] (128 MiB).
    pub chunk_max_bytes: u64,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            metadata: BTreeMap::new(),
            chunk_interval_ns: 1_000_000_000,
            chunk_max_bytes: DEFAULT_CHUNK_MAX_BYTES,
        }
    }
}

/// What was recorded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordStats {
    /// Messages written.
    pub messages: u64,
    /// Of those, on schemaless (raw) channels.
    pub raw_messages: u64,
    /// Payload bytes written.
    pub bytes: u64,
    /// Channels created.
    pub channels: u64,
    /// Chunks closed before the end (by size or by time).
    pub chunks_closed: u64,
    /// Of the messages, derived frame transforms.
    pub frames: u64,
}

/// A recording in progress.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<output::Guarded<W>>,
    output: Arc<output::Status>,
    schemas: HashMap<&'static str, u16>,
    typed: HashMap<String, (u16, &'static str)>,
    raw: HashMap<String, u16>,
    frames: HashMap<String, u16>,
    frames_schema: Option<u16>,
    scratch: Vec<u8>,
    sequence: u32,
    chunk_started_ns: Option<u64>,
    chunk_interval_ns: u64,
    /// Uncompressed bytes of the messages in the open chunk.
    chunk_bytes: u64,
    chunk_max_bytes: u64,
    stats: RecordStats,
}

impl<W: Write + Seek> std::fmt::Debug for Recorder<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// The error of a writer call: [`RecorderError::WriteFailed`] once the output has failed.
fn writer_error(output: &output::Status, e: mcap::McapError) -> RecorderError {
    match output.failure() {
        Some(f) => RecorderError::write_failed(f),
        None => RecorderError::Mcap(e),
    }
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording on `w`, from where `w` is.
    pub fn new(w: W, opts: RecorderOptions) -> Result<Self, RecorderError> {
        let (w, output) = output::Guarded::new(w).map_err(|e| RecorderError::WriteFailed {
            bytes_written: 0,
            disk_full: false,
            kind: e.kind(),
            message: e.to_string(),
        })?;
        let mut writer = mcap::WriteOptions::new()
            .profile("auvms")
            .library(format!("auvms {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            // Chunks are closed here, by size and by time, and nowhere else.
            .chunk_size(None)
            .create(w)
            .map_err(|e| writer_error(&output, e))?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "auvms".into(),
                metadata: opts.metadata,
            })
            .map_err(|e| writer_error(&output, e))?;
        Ok(Self {
            writer,
            output,
            schemas: HashMap::new(),
            typed: HashMap::new(),
            raw: HashMap::new(),
            frames: HashMap::new(),
            frames_schema: None,
            scratch: Vec::with_capacity(512),
            sequence: 0,
            chunk_started_ns: None,
            chunk_interval_ns: opts.chunk_interval_ns.max(1),
            chunk_bytes: 0,
            chunk_max_bytes: opts.chunk_max_bytes.clamp(1, MAX_CHUNK_MAX_BYTES),
            stats: RecordStats::default(),
        })
    }

    /// [`RecorderError::WriteFailed`] if the output has failed: nothing more is written.
    fn check_output(&self) -> Result<(), RecorderError> {
        match self.output.failure() {
            Some(f) => Err(RecorderError::write_failed(f)),
            None => Ok(()),
        }
    }

    fn typed_channel(&mut self, key: &str, type_name: &'static str) -> Result<u16, RecorderError> {
        if let Some((id, _)) = self.typed.get(key) {
            return Ok(*id);
        }
        let schema_id = match self.schemas.get(type_name) {
            Some(id) => *id,
            None => {
                let schema = protocol::schema_of(type_name).unwrap_or(serde_json::Value::Null);
                let bytes = serde_json::to_vec(&schema).unwrap_or_default();
                let id = self
                    .writer
                    .add_schema(type_name, "jsonschema", &bytes)
                    .map_err(|e| writer_error(&self.output, e))?;
                self.schemas.insert(type_name, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("auvms.type".to_string(), type_name.to_string());
        let id = self
            .writer
            .add_channel(schema_id, key, "json", &meta)
            .map_err(|e| writer_error(&self.output, e))?;
        self.typed.insert(key.to_string(), (id, type_name));
        self.stats.channels += 1;
        Ok(id)
    }

    fn raw_channel(&mut self, key: &str) -> Result<u16, RecorderError> {
        if let Some(id) = self.raw.get(key) {
            return Ok(*id);
        }
        let mut meta = BTreeMap::new();
        meta.insert("auvms.raw".to_string(), "true".to_string());
        let id = self
            .writer
            .add_channel(0, key, "", &meta)
            .map_err(|e| writer_error(&self.output, e))?;
        self.raw.insert(key.to_string(), id);
        self.stats.channels += 1;
        Ok(id)
    }

    /// Refuses a payload over [`MAX_MESSAGE_BYTES`], and anything once the output has failed.
    fn admit(&self, key: &str, payload: &[u8]) -> Result<(), RecorderError> {
        self.check_output()?;
        if payload.len() as u64 > MAX_MESSAGE_BYTES {
            return Err(RecorderError::MessageTooLarge {
                key: key.to_string(),
                bytes: payload.len() as u64,
                max_bytes: MAX_MESSAGE_BYTES,
            });
        }
        Ok(())
    }

    /// Records one sample received on `key` at `log_time_ns`: on its key's typed channel if
    /// it decodes as the key's type, else on the key's raw channel.
    pub fn record(
        &mut self,
        key: &str,
        payload: &[u8],
        log_time_ns: u64,
    ) -> Result<(), RecorderError> {
        self.admit(key, payload)?;
        let typed = protocol::type_of_key(key).and_then(|t| {
            protocol::check_payload(t, payload)
                .ok()
                .map(|h| (t, h.stamp_ns))
        });
        match typed {
            Some((type_name, stamp_ns)) => {
                self.record_valid(key, type_name, stamp_ns, payload, log_time_ns)
            }
            None => {
                let channel_id = self.raw_channel(key)?;
                self.write(channel_id, log_time_ns, payload, log_time_ns)?;
                self.stats.raw_messages += 1;
                Ok(())
            }
        }
    }

    /// Records a sample the caller has already decoded as `type_name` (the type of `key`),
    /// whose header stamp is `stamp_ns`: [`Self::record`] without decoding it again.
    pub fn record_valid(
        &mut self,
        key: &str,
        type_name: &'static str,
        stamp_ns: u64,
        payload: &[u8],
        log_time_ns: u64,
    ) -> Result<(), RecorderError> {
        self.admit(key, payload)?;
        let channel_id = self.typed_channel(key, type_name)?;
        self.write(channel_id, stamp_ns, payload, log_time_ns)
    }

    /// Writes one message and closes the chunk when its messages reach the chunk size or it
    /// has been open for the interval.
    fn write(
        &mut self,
        channel_id: u16,
        publish_time: u64,
        payload: &[u8],
        log_time_ns: u64,
    ) -> Result<(), RecorderError> {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, payload)
            .map_err(|e| writer_error(&self.output, e))?;
        self.stats.messages += 1;
        self.stats.bytes += payload.len() as u64;
        self.chunk_bytes += payload.len() as u64 + MESSAGE_RECORD_OVERHEAD_BYTES;
        let started = *self.chunk_started_ns.get_or_insert(log_time_ns);
        if self.chunk_bytes >= self.chunk_max_bytes
            || log_time_ns.saturating_sub(started) >= self.chunk_interval_ns
        {
            self.close_chunk()?;
        }
        Ok(())
    }

    fn frames_channel(&mut self, topic: &str) -> Result<u16, RecorderError> {
        if let Some(id) = self.frames.get(topic) {
            return Ok(*id);
        }
        let schema_id = match self.frames_schema {
            Some(id) => id,
            None => {
                let bytes = serde_json::to_vec(&protocol::foxglove::frame_transform_schema())
                    .unwrap_or_default();
                let id = self
                    .writer
                    .add_schema(FRAMES_SCHEMA, "jsonschema", &bytes)
                    .map_err(|e| writer_error(&self.output, e))?;
                self.frames_schema = Some(id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("auvms.derived".to_string(), "true".to_string());
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &meta)
            .map_err(|e| writer_error(&self.output, e))?;
        self.frames.insert(topic.to_string(), id);
        self.stats.channels += 1;
        Ok(id)
    }

    /// Records frame transforms (`foxglove.FrameTransform`, one message each) on `topic`, a
    /// channel of derived data that no Zenoh key carries.
    pub fn record_frames(
        &mut self,
        topic: &str,
        frames: &[FrameTransform],
        publish_time_ns: u64,
        log_time_ns: u64,
    ) -> Result<(), RecorderError> {
        self.check_output()?;
        let channel_id = self.frames_channel(topic)?;
        let mut buf = std::mem::take(&mut self.scratch);
        let mut result = Ok(());
        for f in frames {
            buf.clear();
            if serde_json::to_writer(&mut buf, f).is_err() {
                continue; // plain numbers and strings: cannot fail
            }
            result = self
                .admit(topic, &buf)
                .and_then(|()| self.write(channel_id, publish_time_ns, &buf, log_time_ns));
            if result.is_err() {
                break;
            }
            self.stats.frames += 1;
        }
        self.scratch = buf;
        result
    }

    /// Closes the open chunk if it has been open for the chunk interval by `now_ns` (call it
    /// when idle, so that a quiet recording still reaches the disk).
    pub fn tick(&mut self, now_ns: u64) -> Result<(), RecorderError> {
        self.check_output()?;
        if let Some(started) = self.chunk_started_ns {
            if now_ns.saturating_sub(started) >= self.chunk_interval_ns {
                self.close_chunk()?;
            }
        }
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<(), RecorderError> {
        self.writer
            .flush()
            .map_err(|e| writer_error(&self.output, e))?;
        self.stats.chunks_closed += 1;
        self.chunk_started_ns = None;
        self.chunk_bytes = 0;
        Ok(())
    }

    /// What has been recorded so far.
    pub fn stats(&self) -> RecordStats {
        self.stats
    }

    /// The recording's bytes on the output so far (the furthest byte written).
    pub fn bytes_written(&self) -> u64 {
        self.output.bytes_written()
    }

    /// Writes the summary and index and returns the output.
    pub fn finish(mut self) -> Result<(RecordStats, W), RecorderError> {
        self.check_output()?;
        self.writer
            .finish()
            .map_err(|e| writer_error(&self.output, e))?;
        Ok((self.stats, self.writer.into_inner().into_inner()))
    }
}
