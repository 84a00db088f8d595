//! Recordings read back by the mcap crate's reader: channels, schemas, exact payloads, times,
//! raw channels for undecodable payloads, and what survives a cut-off file.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use protocol::{encode, ArmCommand, Header, Keys, SCHEMA_VERSION};

fn command(k: u64) -> Vec<u8> {
    encode(&ArmCommand {
        header: Header {
            schema: SCHEMA_VERSION,
            k,
            stamp_ns: 1_000 + k * 50_000_000,
            source: "planner".into(),
            incarnation: 7,
            seq: k,
        },
        qdot_rad_s: [0.1 * k as f64, 0.0, -0.2, 0.0, 0.0, 1.0 / 3.0],
    })
}

fn record(n: u64) -> (Vec<u8>, Vec<u64>) {
    let keys = Keys::new("spir").unwrap();
    let mut rec = crate::common::in_memory(&[("version", "test")], 1_000_000_000);
    let mut flush_points = Vec::new();
    for k in 0..n {
        let log = k * 50_000_000 + 5;
        let before = rec.stats().chunks_closed;
        rec.record(&keys.arm_command(), &command(k), log).unwrap();
        if k % 7 == 0 {
            rec.record(
                &keys.arm_command(),
                b"garbage that does not decode",
                log + 1,
            )
            .unwrap();
        }
        rec.record("elsewhere/not/ours", b"{\"x\":1}", log + 2)
            .unwrap();
        if rec.stats().chunks_closed > before {
            flush_points.push(k);
        }
    }
    let (stats, cursor) = rec.finish().unwrap();
    assert_eq!(stats.messages, n * 2 + n.div_ceil(7));
    (cursor.into_inner(), flush_points)
}

#[test]
fn the_mcap_reader_reads_every_message_back_exactly() {
    let (bytes, _) = record(100);
    let mut typed = 0;
    let mut raw = 0;
    let mut other = 0;
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let ch = &msg.channel;
        if let (true, Some(schema)) = (ch.topic == "auvms/spir/arm/command", ch.schema.as_ref()) {
            assert_eq!(schema.name, "ArmCommand");
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(ch.message_encoding, "json");
            let k = typed as u64;
            assert_eq!(&msg.data[..], &command(k)[..], "exact payload bytes");
            assert_eq!(
                msg.publish_time,
                1_000 + k * 50_000_000,
                "publish time is the header's stamp"
            );
            assert_eq!(
                msg.log_time,
                k * 50_000_000 + 5,
                "log time is the receive time"
            );
            let schema_json: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            assert!(schema_json["properties"]["qdot_rad_s"].is_object());
            typed += 1;
        } else if ch.topic == "auvms/spir/arm/command" {
            assert_eq!(
                ch.metadata.get("auvms.raw").map(String::as_str),
                Some("true")
            );
            assert_eq!(&msg.data[..], b"garbage that does not decode");
            raw += 1;
        } else {
            assert_eq!(ch.topic, "elsewhere/not/ours");
            other += 1;
        }
    }
    assert_eq!((typed, raw, other), (100, 15, 100));
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert_eq!(summary.channels.len(), 3);
    assert!(
        summary.chunk_indexes.len() >= 5,
        "chunks closed once a second: {}",
        summary.chunk_indexes.len()
    );
}

#[test]
fn a_file_cut_off_mid_recording_keeps_every_closed_chunk() {
    let (bytes, flushes) = record(100);
    assert!(!flushes.is_empty());
    // Cut the file in the middle of the data section, as a kill -9 would leave it.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunks = &summary.chunk_indexes;
    let cut = (chunks[2].chunk_start_offset + chunks[2].chunk_length / 2) as usize;
    let broken = &bytes[..cut];
    let options = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let mut read = 0;
    for msg in mcap::MessageStream::new_with_options(broken, options).unwrap() {
        match msg {
            Ok(_) => read += 1,
            Err(_) => break,
        }
    }
    let in_first_two: u64 = chunks[..2]
        .iter()
        .map(|c| c.message_index_offsets.len() as u64)
        .sum();
    assert!(in_first_two > 0);
    let expected: u64 = {
        let full: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap().log_time)
            .collect();
        full.iter()
            .filter(|t| **t <= chunks[1].message_end_time)
            .count() as u64
    };
    assert_eq!(
        read as u64, expected,
        "every message of the two closed chunks"
    );
}
