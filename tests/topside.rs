//! Topside: the predictor on a "topside" host, the planner and simulator "onboard", two Linux
//! network namespaces joined by a veth pair, and 20 ms of one-way delay on the link (a small
//! delaying TCP relay in this test: these kernels lack netem). The planner shifts the late
//! forecasts to the current step; the test prints what that latency costs in accuracy.
//!
//! Skips with a printed reason where namespaces cannot be made, except under CI=true.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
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

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn in_ns(ns: &str, args: &[&str]) -> Proc {
    Proc(
        Command::new("ip")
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

/// One realtime run with the predictor topside behind `delay`; returns (summary, report).
fn topside_run(
    hosts: &Hosts,
    delay: Duration,
    seconds: u32,
    tag: &str,
) -> (serde_json::Value, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("summary.json");
    let report = dir.path().join("report.json");
    let robot = format!("top{tag}");
    let stop = Arc::new(AtomicBool::new(false));
    let mut planner = in_ns(
        &hosts.onboard,
        &[
            "planner",
            "--robot",
            &robot,
            "--listen",
            "tcp/10.201.0.1:7447",
            "--predictor",
            "topside-ar2",
            "--report-json",
            report.to_str().unwrap(),
        ],
    );
    let relay_port = relay(
        hosts.topside.clone(),
        "10.201.0.1:7447".parse().unwrap(),
        delay,
        stop.clone(),
    );
    let _predictor = in_ns(
        &hosts.topside,
        &[
            "predictor",
            "--robot",
            &robot,
            "--model",
            "ar2",
            "--id",
            "topside-ar2",
            "--mode",
            "client",
            "--connect",
            &format!("tcp/127.0.0.1:{relay_port}"),
        ],
    );
    let mut sim = in_ns(
        &hosts.onboard,
        &[
            "vehicle-sim",
            "--robot",
            &robot,
            "--connect",
            "tcp/10.201.0.1:7447",
            "--duration",
            &seconds.to_string(),
            "--summary-json",
            summary.to_str().unwrap(),
        ],
    );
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
    (s, r)
}

#[test]
fn a_topside_predictor_behind_20_ms_of_delay() {
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    remove_leftovers();
    let hosts = match Hosts::new() {
        Ok(h) => h,
        Err(e) => {
            assert!(!ci, "CI=true and network namespaces cannot be made: {e}");
            println!("SKIP: cannot make network namespaces here ({e})");
            return;
        }
    };
    let seconds = 20;
    let (near, near_report) = topside_run(&hosts, Duration::ZERO, seconds, "a");
    let (far, far_report) = topside_run(&hosts, Duration::from_millis(20), seconds, "b");
    for (s, r) in [(&near, &near_report), (&far, &far_report)] {
        assert_eq!(s["ticks"], u64::from(seconds) * 20);
        assert_eq!(s["limit_violations"], 0);
        let used = r["used_sources"]["topside-ar2"].as_u64().unwrap_or(0);
        assert!(
            used * 10 >= u64::from(seconds) * 20 * 9,
            "the topside forecasts were used: {r}"
        );
    }
    let near_mm = near["pos_mean_mm"].as_f64().unwrap();
    let far_mm = far["pos_mean_mm"].as_f64().unwrap();
    let shifted = far_report["shifted_ticks"].as_u64().unwrap();
    println!(
        "topside AR(2), N=3, {seconds} s realtime: no delay {near_mm:.3} mm ({} shifted ticks); \
         20 ms one-way {far_mm:.3} mm ({shifted} of {} ticks on a forecast shifted to the current step)",
        near_report["shifted_ticks"], far_report["steps"]
    );
    assert!(
        shifted * 10 >= u64::from(seconds) * 20 * 9,
        "late forecasts were shifted: {far_report}"
    );
    assert!(
        far_mm.is_finite() && far_mm > near_mm,
        "latency costs accuracy"
    );
}
