//! The reader's memory budget: a chunk is refused by its declared size against an absolute
//! cap, not by its compression ratio, so that a flood of identical messages (past 1000:1) is
//! read whole; a chunk that does not decompress to what it declares is corrupt; a file whose
//! chunks declare more than the read budget in all is refused before anything is decompressed.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::io::Cursor;
use std::time::Instant;

use recorder::{read_recording, ReadError, MAX_CHUNK_UNCOMPRESSED_BYTES};

/// 300,000 identical messages of 170 bytes (same header too) on one auvms channel, in 4 MiB
/// chunks, as another writer would put them.
fn flood(crcs: bool) -> (Vec<u8>, Vec<u8>) {
    let mut payload = br#"{"header":{"schema":1,"k":0,"stamp_ns":0,"source":"flood","incarnation":1,"seq":0},"note":""#.to_vec();
    payload.resize(168, b'x');
    payload.extend_from_slice(b"\"}");
    assert_eq!(payload.len(), 170);
    serde_json::from_slice::<serde_json::Value>(&payload).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("auvms")
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4 << 20))
        .calculate_chunk_crcs(crcs)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut meta = BTreeMap::new();
    meta.insert("version".to_string(), "flood".to_string());
    w.write_metadata(&mcap::records::Metadata {
        name: "auvms".into(),
        metadata: meta,
    })
    .unwrap();
    let ch = w
        .add_channel(0, "auvms/flood/raw", "json", &BTreeMap::new())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 0,
        log_time: 1_000,
        publish_time: 1_000,
    };
    for _ in 0..300_000 {
        w.write_to_known_channel(&header, &payload).unwrap();
    }
    w.finish().unwrap();
    (w.into_inner().into_inner(), payload)
}

#[test]
fn a_flood_of_identical_messages_compressing_past_1000_to_1_is_read_whole() {
    let (bytes, payload) = flood(true);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunks = &summary.chunk_indexes;
    assert!(chunks.len() >= 10, "{} chunks", chunks.len());
    let ratios: Vec<f64> = chunks
        .iter()
        .map(|c| c.uncompressed_size as f64 / c.compressed_size as f64)
        .collect();
    // Every whole chunk (all but the last) compresses past the old 1000:1 guard.
    let min = ratios[..ratios.len() - 1]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    assert!(min > 1000.0, "ratios {ratios:?}");
    let t = Instant::now();
    let rec = read_recording("flood.mcap", &bytes).unwrap();
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{} bytes, {} chunks, ratio {min:.0}:1 or more, read in {secs:.3} s",
        bytes.len(),
        chunks.len()
    );
    assert!(rec.complete);
    assert_eq!(rec.messages.len(), 300_000);
    assert!(rec
        .messages
        .iter()
        .all(|m| m.data == payload && m.topic == "auvms/flood/raw" && m.log_time_ns == 1_000));
    assert_eq!(
        rec.metadata.get("version").map(String::as_str),
        Some("flood")
    );
}

#[test]
fn a_flood_without_chunk_crcs_is_read_whole_too() {
    let (bytes, _) = flood(false);
    let rec = read_recording("flood.mcap", &bytes).unwrap();
    assert_eq!(rec.messages.len(), 300_000);
}

/// The offset of every top-level chunk record.
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut pos = 8;
    let mut out = Vec::new();
    while pos + 9 <= bytes.len() {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if op == 0x06 {
            out.push(pos);
        }
        if op == 0x02 {
            break;
        }
        pos += 9 + len;
    }
    out
}

fn declared(bytes: &[u8], chunk: usize) -> u64 {
    u64::from_le_bytes(bytes[chunk + 25..chunk + 33].try_into().unwrap())
}

fn declare(bytes: &mut [u8], chunk: usize, size: u64) {
    bytes[chunk + 25..chunk + 33].copy_from_slice(&size.to_le_bytes());
}

/// A small recording in chunks of a few messages, with or without chunk CRCs.
fn small(crcs: bool) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .profile("auvms")
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(2_000))
        .calculate_chunk_crcs(crcs)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let ch = w
        .add_channel(0, "auvms/small/raw", "json", &BTreeMap::new())
        .unwrap();
    for k in 0..100u32 {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: k,
            log_time: u64::from(k),
            publish_time: u64::from(k),
        };
        w.write_to_known_channel(&header, format!("{{\"k\":{k}}}").repeat(20).as_bytes())
            .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn a_chunk_that_does_not_decompress_to_its_declared_size_is_corrupt() {
    for crcs in [true, false] {
        let bytes = small(crcs);
        assert_eq!(
            read_recording("ok.mcap", &bytes).unwrap().messages.len(),
            100
        );
        let chunks = chunk_offsets(&bytes);
        assert!(chunks.len() >= 3);
        let at = chunks[1];
        let size = declared(&bytes, at);
        // One message record is 9 + 22 + its payload bytes: declaring one record fewer stops
        // exactly at a record boundary, so only the size check can tell.
        let record = 9 + 22 + "{\"k\":10}".repeat(20).len() as u64;
        for wrong in [size - record, size - 1, size + 1, size + record, 1, 0] {
            let mut bad = bytes.clone();
            declare(&mut bad, at, wrong);
            match read_recording("sized.mcap", &bad) {
                Err(ReadError::Corrupt { file, offset, .. }) => {
                    assert_eq!(file, "sized.mcap");
                    assert_eq!(offset, at as u64, "crcs {crcs}, declared {wrong}");
                }
                other => panic!("crcs {crcs}, declared {wrong} of {size}: {other:?}"),
            }
        }
    }
}

#[test]
fn chunks_declaring_more_than_the_read_budget_in_all_are_refused_before_decompressing() {
    // Chunks that each declare the most a chunk may (and hold nothing): 33 of them declare
    // 8.25 GiB, over the 8 GiB of a read.
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    let header = [
        &[0x01u8][..],
        &8u64.to_le_bytes(),
        &0u32.to_le_bytes(),
        &0u32.to_le_bytes(),
    ]
    .concat();
    bytes.extend_from_slice(&header);
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes()); // start
    body.extend_from_slice(&0u64.to_le_bytes()); // end
    body.extend_from_slice(&MAX_CHUNK_UNCOMPRESSED_BYTES.to_le_bytes());
    body.extend_from_slice(&1u32.to_le_bytes()); // crc
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"zstd");
    body.extend_from_slice(&0u64.to_le_bytes()); // records
    let mut offsets = Vec::new();
    for _ in 0..40 {
        offsets.push(bytes.len());
        bytes.push(0x06);
        bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&body);
    }
    let t = Instant::now();
    match read_recording("budget.mcap", &bytes) {
        Err(ReadError::TooLarge {
            file,
            offset,
            limit_bytes,
        }) => {
            assert_eq!(file, "budget.mcap");
            assert_eq!(offset, offsets[32] as u64);
            assert_eq!(limit_bytes, 8 << 30);
        }
        other => panic!("{other:?}"),
    }
    assert!(t.elapsed().as_secs_f64() < 1.0);
}
