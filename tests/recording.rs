//! A recording of a whole `up` session, read by independent readers: the Rust mcap crate and
//! the Python `mcap` library, every message decoded as JSON and checked against its channel's
//! JSON Schema.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::process::Command;

fn python_has(modules: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            !std::env::var("CI").is_ok_and(|v| v == "true"),
            "CI=true and python3 cannot import {modules} (.ci/run installs them)"
        );
        println!("SKIP: python3 cannot import {modules} (pip install mcap jsonschema)");
    }
    ok
}

const CHECK: &str = r#"
import json, sys, collections
import jsonschema
from mcap.reader import make_reader
counts = collections.Counter()
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert "configuration" in meta["auvms"] and "git_commit" in meta["auvms"], meta
    validators = {}
    for schema, channel, message in reader.iter_messages():
        if schema is None:
            counts["raw"] += 1
            continue
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        if schema.id not in validators:
            validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
        validators[schema.id].validate(json.loads(message.data))
        counts[schema.name] += 1
print(json.dumps(counts))
"#;

#[test]
fn an_up_session_is_recorded_and_read_by_independent_readers() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("session.mcap");
    let up_json = dir.path().join("up.json");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let out = common::auvms(&[
        "up",
        "--clock",
        "lockstep",
        "--quiet",
        "--duration",
        "10",
        "--robot",
        "rec",
        "--listen",
        &format!("tcp/127.0.0.1:{port}"),
        "--record",
        rec.to_str().unwrap(),
        "--json",
        up_json.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    // The Rust reader.
    let bytes = std::fs::read(&rec).expect("recording written");
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary and index written at the end");
    let mut per_topic = std::collections::BTreeMap::<String, u64>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *per_topic.entry(m.channel.topic.clone()).or_default() += 1;
    }
    for topic in [
        "vehicle/state",
        "disturbance",
        "forecast/ar2",
        "arm/command",
        "planner/status",
        "sim/truth",
    ] {
        assert_eq!(
            per_topic.get(&format!("auvms/rec/{topic}")),
            Some(&200),
            "{topic}: {per_topic:?}"
        );
    }
    assert_eq!(per_topic.get("auvms/rec/sim/summary"), Some(&1));
    assert!(summary.channels.len() >= 10);
    // `report` from the recording alone gives the run's own figures, bit for bit.
    let report_json = dir.path().join("report.json");
    let out = common::auvms(&[
        "report",
        rec.to_str().unwrap(),
        "--json",
        report_json.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report_json).unwrap()).unwrap();
    let up: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&up_json).unwrap()).unwrap();
    for field in ["pos_mean_mm", "pos_std_mm", "ang_mean_deg", "ang_std_deg"] {
        assert_eq!(
            report[field].as_f64().unwrap().to_bits(),
            up[field].as_f64().unwrap().to_bits(),
            "{field}"
        );
    }
    for field in [
        "horizon",
        "predictor",
        "steps",
        "missed_ticks",
        "fallback_ticks",
        "limit_violations",
    ] {
        assert_eq!(report[field], up[field], "{field}");
    }
    assert_eq!(report["complete"], true);
    let ar2 = report["forecast_rmse"]["ar2"]
        .as_array()
        .expect("ar2 scored");
    assert_eq!(ar2.len(), 3, "one row per horizon step");
    assert!(common::stdout(&out).contains("| 3 | ar2 |"));
    // The Python reader, with schema validation of every message.
    if !python_has("mcap, jsonschema") {
        return;
    }
    let py = Command::new("python3")
        .args(["-c", CHECK, rec.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let counts: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(counts["ArmCommand"], 200);
    assert_eq!(counts["VehicleState"], 200);
    assert_eq!(counts["SimSummary"], 1);
}
