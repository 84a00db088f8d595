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
    let port = common::free_port();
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
    // Frames for Foxglove's 3D panel, derived from each state: body and end effector in {I}.
    // The end effector's agrees with the simulator's own truth (noise is off).
    assert_eq!(per_topic.get("auvms/rec/frames"), Some(&600));
    let mut ee_truth = std::collections::BTreeMap::new();
    let mut ee_frames = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        if m.channel.topic == "auvms/rec/sim/truth" {
            ee_truth.insert(m.publish_time, v["ee_position_m"].clone());
        } else if m.channel.topic == "auvms/rec/frames" {
            assert_eq!(
                m.channel.schema.as_ref().unwrap().name,
                "foxglove.FrameTransform"
            );
            let parent = if v["child_frame_id"] == "world" {
                "map"
            } else {
                "world"
            };
            assert_eq!(v["parent_frame_id"], parent);
            let q = &v["rotation"];
            let norm: f64 = ["x", "y", "z", "w"]
                .iter()
                .map(|c| q[c].as_f64().unwrap().powi(2))
                .sum();
            assert!((norm - 1.0).abs() < 1e-12, "unit quaternion: {norm}");
            if v["child_frame_id"] == "end_effector" {
                ee_frames.insert(m.publish_time, v["translation"].clone());
            }
        }
    }
    assert_eq!(ee_frames.len(), 200);
    for (t, p) in &ee_frames {
        let truth = &ee_truth[t];
        for (i, c) in ["x", "y", "z"].iter().enumerate() {
            let d = p[c].as_f64().unwrap() - truth[i].as_f64().unwrap();
            assert!(d.abs() < 1e-9, "at {t}: {c} differs by {d} m");
        }
    }
    assert!(summary.channels.len() >= 10);
    // `report` from the recording alone gives the run's own figures, bit for bit.
    let report_json = dir.path().join("report.json");
    let plots = dir.path().join("plots");
    let out = common::auvms(&[
        "report",
        rec.to_str().unwrap(),
        "--json",
        report_json.to_str().unwrap(),
        "--plots",
        plots.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    for png in ["errors", "motion", "forecasts", "timing"] {
        let bytes = std::fs::read(plots.join(format!("{png}.png"))).expect(png);
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
            "{png}"
        );
    }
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

/// A lockstep `up` of `secs` on robot `robot`, recorded into `rec`; extra flags appended.
fn up_recorded(robot: &str, rec: &std::path::Path, secs: &str, extra: &[&str]) {
    let listen = format!("tcp/127.0.0.1:{}", common::free_port());
    let mut args = vec![
        "up",
        "--clock",
        "lockstep",
        "--quiet",
        "--duration",
        secs,
        "--robot",
        robot,
        "--listen",
        &listen,
        "--record",
        rec.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let out = common::auvms(&args);
    assert!(out.status.success(), "{}", common::stderr(&out));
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
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    let c = dir.path().join("c.mcap");
    let a_json = dir.path().join("a.json");
    up_recorded("replay-a", &a, "10", &["--json", a_json.to_str().unwrap()]);
    // The same configuration, the recorded sea instead of the built-in one.
    up_recorded("replay-b", &b, "10", &["--motion", a.to_str().unwrap()]);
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
    // A substituted predictor on the recorded sea: other commands, and the figures of the
    // in-process sweep on the same recorded sea, bit for bit.
    let up_json = dir.path().join("c.json");
    up_recorded(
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
    let out = common::auvms(&[
        "sweep",
        "--motion",
        a.to_str().unwrap(),
        "--duration",
        "10",
        "--horizons",
        "3",
        "--predictors",
        "last",
        "--json",
        sweep_json.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let sweep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sweep_json).unwrap()).unwrap();
    let up: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&up_json).unwrap()).unwrap();
    for field in ["pos_mean_mm", "pos_std_mm", "ang_mean_deg", "ang_std_deg"] {
        assert_eq!(
            sweep[0][field].as_f64().unwrap().to_bits(),
            up[field].as_f64().unwrap().to_bits(),
            "{field}"
        );
    }
}

#[test]
fn a_recorded_sea_with_station_keeping_or_another_period_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    up_recorded("replay-d", &a, "2", &[]);
    let out = common::auvms(&[
        "sweep",
        "--motion",
        a.to_str().unwrap(),
        "--duration",
        "2",
        "--station-keeping",
        "10",
    ]);
    assert!(!out.status.success());
    assert!(
        common::stderr(&out).contains("station_keeping_tau_secs = 0"),
        "{}",
        common::stderr(&out)
    );
    let out = common::auvms(&["sweep", "--motion", a.to_str().unwrap(), "--duration", "5"]);
    assert!(!out.status.success());
    assert!(
        common::stderr(&out).contains("covers only 2.000 s"),
        "{}",
        common::stderr(&out)
    );
}

#[test]
fn evaluate_ranks_predictors_on_a_recorded_sea() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let a_json = dir.path().join("a.json");
    up_recorded("evaluate", &a, "10", &["--json", a_json.to_str().unwrap()]);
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
    assert!(out.status.success(), "{}", common::stderr(&out));
    assert!(
        common::stdout(&out).contains("| 3 | 1 | ar2 |"),
        "{}",
        common::stdout(&out)
    );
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
    let up: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&a_json).unwrap()).unwrap();
    let ar2 = rows
        .iter()
        .find(|r| r["horizon"] == 3 && r["predictor"] == "ar2")
        .unwrap();
    for field in ["pos_mean_mm", "pos_std_mm", "ang_mean_deg", "ang_std_deg"] {
        assert_eq!(
            ar2[field].as_f64().unwrap().to_bits(),
            up[field].as_f64().unwrap().to_bits(),
            "{field}"
        );
    }
    // A file that is not a recording: a clear error, no panic.
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, "t,u,v,w,p,q,r\n").unwrap();
    let out = common::auvms(&["evaluate", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(
        common::stderr(&out).contains("not an MCAP file"),
        "{}",
        common::stderr(&out)
    );
}

/// Plays `file` with `flags` into a listening session in this process, subscribed to
/// `listen_to`; returns every (key, payload) received, in arrival order.
/// Waits for `want` messages (at most 30 s), then 300 ms more for any beyond them.
fn play_into(
    file: &std::path::Path,
    listen_to: &str,
    want: usize,
    flags: &[&str],
) -> Vec<(String, Vec<u8>)> {
    let bus = common::TestSession::listen();
    let endpoint = bus.endpoint.clone();
    let sub = bus.subscribe(listen_to);
    let mut args = vec!["play", file.to_str().unwrap(), "--connect", &endpoint];
    args.extend_from_slice(flags);
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_auvms"))
        .args(&args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = common::wait_output(child, std::time::Duration::from_secs(60));
    assert!(out.status.success(), "{}", common::stderr(&out));
    let mut got = Vec::new();
    collect(&sub, want, |s| {
        got.push((
            s.key_expr().as_str().to_string(),
            s.payload().to_bytes().into_owned(),
        ))
    });
    bus.close();
    got
}

#[test]
fn play_sends_the_recorded_messages_again_selected_windowed_and_remapped() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    up_recorded("play-src", &a, "2", &[]);
    let bytes = std::fs::read(&a).unwrap();
    let recorded: Vec<(u64, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "auvms/play-src/arm/command")
        .map(|m| (m.publish_time, m.data.into_owned()))
        .collect();
    assert_eq!(recorded.len(), 40);
    // Every command, in order, byte for byte, on the remapped key.
    let got = play_into(
        &a,
        "auvms/replayed/**",
        40,
        &[
            "--speed",
            "10",
            "--keys",
            "auvms/*/arm/command",
            "--remap",
            "auvms/play-src=auvms/replayed",
        ],
    );
    assert_eq!(
        got.len(),
        40,
        "{:?}",
        got.iter().map(|g| &g.0).collect::<Vec<_>>()
    );
    for ((key, data), (_, want)) in got.iter().zip(&recorded) {
        assert_eq!(key, "auvms/replayed/arm/command");
        assert_eq!(data, want);
    }
    // A window by publish time: steps 20..30 (1.0 s to 1.5 s of a 20 Hz run).
    let got = play_into(
        &a,
        "auvms/play-src/arm/command",
        10,
        &["--speed", "10", "--start", "1", "--end", "1.5"],
    );
    let ks: Vec<u64> = got
        .iter()
        .map(|(_, d)| {
            protocol::decode::<protocol::ArmCommand>(d)
                .unwrap()
                .header
                .k
        })
        .collect();
    assert_eq!(ks, (20..30).collect::<Vec<_>>());
    // --loop: the window again and again until SIGINT, then a clean exit.
    let got = play_looped(&a, "auvms/play-src/arm/command", 30);
    let ks: Vec<u64> = got
        .iter()
        .map(|d| {
            protocol::decode::<protocol::ArmCommand>(d)
                .unwrap()
                .header
                .k
        })
        .collect();
    assert!(ks.len() >= 30);
    for (i, k) in ks.iter().enumerate() {
        assert_eq!(*k, (i % 5) as u64, "pass {} of the 5-message window", i / 5);
    }
    // Bad flags: clear errors, no panic.
    for (flags, want) in [
        (vec!["--speed", "0"], "--speed 0: must be > 0"),
        (vec!["--remap", "nonsense"], "is not FROM=TO"),
        (vec!["--keys", "auvms/nothing/here"], "nothing to play"),
        (vec!["--start", "2", "--end", "1"], "must be after --start"),
    ] {
        let mut args = vec!["play", a.to_str().unwrap()];
        args.extend_from_slice(&flags);
        let out = common::auvms(&args);
        assert!(!out.status.success(), "{flags:?}");
        assert!(
            common::stderr(&out).contains(want),
            "{flags:?}: {}",
            common::stderr(&out)
        );
    }
}

/// Plays steps 0..5 of `file` in a loop into this process until at least `want` messages on
/// `key` have arrived, then stops the player with SIGINT; returns the payloads in order.
fn play_looped(file: &std::path::Path, key: &str, want: usize) -> Vec<Vec<u8>> {
    let bus = common::TestSession::listen();
    let endpoint = bus.endpoint.clone();
    let sub = bus.subscribe(key);
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_auvms"))
        .args([
            "play",
            file.to_str().unwrap(),
            "--connect",
            &endpoint,
            "--keys",
            key,
            "--end",
            "0.25",
            "--speed",
            "5",
            "--loop",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut got = Vec::new();
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while got.len() < want && std::time::Instant::now() < until {
        match sub.try_recv() {
            Ok(Some(s)) => got.push(s.payload().to_bytes().into_owned()),
            _ => std::thread::sleep(std::time::Duration::from_millis(5)),
        }
    }
    let pid = child.id().to_string();
    std::process::Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap();
    let out = common::wait_output(child, std::time::Duration::from_secs(30));
    assert!(out.status.success(), "{}", common::stderr(&out));
    assert!(
        common::stderr(&out).contains("(stopped)"),
        "{}",
        common::stderr(&out)
    );
    bus.close();
    got
}

#[test]
fn a_recorded_sea_played_into_a_new_predictor_gives_the_in_process_forecasts() {
    use predictor::PredictorSpec;
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    up_recorded("feed-src", &a, "2", &[]);
    // The recorded samples, in step order.
    let bytes = std::fs::read(&a).unwrap();
    let mut samples: Vec<protocol::Disturbance> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "auvms/feed-src/disturbance")
        .map(|m| protocol::decode(&m.data).unwrap())
        .collect();
    samples.sort_by_key(|d| d.header.k);
    samples.dedup_by_key(|d| d.header.k);
    assert_eq!(samples.len(), 41);

    // A listening session here; a new AR(3) predictor on robot "feed" joins it, and the
    // recording's disturbance stream is played to it under that robot's keys.
    let bus = common::TestSession::listen();
    let endpoint = bus.endpoint.clone();
    let keys = protocol::Keys::new("feed").unwrap();
    let sub = bus.subscribe(&keys.forecast("ar3"));
    let mut predictor = std::process::Command::new(env!("CARGO_BIN_EXE_auvms"))
        .args([
            "predictor",
            "--model",
            "ar3",
            "--robot",
            "feed",
            "--clock",
            "lockstep",
            "--connect",
            &endpoint,
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let up = bus.wait_alive(
        &keys.alive("predictor", "ar3"),
        std::time::Duration::from_secs(30),
    );
    assert!(up, "the predictor came up");
    let out = common::auvms(&[
        "play",
        a.to_str().unwrap(),
        "--connect",
        &endpoint,
        "--keys",
        "auvms/feed-src/disturbance",
        "--remap",
        "auvms/feed-src=auvms/feed",
        "--speed",
        "5",
    ]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let mut got: std::collections::BTreeMap<u64, protocol::Forecast> = Default::default();
    collect(&sub, samples.len(), |s| {
        let f: protocol::Forecast = protocol::decode(&s.payload().to_bytes()).unwrap();
        got.insert(f.start_step, f);
    });
    let _ = predictor.kill();
    let _ = predictor.wait();
    bus.close();

    // The same predictor in this process over the same samples: the same forecasts, bit for
    // bit, for every step (window 12 and N + 2 = 5 steps: the reference scenario's).
    let mut p = PredictorSpec::Ar(3).build(6, 12).unwrap();
    let mut buf = vec![0.0; 5 * 6];
    assert_eq!(
        got.len(),
        samples.len(),
        "a forecast for every played sample"
    );
    for d in &samples {
        if let (Some(nu), Some(t)) = (d.nu, d.sample_t_secs) {
            p.observe(t, &nu).unwrap();
        }
        p.forecast(5, &mut buf).unwrap();
        let f = &got[&d.header.k];
        let flat: Vec<u64> = f.steps.iter().flatten().map(|x| x.to_bits()).collect();
        assert_eq!(
            flat,
            buf.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "step {}",
            d.header.k
        );
    }
}

/// Hands `sub`'s samples to `take` until `want` have come (at most 30 s), then for 300 ms more
/// (so that a test sees any beyond the expected).
fn collect(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    want: usize,
    mut take: impl FnMut(zenoh::sample::Sample),
) {
    let start = std::time::Instant::now();
    let mut n = 0;
    let mut enough_at: Option<std::time::Instant> = None;
    loop {
        if let Some(t) = enough_at {
            if t.elapsed() > std::time::Duration::from_millis(300) {
                break;
            }
        } else if start.elapsed() > std::time::Duration::from_secs(30) {
            break;
        }
        match sub.try_recv() {
            Ok(Some(s)) => {
                take(s);
                n += 1;
                if n >= want && enough_at.is_none() {
                    enough_at = Some(std::time::Instant::now());
                }
            }
            _ => std::thread::sleep(std::time::Duration::from_millis(5)),
        }
    }
}
