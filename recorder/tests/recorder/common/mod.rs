//! Shared by the tests: a recorded session, a disk that fills up, and the mcap crate's
//! indexed and streaming reads of a file.

#![allow(clippy::expect_used, clippy::unwrap_used, dead_code)]

use std::io::{self, Seek, SeekFrom, Write};

use protocol::{encode, ArmCommand, Header, Keys, VehicleState, SCHEMA_VERSION};
use recorder::{FrameTransform, Recorder, RecorderError, RecorderOptions};

/// The header of step `k` (50 ms steps from `start_ns`, sequence number `k`) of `source`'s
/// incarnation `incarnation`.
pub fn header_at(k: u64, start_ns: u64, source: &str, incarnation: u64) -> Header {
    Header {
        schema: SCHEMA_VERSION,
        k,
        stamp_ns: start_ns + k * 50_000_000,
        source: source.into(),
        incarnation,
        seq: k,
    }
}

fn header(k: u64) -> Header {
    header_at(k, 1_000, "test", 3)
}

/// The state of step `k` (the vehicle 1 mm deeper each step, the arm still) under `header`.
pub fn state(header: Header, k: u64) -> VehicleState {
    VehicleState {
        header,
        t_secs: k as f64 * 0.05,
        q_rad: [0.1; 6],
        vehicle_position_m: [0.0, 0.0, k as f64 * 1e-3],
        vehicle_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        vehicle_eta: [0.0; 6],
        arm_stopped: false,
    }
}

/// The options of [`session`]: chunks closed every 200 ms of log time.
pub fn session_options() -> RecorderOptions {
    let mut metadata = std::collections::BTreeMap::new();
    metadata.insert("configuration".into(), "[timing]\ndt_secs = 0.05\n".into());
    RecorderOptions {
        metadata,
        chunk_interval_ns: 200_000_000,
        ..RecorderOptions::default()
    }
}

/// A recorder into memory with `metadata` (name, value) and chunks closed every
/// `chunk_interval_ns` of log time.
pub fn in_memory(
    metadata: &[(&str, &str)],
    chunk_interval_ns: u64,
) -> Recorder<io::Cursor<Vec<u8>>> {
    let options = RecorderOptions {
        metadata: metadata
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
        chunk_interval_ns,
        ..RecorderOptions::default()
    };
    Recorder::new(io::Cursor::new(Vec::new()), options).unwrap()
}

/// Records `steps` steps of 50 ms: a command, a state, its frames, now and then a payload
/// that does not decode; stops at the first error and returns it.
pub fn session<W: Write + Seek>(rec: &mut Recorder<W>, steps: u64) -> Result<(), RecorderError> {
    let keys = Keys::new("spir").unwrap();
    for k in 0..steps {
        let t = k * 50_000_000;
        let cmd = ArmCommand {
            header: header(k),
            qdot_rad_s: [k as f64 * 0.01, 0.0, -0.2, 0.0, 0.0, 1.0 / 3.0],
        };
        rec.record(&keys.arm_command(), &encode(&cmd), t + 5)?;
        let state = state(header(k), k);
        rec.record(&keys.vehicle_state(), &encode(&state), t + 6)?;
        let frames = [FrameTransform {
            timestamp: protocol::foxglove::Time::from_ns(t),
            parent_frame_id: "map".into(),
            child_frame_id: "vehicle".into(),
            translation: protocol::foxglove::Vector3 {
                x: 0.0,
                y: 0.0,
                z: k as f64 * 1e-3,
            },
            rotation: protocol::foxglove::Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        }];
        rec.record_frames("auvms/spir/frames", &frames, t, t + 7)?;
        if k % 7 == 3 {
            rec.record(&keys.arm_command(), b"{not json", t + 8)?;
        }
    }
    Ok(())
}

/// A complete recording of [`session`].
pub fn recording(steps: u64) -> Vec<u8> {
    let mut rec = Recorder::new(io::Cursor::new(Vec::new()), session_options()).unwrap();
    session(&mut rec, steps).unwrap();
    rec.finish().unwrap().1.into_inner()
}

/// A message as the mcap crate reads it: topic, schema name, sequence, log time, publish
/// time, bytes.
pub type Read = (String, Option<String>, u32, u64, u64, Vec<u8>);

fn read_of(m: mcap::Message<'_>) -> Read {
    (
        m.channel.topic.clone(),
        m.channel.schema.as_ref().map(|s| s.name.clone()),
        m.sequence,
        m.log_time,
        m.publish_time,
        m.data.into_owned(),
    )
}

/// Every message of a complete file, read through its summary and chunk index.
pub fn indexed_read(bytes: &[u8]) -> Vec<Read> {
    let summary = mcap::Summary::read(bytes)
        .unwrap()
        .expect("a summary and index");
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let mut out = Vec::new();
    for c in &chunks {
        for m in summary.stream_chunk(bytes, c).unwrap() {
            out.push(read_of(m.unwrap()));
        }
    }
    out
}

/// Every message of a complete file, read from start to end (end magic required).
pub fn stream_read(bytes: &[u8]) -> Vec<Read> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| read_of(m.unwrap()))
        .collect()
}

/// How a [`Disk`] fills up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fill {
    /// The file cannot grow past the capacity (overwriting what it holds still works): a
    /// file system that is full.
    Grow,
    /// At most the capacity is written in all, overwrites included: harsher, it fails while
    /// a chunk's header is written over its placeholder too.
    Total,
}

/// An in-memory file on a disk of `capacity` bytes: a write that does not fit writes what
/// fits and the next one fails with "No space left on device".
#[derive(Debug)]
pub struct Disk {
    /// The file's bytes.
    pub data: Vec<u8>,
    pos: usize,
    capacity: usize,
    written: usize,
    fill: Fill,
    /// The error's kind: `StorageFull` (ENOSPC) or `Other`, both saying "No space left on
    /// device", or another kind that does not.
    kind: io::ErrorKind,
    /// Whether a write has failed.
    pub failed: bool,
    /// Calls (write, seek, flush) after the first failure.
    pub calls_after_failure: usize,
    /// Whether space is freed right after the first failure (a transient error).
    transient: bool,
}

impl Disk {
    /// An empty file on a disk of `capacity` bytes.
    pub fn new(capacity: usize, fill: Fill, kind: io::ErrorKind) -> Self {
        Self {
            data: Vec::new(),
            pos: 0,
            capacity,
            written: 0,
            fill,
            kind,
            failed: false,
            calls_after_failure: 0,
            transient: false,
        }
    }

    /// The same disk, on which space is freed right after the first failure: a later write
    /// would succeed.
    pub fn transient(mut self) -> Self {
        self.transient = true;
        self
    }
}

impl Write for Disk {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.failed {
            self.calls_after_failure += 1;
        }
        let room = match self.fill {
            Fill::Grow => self.capacity.saturating_sub(self.pos),
            Fill::Total => self.capacity.saturating_sub(self.written),
        };
        let n = buf.len().min(room);
        if n == 0 && !buf.is_empty() {
            self.failed = true;
            if self.transient {
                self.capacity = usize::MAX;
            }
            let message = match self.kind {
                io::ErrorKind::StorageFull | io::ErrorKind::Other => {
                    "No space left on device (os error 28)"
                }
                _ => "the device refused the write",
            };
            return Err(io::Error::new(self.kind, message));
        }
        if self.data.len() < self.pos + n {
            self.data.resize(self.pos + n, 0);
        }
        self.data[self.pos..self.pos + n].copy_from_slice(&buf[..n]);
        self.pos += n;
        self.written += n;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.failed {
            self.calls_after_failure += 1;
        }
        Ok(())
    }
}

impl Seek for Disk {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        if self.failed {
            self.calls_after_failure += 1;
        }
        let pos = match to {
            SeekFrom::Start(p) => p as i64,
            SeekFrom::End(d) => self.data.len() as i64 + d,
            SeekFrom::Current(d) => self.pos as i64 + d,
        };
        if pos < 0 {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "before start"));
        }
        self.pos = pos as usize;
        Ok(self.pos as u64)
    }
}
