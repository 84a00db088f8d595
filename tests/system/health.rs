//! Health in `auvms up`, on the path a user takes: a component stopped (SIGSTOP) for 1 s is
//! reported as a stall within 3 periods (a warning on up's standard error naming it) and counted
//! in `--json`'s `stalls`; the error is back to normal within 1 s of SIGCONT; `--fail-on-faults`
//! exits 2 on such a run and 0 on a clean one; a child that does not end on SIGTERM is killed
//! after 1 s and counted in `killed_children`. Real processes on loopback, one run at a time, a
//! timeout around every wait.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use common::procs::{children_running, wait_child};
use common::{n, read_json, Up};

/// The control period of the reference scenario.
const PERIOD: Duration = Duration::from_millis(50);

/// A running `up`: its standard error read line by line (each with the instant it was read),
/// killed when dropped.
struct Running {
    child: common::Proc,
    lines: mpsc::Receiver<(Instant, String)>,
    seen: Vec<(Instant, String)>,
}

impl Running {
    fn start(up: &Up) -> Self {
        let mut child = up
            .command()
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn auvms up");
        let err = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines() {
                let Ok(line) = line else { break };
                if tx.send((Instant::now(), line)).is_err() {
                    break;
                }
            }
        });
        Self {
            child: common::Proc(child),
            lines,
            seen: Vec::new(),
        }
    }

    fn pid(&self) -> u32 {
        self.child.0.id()
    }

    /// The first line (read so far or within `timeout`) that contains every one of `words`.
    fn line_with(&mut self, words: &[&str], timeout: Duration) -> Option<(Instant, String)> {
        let has = |l: &str| words.iter().all(|w| l.contains(w));
        if let Some(found) = self.seen.iter().find(|(_, l)| has(l)) {
            return Some(found.clone());
        }
        let deadline = Instant::now() + timeout;
        while let Ok(line) = self
            .lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            self.seen.push(line.clone());
            if has(&line.1) {
                return Some(line);
            }
        }
        None
    }

    /// Waits for `up` to exit (at most `timeout`); returns its exit code, when it exited, and
    /// its whole standard error.
    fn finish(mut self, timeout: Duration) -> (Option<i32>, Instant, String) {
        let deadline = Instant::now() + timeout;
        let (code, at) = loop {
            if let Some(status) = self.child.0.try_wait().unwrap() {
                break (status.code(), Instant::now());
            }
            assert!(
                Instant::now() < deadline,
                "up did not finish within {timeout:?}: {}",
                self.text()
            );
            std::thread::sleep(Duration::from_millis(10));
        };
        // The rest of standard error, to its end.
        let until = Instant::now() + Duration::from_secs(10);
        while let Ok(line) = self
            .lines
            .recv_timeout(until.saturating_duration_since(Instant::now()))
        {
            self.seen.push(line);
        }
        (code, at, self.text())
    }

    fn text(&self) -> String {
        self.seen
            .iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// Starts `up` on robot `robot` with `--fail-on-faults` and its `--json` in a temporary
/// directory of its own, set up by `configure` (given the directory); returns the directory,
/// the `--json` path and the running `up`.
fn start_failing_on_faults(
    robot: &str,
    configure: impl FnOnce(Up, &Path) -> Up,
) -> (tempfile::TempDir, PathBuf, Running) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("up.json");
    let up = configure(Up::new(robot), dir.path())
        .json(&out)
        .args(&["--fail-on-faults"]);
    (dir, out, Running::start(&up))
}

fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: kill(2) on a process this test started (or a child of it).
    let r = unsafe { libc::kill(pid as i32, sig) };
    assert_eq!(r, 0, "kill({pid}, {sig})");
}

fn epoch_ns(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// The recorded truth of each step: (stamp ns, position error mm).
fn truths(rec: &Path) -> Vec<(u64, f64)> {
    let bytes = std::fs::read(rec).unwrap();
    let recording = recorder::read_recording(&rec.display().to_string(), &bytes).unwrap();
    let mut out: Vec<(u64, f64)> = recording
        .messages
        .iter()
        .filter(|m| m.topic.ends_with("/sim/truth"))
        .map(|m| {
            let t: protocol::SimTruth = protocol::decode(&m.data).unwrap();
            (t.header.stamp_ns, t.pos_error_mm)
        })
        .collect();
    out.sort_by_key(|(stamp, _)| *stamp);
    out
}

/// Stops the `subcommand` child of a realtime `up` (8 s, recorded, `--fail-on-faults`) for 1 s
/// once the run is 3 s in, and checks what a user sees: the stall reported within 3 periods,
/// `stalls` in `--json`, the error normal again within 1 s of SIGCONT, exit code 2.
fn stop_for_a_second(subcommand: &str, component: &str) {
    let _one = common::serial();
    let robot = format!("health-{subcommand}");
    let (dir, out, mut up) = start_failing_on_faults(&robot, |up, dir| {
        up.duration(8).record(&dir.join("session.mcap"))
    });
    let rec = dir.path().join("session.mcap");
    let pid = up.pid();
    wait_child(pid, "vehicle-sim", Duration::from_secs(30));
    let victim = wait_child(pid, subcommand, Duration::from_secs(30));
    // The run is going (its first states are out) well before the stop.
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(
        up.line_with(&["STALL"], Duration::ZERO),
        None,
        "no stall before the stop"
    );
    let (stopped, stopped_at) = (Instant::now(), SystemTime::now());
    signal(victim, libc::SIGSTOP);
    let report = up.line_with(
        &["STALL", &format!("the {component} ")],
        Duration::from_secs(2),
    );
    std::thread::sleep(Duration::from_secs(1).saturating_sub(stopped.elapsed()));
    let continued = SystemTime::now();
    signal(victim, libc::SIGCONT);
    let (reported_at, line) = report.expect("the stall is reported on standard error");
    let to_report = reported_at - stopped;
    println!("{component}: SIGSTOP to report {to_report:?}: {line}");
    assert!(
        to_report <= 3 * PERIOD,
        "reported within 3 periods of the stop: {to_report:?}: {line}"
    );
    assert!(
        line.contains(&format!("auvms/{robot}/")),
        "the line names the key: {line}"
    );
    let ended = up.line_with(
        &[&format!("the {component} published"), "stall ended"],
        Duration::from_secs(5),
    );
    assert!(ended.is_some(), "its end is reported: {}", up.text());
    let (code, _, err) = up.finish(Duration::from_secs(60));
    assert_eq!(
        code,
        Some(2),
        "--fail-on-faults on a run with faults: {err}"
    );
    assert!(
        err.contains("the run had faults") && err.contains("stalls"),
        "{err}"
    );
    let m = read_json(&out);
    let stalls = m["stalls"].as_object().expect("stalls is an object");
    assert!(
        stalls.get(component).and_then(|v| v.as_u64()).unwrap_or(0) >= 1,
        "a stall episode of the {component}: {m}"
    );
    assert_eq!(
        stalls.keys().collect::<Vec<_>>(),
        vec![component],
        "only the stopped component stalled: {m}"
    );
    assert!(n(&m, "missed_ticks") > 0, "{m}");
    assert_eq!(m["killed_children"], serde_json::json!({}), "{m}");
    assert_eq!(m["interrupted"], false, "{m}");
    // The error: normal before the stop (from 1 s on), normal again from 1 s after SIGCONT.
    let truths = truths(&rec);
    let first = truths.first().unwrap().0;
    let (stop_ns, cont_ns) = (epoch_ns(stopped_at), epoch_ns(continued));
    let before: Vec<f64> = truths
        .iter()
        .filter(|(t, _)| *t >= first + 1_000_000_000 && *t < stop_ns)
        .map(|(_, e)| *e)
        .collect();
    let after: Vec<f64> = truths
        .iter()
        .filter(|(t, _)| *t >= cont_ns + 1_000_000_000)
        .map(|(_, e)| *e)
        .collect();
    let max = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
    let peak = max(&truths
        .iter()
        .filter(|(t, _)| *t >= stop_ns && *t < cont_ns + 1_000_000_000)
        .map(|(_, e)| *e)
        .collect::<Vec<_>>());
    println!(
        "{component}: max error before the stop {:.3} mm ({} steps), while stopped and just after \
         {peak:.3} mm, from 1 s after SIGCONT {:.3} mm ({} steps)",
        max(&before),
        before.len(),
        max(&after),
        after.len()
    );
    assert!(
        before.len() >= 30 && after.len() >= 30,
        "{before:?} {after:?}"
    );
    assert!(
        max(&after) <= 2.0 * max(&before),
        "the error is normal again within 1 s of SIGCONT: {:.3} mm after, {:.3} mm before",
        max(&after),
        max(&before)
    );
}

#[test]
fn a_stopped_planner_is_a_stall_reported_within_3_periods() {
    stop_for_a_second("planner", "planner");
}

#[test]
fn a_stopped_simulator_is_a_stall_reported_within_3_periods() {
    stop_for_a_second("vehicle-sim", "vehicle-sim");
}

#[test]
fn fail_on_faults_exits_0_on_a_clean_run() {
    let _one = common::serial();
    let (_dir, out, up) = start_failing_on_faults("health-clean", |up, dir| {
        up.duration(5).record(&dir.join("session.mcap"))
    });
    let (code, _, err) = up.finish(Duration::from_secs(60));
    assert_eq!(code, Some(0), "a clean run: {err}");
    assert!(!err.contains("STALL"), "{err}");
    let m = read_json(&out);
    assert_eq!(m["stalls"], serde_json::json!({}), "{m}");
    assert_eq!(m["killed_children"], serde_json::json!({}), "{m}");
    for field in ["missed_ticks", "safe_stops", "arm_stopped_ticks"] {
        assert_eq!(n(&m, field), 0, "{m}");
    }
}

#[test]
fn a_child_that_ignores_sigterm_is_killed_after_1_s_and_counted() {
    let _one = common::serial();
    let (_dir, out, mut up) = start_failing_on_faults("health-kill", |up, dir| {
        up.duration(600).record(&dir.join("session.mcap"))
    });
    let pid = up.pid();
    wait_child(pid, "vehicle-sim", Duration::from_secs(30));
    let planner = wait_child(pid, "planner", Duration::from_secs(30));
    std::thread::sleep(Duration::from_secs(2));
    // A stopped process does not handle SIGTERM.
    signal(planner, libc::SIGSTOP);
    assert!(
        up.line_with(&["STALL", "the planner "], Duration::from_secs(2))
            .is_some(),
        "{}",
        up.text()
    );
    let interrupted = Instant::now();
    signal(pid, libc::SIGINT);
    let (code, exited, err) = up.finish(Duration::from_secs(30));
    let took = exited - interrupted;
    println!("Ctrl-C to up's exit with a stopped planner: {took:?}");
    assert_eq!(code, Some(130), "Ctrl-C, whatever the faults: {err}");
    assert!(
        err.contains("planner") && err.contains("did not exit within 1000 ms of SIGTERM"),
        "the kill is logged: {err}"
    );
    assert!(
        took >= Duration::from_secs(1) && took < Duration::from_secs(3),
        "killed after its 1 s, and up finishes promptly: {took:?}"
    );
    assert!(
        children_running(pid, "planner").is_empty()
            && !Path::new(&format!("/proc/{planner}")).exists(),
        "the planner is gone"
    );
    let m = read_json(&out);
    assert_eq!(
        m["killed_children"],
        serde_json::json!({"planner": 1}),
        "{m}"
    );
    assert_eq!(m["interrupted"], true, "{m}");
    assert!(n(&m, "steps") > 0, "{m}");
}

#[test]
fn in_lockstep_a_stopped_planner_is_a_stall_of_the_planner_alone() {
    let _one = common::serial();
    let (_dir, out, mut up) = start_failing_on_faults("health-lockstep", |up, _| {
        up.lockstep().duration(300).no_record()
    });
    let pid = up.pid();
    let sim = wait_child(pid, "vehicle-sim", Duration::from_secs(30));
    let planner = wait_child(pid, "planner", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        children_running(pid, "vehicle-sim").contains(&sim),
        "the run is still going when the planner is stopped"
    );
    let stopped = Instant::now();
    signal(planner, libc::SIGSTOP);
    // The loop waits on the planner (the simulator resends its state, the predictor answers
    // it again): a stall of the planner, 2 periods of wall time on.
    let report = up.line_with(&["STALL", "the planner "], Duration::from_secs(2));
    std::thread::sleep(Duration::from_secs(1).saturating_sub(stopped.elapsed()));
    signal(planner, libc::SIGCONT);
    let (reported_at, line) = report.expect("the stall is reported on standard error");
    let to_report = reported_at - stopped;
    println!("lockstep planner: SIGSTOP to report {to_report:?}: {line}");
    assert!(to_report <= 3 * PERIOD, "{to_report:?}: {line}");
    let (code, _, err) = up.finish(Duration::from_secs(120));
    assert_eq!(code, Some(2), "a stall is a fault: {err}");
    let m = read_json(&out);
    assert_eq!(m["stalls"], serde_json::json!({"planner": 1}), "{m}");
    assert_eq!(
        n(&m, "fresh_ticks"),
        6000,
        "every step on its forecast: {m}"
    );
    for field in ["missed_ticks", "safe_stops", "arm_stopped_ticks"] {
        assert_eq!(n(&m, field), 0, "{m}");
    }
}
