//! A recording of a whole `up` session, read by independent readers: the Rust mcap crate and
//! the Python `mcap` library, every message decoded as JSON and checked against its channel's
//! JSON Schema.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;
use crate::viewer;

/// Every channel's schema follows the viewer rules, a Foxglove-style viewer makes a
/// definition of it, and that definition describes every field of every message on it.
/// Returns the number of channels checked.
fn every_channel_opens_in_a_viewer(bytes: &[u8]) -> usize {
    let summary = mcap::Summary::read(bytes).unwrap().expect("summary");
    let mut defs = std::collections::BTreeMap::new();
    for (id, ch) in &summary.channels {
        let Some(schema) = &ch.schema else {
            continue; // raw channels: payloads that did not decode
        };
        assert_eq!(schema.encoding, "jsonschema", "{}", ch.topic);
        let s: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let breaches = protocol::viewer_rule_violations(&s);
        assert!(
            breaches.is_empty(),
            "{} ({}): {breaches:#?}",
            ch.topic,
            schema.name
        );
        let d = viewer::message_definition(&s)
            .unwrap_or_else(|e| panic!("{} ({}): a viewer refuses it: {e}", ch.topic, schema.name));
        defs.insert(*id, d);
    }
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        let Some(d) = defs.get(&m.channel.id) else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let missing = viewer::undescribed_fields(d, &v);
        assert!(missing.is_empty(), "{}: {missing:?}", m.channel.topic);
    }
    defs.len()
}

/// The log-time span and the header-stamp span of the typed messages, s.
fn time_spans(bytes: &[u8]) -> (f64, f64) {
    let (mut log, mut stamp) = ((u64::MAX, 0u64), (u64::MAX, 0u64));
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.schema.is_none() {
            continue;
        }
        log = (log.0.min(m.log_time), log.1.max(m.log_time));
        stamp = (stamp.0.min(m.publish_time), stamp.1.max(m.publish_time));
    }
    (
        (log.1 - log.0) as f64 * 1e-9,
        (stamp.1 - stamp.0) as f64 * 1e-9,
    )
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
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("session.mcap");
    let up_json = dir.path().join("up.json");
    let up = common::Up::new("rec")
        .lockstep()
        .duration(10)
        .record(&rec)
        .json(&up_json);
    let out = up.output();
    assert!(out.status.success(), "{}", common::stderr(&out));
    // The Rust reader.
    let bytes = std::fs::read(&rec).expect("recording written");
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary and index written at the end");
    messages_per_topic(&bytes);
    frames_compose_to_the_simulators_truth(&bytes);
    assert!(summary.channels.len() >= 10);
    // Every channel opens in a viewer, and the recording plays at the speed of its sea: the
    // log times span the stamps' span (lockstep: start + k dT), not the run's wall time.
    assert!(every_channel_opens_in_a_viewer(&bytes) >= 10);
    let (log_span, stamp_span) = time_spans(&bytes);
    assert!(stamp_span > 9.9, "stamps span {stamp_span} s");
    assert!(
        (log_span - stamp_span).abs() <= 0.01 * stamp_span,
        "log times span {log_span} s, stamps {stamp_span} s"
    );
    report_gives_the_runs_figures(dir.path(), &rec, &up_json);
    // The Python reader, with schema validation of every message.
    if !common::python_has("mcap, jsonschema", "pip install mcap jsonschema") {
        return;
    }
    let counts = common::python_json(CHECK, &[rec.to_str().unwrap()]);
    assert_eq!(counts["ArmCommand"], 200);
    assert_eq!(counts["VehicleState"], 200);
    assert_eq!(counts["SimSummary"], 1);
}

/// The messages of the 10 s session on each topic.
fn messages_per_topic(bytes: &[u8]) {
    let mut per_topic = std::collections::BTreeMap::<String, u64>::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        *per_topic.entry(m.channel.topic.clone()).or_default() += 1;
    }
    // The simulator sends the last step's sample after the run: 201 samples for 200 steps.
    assert_eq!(per_topic.get("auvms/rec/disturbance"), Some(&201));
    assert!(per_topic.get("auvms/rec/forecast/ar2") >= Some(&200));
    for topic in [
        "vehicle/state",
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
    // Frames: ten per state (below).
    assert_eq!(per_topic.get("auvms/rec/frames"), Some(&2000));
}

/// Frames for Foxglove's 3D panel, derived from each state: one chain from map to the end
/// effector through the body, the arm base and the six links. The end effector composed
/// through the chain agrees with the simulator's own truth (noise is off).
fn frames_compose_to_the_simulators_truth(bytes: &[u8]) {
    let parents = [
        ("world", "map"),
        ("body", "world"),
        ("arm_base", "body"),
        ("link1", "arm_base"),
        ("link2", "link1"),
        ("link3", "link2"),
        ("link4", "link3"),
        ("link5", "link4"),
        ("link6", "link5"),
        ("end_effector", "link6"),
    ];
    let mut ee_truth = std::collections::BTreeMap::new();
    let mut chains =
        std::collections::BTreeMap::<u64, std::collections::BTreeMap<String, _>>::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        if m.channel.topic == "auvms/rec/sim/truth" {
            ee_truth.insert(m.publish_time, v["ee_position_m"].clone());
        } else if m.channel.topic == "auvms/rec/frames" {
            assert_eq!(
                m.channel.schema.as_ref().unwrap().name,
                "foxglove.FrameTransform"
            );
            let child = v["child_frame_id"].as_str().unwrap().to_string();
            let parent = parents
                .iter()
                .find(|(c, _)| *c == child)
                .expect("a known frame")
                .1;
            assert_eq!(v["parent_frame_id"], parent, "{child}");
            let q = &v["rotation"];
            let c = |o: &serde_json::Value, n: &str| o[n].as_f64().unwrap();
            let norm: f64 = ["x", "y", "z", "w"].iter().map(|n| c(q, n).powi(2)).sum();
            assert!((norm - 1.0).abs() < 1e-12, "unit quaternion: {norm}");
            let rotation = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                c(q, "w"),
                c(q, "x"),
                c(q, "y"),
                c(q, "z"),
            ));
            let t = &v["translation"];
            let translation = nalgebra::Vector3::new(c(t, "x"), c(t, "y"), c(t, "z"));
            chains.entry(m.publish_time).or_default().insert(
                child,
                nalgebra::Isometry3::from_parts(translation.into(), rotation),
            );
        }
    }
    assert_eq!(chains.len(), 200);
    for (t, frames) in &chains {
        assert_eq!(frames.len(), parents.len());
        // end_effector in world: link by link, up to the body in world.
        let ee = parents[1..]
            .iter()
            .rev()
            .fold(nalgebra::Isometry3::identity(), |acc, (child, _)| {
                frames[*child] * acc
            });
        let truth = &ee_truth[t];
        for i in 0..3 {
            let d = ee.translation.vector[i] - truth[i].as_f64().unwrap();
            assert!(d.abs() < 1e-9, "at {t}: axis {i} differs by {d} m");
        }
    }
}

/// `report` from the recording alone gives the run's own figures (`up_json`), bit for bit,
/// also from the recording rewritten as schema version 1.
fn report_gives_the_runs_figures(
    dir: &std::path::Path,
    rec: &std::path::Path,
    up_json: &std::path::Path,
) {
    let report_json = dir.join("report.json");
    let plots = dir.join("plots");
    let out = common::auvms_ok(&[
        "report",
        rec.to_str().unwrap(),
        "--json",
        report_json.to_str().unwrap(),
        "--plots",
        plots.to_str().unwrap(),
    ]);
    for png in ["errors", "motion", "forecasts", "timing"] {
        let bytes = std::fs::read(plots.join(format!("{png}.png"))).expect(png);
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
            "{png}"
        );
    }
    let report = common::read_json(&report_json);
    let up = common::read_json(up_json);
    common::assert_same_figures(&report, &up, "report vs up");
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
    // A recording of schema version 1 is still read: `report` gives the same figures.
    let v1 = dir.join("v1.mcap");
    assert!(common::downgrade_to_v1(rec, &v1) > 1000);
    let v1_json = dir.join("report-v1.json");
    let v1_report = common::auvms_json(&["report", v1.to_str().unwrap()], &v1_json);
    for field in [
        "pos_mean_mm",
        "pos_std_mm",
        "ang_mean_deg",
        "steps",
        "forecast_rmse",
    ] {
        assert_eq!(v1_report[field], report[field], "version 1: {field}");
    }
    let ar2 = report["forecast_rmse"]["ar2"]
        .as_array()
        .expect("ar2 scored");
    assert_eq!(ar2.len(), 3, "one row per horizon step");
    assert!(common::stdout(&out).contains("| 3 | ar2 |"));
}

/// The recorded arm commands, by step: the joint rates' exact bytes as published.
fn commands(rec: &std::path::Path) -> Vec<(u64, Vec<u8>)> {
    let bytes = std::fs::read(rec).unwrap();
    let mut v = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic.ends_with("/arm/command") {
            let c: protocol::ArmCommand = protocol::decode(&m.data).unwrap();
            let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let qdot = serde_json::to_vec(&json["qdot_rad_s"]).unwrap();
            assert_eq!(
                c.qdot_rad_s.map(f64::to_bits),
                serde_json::from_slice::<[f64; 6]>(&qdot)
                    .unwrap()
                    .map(f64::to_bits)
            );
            v.push((c.header.k, qdot));
        }
    }
    v.sort();
    v.dedup_by_key(|(k, _)| *k);
    v
}

#[test]
fn a_lockstep_recording_replayed_as_the_sea_gives_the_same_commands() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    let c = dir.path().join("c.mcap");
    let a_json = dir.path().join("a.json");
    common::up_recorded("replay-a", &a, "10", &["--json", a_json.to_str().unwrap()]);
    // The same configuration, the recorded sea instead of the built-in one.
    common::up_recorded("replay-b", &b, "10", &["--motion", a.to_str().unwrap()]);
    let (ca, cb) = (commands(&a), commands(&b));
    assert_eq!(ca.len(), 200);
    assert_eq!(
        ca.iter().map(|(k, _)| *k).collect::<Vec<_>>(),
        (0..200).collect::<Vec<_>>()
    );
    for ((ka, qa), (kb, qb)) in ca.iter().zip(&cb) {
        assert_eq!(ka, kb);
        assert_eq!(
            String::from_utf8_lossy(qa),
            String::from_utf8_lossy(qb),
            "step {ka}: the replayed command differs"
        );
    }
    assert_eq!(ca.len(), cb.len());
    // The same sea from a recording of schema version 1: the same commands.
    let a_v1 = dir.path().join("a-v1.mcap");
    let b_v1 = dir.path().join("b-v1.mcap");
    common::downgrade_to_v1(&a, &a_v1);
    common::up_recorded(
        "replay-v1",
        &b_v1,
        "10",
        &["--motion", a_v1.to_str().unwrap()],
    );
    assert_eq!(
        commands(&b_v1),
        cb,
        "a version-1 sea replays as the same sea"
    );
    // A substituted predictor on the recorded sea: other commands, and the figures of the
    // in-process sweep on the same recorded sea, bit for bit.
    let up_json = dir.path().join("c.json");
    common::up_recorded(
        "replay-c",
        &c,
        "10",
        &[
            "--motion",
            a.to_str().unwrap(),
            "--predictor",
            "last",
            "--json",
            up_json.to_str().unwrap(),
        ],
    );
    let cc = commands(&c);
    assert_eq!(cc.len(), 200);
    assert!(cc.iter().zip(&ca).filter(|(x, y)| x.1 != y.1).count() > 150);
    let sweep_json = dir.path().join("sweep.json");
    let sweep = common::auvms_json(
        &[
            "sweep",
            "--motion",
            a.to_str().unwrap(),
            "--duration",
            "10",
            "--horizons",
            "3",
            "--predictors",
            "last",
        ],
        &sweep_json,
    );
    let up = common::read_json(&up_json);
    common::assert_same_figures(&sweep[0], &up, "sweep vs up");
}

#[test]
fn a_recorded_sea_with_station_keeping_or_another_period_is_refused() {
    let _any = common::parallel();
    let (_dir, a, _) = common::recorded_in_temp("replay-d", "a.mcap", "2");
    let out = common::auvms(&[
        "sweep",
        "--motion",
        a.to_str().unwrap(),
        "--duration",
        "2",
        "--station-keeping",
        "10",
    ]);
    common::assert_fails_saying(&out, &["station_keeping_tau_secs = 0"]);
    let out = common::auvms(&["sweep", "--motion", a.to_str().unwrap(), "--duration", "5"]);
    common::assert_fails_saying(&out, &["covers only 2.000 s"]);
}

#[test]
fn evaluate_ranks_predictors_on_a_recorded_sea() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let a_json = dir.path().join("a.json");
    common::up_recorded("evaluate", &a, "10", &["--json", a_json.to_str().unwrap()]);
    let json = dir.path().join("board.json");
    let out = common::auvms(&[
        "evaluate",
        a.to_str().unwrap(),
        "--predictors",
        "none,last,ar2",
        "--horizons",
        "1,3",
        "--json",
        json.to_str().unwrap(),
    ]);
    common::assert_succeeds_saying(&out, &["| 3 | 1 | ar2 |"]);
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(rows.len(), 6);
    for n in [1, 3] {
        let at: Vec<&serde_json::Value> = rows.iter().filter(|r| r["horizon"] == n).collect();
        assert_eq!(
            at.iter()
                .map(|r| r["rank"].as_u64().unwrap())
                .collect::<Vec<_>>(),
            [1, 2, 3]
        );
        assert!(at
            .windows(2)
            .all(|w| w[0]["pos_mean_mm"].as_f64() <= w[1]["pos_mean_mm"].as_f64()));
        assert_eq!(at[2]["predictor"], "none", "no prediction is last at N={n}");
    }
    // The recorded run itself (ar2, N = 3) is reproduced offline, bit for bit.
    let up = common::read_json(&a_json);
    let ar2 = rows
        .iter()
        .find(|r| r["horizon"] == 3 && r["predictor"] == "ar2")
        .unwrap();
    common::assert_same_figures(ar2, &up, "evaluate vs up");
    // A file that is not a recording: a clear error, no panic.
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, "t,u,v,w,p,q,r\n").unwrap();
    let out = common::auvms(&["evaluate", bad.to_str().unwrap()]);
    common::assert_fails_saying(&out, &["not an MCAP file"]);
}

#[test]
fn a_realtime_recording_is_logged_at_receive_time_and_opens_in_a_viewer() {
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("realtime.mcap");
    let out = common::Up::new("rt-rec")
        .args(&["--clock", "realtime"])
        .duration(3)
        .record(&rec)
        .output();
    assert!(out.status.success(), "{}", common::stderr(&out));
    let bytes = std::fs::read(&rec).expect("recording written");
    assert!(every_channel_opens_in_a_viewer(&bytes) >= 10);
    let (log_span, stamp_span) = time_spans(&bytes);
    assert!(stamp_span > 2.9, "stamps span {stamp_span} s");
    assert!(
        (log_span - stamp_span).abs() <= 0.05 * stamp_span,
        "log times span {log_span} s, stamps {stamp_span} s"
    );
}
