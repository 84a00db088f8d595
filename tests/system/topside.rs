//! Topside: the predictor on a "topside" host, the planner and simulator "onboard", two Linux
//! network namespaces joined by a veth pair, and 20, 50 or 100 ms of one-way delay on the link
//! (a small delaying TCP relay in this test: these kernels lack netem). The predictor sends its
//! model with each forecast; the planner re-anchors it on its own newest samples (or, with
//! re-anchoring off, shifts the late forecast as before). The test checks and prints what each
//! costs against the predictor onboard.
//!
//! The last run goes over TLS with mutual authentication and the access control of the key
//! table (`--secure` on every process, the secure tether).
//!
//! Skips with a printed reason where namespaces cannot be made, except under CI=true.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;
use common::Proc;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

const PREFIX: &str = "auvmst-";

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Removes namespaces left by an earlier run of this test.
fn remove_leftovers() {
    if let Ok(out) = Command::new("ip").args(["netns", "list"]).output() {
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            if let Some(name) = line
                .split_whitespace()
                .next()
                .filter(|n| n.starts_with(PREFIX))
            {
                let _ = ip(&["netns", "del", name]);
            }
        }
    }
}

/// Two namespaces and their veth link, removed on drop (also when the test fails).
struct Hosts {
    onboard: String,
    topside: String,
}

impl Hosts {
    fn new() -> Result<Self, String> {
        let id = std::process::id() % 100_000;
        let h = Hosts {
            onboard: format!("{PREFIX}{id}-on"),
            topside: format!("{PREFIX}{id}-top"),
        };
        let (vo, vt) = (format!("avo{id}"), format!("avt{id}"));
        ip(&["netns", "add", &h.onboard])?;
        ip(&["netns", "add", &h.topside])?;
        ip(&["link", "add", &vo, "type", "veth", "peer", "name", &vt])?;
        ip(&["link", "set", &vo, "netns", &h.onboard])?;
        ip(&["link", "set", &vt, "netns", &h.topside])?;
        for (ns, dev, addr) in [
            (&h.onboard, &vo, "10.201.0.1/30"),
            (&h.topside, &vt, "10.201.0.2/30"),
        ] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(h)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        let _ = ip(&["netns", "del", &self.onboard]);
        let _ = ip(&["netns", "del", &self.topside]);
    }
}

/// Moves the calling thread into network namespace `ns`.
fn enter(ns: &str) {
    let path = std::ffi::CString::new(format!("/var/run/netns/{ns}")).unwrap();
    // SAFETY: open/setns/close on a namespace file; setns affects only this thread.
    unsafe {
        let fd = libc::open(path.as_ptr(), libc::O_RDONLY | libc::O_CLOEXEC);
        assert!(fd >= 0, "open {ns}");
        assert_eq!(libc::setns(fd, libc::CLONE_NEWNET), 0, "setns {ns}");
        libc::close(fd);
    }
}

/// Copies `from` to `to`, each chunk `delay` after it was read, in order.
fn delayed_pipe(mut from: TcpStream, mut to: TcpStream, delay: Duration, stop: Arc<AtomicBool>) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    std::thread::spawn(move || {
        let mut buf = vec![0u8; 64 * 1024];
        while !stop.load(Ordering::Relaxed) {
            match from.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    if tx
                        .send((Instant::now() + delay, buf[..n].to_vec()))
                        .is_err()
                    {
                        break;
                    }
                }
            }
        }
    });
    std::thread::spawn(move || {
        while let Ok((due, bytes)) = rx.recv() {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            if to.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = to.shutdown(std::net::Shutdown::Both);
    });
}

/// A TCP relay in namespace `ns` on a free port of its 127.0.0.1 -> `target`, `delay` each
/// way; returns the port.
fn relay(ns: String, target: SocketAddr, delay: Duration, stop: Arc<AtomicBool>) -> u16 {
    let (ready_tx, ready_rx) = mpsc::channel();
    std::thread::spawn(move || {
        enter(&ns);
        thread_at_control_priority();
        let listener = TcpListener::bind(("127.0.0.1", 0)).expect("relay bind");
        listener.set_nonblocking(true).unwrap();
        ready_tx
            .send(listener.local_addr().unwrap().port())
            .unwrap();
        while !stop.load(Ordering::Relaxed) {
            match listener.accept() {
                Ok((down, _)) => {
                    down.set_nonblocking(false).unwrap();
                    let Ok(up) = TcpStream::connect_timeout(&target, Duration::from_secs(2)) else {
                        continue;
                    };
                    let _ = down.set_nodelay(true);
                    let _ = up.set_nodelay(true);
                    delayed_pipe(
                        down.try_clone().unwrap(),
                        up.try_clone().unwrap(),
                        delay,
                        stop.clone(),
                    );
                    delayed_pipe(up, down, delay, stop.clone());
                }
                Err(_) => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    });
    ready_rx
        .recv_timeout(Duration::from_secs(5))
        .expect("relay up")
}

/// Runs what `cmd` starts at the control priority (`node_kit::priority::CONTROL_NICE`),
/// as `up` runs its children: the components here are started without `up`, and at the
/// default priority anything else on the machine (another build) delayed them enough to miss
/// ticks (44 of 400 under a load average of 10), which says nothing about the placement.
fn at_control_priority(cmd: &mut Command) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: setpriority(2) on the child itself between fork and exec: async-signal-safe,
    // touches no memory. Without the privilege it fails and the child runs as it would.
    unsafe {
        cmd.pre_exec(|| {
            libc::setpriority(libc::PRIO_PROCESS, 0, node_kit::priority::CONTROL_NICE);
            Ok(())
        })
    }
}

/// The calling thread (and the threads it starts) at the control priority, for the relay
/// that stands in for the tether's network.
fn thread_at_control_priority() {
    // SAFETY: as above, on the calling thread only.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, node_kit::priority::CONTROL_NICE);
    }
}

fn in_ns(ns: &str, args: &[&str]) -> Proc {
    Proc(
        at_control_priority(&mut Command::new("ip"))
            .args(["netns", "exec", ns, env!("CARGO_BIN_EXE_auvms")])
            .args(args)
            .current_dir(common::workspace_root())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("ip netns exec"),
    )
}

fn wait_exit(p: &mut Proc, timeout: Duration) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = p.0.try_wait() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

/// Where the predictor runs, and how the planner treats its late forecasts.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Placement {
    /// In the onboard namespace, beside the planner.
    Onboard,
    /// Topside behind the delay; the planner re-anchors the model of a late forecast.
    TopsideReanchored,
    /// Topside behind the delay; the planner only shifts (re-anchoring off:
    /// `runtime.model_stale_periods = 0`), as before models went over the tether.
    TopsideShifted,
}

/// The reference scenario with re-anchoring off.
fn shift_only_config(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(common::workspace_root().join("configs/reference.toml"))
        .expect("configs/reference.toml");
    let line = text
        .lines()
        .find(|l| l.starts_with("model_stale_periods"))
        .expect("configs/reference.toml sets runtime.model_stale_periods");
    let path = dir.join("shift-only.toml");
    std::fs::write(&path, text.replace(line, "model_stale_periods = 0")).unwrap();
    path
}

/// One realtime run of `model` placed as `placement`, behind `delay` one way when topside, on
/// the sea `motion` (the built-in one if `None`); returns (summary, report).
fn topside_run(
    hosts: &Hosts,
    (model, placement, delay): (&str, Placement, Duration),
    motion: Option<&std::path::Path>,
    seconds: u32,
    tag: &str,
    secure: Option<&std::path::Path>,
) -> (serde_json::Value, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    // Over TLS (`--secure DIR` on every process), or plain TCP.
    let proto = if secure.is_some() { "tls" } else { "tcp" };
    let onboard_ep = format!("{proto}/10.201.0.1:7447");
    let secure_flags: Vec<&str> = match secure {
        Some(d) => vec!["--secure", d.to_str().unwrap()],
        None => Vec::new(),
    };
    let summary = dir.path().join("summary.json");
    let report = dir.path().join("report.json");
    let robot = format!("top{tag}");
    let stop = Arc::new(AtomicBool::new(false));
    let mut sea: Vec<String> = Vec::new();
    if let Some(m) = motion {
        sea = vec!["--motion".into(), m.display().to_string()];
    }
    let sea: Vec<&str> = sea.iter().map(String::as_str).collect();
    let config = shift_only_config(dir.path());
    // In TCP the planner listens for the others. Over TLS a Zenoh router (zenohd, the
    // `router` certificate, `auvms acl --router`'s configuration) listens onboard and forwards
    // for the topside client: a session that forwards for others must hold the router's
    // certificate, for the access control to take what it forwards.
    let _router = secure.map(|d| {
        let out = common::auvms_ok(&[
            "acl",
            "--robot",
            &robot,
            "--router",
            "--certs",
            d.to_str().unwrap(),
            "--listen",
            &onboard_ep,
        ]);
        let cfg = dir.path().join("router.json5");
        std::fs::write(&cfg, common::stdout(&out)).unwrap();
        let router = Proc(
            at_control_priority(&mut Command::new("ip"))
                .args(["netns", "exec", &hosts.onboard, "zenohd", "-c"])
                .arg(&cfg)
                .env("RUST_LOG", "warn")
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("zenohd"),
        );
        std::thread::sleep(Duration::from_millis(500));
        router
    });
    let role = if secure.is_some() {
        "--connect"
    } else {
        "--listen"
    };
    let mut planner_args = vec![
        "planner",
        "--robot",
        &robot,
        role,
        &onboard_ep,
        "--predictor",
        "the-predictor",
        "--report-json",
        report.to_str().unwrap(),
    ];
    if placement == Placement::TopsideShifted {
        planner_args.extend(["--config", config.to_str().unwrap()]);
    }
    planner_args.extend(&sea);
    planner_args.extend(&secure_flags);
    let mut planner = in_ns(&hosts.onboard, &planner_args);
    let predictor_args = |connect: String| -> Vec<String> {
        [
            "predictor",
            "--robot",
            &robot,
            "--model",
            model,
            "--id",
            "the-predictor",
            "--mode",
            "client",
            "--connect",
            &connect,
        ]
        .iter()
        .chain(&secure_flags)
        .map(|a| a.to_string())
        .collect()
    };
    let _predictor = if placement == Placement::Onboard {
        let args = predictor_args(onboard_ep.clone());
        in_ns(
            &hosts.onboard,
            &args.iter().map(String::as_str).collect::<Vec<_>>(),
        )
    } else {
        let relay_port = relay(
            hosts.topside.clone(),
            "10.201.0.1:7447".parse().unwrap(),
            delay,
            stop.clone(),
        );
        let args = predictor_args(format!("{proto}/127.0.0.1:{relay_port}"));
        in_ns(
            &hosts.topside,
            &args.iter().map(String::as_str).collect::<Vec<_>>(),
        )
    };
    let duration = seconds.to_string();
    let mut sim_args = vec![
        "vehicle-sim",
        "--robot",
        &robot,
        "--connect",
        &onboard_ep,
        "--duration",
        &duration,
        "--summary-json",
        summary.to_str().unwrap(),
    ];
    sim_args.extend(&sea);
    sim_args.extend(&secure_flags);
    let mut sim = in_ns(&hosts.onboard, &sim_args);
    assert!(
        wait_exit(&mut sim, Duration::from_secs(u64::from(seconds) + 60)),
        "the simulator finished"
    );
    // SAFETY: kill(2) on our own child (ip netns exec execs the planner in place).
    unsafe {
        libc::kill(planner.0.id() as i32, libc::SIGTERM);
    }
    assert!(
        wait_exit(&mut planner, Duration::from_secs(10)),
        "the planner stopped on SIGTERM"
    );
    stop.store(true, Ordering::Relaxed);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary written")).unwrap();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report written")).unwrap();
    assert_eq!(
        s["ticks"],
        u64::from(seconds) * 20,
        "{placement:?} {delay:?}"
    );
    assert_eq!(s["limit_violations"], 0, "{placement:?} {delay:?}");
    // A figure measured with commands missing their ticks (a machine too loaded for real time)
    // says nothing about the predictor's placement.
    let missed = s["missed_ticks"].as_u64().unwrap();
    assert!(
        missed * 100 <= u64::from(seconds) * 20,
        "{model} {placement:?} {delay:?}: {missed} missed ticks: {s}"
    );
    (s, r)
}

fn count(r: &serde_json::Value, field: &str) -> u64 {
    r[field].as_u64().unwrap_or(0)
}

/// The in-process closed loop of `spec` planned on its model `delay` steps old, re-anchored on
/// the newest samples (`sweep --model-delay`), over the first `seconds` of the sea.
fn in_process(spec: &str, delay: usize, motion: Option<&std::path::Path>, seconds: u32) -> f64 {
    use auvms::lab::closed_loop::{self, RunSpec};
    let mut scn = auvms::scenario::Scenario::reference();
    scn.timing.duration_secs = f64::from(seconds);
    let series = auvms::sea_source::load(&scn, motion, scn.disturbance.seed).unwrap();
    let window = series
        .window(scn.timing.start_secs, scn.timing.duration_secs)
        .unwrap();
    let spec = RunSpec {
        model_delay_steps: delay,
        ..RunSpec::new(spec.parse().unwrap(), 3)
    };
    let r = closed_loop::run(&scn, window, spec, false, |_| {}).unwrap();
    r.metrics.pos_mean_mm
}

/// The figures of one sea: onboard AR(2) and last value, and AR(2) topside shifted and
/// re-anchored at 20, 50 and 100 ms one way, N = 3, realtime; checked, printed as a table row.
fn one_sea(hosts: &Hosts, sea: &str, motion: Option<&std::path::Path>, seconds: u32) {
    let ticks = u64::from(seconds) * 20;
    let mm = |s: &serde_json::Value| s["pos_mean_mm"].as_f64().unwrap();
    let (onboard, onboard_r) = topside_run(
        hosts,
        ("ar2", Placement::Onboard, Duration::ZERO),
        motion,
        seconds,
        "on",
        None,
    );
    let (last, _) = topside_run(
        hosts,
        ("last", Placement::Onboard, Duration::ZERO),
        motion,
        seconds,
        "last",
        None,
    );
    assert!(
        count(&onboard_r, "fresh_ticks") * 10 >= ticks * 9,
        "onboard forecasts arrive in time: {onboard_r}"
    );
    let mut row = format!("| {sea} | {:.3} | {:.3} |", mm(&onboard), mm(&last));
    for ms in [20u64, 50, 100] {
        let delay = Duration::from_millis(ms);
        let (shifted, shifted_r) = topside_run(
            hosts,
            ("ar2", Placement::TopsideShifted, delay),
            motion,
            seconds,
            &format!("s{ms}"),
            None,
        );
        let (re, re_r) = topside_run(
            hosts,
            ("ar2", Placement::TopsideReanchored, delay),
            motion,
            seconds,
            &format!("r{ms}"),
            None,
        );
        println!(
            "{sea}, {ms} ms one way: shifted {:.3} mm {shifted_r}\n  re-anchored {:.3} mm {re_r}",
            mm(&shifted),
            mm(&re)
        );
        assert!(
            count(&re_r, "reanchored_ticks") * 10 >= ticks * 9,
            "{ms} ms: late forecasts re-anchored: {re_r}"
        );
        assert_eq!(
            count(&shifted_r, "reanchored_ticks"),
            0,
            "re-anchoring off: {shifted_r}"
        );
        // Where a shifted forecast is still within its 2 periods (20 and 50 ms one way: 1
        // and 2 steps late), re-anchoring beats it; at 100 ms (4 steps) a forecast without its
        // model is stale and the planner plans on last value.
        if count(&shifted_r, "shifted_ticks") * 10 >= ticks * 9 {
            assert!(
                mm(&re) < mm(&shifted),
                "{sea}, {ms} ms: re-anchored {:.3} mm beats shifted {:.3} mm",
                mm(&re),
                mm(&shifted)
            );
        } else {
            assert_eq!(ms, 100, "shifted at {ms} ms: {shifted_r}");
            assert!(
                count(&shifted_r, "fallback_ticks") * 10 >= ticks * 9,
                "{shifted_r}"
            );
        }
        // 2 x 20 ms there and back is one step, 2 x 50 ms two, 2 x 100 ms four: over the
        // tether the planner gets what the in-process loop gets from the model that many steps
        // old (`sweep --model-delay`): the tether costs nothing beyond the model's age.
        let steps_late = match ms {
            20 => 1,
            50 => 2,
            _ => 4,
        };
        let same_age = in_process("ar2", steps_late, motion, seconds);
        assert!(
            // 4 %: a forecast that meets more jitter than usual is a step later still.
            (mm(&re) - same_age).abs() <= 0.04 * same_age,
            "{sea}, {ms} ms: re-anchored topside {:.3} mm against the in-process model \
             {steps_late} steps old {same_age:.3} mm",
            mm(&re)
        );
        row.push_str(&format!(" {:.3} | {:.3} |", mm(&shifted), mm(&re)));
    }
    println!(
        "| sea | AR(2) onboard | last onboard | 20 ms shifted | 20 ms re-anchored | 50 ms shifted | \
         50 ms re-anchored | 100 ms shifted | 100 ms re-anchored |\n|---|---|---|---|---|---|---|---|---|\n{row}"
    );
}

/// Topside across namespaces at 20, 50 and 100 ms one way on the built-in sea (and, with
/// `AUVMS_TOPSIDE_SEAS=all`, on the two shared series: the README's table); the long-memory
/// predictor re-anchored at 100 ms against itself onboard.
#[test]
fn a_topside_predictor_sends_its_model_and_pays_at_every_delay() {
    let _one = common::serial();
    let ci = common::in_ci();
    remove_leftovers();
    let hosts = match Hosts::new() {
        Ok(h) => h,
        Err(e) => {
            assert!(!ci, "CI=true and network namespaces cannot be made: {e}");
            println!("SKIP: cannot make network namespaces here ({e})");
            return;
        }
    };
    one_sea(&hosts, "built-in", None, 20);
    // rls16's coefficients barely move from one step to the next once it has converged: 60 s
    // (as the reference figures), so that its first seconds of convergence do not dominate.
    let seconds = 60;
    let mm = |s: &serde_json::Value| s["pos_mean_mm"].as_f64().unwrap();
    let onboard = in_process("rls16", 0, None, seconds);
    let (re, re_r) = topside_run(
        &hosts,
        (
            "rls16",
            Placement::TopsideReanchored,
            Duration::from_millis(100),
        ),
        None,
        seconds,
        "rls-top",
        None,
    );
    println!(
        "rls16, built-in sea, 60 s: onboard (in-process, as a lockstep or realtime run onboard \
         gives) {onboard:.3} mm, topside re-anchored behind 100 ms one way {:.3} mm {re_r}",
        mm(&re)
    );
    assert!(
        count(&re_r, "reanchored_ticks") * 10 >= u64::from(seconds) * 20 * 9,
        "{re_r}"
    );
    assert!(
        mm(&re) <= 1.05 * onboard,
        "rls16 re-anchored topside at 100 ms {:.3} mm within 5 % of onboard {onboard:.3} mm",
        mm(&re)
    );
    // The same tether over TLS with mutual authentication and the access control of the key
    // table (`--secure` on every process; the planner's certificate names the onboard
    // address): AR(2) topside behind 50 ms one way, re-anchored, pays what it pays in TCP.
    if !common::has_zenohd("the TLS part") {
        return;
    }
    let certs = tempfile::tempdir().unwrap();
    let d = certs.path().join("certs");
    common::auvms_ok(&[
        "certs",
        "--out",
        d.to_str().unwrap(),
        "--host",
        "10.201.0.1",
        "--add",
        "predictor:the-predictor",
    ]);
    let seconds = 20;
    let (tls, tls_r) = topside_run(
        &hosts,
        (
            "ar2",
            Placement::TopsideReanchored,
            Duration::from_millis(50),
        ),
        None,
        seconds,
        "tls",
        Some(&d),
    );
    let same_age = in_process("ar2", 2, None, seconds);
    println!(
        "over TLS, AR(2) topside behind 50 ms one way, re-anchored: {:.3} mm (the in-process \
         model 2 steps old: {same_age:.3} mm) {tls_r}",
        mm(&tls)
    );
    assert!(
        count(&tls_r, "reanchored_ticks") * 10 >= u64::from(seconds) * 20 * 9,
        "over TLS: {tls_r}"
    );
    assert!(
        (mm(&tls) - same_age).abs() <= 0.04 * same_age,
        "over TLS: re-anchored topside {:.3} mm against the in-process model 2 steps old \
         {same_age:.3} mm",
        mm(&tls)
    );
    if std::env::var("AUVMS_TOPSIDE_SEAS").is_ok_and(|v| v == "all") {
        for (sea, file) in [
            ("synthetic-sea-seed1", "synthetic-sea-seed1.csv"),
            ("Morro Bay", "morro-bay-small-vehicle.csv"),
        ] {
            if let Some(path) = common::shared_data(file) {
                one_sea(&hosts, sea, Some(&path), 20);
            }
        }
    }
}
