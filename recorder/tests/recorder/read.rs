//! The tolerant reader: cut-off files read to their last chunk; missing, foreign and corrupt
//! input is a clear error, never a panic.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::io::Cursor;

use protocol::{encode, ArmCommand, Header, Keys, SCHEMA_VERSION};
use recorder::{read_recording, ReadError};

fn recording(n: u64) -> Vec<u8> {
    let keys = Keys::new("spir").unwrap();
    let mut rec = crate::common::in_memory(&[("configuration", "[timing]")], 500_000_000);
    for k in 0..n {
        let cmd = ArmCommand {
            header: Header {
                schema: SCHEMA_VERSION,
                k,
                stamp_ns: k,
                source: "p".into(),
                incarnation: 1,
                seq: k,
            },
            qdot_rad_s: [k as f64; 6],
        };
        rec.record(&keys.arm_command(), &encode(&cmd), k * 50_000_000)
            .unwrap();
    }
    rec.finish().unwrap().1.into_inner()
}

#[test]
fn a_complete_recording_reads_whole() {
    let bytes = recording(100);
    let r = read_recording("ok.mcap", &bytes).unwrap();
    assert!(r.complete);
    assert_eq!(r.messages.len(), 100);
    assert_eq!(
        r.metadata.get("configuration").map(String::as_str),
        Some("[timing]")
    );
    assert_eq!(r.messages[7].schema.as_deref(), Some("ArmCommand"));
}

#[test]
fn a_cut_off_recording_reads_to_its_last_closed_chunk() {
    let bytes = recording(100);
    let full = read_recording("ok.mcap", &bytes).unwrap();
    let mut last = usize::MAX;
    for cut in (8..bytes.len()).step_by(97) {
        let r = match read_recording("cut.mcap", &bytes[..cut]) {
            Ok(r) => r,
            // Cut before anything of auvms was written: nothing identifies the file.
            Err(ReadError::Foreign(_)) if last == usize::MAX => continue,
            Err(e) => panic!("cut at {cut}: {e}"),
        };
        assert!(!r.complete || cut == bytes.len());
        assert!(r.messages.len() <= 100);
        // Whatever is read is a prefix of the whole.
        assert_eq!(&r.messages[..], &full.messages[..r.messages.len()]);
        if last != usize::MAX {
            assert!(r.messages.len() >= last, "longer files never read less");
        }
        last = r.messages.len();
    }
    assert!(
        last >= 80,
        "most of the file is read from a late cut: {last}"
    );
}

#[test]
fn bad_files_are_clear_errors() {
    assert_eq!(
        read_recording("empty.mcap", b""),
        Err(ReadError::NotMcap("empty.mcap".into()))
    );
    assert_eq!(
        read_recording("text.mcap", b"t,u,v\n1,2,3\n"),
        Err(ReadError::NotMcap("text.mcap".into()))
    );
    // Another tool's MCAP: no auvms metadata, no auvms channels.
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let ch = w
        .add_channel(0, "/camera", "raw", &Default::default())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 1,
            publish_time: 1,
        },
        b"x",
    )
    .unwrap();
    w.finish().unwrap();
    let foreign = w.into_inner().into_inner();
    assert_eq!(
        read_recording("other.mcap", &foreign),
        Err(ReadError::Foreign("other.mcap".into()))
    );
    // An impossible opcode right after the magic.
    let mut bad = recording(10);
    bad[8] = 0x42;
    assert!(matches!(
        read_recording("bad.mcap", &bad),
        Err(ReadError::Corrupt { offset: 8, .. })
    ));
}

#[test]
fn a_chunk_declaring_a_huge_uncompressed_size_is_refused_before_allocating() {
    let mut bytes = recording(20);
    // Walk the top-level records to the first chunk (opcode 0x06).
    let mut pos = 8;
    while bytes[pos] != 0x06 {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap());
        pos += 9 + len as usize;
    }
    // Its uncompressed size: after the opcode, length, start and end times.
    let at = pos + 9 + 16;
    bytes[at..at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    match read_recording("huge.mcap", &bytes) {
        Err(ReadError::Corrupt { file, message, .. }) => {
            assert_eq!(file, "huge.mcap");
            assert!(
                message.contains("1099511627776 bytes uncompressed"),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
}
