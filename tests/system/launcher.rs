//! The launcher and the tools around a running system, with real processes on loopback: no
//! orphans, a port in use, `ps`, a Python predictor swapped in, a recorder killed with -9.
//! One multi-process test at a time; a timeout around every wait.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use common::bus::*;

fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir("/proc") {
        for e in entries.flatten() {
            let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            if let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) {
                // ppid is the 4th field, after the ")" that closes the command name.
                if let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) {
                    let fields: Vec<&str> = rest.split_whitespace().collect();
                    if fields.get(1).and_then(|f| f.parse::<u32>().ok()) == Some(pid) {
                        out.push(p);
                    }
                }
            }
        }
    }
    out
}

fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            !s.rsplit_once(')')
                .map(|(_, r)| r.trim_start().starts_with('Z'))
                .unwrap_or(true)
        })
        .unwrap_or(false)
}

#[test]
fn up_leaves_no_orphans_when_stopped_or_killed() {
    let _one = common::serial();
    for signal in [libc::SIGINT, libc::SIGKILL] {
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("orphans.mcap");
        let up = common::Up::new("orphans").duration(600).record(&rec);
        let mut up = spawn(&up.argv());
        let pid = up.0.id();
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut kids = Vec::new();
        while Instant::now() < deadline {
            kids = children_of(pid);
            if kids.len() >= 4 {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        assert_eq!(
            kids.len(),
            4,
            "recorder, predictor, planner and vehicle-sim started"
        );
        std::thread::sleep(Duration::from_millis(500));
        // SAFETY: kill(2) on our own child.
        unsafe {
            libc::kill(pid as i32, signal);
        }
        let _ = up.0.wait();
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline && kids.iter().any(|k| alive(*k)) {
            std::thread::sleep(Duration::from_millis(50));
        }
        let left: Vec<u32> = kids.iter().copied().filter(|k| alive(*k)).collect();
        assert!(
            left.is_empty(),
            "signal {signal}: children {left:?} outlived up"
        );
    }
}

#[test]
fn a_port_in_use_is_a_clear_error_naming_both_flags() {
    let _one = common::serial();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let out = common::Up::listening("port-in-use", &format!("tcp/127.0.0.1:{port}"))
        .duration(5)
        .output();
    common::assert_fails_saying(&out, &["--listen", "--connect"]);
}

#[test]
fn ps_lists_the_live_components() {
    let _one = common::serial();
    let bus = Bus::new("pslist");
    let _p = bus.component(&["predictor", "--model", "last", "--id", "topside-last"]);
    let _planner = bus.component(&["planner", "--predictor", "topside-last"]);
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let out = common::auvms(&[
            "ps",
            "--robot",
            "pslist",
            "--connect",
            &bus.endpoint,
            "--wait-ms",
            "500",
        ]);
        let text = common::stdout(&out);
        if text.contains("| predictor | topside-last |") && text.contains("| planner | planner |") {
            break;
        }
        assert!(Instant::now() < deadline, "ps never listed both: {text}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn the_planner_swaps_to_a_python_predictor() {
    let _one = common::serial();
    if !common::python_has("zenoh", "pip install eclipse-zenoh==1.10.2") {
        return;
    }
    let bus = Bus::new("python");
    let _rust = bus.component(&["predictor", "--model", "ar2", "--clock", "lockstep"]);
    let script = common::workspace_root().join("examples/python_predictor.py");
    let _py = Proc(
        Command::new("python3")
            .arg(&script)
            .args([
                "--connect",
                &bus.endpoint,
                "--robot",
                "python",
                "--id",
                "python-lin",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("python3 runs"),
    );
    // Wait until the Python predictor is alive.
    bus.wait_live("predictor", Some("python-lin"), Duration::from_secs(30));
    let keys = bus.keys();
    let _planner = bus.component(&["planner", "--predictor", "ar2", "--clock", "lockstep"]);
    let _sim = bus.component(&["vehicle-sim", "--clock", "lockstep", "--duration", "60"]);
    let session = bus.session.clone();
    let mut asked = false;
    let reply = std::sync::Arc::new(Mutex::new(None));
    let run = collect(&bus, Duration::from_secs(120), |s| {
        if !asked && s.header.k == 300 {
            asked = true;
            let (session, keys, reply) = (session.clone(), keys.clone(), reply.clone());
            std::thread::spawn(move || {
                let rt = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .unwrap();
                let r = rt.block_on(auvms::launch::switch(
                    &session,
                    &keys,
                    "python-lin",
                    Duration::from_secs(10),
                ));
                *reply.lock().unwrap() = Some(r.map(|r| r.ok));
            });
        }
    });
    let summary = run.summary.expect("finished");
    assert_eq!(summary.missed_ticks, 0);
    assert_eq!(run.statuses.len(), 1200);
    assert!(
        matches!(*reply.lock().unwrap(), Some(Ok(true))),
        "the switch was acknowledged"
    );
    let first = run
        .statuses
        .iter()
        .position(|s| s.used_source == "python-lin")
        .expect("the planner used the python forecasts");
    assert!(run.statuses[first..]
        .iter()
        .all(|s| s.used_source == "python-lin" && !s.fallback));
    assert!(run.statuses[..first].iter().all(|s| s.used_source == "ar2"));
    assert_eq!(summary.dropped.total(), 0);
}

#[test]
fn a_recorder_killed_with_9_leaves_a_file_that_report_reads() {
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("killed.mcap");
    let bus = Bus::new("killed");
    let recorder = bus.component(&["record", "--out", file.to_str().unwrap()]);
    bus.wait_live("recorder", None, Duration::from_secs(20));
    let _procs = bus.ar2_loop("realtime", "4");
    // kill -9 after 2.5 s of the run: chunks are closed every second.
    let run = collect_killing(&bus, Duration::from_secs(60), recorder, 50);
    assert!(run.summary.is_some(), "the run itself went on");
    let out = common::auvms(&["report", file.to_str().unwrap()]);
    common::assert_succeeds_saying(&out, &["cut off: read to its last complete chunk"]);
    let bytes = std::fs::read(&file).unwrap();
    let rec = recorder::read_recording("killed.mcap", &bytes).unwrap();
    assert!(!rec.complete);
    let truths = rec
        .messages
        .iter()
        .filter(|m| m.topic.ends_with("/sim/truth"))
        .count();
    // Killed at tick 50 (2.5 s at 20 Hz); at most the last second (20 ticks) is lost.
    assert!(
        (25..=51).contains(&truths),
        "{truths} sim/truth messages survived"
    );
}
