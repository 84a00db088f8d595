//! Supervision under `auvms up`, on the path a user takes: a child killed with -9 is restarted
//! and the run reaches its end (predictor, planner, recorder in realtime; the planner in
//! lockstep); Ctrl-C writes `--json` and exits 130; a remote predictor joins a running `up`.
//! Real processes on loopback, one run at a time, a timeout around every wait.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use common::procs::{children_running, wait_child};

use std::path::Path;
use std::time::{Duration, Instant};

use common::{n, read_json, Proc, Up};

/// Waits for `up` to exit (at most `timeout`); returns its exit code and its standard error.
fn finish(up: Proc, timeout: Duration) -> (Option<i32>, String) {
    let out = up.finish(timeout);
    (out.status.code(), common::stderr(&out))
}

fn restarts(v: &serde_json::Value) -> (u64, serde_json::Value) {
    let r = v["restarts"].clone();
    let sum = r
        .as_object()
        .expect("restarts is an object")
        .values()
        .map(|c| c.as_u64().unwrap())
        .sum();
    (sum, r)
}

/// What [`kill_one`] leaves.
struct Killed {
    /// The temporary directory of the run.
    dir: tempfile::TempDir,
    /// The run's `--json`.
    m: serde_json::Value,
    /// Its recording (the first part).
    rec: std::path::PathBuf,
    /// Its standard error.
    err: String,
    /// `report`'s output on the recording.
    report: String,
}

/// Kills the `subcommand` child of a running `up` (in a temporary directory of its own) with
/// -9 once the run is `after` in, and lets the run end; requires that the exit was logged,
/// that the child was restarted once and is not a stall, and that `report` reads the
/// recording.
fn kill_one(subcommand: &str, clock: &str, seconds: &str, after: Duration) -> Killed {
    let dir = tempfile::tempdir().unwrap();
    let component = if subcommand == "record" {
        "recorder"
    } else {
        subcommand
    };
    let rec = dir.path().join("session.mcap");
    let out = dir.path().join("up.json");
    let robot = format!("sv-{subcommand}-{clock}");
    let up = Up::new(&robot)
        .args(&["--clock", clock])
        .duration(seconds)
        .record(&rec)
        .json(&out)
        .spawn();
    let pid = up.0.id();
    let first_sim = wait_child(pid, "vehicle-sim", Duration::from_secs(30));
    let victim = wait_child(pid, subcommand, Duration::from_secs(30));
    std::thread::sleep(after);
    assert!(
        children_running(pid, "vehicle-sim").contains(&first_sim),
        "the run is still going when the {subcommand} is killed"
    );
    // SAFETY: kill(2) on a child of our child.
    unsafe {
        libc::kill(victim as i32, libc::SIGKILL);
    }
    let restarted = {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let now: Vec<u32> = children_running(pid, subcommand);
            if let Some(p) = now.iter().find(|p| **p != victim) {
                break *p;
            }
            assert!(
                Instant::now() < deadline,
                "the {subcommand} was not restarted"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    assert_ne!(restarted, victim);
    let (code, err) = finish(up, Duration::from_secs(120));
    assert_eq!(code, Some(0), "the run reached its end: {err}");
    let m = read_json(&out);
    assert_eq!(
        m["stalls"],
        serde_json::json!({}),
        "a killed and restarted {subcommand} is not a stall: {m}"
    );
    assert!(
        err.contains(&format!("the {component}")),
        "the exit is logged: {err}"
    );
    let (sum, r) = restarts(&m);
    assert_eq!((sum, r[component].as_u64()), (1, Some(1)), "{m}");
    let report = report_reads(&rec);
    Killed {
        dir,
        m,
        rec,
        err,
        report,
    }
}

/// [`kill_one`] in an 8 s realtime run, 3 s in.
fn kill_one_in_realtime(subcommand: &str) -> Killed {
    kill_one(subcommand, "realtime", "8", Duration::from_secs(3))
}

/// Every part of a recording is read by `report`.
fn report_reads(rec: &Path) -> String {
    let out = common::auvms_ok(&["report", rec.to_str().unwrap()]);
    common::stdout(&out)
}

#[test]
fn a_killed_predictor_is_restarted_and_the_planner_falls_back_meanwhile() {
    let _one = common::serial();
    let Killed { m, .. } = kill_one_in_realtime("predictor");
    assert_eq!(
        n(&m, "steps"),
        140,
        "the metrics' steps (from 1 s on) of all 160: {m}"
    );
    assert_eq!(n(&m, "missed_ticks"), 0, "{m}");
    assert!(n(&m, "fallback_ticks") > 0, "{m}");
    assert_eq!(n(&m, "safe_stops"), 0, "{m}");
    assert_eq!(n(&m, "arm_stopped_ticks"), 0, "{m}");
    assert!(
        n(&m, "fresh_ticks") > n(&m, "fallback_ticks"),
        "back on the restarted stream: {m}"
    );
}

#[test]
fn a_killed_planner_stops_the_arm_and_the_restarted_one_takes_over() {
    let _one = common::serial();
    // The directory holds the recording read below.
    let Killed {
        dir: _dir, m, rec, ..
    } = kill_one_in_realtime("planner");
    let stopped = n(&m, "arm_stopped_ticks");
    assert!(stopped >= 1, "the simulator stopped the arm: {m}");
    // Commands resume: the restarted planner's commands reach the end of the run.
    let bytes = std::fs::read(&rec).unwrap();
    let recording = recorder::read_recording("session.mcap", &bytes).unwrap();
    let mut by_incarnation = std::collections::BTreeMap::<u64, (u64, u64)>::new();
    for msg in &recording.messages {
        if msg.topic.ends_with("/arm/command") {
            let c: protocol::ArmCommand = protocol::decode(&msg.data).unwrap();
            let e = by_incarnation
                .entry(c.header.incarnation)
                .or_insert((u64::MAX, 0));
            *e = (e.0.min(c.header.k), e.1.max(c.header.k));
        }
    }
    assert_eq!(
        by_incarnation.len(),
        2,
        "two planners commanded: {by_incarnation:?}"
    );
    let (first, second) = {
        let mut v: Vec<(u64, u64)> = by_incarnation.into_values().collect();
        v.sort();
        (v[0], v[1])
    };
    assert!(
        second.0 > first.1,
        "the restarted planner took over after the first: {first:?} {second:?}"
    );
    assert!(
        second.1 >= 158,
        "its commands go on to the end of the run: {second:?}"
    );
    assert!(
        stopped < 160 - second.0 + 40,
        "the arm moves again once it commands: {m}"
    );
}

#[test]
fn a_killed_recorder_goes_on_into_the_next_part_and_report_reads_them_all() {
    let _one = common::serial();
    let Killed {
        dir,
        m,
        rec,
        err,
        report: text,
    } = kill_one_in_realtime("record");
    assert_eq!(n(&m, "missed_ticks"), 0, "{m}");
    let part = dir.path().join("session.1.mcap");
    assert!(part.is_file(), "the second part exists: {err}");
    assert!(err.contains("session.1.mcap"), "{err}");
    // Each part alone, and both through the first.
    let truths = |p: &Path| {
        let bytes = std::fs::read(p).unwrap();
        let rec = recorder::read_recording(&p.display().to_string(), &bytes).unwrap();
        rec.messages
            .iter()
            .filter(|m| m.topic.ends_with("/sim/truth"))
            .count()
    };
    let (a, b) = (truths(&rec), truths(&part));
    assert!(a > 20 && b > 20, "both parts hold the run: {a} + {b}");
    assert!(
        text.contains("further part"),
        "report names the parts: {text}"
    );
    let (_, session) = auvms::recording::read_recording_file(&rec).unwrap();
    let s = auvms::recording::Session::from_recording("session", &session).unwrap();
    assert!(s.truths.len() >= a.max(b), "the session holds both parts");
    assert!(
        s.summary.is_some(),
        "the summary, in the second part, is found"
    );
    // The sea lost while the recorder was down is not made up: replaying it (evaluate,
    // --motion) is refused with the steps missing, across the parts.
    let out = common::auvms(&["evaluate", rec.to_str().unwrap(), "--predictors", "last"]);
    let err = common::stderr(&out);
    assert!(
        !out.status.success() && err.contains("missing") && err.contains("restarted"),
        "{err}"
    );
    assert!(
        err.contains("further part"),
        "the error names the parts: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn in_lockstep_a_killed_planner_holds_the_step_and_the_arm_never_stops() {
    let _one = common::serial();
    let Killed { m, .. } = kill_one("planner", "lockstep", "600", Duration::from_millis(1500));
    assert_eq!(
        n(&m, "steps"),
        11_980,
        "the metrics' steps (from 1 s on) of all 12,000: {m}"
    );
    // Every tick planned on its forecast. The counts are the planners' own, from each
    // incarnation's last status: the killed planner publishes a tick's command before its
    // status, so a kill between the two leaves that one tick (planned fresh and applied)
    // uncounted.
    let fresh = n(&m, "fresh_ticks");
    assert!(
        (11_999..=12_000).contains(&fresh),
        "every tick planned on its forecast (the killed planner's last uncounted at most): {m}"
    );
    for f in ["reanchored_ticks", "shifted_ticks", "fallback_ticks"] {
        assert_eq!(n(&m, f), 0, "{f}: {m}");
    }
    assert_eq!(n(&m, "arm_stopped_ticks"), 0, "{m}");
    assert_eq!(n(&m, "missed_ticks"), 0, "{m}");
}

#[test]
fn ctrl_c_writes_the_json_and_exits_130() {
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("up.json");
    let up = Up::new("sv-ctrl-c")
        .no_record()
        .duration(600)
        .json(&out)
        .spawn();
    let pid = up.0.id();
    wait_child(pid, "vehicle-sim", Duration::from_secs(30));
    std::thread::sleep(Duration::from_secs(3));
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(pid as i32, libc::SIGINT);
    }
    let (code, err) = finish(up, Duration::from_secs(30));
    assert_eq!(code, Some(130), "{err}");
    let m = read_json(&out);
    assert_eq!(m["interrupted"], true, "{m}");
    let steps = n(&m, "steps");
    assert!(
        (20..12_000).contains(&steps),
        "the steps run before Ctrl-C: {m}"
    );
}

/// An `ar2` predictor of id `topside` joining `up` as a client, with `extra` flags.
fn topside_predictor(up: &Up, extra: &[&str]) -> Proc {
    let robot = up.robot();
    let mut args = vec!["predictor", "--model", "ar2", "--id", "topside"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&[
        "--mode",
        "client",
        "--connect",
        up.endpoint(),
        "--robot",
        robot,
    ]);
    common::bus::spawn(&args)
}

#[test]
fn a_remote_predictor_joins_a_running_up() {
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    // Lockstep: step 0 waits for it, then every step is planned on it.
    let out = dir.path().join("lockstep.json");
    let up = Up::new("sv-remote")
        .no_record()
        .lockstep()
        .duration(10)
        .args(&["--remote-predictor", "topside"])
        .json(&out);
    let running = up.spawn();
    std::thread::sleep(Duration::from_secs(2));
    let _topside = topside_predictor(&up, &["--clock", "lockstep"]);
    let (code, err) = finish(running, Duration::from_secs(90));
    assert_eq!(code, Some(0), "{err}");
    let m = read_json(&out);
    assert_eq!(m["predictor"], "topside", "{m}");
    assert_eq!(
        n(&m, "fresh_ticks"),
        200,
        "every step on the remote stream: {m}"
    );
    assert_eq!(n(&m, "fallback_ticks"), 0, "{m}");
    // Realtime: the planner starts on its fallback and takes the stream when it arrives;
    // the local predictor given after it is not the one selected.
    let out = dir.path().join("realtime.json");
    let up = Up::new("sv-remote-rt")
        .no_record()
        .duration(8)
        .args(&["--remote-predictor", "topside", "--predictor", "last"])
        .json(&out);
    let running = up.spawn();
    wait_child(running.0.id(), "vehicle-sim", Duration::from_secs(30));
    std::thread::sleep(Duration::from_secs(2));
    let _topside = topside_predictor(&up, &[]);
    let (code, err) = finish(running, Duration::from_secs(60));
    assert_eq!(code, Some(0), "{err}");
    let m = read_json(&out);
    assert_eq!(m["predictor"], "topside", "{m}");
    assert!(
        n(&m, "fallback_ticks") > 0,
        "the fallback until it joined: {m}"
    );
    assert!(n(&m, "fresh_ticks") > 0, "then its stream: {m}");
    assert_eq!(n(&m, "missed_ticks"), 0, "{m}");
}

#[test]
fn a_remote_predictor_that_never_joins_a_lockstep_run_is_a_clear_error() {
    let _one = common::serial();
    let up = Up::new("sv-never")
        .no_record()
        .lockstep()
        .duration(5)
        .args(&["--remote-predictor", "topside", "--wait", "2"])
        .spawn();
    let (code, err) = finish(up, Duration::from_secs(60));
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("topside") && err.contains("auvms predictor") && err.contains("--connect"),
        "the error says what to start where: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}
