//! A full disk: the first failed write stops the recorder for good (every later call is
//! `WriteFailed`, nothing more reaches the output, not even on drop), so that the file is a
//! valid prefix, complete chunks then at most one partial record: the tolerant reader reads
//! every message of the complete chunks, and `recover` makes a file the mcap crate's indexed
//! reader opens, with the same messages.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::io::{Cursor, ErrorKind};

use common::{indexed_read, recording, session, session_options, stream_read, Disk, Fill};
use recorder::{read_recording, recover, ReadError, Recorder, RecorderError};

const STEPS: u64 = 120;
/// A chunk header written over its placeholder: opcode and length (9), times (16), size (8),
/// CRC (4), compression ("zstd", 8), compressed size (8).
const CHUNK_HEADER_BYTES: usize = 53;

/// Records the session on a disk of `capacity` bytes; returns the file and the error.
fn record_on(capacity: usize, fill: Fill, kind: ErrorKind) -> (Vec<u8>, Option<RecorderError>) {
    let mut disk = Disk::new(capacity, fill, kind);
    let error = match Recorder::new(&mut disk, session_options()) {
        Err(e) => Some(e),
        Ok(mut rec) => match session(&mut rec, STEPS) {
            Ok(()) => rec.finish().err(),
            Err(e) => {
                // Every later call fails the same way, and writes nothing.
                let keys = protocol::Keys::new("spir").unwrap();
                for again in [
                    rec.record(&keys.arm_command(), b"{}", u64::MAX),
                    rec.tick(u64::MAX),
                    rec.record_frames("auvms/spir/frames", &[], 0, u64::MAX),
                ] {
                    assert!(
                        matches!(again, Err(RecorderError::WriteFailed { .. })),
                        "{again:?}"
                    );
                }
                assert!(matches!(
                    rec.finish(),
                    Err(RecorderError::WriteFailed { .. })
                ));
                Some(e)
            }
        },
    };
    assert_eq!(
        disk.calls_after_failure, 0,
        "capacity {capacity}: the output was used after it failed"
    );
    (disk.data, error)
}

/// Records the session on disks of many capacities that fill up as `fill` does, and checks
/// what each leaves.
fn fill_up(fill: Fill) {
    let reference = recording(STEPS);
    let full = read_recording("ref.mcap", &reference).unwrap();
    let sequences: Vec<u32> = stream_read(&reference).iter().map(|m| m.2).collect();
    let summary = mcap::Summary::read(&reference).unwrap().unwrap();
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    assert!(chunks.len() >= 20);
    // (end of the chunk record, messages up to and including it)
    let mut ends = Vec::new();
    let mut count = 0usize;
    for c in &chunks {
        count += summary.stream_chunk(&reference, c).unwrap().count();
        ends.push(((c.chunk_start_offset + c.chunk_length) as usize, count));
    }
    assert_eq!(count, full.messages.len());

    // Every 211th capacity, each chunk's end and the bytes around it, and for a few chunks
    // every byte of the header written over the placeholder (where the harsher disk fills
    // up in the middle of it).
    let mut capacities: Vec<usize> = (0..reference.len()).step_by(211).collect();
    let dense = [0, 1, ends.len() / 2, ends.len() - 2];
    for (k, (end, _)) in ends.iter().enumerate() {
        for d in [-1i64, 0, 1] {
            capacities.push((*end as i64 + d) as usize);
        }
        let patched = end + CHUNK_HEADER_BYTES * (k + 1);
        capacities.push(patched - 1);
        capacities.push(patched);
        if dense.contains(&k) {
            for d in 0..=CHUNK_HEADER_BYTES + 1 {
                capacities.push(patched + 1 - d);
            }
        }
    }
    capacities.retain(|c| *c < reference.len());
    capacities.sort_unstable();
    capacities.dedup();

    let mut runs = 0;
    {
        for (i, &capacity) in capacities.iter().enumerate() {
            let kind = if i % 2 == 0 {
                ErrorKind::StorageFull
            } else {
                ErrorKind::Other
            };
            let (data, error) = record_on(capacity, fill, kind);
            match error {
                Some(RecorderError::WriteFailed {
                    bytes_written,
                    disk_full,
                    ..
                }) => {
                    assert!(disk_full, "capacity {capacity}");
                    assert_eq!(bytes_written, data.len() as u64, "capacity {capacity}");
                    assert!(data.len() <= capacity);
                }
                other => panic!("capacity {capacity} ({fill:?}): {other:?}"),
            }
            // The messages of the chunks that were completely written, header included.
            let expected = ends
                .iter()
                .enumerate()
                .filter(|(k, (end, _))| match fill {
                    Fill::Grow => *end <= capacity,
                    Fill::Total => end + CHUNK_HEADER_BYTES * (k + 1) <= capacity,
                })
                .map(|(_, (_, n))| *n)
                .next_back()
                .unwrap_or(0);
            let read = match read_recording("full-disk.mcap", &data) {
                Ok(r) => r,
                Err(ReadError::NotMcap(_) | ReadError::Foreign(_)) if expected == 0 => continue,
                Err(e) => panic!("capacity {capacity} ({fill:?}): {e}"),
            };
            assert!(!read.complete);
            assert_eq!(
                read.messages.len(),
                expected,
                "capacity {capacity} ({fill:?}): every message of the complete chunks"
            );
            assert_eq!(&read.messages[..], &full.messages[..expected]);
            assert_eq!(read.metadata, full.metadata);

            let mut out = Cursor::new(Vec::new());
            let report = recover("full-disk.mcap", &data, &mut out).unwrap();
            assert_eq!(report.messages, expected as u64);
            assert!(!report.already_complete);
            let out = out.into_inner();
            let indexed = indexed_read(&out);
            assert_eq!(indexed.len(), expected);
            for (m, r) in indexed.iter().zip(&read.messages) {
                assert_eq!(
                    (&m.0, &m.1, m.3, m.4, &m.5),
                    (
                        &r.topic,
                        &r.schema,
                        r.log_time_ns,
                        r.publish_time_ns,
                        &r.data
                    )
                );
            }
            let seqs: Vec<u32> = indexed.iter().map(|m| m.2).collect();
            assert_eq!(&seqs[..], &sequences[..expected]);
            runs += 1;
        }
    }
    println!("{fill:?}: {runs} full disks recovered");
    assert!(runs > 100);
}

#[test]
fn a_full_disk_leaves_a_file_read_to_its_last_chunk_and_recovered_whole() {
    fill_up(Fill::Grow);
}

#[test]
fn a_disk_full_while_a_chunk_header_is_written_leaves_the_file_read_to_the_chunk_before() {
    fill_up(Fill::Total);
}

#[test]
fn the_messages_counted_in_closed_chunks_are_in_the_file_when_the_disk_fills() {
    let reference = recording(STEPS);
    let total = read_recording("ref.mcap", &reference)
        .unwrap()
        .messages
        .len() as u64;
    let mut checked = 0;
    for capacity in (2_000..reference.len()).step_by(997) {
        let mut disk = Disk::new(capacity, Fill::Grow, ErrorKind::StorageFull);
        let mut rec = Recorder::new(&mut disk, session_options()).unwrap();
        let failed = session(&mut rec, STEPS).is_err() || rec.tick(u64::MAX).is_err();
        let stats = rec.stats();
        if !failed {
            // Every chunk fitted: the summary does not.
            assert!(rec.finish().is_err(), "capacity {capacity}: the disk fills");
        } else {
            // Given up as it is: nothing more reaches the disk.
            let _ = rec.abandon();
            assert_eq!(disk.calls_after_failure, 0, "capacity {capacity}");
        }
        let read = match read_recording("full-disk.mcap", &disk.data) {
            Ok(r) => r.messages.len() as u64,
            Err(ReadError::NotMcap(_) | ReadError::Foreign(_)) => 0,
            Err(e) => panic!("capacity {capacity}: {e}"),
        };
        // What the recorder reports as written is in the file; what it accepted after the
        // last closed chunk may be (a chunk whose close failed after its last byte) or not.
        assert!(
            stats.messages_in_closed_chunks <= read && read <= stats.messages,
            "capacity {capacity}: {stats:?}, {read} in the file"
        );
        checked += 1;
    }
    assert!(checked > 20, "{checked}");
    let mut rec = Recorder::new(Cursor::new(Vec::new()), session_options()).unwrap();
    session(&mut rec, STEPS).unwrap();
    let (stats, _) = rec.finish().unwrap();
    assert_eq!(stats.messages_in_closed_chunks, stats.messages);
    assert_eq!(stats.messages, total);
}

#[test]
fn a_disk_full_error_says_so_with_the_bytes_written() {
    let (data, error) = record_on(20_000, Fill::Grow, ErrorKind::StorageFull);
    let e = error.unwrap();
    let text = e.to_string();
    assert!(text.contains("the disk is full"), "{text}");
    assert!(
        text.contains(&format!("after {} bytes", data.len())),
        "{text}"
    );
    // Another error is not called a full disk.
    let (_, error) = record_on(5_000, Fill::Grow, ErrorKind::PermissionDenied);
    match error {
        Some(RecorderError::WriteFailed {
            kind, disk_full, ..
        }) => {
            assert_eq!(kind, ErrorKind::PermissionDenied);
            assert!(!disk_full);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_transient_write_error_in_the_middle_of_a_chunk_still_stops_the_recording() {
    // Incompressible payloads in chunks of 32 MiB, so that the compressor (whose jobs are
    // 8 MiB) writes out parts of a chunk while messages are recorded, and the write fails
    // there: the mcap writer does not stop by itself then (it does when closing a chunk).
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut blob = || -> Vec<u8> {
        (0..32 << 10)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect()
    };
    let blobs: Vec<Vec<u8>> = (0..1600).map(|_| blob()).collect();
    let options = || recorder::RecorderOptions {
        chunk_interval_ns: u64::MAX,
        chunk_max_bytes: 32 << 20,
        ..session_options()
    };
    let record = |rec: &mut Recorder<&mut Disk>| -> Result<(), RecorderError> {
        for (k, b) in blobs.iter().enumerate() {
            rec.record("auvms/spir/blob", b, k as u64)?;
        }
        Ok(())
    };
    let mut reference = Recorder::new(Cursor::new(Vec::new()), options()).unwrap();
    for (k, b) in blobs.iter().enumerate() {
        reference.record("auvms/spir/blob", b, k as u64).unwrap();
    }
    let reference = reference.finish().unwrap().1.into_inner();
    let full = read_recording("ref.mcap", &reference).unwrap();
    let summary = mcap::Summary::read(&reference).unwrap().unwrap();
    assert!(summary.chunk_indexes.len() >= 2);
    // All within the first chunk, so that the write fails by its close at the latest (the
    // compressor writes out its jobs when they are done, not at fixed points).
    for capacity in [3 << 20, (20 << 20) + 12_345, 31 << 20] {
        let mut disk = Disk::new(capacity, Fill::Grow, ErrorKind::StorageFull).transient();
        let mut rec = Recorder::new(&mut disk, options()).unwrap();
        let error = record(&mut rec).unwrap_err();
        let after = rec.bytes_written();
        assert!(matches!(
            error,
            RecorderError::WriteFailed {
                disk_full: true,
                ..
            }
        ));
        // Space is back, but nothing more is written: not by later calls, not on drop.
        assert!(matches!(
            rec.record("auvms/spir/blob", b"x", u64::MAX),
            Err(RecorderError::WriteFailed { .. })
        ));
        assert!(rec.finish().is_err());
        assert_eq!(disk.calls_after_failure, 0, "capacity {capacity}");
        assert_eq!(disk.data.len() as u64, after);
        let read = read_recording("blob.mcap", &disk.data).unwrap();
        let expected: usize = {
            let mut n = 0;
            for c in &summary.chunk_indexes {
                if c.chunk_start_offset + c.chunk_length <= capacity as u64 {
                    n += summary.stream_chunk(&reference, c).unwrap().count();
                }
            }
            n
        };
        assert_eq!(read.messages.len(), expected, "capacity {capacity}");
        assert_eq!(&read.messages[..], &full.messages[..expected]);
        let mut out = Cursor::new(Vec::new());
        let report = recover("blob.mcap", &disk.data, &mut out).unwrap();
        assert_eq!(report.messages as usize, expected);
        assert_eq!(indexed_read(&out.into_inner()).len(), expected);
    }
}
