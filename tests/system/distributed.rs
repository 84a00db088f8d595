//! The distributed runtime with real processes on loopback: lockstep equals the in-process
//! sweep bit for bit, runtime swap, predictor and planner deaths, garbage on the command key,
//! a short forecast. One multi-process test at a time; a timeout around every wait.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::time::Duration;

use common::bus::*;
use protocol::{decode, SimTruth};
#[test]
fn lockstep_up_equals_sweep_bit_for_bit() {
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let port = common::free_port().to_string();
    let listen = format!("tcp/127.0.0.1:{port}");
    for (spec, horizon) in [("ar2", 3), ("last", 1), ("none", 5)] {
        let json = dir.path().join(format!("{spec}.json"));
        let up = common::Up::listening(&format!("eq{spec}"), &listen)
            .lockstep()
            .duration(30)
            .args(&["--horizon", &horizon.to_string(), "--predictor", spec])
            .json(&json)
            .no_record()
            .run();
        let zero = [
            "missed_ticks",
            "fallback_ticks",
            "safe_stops",
            "dropped_messages",
            "limit_violations",
        ];
        let what = format!("{spec} N={horizon}: up vs sweep");
        assert_up_is_the_sweep(&up, spec, horizon, 30.0, &zero, &what);
        for field in [
            "solve_p50_us",
            "solve_p99_us",
            "step_p50_us",
            "step_p99_us",
            "latency_p50_us",
            "latency_p99_us",
        ] {
            assert!(up[field].as_f64().unwrap() > 0.0, "{field}");
        }
    }
}

#[test]
fn a_swap_mid_run_takes_effect_on_the_next_tick_with_no_tick_missed() {
    let _one = common::serial();
    let bus = Bus::new("swap");
    let _p1 = bus.component(&["predictor", "--model", "ar2", "--clock", "lockstep"]);
    let _p2 = bus.component(&[
        "predictor",
        "--model",
        "last",
        "--id",
        "backup-last",
        "--clock",
        "lockstep",
    ]);
    let _planner = bus.component(&["planner", "--predictor", "ar2", "--clock", "lockstep"]);
    let _sim = bus.component(&["vehicle-sim", "--clock", "lockstep", "--duration", "120"]);
    let keys = bus.keys();
    let mut switched_at: Option<u64> = None;
    let session = bus.session.clone();
    let run = collect(&bus, Duration::from_secs(120), |s| {
        if switched_at.is_none() && s.header.k == 600 {
            // Ask from another thread: the collector keeps draining meanwhile.
            let (session, keys) = (session.clone(), keys.clone());
            std::thread::spawn(move || {
                let rt = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .unwrap();
                let _ = rt.block_on(async {
                    auvms::launch::switch(&session, &keys, "backup-last", Duration::from_secs(10))
                        .await
                });
            });
            switched_at = Some(s.header.k);
        }
    });
    let summary = run.summary.expect("the run finished");
    assert_eq!(summary.missed_ticks, 0);
    assert_eq!(run.statuses.len(), 2400, "every tick planned once");
    for (i, s) in run.statuses.iter().enumerate() {
        assert_eq!(s.header.k, i as u64, "no tick missed or repeated");
        assert!(!s.fallback, "tick {i} fell back");
    }
    let first_new = run
        .statuses
        .iter()
        .position(|s| s.used_source == "backup-last")
        .expect("the swap happened");
    assert!(first_new > 600, "swapped after it was asked: {first_new}");
    assert!(run.statuses[..first_new]
        .iter()
        .all(|s| s.used_source == "ar2"));
    assert!(run.statuses[first_new..]
        .iter()
        .all(|s| s.used_source == "backup-last" && s.selected_source == "backup-last"));
    // Shadow scores of both live streams, whichever is selected: computed at every 20th tick,
    // one row per horizon step, over a full window of 200 forecasts. (Which predictor wins
    // depends on the window of sea: the figures are printed, the mechanism is checked.)
    let last_score = |id: &str| {
        run.scores
            .iter()
            .rev()
            .find(|s| s.predictor_id == id)
            .cloned()
            .unwrap_or_else(|| panic!("no score for {id}"))
    };
    let (ar, lv) = (last_score("ar2"), last_score("backup-last"));
    for sc in [&ar, &lv] {
        assert_eq!(sc.header.k % 20, 0, "scores describe every 20th tick");
        assert_eq!(sc.rmse.len(), 3, "one row per horizon step");
        assert!(
            sc.samples.iter().all(|n| *n == 200),
            "a full window: {:?}",
            sc.samples
        );
        assert!(sc.rmse.iter().flatten().all(|v| v.is_finite() && *v > 0.0));
    }
    assert!(
        run.scores
            .iter()
            .filter(|s| s.predictor_id == "ar2")
            .count()
            >= 100,
        "a score every 20 ticks"
    );
    let sum = |r: &[f64; 6]| r.iter().sum::<f64>();
    for h in 0..3 {
        println!(
            "tick {}, horizon step {}: RMSE summed over axes, AR(2) {:.4}, last {:.4}",
            ar.header.k,
            h + 1,
            sum(&ar.rmse[h]),
            sum(&lv.rmse[h])
        );
    }
    // An unknown predictor is refused with a clear error.
    let err = bus.rt.block_on(auvms::launch::switch(
        &bus.session,
        &bus.keys(),
        "nosuch",
        Duration::from_secs(5),
    ));
    let reply = err.expect("a planner answered");
    assert!(
        !reply.ok && reply.message.contains("no live predictor 'nosuch'"),
        "{}",
        reply.message
    );
}

#[test]
fn a_killed_predictor_falls_back_at_once_and_is_taken_back_when_it_returns() {
    let _one = common::serial();
    let bus = Bus::new("health");
    let mut predictor =
        Some(bus.component(&["predictor", "--model", "ar2", "--clock", "lockstep"]));
    let _planner = bus.component(&["planner", "--predictor", "ar2", "--clock", "lockstep"]);
    // 12,000 ticks: room for the restarted process to come up on a loaded machine.
    let _sim = bus.component(&["vehicle-sim", "--clock", "lockstep", "--duration", "600"]);
    let mut killed_at = None;
    let mut restarted: Option<Proc> = None;
    let run = collect(&bus, Duration::from_secs(150), |s| {
        if killed_at.is_none() && s.header.k == 500 {
            if let Some(p) = predictor.take() {
                p.kill9();
            }
            killed_at = Some(s.header.k);
        }
        if restarted.is_none() && killed_at.is_some() && s.header.k >= 1500 {
            restarted =
                Some(bus.component(&["predictor", "--model", "ar2", "--clock", "lockstep"]));
        }
    });
    let summary = run.summary.expect("the run finished");
    let ks: std::collections::BTreeSet<u64> = run.statuses.iter().map(|s| s.header.k).collect();
    let missing: Vec<u64> = (0..12000).filter(|k| !ks.contains(k)).collect();
    assert_eq!(
        run.statuses.len(),
        12000,
        "every step still solved; missing {missing:?}, {summary:?}"
    );
    assert_eq!(summary.missed_ticks, 0, "no tick without a command");
    assert_eq!(summary.stopped_ticks, 0);
    let fb: Vec<u64> = run
        .statuses
        .iter()
        .filter(|s| s.fallback)
        .map(|s| s.header.k)
        .collect();
    assert!(!fb.is_empty(), "the fallback was used after the kill");
    assert!(fb[0] > 500, "no fallback before the kill: {}", fb[0]);
    assert!(run
        .statuses
        .iter()
        .filter(|s| s.fallback)
        .all(|s| s.used_source == "fallback-last" && s.plan_source == "active-set"));
    let back = run.statuses.iter().rposition(|s| s.fallback).unwrap() + 1;
    assert!(back < 12000, "the restarted predictor was taken back");
    assert!(run.statuses[back..].iter().all(|s| s.used_source == "ar2"));
    assert!(run.statuses[back].header.k > 1500);
}

#[test]
fn a_killed_planner_stops_the_arm() {
    let _one = common::serial();
    let bus = Bus::new("stop");
    let procs = bus.ar2_loop("lockstep", "60");
    let run = collect_killing(&bus, Duration::from_secs(120), procs.planner, 400);
    let summary = run.summary.expect("the simulator finished on its own");
    assert_eq!(summary.ticks, 1200);
    assert!(summary.stopped_ticks > 700, "{summary:?}");
    let stopped: Vec<&SimTruth> = run.truths.iter().filter(|t| t.arm_stopped).collect();
    assert!(!stopped.is_empty());
    assert!(stopped[0].header.k > 400);
    assert!(
        run.truths.last().unwrap().arm_stopped,
        "still stopped at the end"
    );
}

#[test]
fn garbage_on_the_command_key_is_counted_and_the_loop_goes_on() {
    let _one = common::serial();
    let bus = Bus::new("garbage");
    let _procs = bus.ar2_loop("lockstep", "30");
    // A flood of garbage from another thread while the loop runs.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (session, keys, flag) = (bus.session.clone(), bus.keys(), stop.clone());
    let flooder = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let flood = node_kit::control_publisher(&session, keys.arm_command()).await.unwrap();
            let mut sent = 0u64;
            let mut k = 0u64;
            while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                let header = format!("\"header\":{{\"schema\":{},\"k\":{k},\"stamp\":{{\"sec\":0,\"nsec\":0}},\"source\":\"evil\",\"incarnation\":1,\"seq\":{k}}}", protocol::SCHEMA_VERSION);
                let payloads: Vec<Vec<u8>> = vec![
                    b"not json at all".to_vec(),
                    b"{\"header\":{}}".to_vec(),
                    format!("{{{header},\"qdot_rad_s\":[1e999,0,0,0,0,0]}}").into_bytes(),
                    format!("{{\"header\":{{\"schema\":99,\"k\":{k},\"stamp\":{{\"sec\":0,\"nsec\":0}},\"source\":\"evil\",\"incarnation\":1,\"seq\":{k}}},\"qdot_rad_s\":[0,0,0,0,0,0]}}").into_bytes(),
                    vec![0xff, 0xfe, 0x00],
                ];
                for p in payloads {
                    flood.put(p).await.unwrap();
                    sent += 1;
                }
                k += 1;
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
            sent
        })
    });
    let run = collect(&bus, Duration::from_secs(60), |_| {});
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = flooder.join().unwrap();
    println!("{sent} garbage messages sent");
    let summary = run.summary.expect("the loop went on to the end");
    assert_eq!(summary.ticks, 600);
    assert_eq!(run.statuses.len(), 600);
    assert_eq!(summary.missed_ticks, 0);
    assert!(
        sent >= 250 && summary.dropped.total() >= 250,
        "{sent} sent, {:?}",
        summary.dropped
    );
    assert!(
        summary.dropped.malformed > 0 && summary.dropped.schema_version > 0,
        "{:?}",
        summary.dropped
    );
    assert!(summary.pos_mean_mm.is_finite());
    let clean = sweep_metrics("ar2", 3, 30.0);
    assert_eq!(
        summary.pos_mean_mm.to_bits(),
        clean.pos_mean_mm.to_bits(),
        "garbage changed nothing"
    );
}

#[test]
fn a_forecast_shorter_than_the_horizon_is_dropped_and_counted() {
    let _one = common::serial();
    let bus = Bus::new("short");
    let keys = bus.keys();
    // A predictor of our own that answers every sample with a one-row forecast (N = 3).
    let publisher = std::sync::Arc::new(
        bus.rt
            .block_on(node_kit::control_publisher(
                &bus.session,
                keys.forecast("short"),
            ))
            .unwrap(),
    );
    let src = node_kit::Source::new("short").unwrap();
    let token_key = src.token_key(&keys, "predictor");
    let p = publisher.clone();
    let _answer = bus.rt.block_on(async {
        bus.session
            .declare_subscriber(keys.disturbance())
            .callback(move |sample| {
                use zenoh::Wait;
                let Ok(d) = decode::<protocol::Disturbance>(&sample.payload().to_bytes()) else {
                    return;
                };
                let f = protocol::Forecast {
                    header: src.header(d.header.k, d.header.stamp_ns),
                    model: "short".into(),
                    start_step: d.header.k,
                    dt_secs: 0.05,
                    steps: vec![[0.0; 6]],
                    recursion: None,
                };
                let _ = p.put(protocol::encode(&f)).wait();
            })
            .await
            .unwrap()
    });
    let _token = bus.rt.block_on(async {
        bus.session
            .liveliness()
            .declare_token(token_key)
            .await
            .unwrap()
    });
    let _planner = bus.component(&["planner", "--predictor", "short", "--clock", "lockstep"]);
    let _sim = bus.component(&["vehicle-sim", "--clock", "lockstep", "--duration", "10"]);
    let run = collect(&bus, Duration::from_secs(60), |_| {});
    let summary = run.summary.expect("finished");
    assert_eq!(summary.missed_ticks, 0);
    assert_eq!(run.statuses.len(), 200);
    assert!(
        run.statuses
            .iter()
            .all(|s| s.fallback && s.used_source == "fallback-last"),
        "every step on the fallback"
    );
    let last = run.statuses.last().unwrap();
    assert!(last.dropped.short_forecast >= 199, "{:?}", last.dropped);
}
