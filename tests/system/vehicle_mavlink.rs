//! A real vehicle over MAVLink, against a fake ArduSub built on pymavlink
//! (`tests/fakes/fake_ardusub.py`): `up --vehicle mavlink:udpin:...` asks for the control rate
//! and gets it, the motion it passes on is the motion played (so the predictors and the MPC
//! score on it as `sweep` does on the same sea), it asks again when another client lowers the
//! rate, and on silence it stops publishing states: the planner stops and the arm is stopped.
//! The same vehicle behind BlueOS (`up --vehicle blueos:...`): mavlink-server's JSON on a real
//! Zenoh router (zenohd), with an unauthenticated second system and garbage beside it.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::Path;
use std::time::Duration;

use crate::common::{self, fake::FakePeer, recorded, up::Up};

/// How the fake vehicle reaches `up`.
#[derive(Clone, Copy, PartialEq)]
enum Via {
    /// MAVLink over UDP (`--vehicle mavlink:udpin:...`).
    Mavlink,
    /// BlueOS's mavlink-server JSON on a Zenoh router (`--vehicle blueos:...`), the run under
    /// `--secure` on a TLS session of its own.
    BlueosSecure,
    /// The same, plain, with no endpoint given: up joins BlueOS's router.
    BlueosJoined,
    /// mavros's pose and velocity over rmw_zenoh on a ROS host's router
    /// (`--vehicle ros2`).
    Mavros,
}

/// The fake vehicle playing `motion`: `flag` `address` says where (`--connect` a UDP
/// address, or `--blueos` a router's endpoint).
fn fake_vehicle(flag: &str, address: &str, motion: &Path, extra: &[&str]) -> FakePeer {
    let mut args = vec![flag, address, "--motion", motion.to_str().expect("utf-8")];
    args.extend_from_slice(extra);
    FakePeer::start("fake_ardusub.py", &args)
}

fn have_pymavlink() -> bool {
    common::python_has("pymavlink", "pip install pymavlink")
}

fn have_mavros_fake() -> bool {
    common::python_has(
        "pymavlink, zenoh, rosbags, xxhash",
        "pip install pymavlink eclipse-zenoh==1.10.2 rosbags xxhash",
    ) && common::has_zenohd("the ROS host's router")
}

fn have_blueos_fake() -> bool {
    common::python_has(
        "pymavlink, zenoh",
        "pip install pymavlink eclipse-zenoh==1.10.2",
    ) && common::has_zenohd("BlueOS's router")
}

/// `interval` events of the fake for ATTITUDE (id 30).
fn attitude_requests(events: &[serde_json::Value]) -> Vec<f64> {
    events
        .iter()
        .filter(|e| e["event"] == "interval" && e["message_id"] == 30)
        .filter_map(|e| e["interval_us"].as_f64())
        .collect()
}

/// One realtime `up --vehicle mavlink:...` of `up_secs` against the fake vehicle playing
/// `motion_secs` of the exported sea (its `fake` flags added), recorded.
struct FakeRun {
    dir: tempfile::TempDir,
    motion: std::path::PathBuf,
    rec: std::path::PathBuf,
    /// `up --json`.
    m: serde_json::Value,
    /// The fake's events.
    events: Vec<serde_json::Value>,
    /// The recording.
    bytes: Vec<u8>,
}

fn run_against_fake(
    via: Via,
    robot: &str,
    motion_secs: &str,
    fake: &[&str],
    up_secs: u32,
) -> FakeRun {
    let dir = tempfile::tempdir().unwrap();
    let motion = dir.path().join("motion.csv");
    let out = motion.to_str().unwrap();
    common::auvms_ok(&["export-motion", "--duration", motion_secs, "--out", out]);
    let rec = dir.path().join("run.mcap");
    let (up, peer, _router) = match via {
        Via::Mavlink => {
            let port = common::free_port_udp();
            let peer = fake_vehicle(
                "--connect",
                &format!("udpout:127.0.0.1:{port}"),
                &motion,
                fake,
            );
            let vehicle = format!("mavlink:udpin:127.0.0.1:{port}");
            (Up::new(robot).args(&["--vehicle", &vehicle]), peer, None)
        }
        Via::BlueosSecure | Via::BlueosJoined => {
            // BlueOS's router.
            let (router, endpoint) = common::plain_router();
            let peer = fake_vehicle("--blueos", &endpoint, &motion, fake);
            let vehicle = format!("blueos:{endpoint}");
            let up = if via == Via::BlueosSecure {
                let certs = dir.path().join("certs");
                common::auvms_ok(&["certs", "--out", certs.to_str().unwrap()]);
                let tls = format!("tls/127.0.0.1:{}", common::free_port());
                Up::listening(robot, &tls).args(&["--secure", certs.to_str().unwrap()])
            } else {
                // No endpoint given: up joins the router that holds its port.
                Up::on_defaults(robot)
            };
            (up.args(&["--vehicle", &vehicle]), peer, Some(router))
        }
        Via::Mavros => {
            // The ROS host's router, named in [ros2].
            let (router, endpoint) = common::plain_router();
            let peer = fake_vehicle("--mavros", &endpoint, &motion, fake);
            let config = dir.path().join("ros.toml");
            std::fs::write(&config, format!("[ros2]\nrouter = \"{endpoint}\"\n")).unwrap();
            let up = Up::new(robot).args(&["--vehicle", "ros2"]);
            let up = up.args(&["--config", config.to_str().unwrap()]);
            (up, peer, Some(router))
        }
    };
    let up = up
        .duration(up_secs)
        .record(&rec)
        .json(&dir.path().join("up.json"));
    let m = up.run_within(Duration::from_secs(90), "up --vehicle (fake)");
    let events = peer.stop();
    let bytes = std::fs::read(&rec).unwrap();
    FakeRun {
        dir,
        motion,
        rec,
        m,
        events,
        bytes,
    }
}

#[test]
fn a_mavlink_vehicle_at_the_control_rate_gives_the_figures_of_sweep_on_its_motion() {
    if !have_pymavlink() {
        return;
    }
    let _serial = common::serial();
    let run = run_against_fake(Via::Mavlink, "mavlink-fig", "40", &["--seconds", "60"], 24);
    let last = plays_the_motion_at_the_control_rate("mavlink-fig", &run, true);
    assert_eq!(last.foreign_messages, 0);
    assert_eq!(last.malformed_messages, 0);
}

/// The fake with a second sender of wrong motion beside the vehicle and garbage every 40th
/// message.
const WITH_INTRUDERS: [&str; 6] = [
    "--seconds",
    "60",
    "--foreign-system",
    "2",
    "--garbage-every",
    "40",
];

/// Under [`WITH_INTRUDERS`]: the vehicle is system 1, the intruder's messages were heard and
/// dropped as foreign, and the garbage was counted as malformed, and nothing else (at most as
/// many as the fake sent).
fn intruders_were_dropped(last: &protocol::VehicleLink, run: &FakeRun) {
    assert_eq!(last.system_id, Some(1), "{last:?}");
    assert!(last.foreign_messages > 100, "{last:?}");
    let garbage = (run.events.iter())
        .filter(|e| e["event"] == "garbage")
        .count() as u64;
    assert!(
        last.malformed_messages > 5 && last.malformed_messages <= garbage,
        "{last:?}: {garbage} malformed payloads sent"
    );
}

#[test]
fn a_blueos_vehicle_over_zenoh_gives_the_same_figures_from_its_one_system() {
    if !have_blueos_fake() {
        return;
    }
    let _serial = common::serial();
    // Under --secure: the run's own session is TLS, BlueOS's plain router is reached on
    // loopback by a second session of the vehicle source.
    let run = run_against_fake(Via::BlueosSecure, "blueos-fig", "40", &WITH_INTRUDERS, 24);
    let last = plays_the_motion_at_the_control_rate("blueos-fig", &run, true);
    // The second system's heartbeat and wrong attitude were heard and dropped; the garbage
    // was counted.
    intruders_were_dropped(&last, &run);
    // The requests went through mavlink/in from our own system id.
    assert!(
        run.events
            .iter()
            .any(|e| e["event"] == "interval" && e["from_system"] == 254),
        "{:?}",
        run.events
    );
}

#[test]
fn a_vehicle_behind_mavros_gives_the_same_figures_from_its_one_publisher() {
    if !have_mavros_fake() {
        return;
    }
    let _serial = common::serial();
    let run = run_against_fake(Via::Mavros, "mavros-fig", "40", &WITH_INTRUDERS, 24);
    // The rates were raised on the ROS side (mavros's message-interval service, as the fake
    // plays it): the source itself asks nothing over ROS.
    let last = plays_the_motion_at_the_control_rate("mavros-fig", &run, false);
    assert_eq!(last.interval_requests, 0, "{last:?}");
    // The second publisher's velocities were heard and dropped, the samples without an
    // attachment counted as malformed.
    intruders_were_dropped(&last, &run);
}

#[test]
fn a_plain_up_beside_blueos_joins_its_router() {
    if !have_blueos_fake() {
        return;
    }
    let _serial = common::serial();
    let run = run_against_fake(
        Via::BlueosJoined,
        "blueos-joined",
        "20",
        &["--seconds", "30"],
        8,
    );
    assert_eq!(run.m["estimated"], true, "{}", run.m);
    assert!(
        run.m["fresh_ticks"].as_u64().is_some_and(|t| t > 80),
        "steps through BlueOS's router: {}",
        run.m
    );
    assert_eq!(run.m["missed_ticks"], 0, "{}", run.m);
}

/// What every transport must do: get 20 Hz (asking for it when the source `asks`), name the
/// estimate so, publish the motion's own samples step after step, and score on them as
/// `sweep` does (5 %). Returns the last `vehicle/link`.
fn plays_the_motion_at_the_control_rate(
    robot: &str,
    run: &FakeRun,
    asks: bool,
) -> protocol::VehicleLink {
    let FakeRun {
        dir,
        motion,
        rec,
        m,
        events,
        bytes,
    } = run;

    // It asked for 20 Hz (50,000 us) for ATTITUDE and got it.
    let asked = attitude_requests(events);
    assert!(asked.contains(&50_000.0), "requests: {asked:?}");
    let links: Vec<protocol::VehicleLink> = recorded(bytes, &format!("auvms/{robot}/vehicle/link"));
    let last = links.last().expect("vehicle/link recorded").clone();
    assert!(
        (last.attitude_hz - 20.0).abs() < 2.0 && (last.position_hz - 20.0).abs() < 2.0,
        "{last:?}"
    );
    assert!(last.link_up, "{last:?}");
    assert!(!asks || last.interval_accepted >= 2, "{last:?}");
    // The steps follow the stream: held ones only while the rates were being asked for (a
    // grid locked out of the stream holds every step).
    assert!(last.held_steps <= 10, "{last:?}");
    // The estimate is named so, live and in the report of the recording.
    assert_eq!(m["estimated"], true, "{m}");
    assert!(
        m["ee_error_est_pos_mean_mm"].as_f64().is_some() && m.get("pos_mean_mm").is_none(),
        "{m}"
    );
    let rj = dir.path().join("report.json");
    let r = common::auvms_json(&["report", rec.to_str().unwrap()], &rj);
    assert!(
        r["ee_error_est_pos_mean_mm"].as_f64().is_some() && r.get("pos_mean_mm").is_none(),
        "{r}"
    );
    assert_eq!(m["missed_ticks"], 0, "{m}");

    // The samples it published are the motion's own, step after step, once it plays.
    let rows: Vec<[f64; 6]> = csv::Reader::from_path(motion)
        .unwrap()
        .records()
        .map(|r| {
            let r = r.unwrap();
            std::array::from_fn(|i| r[i + 1].parse::<f64>().unwrap())
        })
        .collect();
    let mut samples: Vec<protocol::Disturbance> =
        recorded(bytes, &format!("auvms/{robot}/disturbance"));
    samples.retain(|d| d.nu.is_some());
    samples.sort_by_key(|d| d.header.k);
    let near = |a: &[f64; 6], b: &[f64; 6]| (0..6).all(|i| (a[i] - b[i]).abs() < 1e-5);
    let first = samples
        .iter()
        .position(|d| d.nu.is_some_and(|nu| near(&nu, &rows[0])) && nu_nonzero(&rows[0]))
        .expect("the motion's first sample is among the published ones");
    let played = &samples[first..];
    assert!(played.len() > 300, "{} samples played", played.len());
    for (j, d) in played.iter().enumerate().take(rows.len()) {
        assert_eq!(
            d.sample_step,
            Some(played[0].sample_step.unwrap() + j as u64),
            "no step skipped"
        );
        assert!(
            near(&d.nu.unwrap(), &rows[j]),
            "sample {j}: {:?} vs {:?}",
            d.nu,
            rows[j]
        );
    }

    // The predictors and the MPC on the recorded sea, from where the motion starts, against
    // sweep on the same sea: within 5 %.
    let start = format!("{}", played[0].sample_step.unwrap() as f64 * 0.05);
    let secs = format!("{}", (played.len() as f64 * 0.05 - 1.0).floor());
    let ej = dir.path().join("e.json");
    let e = common::auvms_json(
        &[
            "evaluate",
            rec.to_str().unwrap(),
            "--predictors",
            "none,last,ar2",
            "--horizons",
            "3",
            "--start",
            &start,
            "--duration",
            &secs,
            "--jobs",
            "1",
        ],
        &ej,
    );
    let sj = dir.path().join("s.json");
    let s = common::auvms_json(
        &[
            "sweep",
            "--predictors",
            "none,last,ar2",
            "--horizons",
            "3",
            "--duration",
            &secs,
            "--jobs",
            "1",
        ],
        &sj,
    );
    for p in ["none", "last", "ar2"] {
        let pick = |v: &serde_json::Value| {
            v.as_array()
                .unwrap()
                .iter()
                .find(|r| r["predictor"] == p)
                .and_then(|r| r["pos_mean_mm"].as_f64())
                .unwrap_or_else(|| panic!("{p} in {v}"))
        };
        let (live, offline) = (pick(&e), pick(&s));
        assert!(
            (live - offline).abs() <= 0.05 * offline,
            "{p}: {live} mm on the played motion, {offline} mm in sweep"
        );
    }
    last
}

fn nu_nonzero(nu: &[f64; 6]) -> bool {
    nu.iter().any(|v| v.abs() > 1e-9)
}

#[test]
fn a_lowered_rate_is_asked_for_again_and_silence_stops_the_arm() {
    if !have_pymavlink() {
        return;
    }
    let _serial = common::serial();
    let fake = ["--compete-at", "2", "--silent-at", "9", "--seconds", "40"];
    let FakeRun {
        m, events, bytes, ..
    } = run_against_fake(Via::Mavlink, "mavlink-faults", "30", &fake, 14);
    let asked = attitude_requests(&events);
    assert!(
        asked.iter().filter(|us| **us == 50_000.0).count() >= 2,
        "asked again after the competing request: {asked:?}"
    );
    let links: Vec<protocol::VehicleLink> = recorded(&bytes, "auvms/mavlink-faults/vehicle/link");
    let last = links.last().expect("vehicle/link recorded");
    assert!(!last.link_up && last.stale_steps > 20, "{last:?}");
    assert!(
        last.held_steps > 0,
        "steps on held samples at 5 Hz: {last:?}"
    );
    // After the silence: no state, the arm stopped by its driver.
    let joints: Vec<protocol::ArmJoints> = recorded(&bytes, "auvms/mavlink-faults/arm/joints");
    assert!(
        joints.last().is_some_and(|j| j.arm_stopped),
        "the arm stopped"
    );
    let stalls = &m["stalls"];
    assert!(
        stalls.to_string().contains("vehicle"),
        "the silence is a stall: {m}"
    );
}
