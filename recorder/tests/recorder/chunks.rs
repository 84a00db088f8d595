//! Chunks are closed by size as well as by time: a burst within one interval makes several
//! chunks of about `chunk_max_bytes` of messages each; a slow recording is still closed once
//! per interval.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::io::Cursor;

use protocol::{encode, ArmCommand, Header, Keys, SCHEMA_VERSION};
use recorder::{
    read_recording, Recorder, RecorderOptions, DEFAULT_CHUNK_MAX_BYTES,
    MESSAGE_RECORD_OVERHEAD_BYTES,
};

fn command(k: u64) -> Vec<u8> {
    encode(&ArmCommand {
        header: Header {
            schema: SCHEMA_VERSION,
            k,
            stamp_ns: k,
            source: "burst".into(),
            incarnation: 1,
            seq: k,
        },
        qdot_rad_s: [k as f64 * 1e-3; 6],
    })
}

#[test]
fn the_default_chunk_size_is_one_mebibyte() {
    assert_eq!(DEFAULT_CHUNK_MAX_BYTES, 1 << 20);
    assert_eq!(RecorderOptions::default().chunk_max_bytes, 1 << 20);
}

#[test]
fn a_burst_within_one_interval_is_closed_in_several_chunks_by_size() {
    let keys = Keys::new("spir").unwrap();
    let chunk_max_bytes = 8 << 10;
    let mut rec = Recorder::new(
        Cursor::new(Vec::new()),
        RecorderOptions {
            chunk_interval_ns: 1_000_000_000,
            chunk_max_bytes,
            ..RecorderOptions::default()
        },
    )
    .unwrap();
    let n = 1_000u64;
    let mut record_bytes = 0u64;
    let mut largest = 0u64;
    for k in 0..n {
        let p = command(k);
        record_bytes += p.len() as u64 + MESSAGE_RECORD_OVERHEAD_BYTES;
        largest = largest.max(p.len() as u64 + MESSAGE_RECORD_OVERHEAD_BYTES);
        // All at the same receive time: the interval never closes a chunk.
        rec.record(&keys.arm_command(), &p, 5_000).unwrap();
    }
    let (stats, out) = rec.finish().unwrap();
    let bytes = out.into_inner();
    let expected = record_bytes / chunk_max_bytes;
    assert!(
        stats.chunks_closed >= expected.saturating_sub(1) && stats.chunks_closed <= expected + 1,
        "{} closed for {record_bytes} bytes of messages",
        stats.chunks_closed
    );
    assert!(stats.chunks_closed >= 10);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunks = &summary.chunk_indexes;
    // Every close is a chunk, and the messages after the last close are the last one.
    assert!(
        chunks.len() as u64 == stats.chunks_closed
            || chunks.len() as u64 == stats.chunks_closed + 1
    );
    for (i, c) in chunks.iter().enumerate() {
        // At most the size plus the message that reached it (plus the schema and channel,
        // in the first).
        let slack = if i == 0 { 8 << 10 } else { 0 };
        assert!(
            c.uncompressed_size < chunk_max_bytes + largest + slack,
            "chunk {i}: {} bytes",
            c.uncompressed_size
        );
        if i + 1 < chunks.len() {
            assert!(
                c.uncompressed_size >= chunk_max_bytes,
                "chunk {i} closed early"
            );
        }
    }
    let r = read_recording("burst.mcap", &bytes).unwrap();
    assert_eq!(r.messages.len() as u64, n);
    assert!(r
        .messages
        .iter()
        .enumerate()
        .all(|(k, m)| m.data == command(k as u64)));
}

#[test]
fn a_slow_recording_is_still_closed_once_per_interval() {
    let keys = Keys::new("spir").unwrap();
    let mut rec = Recorder::new(
        Cursor::new(Vec::new()),
        RecorderOptions {
            chunk_interval_ns: 100_000_000,
            ..RecorderOptions::default()
        },
    )
    .unwrap();
    // 50 messages 50 ms apart: far from 1 MiB, 2.5 s of log time.
    for k in 0..50u64 {
        rec.record(&keys.arm_command(), &command(k), k * 50_000_000)
            .unwrap();
    }
    let (stats, _) = rec.finish().unwrap();
    // A chunk opened at t closes with the first message at t + 100 ms or later: three
    // messages a chunk, 16 chunks closed and 2 messages in the last.
    assert_eq!(stats.chunks_closed, 16);
}
