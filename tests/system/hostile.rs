//! Hostile and buggy peers on the bus of a lockstep `auvms up`, on the path a user takes: a
//! second publisher racing the planner's commands, one command and one forecast with a
//! captured header and a sequence number far ahead, a second publisher on the selected
//! forecast stream. Each run's metrics must equal a clean run's bit for bit (lockstep is
//! deterministic), and the attack must be seen and counted.
//!
//! The test's own Zenoh session listens; `up --connect` points every component at it, so the
//! attacker's subscriptions are in place before the run's first step.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use common::n;
use node_kit::Source;
use protocol::{decode, encode, ArmCommand, Disturbance, Forecast, Keys, VehicleState};
use zenoh::Wait;

/// A sequence number far ahead of any real one (and within 2^53, so that it decodes).
const FAR_SEQ: u64 = 1 << 52;

#[derive(Clone, Copy, Debug)]
enum Attack {
    None,
    RacingCommands,
    ForgedCommandSeq,
    ForgedForecastSeq,
    SpoofedForecasts,
}

/// Runs a 6 s lockstep `up` (`--compose` when `compose`) with `attack` going on; returns its
/// `--json` and how many messages the attacker sent.
fn run(attack: Attack, compose: bool, dir: &Path) -> (serde_json::Value, u64) {
    let bus = common::TestSession::listen();
    let robot = format!("hostile-{attack:?}-{compose}").to_lowercase();
    let keys = Keys::new(&robot).unwrap();
    let sent = Arc::new(AtomicU64::new(0));
    let n = sent.clone();
    // The attacker: what it listens to, where it answers, and its answer to a payload.
    type Answer = Box<dyn Fn(&[u8]) -> Option<Vec<Vec<u8>>> + Send + Sync>;
    // Composed, a step's command and forecast arrive inside the session before any remote
    // answer can, and the loop does not wait for the attacker: the racing and the spoofing
    // attackers then also send, on the first step they see, their messages for the whole run
    // at once, so that the attack lands while the loop runs however late its answers are.
    let burst = move |k: u64| {
        if compose && k == 0 {
            k..k + 130
        } else {
            k..k + 1
        }
    };
    let attacker: Option<(String, String, Answer)> = match attack {
        Attack::None => None,
        Attack::RacingCommands => {
            // Answers every state at once, before the planner has solved, with its own
            // source (named like the planner) and incarnation.
            let rogue = Source::new("planner").unwrap();
            let answer = move |bytes: &[u8]| {
                let st = decode::<VehicleState>(bytes).ok()?;
                let commands = burst(st.header.k).map(|k| ArmCommand {
                    header: rogue.header(k, st.header.stamp_ns),
                    qdot_rad_s: [1.0; 6],
                });
                Some(commands.map(|c| encode(&c)).collect())
            };
            Some((keys.vehicle_state(), keys.arm_command(), Box::new(answer)))
        }
        Attack::ForgedCommandSeq | Attack::ForgedForecastSeq => {
            // Captures the planner's (or the predictor's) first message after step 20 and
            // sends it again with a sequence number far ahead.
            let key = match attack {
                Attack::ForgedForecastSeq => keys.forecast("ar2"),
                _ => keys.arm_command(),
            };
            let done = AtomicBool::new(false);
            let answer = move |bytes: &[u8]| {
                let mut v: serde_json::Value = serde_json::from_slice(bytes).ok()?;
                if v["header"]["k"].as_u64()? < 20 || done.swap(true, Ordering::SeqCst) {
                    return None;
                }
                v["header"]["seq"] = FAR_SEQ.into();
                Some(vec![serde_json::to_vec(&v).ok()?])
            };
            Some((key.clone(), key, Box::new(answer)))
        }
        Attack::SpoofedForecasts => {
            // A second publisher on the selected stream (named like its predictor, its own
            // incarnation): a forecast for every step, as soon as the step's sample is out.
            let rogue = Source::new("ar2").unwrap();
            let answer = move |bytes: &[u8]| {
                let d = decode::<Disturbance>(bytes).ok()?;
                let forecasts = burst(d.header.k).map(|k| Forecast {
                    header: rogue.header(k, d.header.stamp_ns),
                    model: "ar2".into(),
                    start_step: k,
                    dt_secs: 0.05,
                    steps: vec![[0.05, -0.05, 0.05, -0.05, 0.05, -0.05]; 5],
                    recursion: None,
                });
                Some(forecasts.map(|f| encode(&f)).collect())
            };
            Some((keys.disturbance(), keys.forecast("ar2"), Box::new(answer)))
        }
    };
    let session = bus.session.clone();
    let _attacker = attacker.map(|(listen, out, answer)| {
        let subscriber = bus.session.declare_subscriber(listen).callback(move |s| {
            for payload in answer(&s.payload().to_bytes()).unwrap_or_default() {
                let _ = session.put(&out, payload).wait();
                n.fetch_add(1, Ordering::Relaxed);
            }
        });
        bus.rt.block_on(async { subscriber.await.unwrap() })
    });
    let json = dir.join(format!("{robot}.json"));
    let rec = dir.join(format!("{robot}.mcap"));
    let mut up = common::Up::connecting(&robot, &bus.endpoint)
        .lockstep()
        .duration(6)
        .json(&json)
        .record(&rec);
    if compose {
        up = up.args(&["--compose"]);
    }
    let m = up.run_within(Duration::from_secs(120), &format!("up under {attack:?}"));
    bus.close();
    let sent = sent.load(Ordering::Relaxed);
    eprintln!(
        "{attack:?}: sent {sent}; pos_mean_mm {}, foreign_commands {}, conflicting_sources {}, dropped_messages {}",
        m["pos_mean_mm"], m["foreign_commands"], m["conflicting_sources"], m["dropped_messages"]
    );
    (m, sent)
}

fn assert_same(clean: &serde_json::Value, attacked: &serde_json::Value, attack: Attack) {
    common::assert_same_run(clean, attacked, &format!("{attack:?}"));
}

#[test]
fn hostile_peers_do_not_change_a_lockstep_run() {
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let (clean, _) = run(Attack::None, false, dir.path());
    assert_eq!(n(&clean, "steps"), 100, "{clean}");
    assert_eq!(n(&clean, "dropped_messages"), 0, "{clean}");
    assert_eq!(n(&clean, "foreign_commands"), 0, "{clean}");
    assert_eq!(n(&clean, "conflicting_sources"), 0, "{clean}");

    let (m, sent) = run(Attack::RacingCommands, false, dir.path());
    assert!(sent >= 100, "the racing publisher answered {sent} states");
    assert_same(&clean, &m, Attack::RacingCommands);
    assert!(
        n(&m, "foreign_commands") >= 100,
        "racing commands counted as foreign: {m}"
    );

    for attack in [Attack::ForgedCommandSeq, Attack::ForgedForecastSeq] {
        let (m, sent) = run(attack, false, dir.path());
        assert_eq!(sent, 1, "one forged message under {attack:?}");
        assert_same(&clean, &m, attack);
        assert_eq!(
            n(&m, "dropped_messages"),
            1,
            "the forged message, dropped and counted: {m}"
        );
    }

    let (m, sent) = run(Attack::SpoofedForecasts, false, dir.path());
    assert!(sent >= 100, "the spoofer sent {sent} forecasts");
    assert_same(&clean, &m, Attack::SpoofedForecasts);
    assert!(
        n(&m, "conflicting_sources") >= 100,
        "spoofed forecasts counted as conflicting: {m}"
    );

    // The onboard loop composed into one process: the same run, bit for bit, and the remote
    // attackers' messages are seen and dropped by the same checks (delivery inside the
    // session passes none of them by).
    let (composed, _) = run(Attack::None, true, dir.path());
    assert_same(&clean, &composed, Attack::None);
    let (m, sent) = run(Attack::RacingCommands, true, dir.path());
    assert!(
        sent >= 100,
        "composed: the racing publisher answered {sent} states"
    );
    assert_same(&clean, &m, Attack::RacingCommands);
    assert!(n(&m, "foreign_commands") >= 100, "composed: {m}");
    let (m, sent) = run(Attack::SpoofedForecasts, true, dir.path());
    assert!(sent >= 100, "composed: the spoofer sent {sent} forecasts");
    assert_same(&clean, &m, Attack::SpoofedForecasts);
    assert!(n(&m, "conflicting_sources") >= 100, "composed: {m}");
}

/// The bound on a process's memory growth under a flood, MiB (ARCHITECTURE.md, "Bounds").
const RSS_GROWTH_BOUND_MIB: f64 = 64.0;

/// A realtime `up` of `secs` listening on a free port, not recorded, and the test's session
/// connected to it (a peer of the run, not its hub).
fn start_realtime(robot: &str, secs: &str, json: &Path) -> (common::Proc, common::TestSession) {
    let up = common::Up::new(robot)
        .no_record()
        .args(&["--clock", "realtime"])
        .duration(secs)
        .json(json)
        .args(&[&format!("--nice={}", up_nice())]);
    (up.spawn(), common::TestSession::connect(up.endpoint()))
}

/// The pid of `up`'s `subcommand` child once the run's states flow (at most 30 s).
fn running_child(bus: &common::TestSession, keys: &Keys, up: u32, subcommand: &str) -> u32 {
    let states = bus.subscribe(&keys.vehicle_state());
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        let pid = common::procs::children_running(up, subcommand)
            .first()
            .copied();
        if let (Some(pid), Ok(Some(_))) = (pid, states.try_recv()) {
            return pid;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no running {subcommand} within 30 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

/// The resident memory of the run's components, from before a flood.
struct Memory(Vec<(&'static str, u32, u64)>);

impl Memory {
    /// Once the run's states flow: the planner's, the simulator's and the predictor's.
    fn before(bus: &common::TestSession, keys: &Keys, up: u32) -> Self {
        let pids: Vec<(&'static str, u32)> = ["planner", "vehicle-sim", "predictor"]
            .into_iter()
            .map(|c| (c, running_child(bus, keys, up, c)))
            .collect();
        std::thread::sleep(Duration::from_secs(2));
        Self(
            pids.into_iter()
                .map(|(c, pid)| (c, pid, common::rss_kib(pid).unwrap()))
                .collect(),
        )
    }

    /// Each one's growth is within the bound.
    fn check(&self, what: &str) {
        for (c, pid, before) in &self.0 {
            let after = common::rss_kib(*pid).unwrap();
            let growth = mib(after.saturating_sub(*before));
            eprintln!(
                "{c} RSS {:.1} -> {:.1} MiB under {what}",
                mib(*before),
                mib(after)
            );
            assert!(
                growth <= RSS_GROWTH_BOUND_MIB,
                "{c} grew {growth:.1} MiB under {what}"
            );
        }
    }
}

/// The `--nice` the realtime runs give `up`: its default, or `AUVMS_UP_NICE` (0 reruns a
/// flood at the default priority: ARCHITECTURE.md, CPU priority).
fn up_nice() -> i32 {
    std::env::var("AUVMS_UP_NICE").map_or(node_kit::priority::CONTROL_NICE, |n| {
        n.parse().expect("AUVMS_UP_NICE: a nice value")
    })
}

/// The nice value of process `pid` (field 19 of `/proc/<pid>/stat`).
fn nice_of(pid: u32) -> i32 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields = &stat[stat.rfind(')').unwrap() + 2..]; // from field 3 on
    fields.split_whitespace().nth(16).unwrap().parse().unwrap()
}

/// `up` and the children it started run at `--nice`'s default (which needs root: without it
/// up warns and runs as it was started; CI runs as root).
fn control_processes_run_at_the_control_priority(up: u32, memory: &Memory) {
    // SAFETY: geteuid has no arguments and cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        assert!(
            !common::in_ci(),
            "CI runs as root: up's priority must be checked"
        );
        eprintln!("skipping the priority check: not root, up cannot raise its priority");
        return;
    }
    let nice = up_nice();
    assert_eq!(nice_of(up), nice, "up");
    for (c, pid, _) in &memory.0 {
        assert_eq!(nice_of(*pid), nice, "{c}, started by up");
    }
}

/// A realtime `up` to flood: its directory, its `--json`, the process, the test's session
/// connected to it, its keys, and its components' memory before the flood.
struct Target {
    dir: tempfile::TempDir,
    json: std::path::PathBuf,
    up: common::Proc,
    bus: common::TestSession,
    keys: Keys,
    memory: Memory,
}

impl Target {
    /// A run of `secs` on `robot`.
    fn start(robot: &str, secs: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let keys = Keys::new(robot).unwrap();
        let json = dir.path().join("up.json");
        let (up, bus) = start_realtime(robot, secs, &json);
        let memory = Memory::before(&bus, &keys, up.0.id());
        Self {
            dir,
            json,
            up,
            bus,
            keys,
            memory,
        }
    }

    /// Ends the run: its `--json`, after `up` exits 0.
    fn finish(self) -> serde_json::Value {
        let out = self.up.finish(Duration::from_secs(120));
        assert!(out.status.success(), "up: {}", common::stderr(&out));
        let m = common::read_json(&self.json);
        drop(self.dir);
        m
    }
}

#[test]
fn a_flood_of_streams_and_switch_requests_leaves_the_loop_and_memory_alone() {
    let _one = common::serial();
    let target = Target::start("hostile-flood", "16");
    let (bus, keys) = (&target.bus, &target.keys);
    control_processes_run_at_the_control_priority(target.up.0.id(), &target.memory);
    let forecast = |src: &Source, k: u64| Forecast {
        header: src.header(k, 0),
        model: "flood".into(),
        start_step: k,
        dt_secs: 0.05,
        steps: vec![[0.0; 6]; 5],
        recursion: None,
    };
    let tokens = bus.rt.block_on(async {
        let mut tokens = Vec::new();
        // 2,000 predictors with live tokens and valid forecasts (each beyond the bound on
        // tracked streams evicts one), 20,000 ids without a token, at a few thousand a second.
        for i in 0..2_000u64 {
            let src = Source::new(&format!("flood{i}")).unwrap();
            let t = bus
                .session
                .liveliness()
                .declare_token(src.token_key(keys, "predictor"));
            tokens.push(t.await.unwrap());
            for k in 0..3 {
                let _ = bus
                    .session
                    .put(keys.forecast(src.id()), encode(&forecast(&src, k)))
                    .await;
            }
            if i % 10 == 0 {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
        for i in 0..20_000u64 {
            let src = Source::new(&format!("untokened{i}")).unwrap();
            let _ = bus
                .session
                .put(keys.forecast(src.id()), encode(&forecast(&src, 0)))
                .await;
            if i % 50 == 0 {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
        // 10,000 switch requests to the flood's ids, not waiting for the answers.
        let rogue = Source::new("switcher").unwrap();
        for i in 0..10_000u64 {
            let req = protocol::SwitchRequest {
                header: rogue.header(0, 0),
                predictor_id: format!("flood{}", i % 2_000),
            };
            let _ = bus
                .session
                .get(keys.planner_switch())
                .payload(encode(&req))
                .await;
            if i % 50 == 0 {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
        tokens
    });
    std::thread::sleep(Duration::from_secs(2));
    target.memory.check("the flood");
    drop(tokens);
    let m = target.finish();
    eprintln!("{m}");
    assert!(n(&m, "missed_ticks") <= 2, "{m}");
    assert_eq!(n(&m, "arm_stopped_ticks"), 0, "{m}");
    assert_eq!(n(&m, "fallback_ticks"), 0, "the run stayed on ar2: {m}");
    assert!(
        n(&m, "evicted_streams") >= 2_000 - 16,
        "streams beyond the bound evicted: {m}"
    );
    assert_eq!(n(&m, "steps"), 300, "{m}");
}

#[test]
fn oversized_forecasts_are_dropped_before_decoding() {
    let _one = common::serial();
    let target = Target::start("hostile-big", "12");
    let (bus, keys) = (&target.bus, &target.keys);
    // Valid forecasts of 115,000 rows (about 13 MB each) on the selected stream, 2 a second.
    let rogue = Source::new("ar2").unwrap();
    let big = |k: u64| Forecast {
        header: rogue.header(k, 0),
        model: "ar2".into(),
        start_step: k,
        dt_secs: 0.05,
        steps: vec![[0.012_345_678_901_234_5; 6]; 115_000],
        recursion: None,
    };
    let payload = encode(&big(0));
    assert!(payload.len() > 12_000_000, "{} bytes", payload.len());
    for k in 0..10 {
        let p = encode(&big(k));
        // Blocking, not dropped on the way when a queue is full (Zenoh's default for data):
        // each one is to reach the planner, whose own bound is what this test checks.
        let put = bus.session.put(keys.forecast("ar2"), p);
        let put = put.congestion_control(zenoh::qos::CongestionControl::Block);
        bus.rt.block_on(async { put.await.unwrap() });
        std::thread::sleep(Duration::from_millis(500));
    }
    std::thread::sleep(Duration::from_secs(1));
    target.memory.check("ten 13 MB forecasts");
    let m = target.finish();
    eprintln!("{m}");
    assert!(n(&m, "missed_ticks") <= 2, "{m}");
    assert!(
        n(&m, "dropped_messages") >= 10,
        "the 10 oversized forecasts: {m}"
    );
    assert_eq!(n(&m, "fallback_ticks"), 0, "{m}");
}
