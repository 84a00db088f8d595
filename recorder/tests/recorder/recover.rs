//! `recover`: a cut-off recording is rewritten as a complete MCAP file that the mcap crate's
//! indexed reader opens, with every message of its complete chunks exactly; a complete
//! recording comes out with the same messages.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::collections::BTreeMap;
use std::io::Cursor;

use common::{indexed_read, recording, stream_read, Read};
use recorder::{read_recording, recover, ReadError, RecordedMessage};

/// A message without its sequence, as the tolerant reader returns it.
fn tolerant(m: &Read) -> RecordedMessage {
    RecordedMessage {
        topic: m.0.clone(),
        schema: m.1.clone(),
        log_time_ns: m.3,
        publish_time_ns: m.4,
        data: m.5.clone(),
    }
}

/// Channels by ID: topic, message encoding, metadata, and schema name, encoding and data.
type ChannelView = (
    String,
    String,
    BTreeMap<String, String>,
    Option<(String, String, Vec<u8>)>,
);

fn channels(bytes: &[u8]) -> BTreeMap<u16, ChannelView> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    summary
        .channels
        .iter()
        .map(|(id, c)| {
            let schema = c
                .schema
                .as_ref()
                .map(|s| (s.name.clone(), s.encoding.clone(), s.data.to_vec()));
            (
                *id,
                (
                    c.topic.clone(),
                    c.message_encoding.clone(),
                    c.metadata.clone(),
                    schema,
                ),
            )
        })
        .collect()
}

fn metadata_records(bytes: &[u8]) -> Vec<mcap::records::Metadata> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(bytes, i).unwrap())
        .collect()
}

#[test]
fn recovering_a_complete_recording_is_an_identity_in_messages() {
    let bytes = recording(150);
    let mut out = Cursor::new(Vec::new());
    let report = recover("full.mcap", &bytes, &mut out).unwrap();
    let out = out.into_inner();
    let original = stream_read(&bytes);
    assert!(report.already_complete);
    assert_eq!(report.dropped_bytes, 0);
    assert_eq!(report.messages, original.len() as u64);
    assert_eq!(report.channels, 4, "command, state, frames, raw");
    assert_eq!(report.metadata, 1);
    assert_eq!(
        stream_read(&out),
        original,
        "same messages, sequences, times, bytes"
    );
    assert_eq!(indexed_read(&out), original);
    assert_eq!(channels(&out), channels(&bytes));
    assert_eq!(metadata_records(&out), metadata_records(&bytes));
    let (a, b) = (
        read_recording("full.mcap", &bytes).unwrap(),
        read_recording("out.mcap", &out).unwrap(),
    );
    assert_eq!(a, b);
    // And again: a recovered file recovers to itself.
    let mut again = Cursor::new(Vec::new());
    recover("out.mcap", &out, &mut again).unwrap();
    assert_eq!(again.into_inner(), out);
}

#[test]
fn a_recording_cut_anywhere_recovers_to_a_complete_file_of_its_tolerant_read() {
    let bytes = recording(120);
    let original = stream_read(&bytes);
    let all_channels = channels(&bytes);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary.chunk_indexes.len() >= 20);
    let mut cuts: Vec<usize> = (0..bytes.len()).step_by(53).collect();
    for c in &summary.chunk_indexes {
        let (start, end) = (
            c.chunk_start_offset as usize,
            (c.chunk_start_offset + c.chunk_length) as usize,
        );
        for d in [0, 1, 8, 9, 10, 40, 41, 60] {
            cuts.push(start + d);
        }
        for d in [-1i64, 0, 1, 9, 30] {
            cuts.push((end as i64 + d) as usize);
        }
    }
    cuts.push(bytes.len() - 1);
    cuts.push(bytes.len());
    cuts.sort_unstable();
    cuts.dedup();
    let (mut recovered, mut refused, mut last) = (0, 0, 0);
    for &cut in &cuts {
        let input = &bytes[..cut];
        let read = read_recording("cut.mcap", input);
        let mut out = Cursor::new(Vec::new());
        let report = recover("cut.mcap", input, &mut out);
        let r = match (read, report) {
            (Err(a), Err(b)) => {
                assert_eq!(a, b, "cut at {cut}");
                assert!(
                    matches!(a, ReadError::NotMcap(_) | ReadError::Foreign(_)),
                    "cut at {cut}: {a}"
                );
                refused += 1;
                continue;
            }
            (Ok(r), Ok(report)) => {
                assert_eq!(report.messages, r.messages.len() as u64, "cut at {cut}");
                assert_eq!(report.already_complete, cut == bytes.len());
                assert!(report.dropped_bytes <= cut as u64);
                r
            }
            (a, b) => panic!("cut at {cut}: read {a:?}, recover {b:?}"),
        };
        let out = out.into_inner();
        // The indexed reader reads what the tolerant reader read of the input, with the
        // original sequences.
        let indexed = indexed_read(&out);
        let as_read: Vec<RecordedMessage> = indexed.iter().map(tolerant).collect();
        assert_eq!(as_read, r.messages, "cut at {cut}");
        assert_eq!(&indexed[..], &original[..indexed.len()], "cut at {cut}");
        assert_eq!(stream_read(&out), indexed, "cut at {cut}");
        // Channels as in the input.
        for (id, c) in channels(&out) {
            assert_eq!(
                all_channels.get(&id),
                Some(&c),
                "cut at {cut}, channel {id}"
            );
        }
        let again = read_recording("out.mcap", &out).unwrap();
        assert!(again.complete);
        assert_eq!(again.messages, r.messages);
        assert_eq!(again.metadata, r.metadata);
        assert!(r.messages.len() >= last, "longer files never recover less");
        last = r.messages.len();
        recovered += 1;
    }
    println!(
        "{} cuts: {recovered} recovered, {refused} refused",
        cuts.len()
    );
    assert!(recovered > 100 && last == original.len());
}
