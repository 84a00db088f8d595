//! `up --compose`: the onboard loop as components of one process on one Zenoh session, on the
//! path a user takes. A lockstep run is the sweep bit for bit, its recording reports the same
//! figures, `ps` sees every component, the secure tether takes it with the one `onboard`
//! certificate, and `--rt` without the privilege warns and runs as today. (The attacks of
//! `hostile.rs` are also run against a composed loop there.)

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::os::unix::process::CommandExt;
use std::time::{Duration, Instant};

use crate::common;

const SECS: f64 = 20.0;

#[test]
fn a_composed_lockstep_run_is_the_sweep_and_every_component_is_seen_on_the_bus() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().unwrap();
    let (json, rec) = (dir.path().join("c.json"), dir.path().join("c.mcap"));
    let up = common::Up::new("compose-ls")
        .lockstep()
        .duration(SECS)
        .args(&["--compose", "--predictor", "ar2", "--predictor", "last"])
        .record(&rec)
        .json(&json);
    let run = up.spawn();
    // One process holds the loop: the simulator, the planner and both predictors.
    let onboard = common::procs::wait_child(run.0.id(), "onboard", Duration::from_secs(30));
    for gone in ["vehicle-sim", "planner", "predictor"] {
        assert!(
            common::procs::children_running(run.0.id(), gone).is_empty(),
            "a {gone} process beside the composed one"
        );
    }
    // `auvms ps` (over the network) sees each component's own token.
    let ps = common::auvms(&["ps", "--robot", up.robot(), "--connect", up.endpoint()]);
    let listed = common::stdout(&ps);
    for c in ["vehicle-sim", "planner", "predictor"] {
        assert!(listed.contains(c), "ps lists no {c}: {listed}");
    }
    assert!(
        listed.contains("ar2") && listed.contains("last"),
        "{listed}"
    );
    let out = run.finish(Duration::from_secs(120));
    assert!(out.status.success(), "{}", common::stderr(&out));
    assert!(
        std::fs::metadata(format!("/proc/{onboard}")).is_err(),
        "the onboard process outlived up"
    );
    let m = common::up::read_json(&json);
    let zero = [
        "missed_ticks",
        "fallback_ticks",
        "arm_stopped_ticks",
        "dropped_messages",
    ];
    common::bus::assert_up_is_the_sweep(&m, "ar2", 3, SECS, &zero, "up --compose");
    // The recorder joined over the network: the file alone gives the run's figures.
    let report = common::auvms_json(
        &["report", rec.to_str().unwrap()],
        &dir.path().join("report.json"),
    );
    common::assert_same_figures(&report, &m, "the report of a composed recording");
}

#[test]
fn a_secure_composed_run_holds_the_onboard_certificate() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path().join("certs");
    common::auvms_ok(&["certs", "--out", certs.to_str().unwrap()]);
    let json = dir.path().join("s.json");
    let listen = format!("tls/127.0.0.1:{}", common::free_port());
    let m = common::Up::listening("compose-tls", &listen)
        .lockstep()
        .duration(5)
        .args(&["--compose", "--secure", certs.to_str().unwrap()])
        .record(&dir.path().join("s.mcap"))
        .json(&json)
        .run_within(Duration::from_secs(120), "a secure composed up");
    let zero = [
        "missed_ticks",
        "fallback_ticks",
        "arm_stopped_ticks",
        "dropped_messages",
    ];
    common::bus::assert_up_is_the_sweep(&m, "ar2", 3, 5.0, &zero, "up --compose --secure");
    // Without the onboard certificate, a composed run is refused before anything starts.
    std::fs::remove_file(certs.join("onboard.pem")).unwrap();
    let out = common::Up::listening("compose-tls", &listen)
        .lockstep()
        .duration(3)
        .args(&["--compose", "--secure", certs.to_str().unwrap()])
        .output();
    common::assert_fails_saying(&out, &["onboard"]);
}

/// The scheduling policy of process `pid` (SCHED_OTHER is 0, SCHED_FIFO 1).
fn policy_of(pid: u32) -> i32 {
    // SAFETY: sched_getscheduler reads a pid and touches no memory of ours.
    unsafe { libc::sched_getscheduler(pid as libc::pid_t) }
}

/// `up --rt` in realtime: with the privilege the composed process runs at SCHED_FIFO; without
/// it (dropped here: no CAP_SYS_NICE, RLIMIT_RTPRIO 0) up warns once and the run goes on with
/// the normal scheduling. Either way the run has no missed tick.
#[test]
fn rt_runs_the_loop_at_sched_fifo_or_warns_without_the_privilege() {
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    for drop_privilege in [false, true] {
        let json = dir.path().join(format!("rt-{drop_privilege}.json"));
        let up = common::Up::new("compose-rt")
            .duration(3)
            .no_record()
            .args(&["--compose", "--rt", "--rt-priority", "20"])
            .json(&json);
        let mut cmd = up.command();
        cmd.stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        if drop_privilege {
            // SAFETY: between fork and exec only async-signal-safe calls (prctl, setrlimit).
            unsafe {
                cmd.pre_exec(|| {
                    // Root keeps CAP_SYS_NICE across exec unless it leaves the bounding set
                    // (an unprivileged test process has neither, and the call fails harmlessly).
                    libc::prctl(libc::PR_CAPBSET_DROP, 23 /* CAP_SYS_NICE */, 0, 0, 0);
                    let none = libc::rlimit {
                        rlim_cur: 0,
                        rlim_max: 0,
                    };
                    if libc::setrlimit(libc::RLIMIT_RTPRIO, &none) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        let run = common::Proc(cmd.spawn().unwrap());
        let onboard = common::procs::wait_child(run.0.id(), "onboard", Duration::from_secs(30));
        // It applies --rt first thing; read while it runs (the run lasts 3 s).
        let until = Instant::now() + Duration::from_secs(1);
        let mut policy = policy_of(onboard);
        while policy != libc::SCHED_FIFO && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(20));
            policy = policy_of(onboard);
        }
        assert!(
            policy >= 0,
            "the onboard process ended before its policy was read"
        );
        let out = run.finish(Duration::from_secs(60));
        let err = common::stderr(&out);
        assert!(out.status.success(), "{err}");
        let allowed = !drop_privilege && node_kit::rt::fifo_allowed(20).is_ok();
        let warned = err.contains("--rt: cannot run thread") && err.contains("normal scheduling");
        match allowed {
            true => assert_eq!((policy, warned), (libc::SCHED_FIFO, false), "{err}"),
            false => {
                assert_eq!(policy, libc::SCHED_OTHER, "without the privilege");
                assert!(warned, "no warning without the privilege: {err}");
                assert_eq!(err.matches("--rt:").count(), 1, "warned once: {err}");
            }
        }
        let m = common::up::read_json(&json);
        common::assert_zero(&m, &["missed_ticks", "arm_stopped_ticks"], "up --rt");
    }
}
