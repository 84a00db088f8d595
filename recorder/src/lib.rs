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

pub mod derive;
pub mod frames;
pub mod live;
#[cfg(feature = "node")]
pub mod node;
mod output;
mod parts;
mod play;
mod read;
mod recover;
pub mod scene;
pub mod task_scene;
mod time_base;
pub use derive::{DeriveStats, Derived, Deriver};
pub use frames::frames_of;
pub use parts::{part_path, session_parts};
pub use play::{plan, PlayItem, PlayWindow, Remap};
pub use protocol::foxglove::{FrameTransform, FRAME_TRANSFORM as FRAMES_SCHEMA};
pub use read::{
    read_recording, ReadError, RecordedMessage, Recording, MAX_CHUNK_UNCOMPRESSED_BYTES,
    MAX_READ_UNCOMPRESSED_BYTES,
};
pub use recover::{recover, RecoverReport};
pub use time_base::{LogClock, TimeBase};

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
    /// How log times are made from receive times and steps ([`TimeBase::Receive`] unless
    /// the run is in lockstep).
    pub time_base: TimeBase,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            metadata: BTreeMap::new(),
            chunk_interval_ns: 1_000_000_000,
            chunk_max_bytes: DEFAULT_CHUNK_MAX_BYTES,
            time_base: TimeBase::Receive,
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
    /// Of the messages, those in chunks closed and flushed to the output: what the output
    /// holds if it fails now (every message once the recording is finished).
    pub messages_in_closed_chunks: u64,
    /// Of the messages, derived for viewers (`foxglove.*`: frames, scene, poses, logs).
    pub derived: u64,
}

/// A recording in progress.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<output::Guarded<W>>,
    output: Arc<output::Status>,
    schemas: HashMap<&'static str, u16>,
    typed: HashMap<String, (u16, &'static str)>,
    raw: HashMap<String, u16>,
    /// Derived channels by topic, and their schemas by name.
    derived: HashMap<String, u16>,
    derived_schemas: HashMap<&'static str, u16>,
    sequence: u32,
    chunk_started_ns: Option<u64>,
    chunk_interval_ns: u64,
    /// Uncompressed bytes of the messages in the open chunk.
    chunk_bytes: u64,
    chunk_max_bytes: u64,
    log_clock: LogClock,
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
            derived: HashMap::new(),
            derived_schemas: HashMap::new(),
            sequence: 0,
            chunk_started_ns: None,
            chunk_interval_ns: opts.chunk_interval_ns.max(1),
            chunk_bytes: 0,
            chunk_max_bytes: opts.chunk_max_bytes.clamp(1, MAX_CHUNK_MAX_BYTES),
            log_clock: LogClock::new(opts.time_base),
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

    /// Records one sample received on `key` at `receive_ns`: on its key's typed channel if
    /// it decodes as the key's type, else on the key's raw channel. Its log time comes from
    /// the recording's [`TimeBase`].
    pub fn record(
        &mut self,
        key: &str,
        payload: &[u8],
        receive_ns: u64,
    ) -> Result<(), RecorderError> {
        self.admit(key, payload)?;
        let typed = protocol::type_of_key(key)
            .and_then(|t| protocol::check_payload(t, payload).ok().map(|h| (t, h)));
        match typed {
            Some((type_name, header)) => {
                self.record_valid(key, type_name, &header, payload, receive_ns)
            }
            None => {
                let channel_id = self.raw_channel(key)?;
                self.write(channel_id, receive_ns, payload, receive_ns, None)?;
                self.stats.raw_messages += 1;
                Ok(())
            }
        }
    }

    /// Records a sample the caller has already decoded as `type_name` (the type of `key`),
    /// with this header: [`Self::record`] without decoding it again.
    pub fn record_valid(
        &mut self,
        key: &str,
        type_name: &'static str,
        header: &protocol::Header,
        payload: &[u8],
        receive_ns: u64,
    ) -> Result<(), RecorderError> {
        self.admit(key, payload)?;
        let channel_id = self.typed_channel(key, type_name)?;
        let step = protocol::header_k_is_step(type_name).then_some(header.k);
        self.write(channel_id, header.stamp_ns, payload, receive_ns, step)
    }

    /// Writes one message (log time from the [`LogClock`], of `step` or the newest step) and
    /// closes the chunk when its messages reach the chunk size or it has been open for the
    /// interval (on the receive clock: a chunk reaches the disk at least once a second of
    /// wall time, however fast a lockstep run goes).
    fn write(
        &mut self,
        channel_id: u16,
        publish_time: u64,
        payload: &[u8],
        receive_ns: u64,
        step: Option<u64>,
    ) -> Result<(), RecorderError> {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: self.log_clock.log_time(receive_ns, step),
            publish_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, payload)
            .map_err(|e| writer_error(&self.output, e))?;
        self.stats.messages += 1;
        self.stats.bytes += payload.len() as u64;
        self.chunk_bytes += payload.len() as u64 + MESSAGE_RECORD_OVERHEAD_BYTES;
        let started = *self.chunk_started_ns.get_or_insert(receive_ns);
        if self.chunk_bytes >= self.chunk_max_bytes
            || receive_ns.saturating_sub(started) >= self.chunk_interval_ns
        {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// The channel of derived messages of schema `schema` (a Foxglove one) on `topic`.
    fn derived_channel(&mut self, topic: &str, schema: &'static str) -> Result<u16, RecorderError> {
        if let Some(id) = self.derived.get(topic) {
            return Ok(*id);
        }
        let schema_id = match self.derived_schemas.get(schema) {
            Some(id) => *id,
            None => {
                let value =
                    protocol::foxglove::schema_of(schema).unwrap_or(serde_json::Value::Null);
                let bytes = serde_json::to_vec(&value).unwrap_or_default();
                let id = self
                    .writer
                    .add_schema(schema, "jsonschema", &bytes)
                    .map_err(|e| writer_error(&self.output, e))?;
                self.derived_schemas.insert(schema, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("auvms.derived".to_string(), "true".to_string());
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &meta)
            .map_err(|e| writer_error(&self.output, e))?;
        self.derived.insert(topic.to_string(), id);
        self.stats.channels += 1;
        Ok(id)
    }

    /// Records one message derived for viewers ([`Derived`], from a [`Deriver`]) on its
    /// topic, a channel of derived data that no Zenoh key carries, published at its stamp,
    /// received at `receive_ns` with the message it derives from (its log time is that
    /// message's: the newest step's).
    pub fn record_derived(&mut self, d: &Derived, receive_ns: u64) -> Result<(), RecorderError> {
        self.admit(&d.topic, &d.json)?;
        let channel_id = self.derived_channel(&d.topic, d.schema)?;
        self.write(channel_id, d.stamp_ns, &d.json, receive_ns, None)?;
        self.stats.derived += 1;
        if d.schema == FRAMES_SCHEMA {
            self.stats.frames += 1;
        }
        Ok(())
    }

    /// Records frame transforms (`foxglove.FrameTransform`, one message each) on `topic`, a
    /// channel of derived data that no Zenoh key carries, received at `receive_ns` with the
    /// message they derive from (their log time is that message's: the newest step's).
    pub fn record_frames(
        &mut self,
        topic: &str,
        frames: &[FrameTransform],
        publish_time_ns: u64,
        receive_ns: u64,
    ) -> Result<(), RecorderError> {
        self.check_output()?;
        self.derived_channel(topic, FRAMES_SCHEMA)?;
        for f in frames {
            let Ok(json) = serde_json::to_vec(f) else {
                continue; // plain numbers and strings: cannot fail
            };
            let d = Derived {
                topic: topic.to_string(),
                schema: FRAMES_SCHEMA,
                json,
                stamp_ns: publish_time_ns,
            };
            self.record_derived(&d, receive_ns)?;
        }
        Ok(())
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
        self.stats.messages_in_closed_chunks = self.stats.messages;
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

    /// Gives the recording up and returns the output as it is, without the summary and index:
    /// after the output has failed nothing more reaches it (what the mcap writer would still
    /// write is refused). Its own buffer, if it has one, is the caller's to discard.
    pub fn abandon(self) -> W {
        self.writer.into_inner().into_inner()
    }

    /// Writes the summary and index and returns the output.
    pub fn finish(mut self) -> Result<(RecordStats, W), RecorderError> {
        self.check_output()?;
        self.writer
            .finish()
            .map_err(|e| writer_error(&self.output, e))?;
        self.stats.messages_in_closed_chunks = self.stats.messages;
        Ok((self.stats, self.writer.into_inner().into_inner()))
    }
}
