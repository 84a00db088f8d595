//! The recorder's status on the wire: its key and type, the optional error left out when there
//! is none, and the checks that drop an inconsistent or oversized status.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use protocol::{
    decode, encode, schema_of, type_of_key, DecodeError, Header, Keys, RecorderStatus,
    MAX_RECORDER_ERROR_BYTES, SCHEMA_VERSION,
};

fn status() -> RecorderStatus {
    RecorderStatus {
        header: Header {
            schema: SCHEMA_VERSION,
            k: 3,
            stamp_ns: 1_700_000_000_000_000_000,
            source: "recorder".into(),
            incarnation: 9,
            seq: 3,
        },
        file: "recordings/run.mcap".into(),
        messages_written: 1200,
        messages_dropped: 0,
        messages_unwritten: 0,
        bytes_written: 65_536,
        write_failures: 0,
        disk_full: false,
        error: None,
    }
}

#[test]
fn the_status_has_its_own_key_and_round_trips() {
    let keys = Keys::new("spir").unwrap();
    assert_eq!(keys.recorder_status(), "auvms/spir/recorder/status");
    assert_eq!(type_of_key(&keys.recorder_status()), Some("RecorderStatus"));
    let ok = status();
    let bytes = encode(&ok);
    let json: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert!(json.get("error").is_none(), "no error, no field: {json}");
    assert_eq!(decode::<RecorderStatus>(&bytes).unwrap(), ok);
    let mut failed = status();
    failed.write_failures = 1;
    failed.disk_full = true;
    failed.messages_unwritten = 17;
    failed.error = Some("recordings/run.mcap: No space left on device (os error 28)".into());
    let back: RecorderStatus = decode(&encode(&failed)).unwrap();
    assert_eq!(back, failed);
    assert_eq!(back.messages_lost(), 17);
    // The schema names every field and needs no union type for the optional error.
    let schema = schema_of("RecorderStatus").unwrap();
    let props = schema["properties"].as_object().unwrap();
    for f in [
        "header",
        "file",
        "messages_written",
        "messages_dropped",
        "messages_unwritten",
        "bytes_written",
        "write_failures",
        "disk_full",
        "error",
    ] {
        assert!(props.contains_key(f), "{f}: {schema}");
    }
    let required: Vec<&str> = schema["required"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(!required.contains(&"error"), "{required:?}");
}

#[test]
fn an_inconsistent_or_oversized_status_is_dropped() {
    let mut no_text = status();
    no_text.write_failures = 1;
    assert!(matches!(
        decode::<RecorderStatus>(&encode(&no_text)),
        Err(DecodeError::Invalid(_))
    ));
    let mut full_without_failure = status();
    full_without_failure.disk_full = true;
    full_without_failure.error = Some("full".into());
    assert!(matches!(
        decode::<RecorderStatus>(&encode(&full_without_failure)),
        Err(DecodeError::Invalid(_))
    ));
    let mut text_without_failure = status();
    text_without_failure.error = Some("what failure?".into());
    assert!(matches!(
        decode::<RecorderStatus>(&encode(&text_without_failure)),
        Err(DecodeError::Invalid(_))
    ));
    let mut huge = status();
    huge.write_failures = 1;
    huge.error = Some("x".repeat(MAX_RECORDER_ERROR_BYTES + 1));
    assert!(matches!(
        decode::<RecorderStatus>(&encode(&huge)),
        Err(DecodeError::Invalid(_))
    ));
    let mut long_name = status();
    long_name.file = "f".repeat(MAX_RECORDER_ERROR_BYTES + 1);
    assert!(matches!(
        decode::<RecorderStatus>(&encode(&long_name)),
        Err(DecodeError::Invalid(_))
    ));
    let text = String::from_utf8(encode(&status())).unwrap();
    let negative = text.replacen("\"messages_written\":1200", "\"messages_written\":-1", 1);
    assert!(matches!(
        decode::<RecorderStatus>(negative.as_bytes()),
        Err(DecodeError::Malformed(_))
    ));
}
