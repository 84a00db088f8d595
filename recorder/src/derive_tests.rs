#![allow(clippy::unwrap_used)]
use super::*;
use crate::frames::tests::{reference_system, state};
use crate::frames::FRAMES_PER_STATE;
use protocol::{encode, Header, SCHEMA_VERSION};

fn header(k: u64, stamp_ns: u64) -> Header {
    Header {
        schema: SCHEMA_VERSION,
        k,
        stamp_ns,
        source: "t".into(),
        incarnation: 1,
        seq: k,
    }
}

fn state_at(k: u64, eta: [f64; 6]) -> VehicleState {
    let mut s = state(
        eta,
        [0.1, -1.2, 1.6, -0.4, std::f64::consts::FRAC_PI_2, 0.0],
    );
    s.header = header(k, 1_000_000_000 + k * 50_000_000);
    s
}

fn forecast(k: u64, start_step: u64, rows: Vec<[f64; 6]>) -> Forecast {
    Forecast {
        header: header(k, 1_000_000_000 + k * 50_000_000 + 1),
        model: "ar2".into(),
        start_step,
        dt_secs: 0.05,
        steps: rows,
        recursion: None,
    }
}

fn on(d: &mut Deriver, key: &str, payload: &[u8]) -> Vec<Derived> {
    let mut out = Vec::new();
    d.derive(key, payload, &mut out);
    out
}

fn json(d: &Derived) -> serde_json::Value {
    serde_json::from_slice(&d.json).unwrap()
}

fn position(p: &serde_json::Value) -> nalgebra::Vector3<f64> {
    let c = |n: &str| p["position"][n].as_f64().unwrap();
    nalgebra::Vector3::new(c("x"), c("y"), c("z"))
}

#[test]
fn a_state_derives_its_frames_and_the_scene_once_then_again_after_the_resend_period() {
    let mut d = Deriver::new(reference_system());
    let key = "auvms/r/vehicle/state";
    let first = on(&mut d, key, &encode(&state_at(0, [0.0; 6])));
    let frames: Vec<_> = first
        .iter()
        .filter(|m| m.schema == foxglove::FRAME_TRANSFORM)
        .collect();
    assert_eq!(frames.len(), FRAMES_PER_STATE);
    assert!(frames
        .iter()
        .all(|m| m.topic == "auvms/r/frames" && m.stamp_ns == 1_000_000_000));
    let scenes: Vec<_> = first
        .iter()
        .filter(|m| m.schema == foxglove::SCENE_UPDATE)
        .collect();
    assert_eq!(scenes.len(), 1);
    assert_eq!(scenes[0].topic, "auvms/r/scene");
    assert_eq!(json(scenes[0])["entities"].as_array().unwrap().len(), 9);
    assert_eq!(first.len(), FRAMES_PER_STATE + 1);
    // The next states: frames only, until the resend period has passed on the states' clock.
    for k in 1..200 {
        let out = on(&mut d, key, &encode(&state_at(k, [0.0; 6])));
        assert_eq!(out.len(), FRAMES_PER_STATE, "step {k}");
    }
    let out = on(&mut d, key, &encode(&state_at(200, [0.0; 6])));
    assert_eq!(out.len(), FRAMES_PER_STATE + 1, "10 s later");
    // Garbage, another key, a key outside the protocol: nothing, no panic.
    assert!(on(&mut d, key, b"{nope").is_empty());
    assert!(on(&mut d, "auvms/r/arm/command", b"{}").is_empty());
    assert!(on(&mut d, "elsewhere", b"{}").is_empty());
}

#[test]
fn the_target_is_a_pose_in_the_inertial_frame() {
    let mut d = Deriver::new(reference_system());
    let body = kinematics::transform_from_eta(&[1.0, -2.0, 3.0, 0.2, -0.1, 0.9].into());
    let (position_m, rotation) = body.to_arrays();
    let t = Target {
        header: header(0, 77),
        position_m,
        rotation,
    };
    let out = on(&mut d, "auvms/r/target", &encode(&t));
    assert_eq!(out.len(), 1);
    assert_eq!(
        (out[0].topic.as_str(), out[0].schema),
        ("auvms/r/target-pose", foxglove::POSE_IN_FRAME)
    );
    let v = json(&out[0]);
    assert_eq!(v["frame_id"], "world");
    assert!((position(&v["pose"]) - body.translation).norm() < 1e-12);
    let o = &v["pose"]["orientation"];
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        o["w"].as_f64().unwrap(),
        o["x"].as_f64().unwrap(),
        o["y"].as_f64().unwrap(),
        o["z"].as_f64().unwrap(),
    ));
    assert!(
        (q.to_rotation_matrix().into_inner() - body.rotation)
            .abs()
            .max()
            < 1e-12
    );
}

#[test]
fn a_forecast_path_integrates_the_forecast_from_the_newest_state() {
    let mut d = Deriver::new(reference_system());
    let eta = [1.0, 2.0, -3.0, 0.1, -0.2, 0.5];
    let rows = vec![
        [0.5, 0.1, -0.2, 0.05, 0.0, 0.3],
        [0.4, 0.0, 0.3, 0.0, 0.1, -0.2],
        [0.1, -0.3, 0.2, 0.2, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    ];
    // The forecast of step 4 arrives before the state of step 4: it waits for it.
    on(&mut d, "auvms/r/vehicle/state", &encode(&state_at(3, eta)));
    let early = on(
        &mut d,
        "auvms/r/forecast/ar2",
        &encode(&forecast(4, 4, rows.clone())),
    );
    assert!(early.is_empty());
    let s4 = state_at(4, eta);
    let out = on(&mut d, "auvms/r/vehicle/state", &encode(&s4));
    let paths: Vec<_> = out
        .iter()
        .filter(|m| m.schema == foxglove::POSES_IN_FRAME)
        .collect();
    assert_eq!(paths.len(), 1);
    assert_eq!(paths[0].topic, "auvms/r/forecast-path/ar2");
    let v = json(paths[0]);
    assert_eq!(v["frame_id"], "world");
    let poses = v["poses"].as_array().unwrap();
    assert_eq!(poses.len(), rows.len() + 1);
    // Independently: T_{j+1} = T_j Exp(dT nu_j) from the state's pose.
    let mut t = kinematics::transform_from_eta(&eta.into());
    assert!((position(&poses[0]) - t.translation).norm() < 1e-12);
    for (j, nu) in rows.iter().enumerate() {
        t = kinematics::integrate_body_velocity(&t, &(*nu).into(), 0.05);
        assert!(
            (position(&poses[j + 1]) - t.translation).norm() < 1e-12,
            "pose {}",
            j + 1
        );
    }
    // A forecast of an earlier step, against the newest state (step 4): the steps before it
    // are skipped.
    let out = on(
        &mut d,
        "auvms/r/forecast/ar2",
        &encode(&forecast(2, 2, rows.clone())),
    );
    assert_eq!(
        json(&out[0])["poses"].as_array().unwrap().len(),
        rows.len() - 2 + 1
    );
    // Entirely before the state, or with a bad step: no path, counted.
    on(
        &mut d,
        "auvms/r/forecast/ar2",
        &encode(&forecast(0, 0, rows[..2].to_vec())),
    );
    let mut bad = forecast(4, 4, rows.clone());
    bad.dt_secs = 0.0;
    on(&mut d, "auvms/r/forecast/ar2", &encode(&bad));
    let mut wild = forecast(4, 4, rows);
    wild.dt_secs = MAX_PATH_DT_SECS;
    wild.steps[0][0] = 1e308; // 1e309 m after one step: not a finite number
    on(&mut d, "auvms/r/forecast/ar2", &encode(&wild));
    assert_eq!(d.stats().forecasts_unusable, 3);
}

#[test]
fn streams_and_robots_are_bounded_and_a_waiting_forecast_is_superseded() {
    let mut d = Deriver::new(reference_system());
    let row = vec![[0.1; 6]; 3];
    on(
        &mut d,
        "auvms/r/vehicle/state",
        &encode(&state_at(5, [0.0; 6])),
    );
    let mut topics = std::collections::BTreeSet::new();
    for i in 0..MAX_FORECAST_STREAMS + 4 {
        for m in on(
            &mut d,
            &format!("auvms/r/forecast/p{i}"),
            &encode(&forecast(5, 5, row.clone())),
        ) {
            topics.insert(m.topic);
        }
    }
    assert_eq!(topics.len(), MAX_FORECAST_STREAMS);
    assert_eq!(d.stats().streams_over_bound, 4);
    // Forecasts ahead of the state wait for it (messages of different publishers may
    // arrive out of order), at most MAX_WAITING_PER_STREAM of them: the oldest beyond it
    // is dropped and counted.
    for k in 6..6 + MAX_WAITING_PER_STREAM as u64 + 2 {
        on(
            &mut d,
            "auvms/r/forecast/p0",
            &encode(&forecast(k, k, row.clone())),
        );
    }
    assert_eq!(d.stats().forecasts_superseded, 2);
    // The state of step 9 makes the paths of the waiting forecasts of steps 8 and 9, that of
    // step 12 those of 10 to 12, that of step 15 those of 13 to 15 (each forecast has rows
    // at or after its state's step).
    let paths = |out: Vec<Derived>| {
        out.iter()
            .filter(|m| m.schema == foxglove::POSES_IN_FRAME)
            .count()
    };
    let out = on(
        &mut d,
        "auvms/r/vehicle/state",
        &encode(&state_at(9, [0.0; 6])),
    );
    assert_eq!(paths(out), 2);
    for k in [12, 15] {
        let out = on(
            &mut d,
            "auvms/r/vehicle/state",
            &encode(&state_at(k, [0.0; 6])),
        );
        assert_eq!(paths(out), 3, "state {k}");
    }
    assert_eq!(d.stats().forecasts_superseded, 2);
    assert_eq!(
        d.stats().forecasts_unusable,
        0,
        "every waiting forecast made a path"
    );
    for r in 0..MAX_ROBOTS + 2 {
        on(
            &mut d,
            &format!("auvms/robot{r}/vehicle/state"),
            &encode(&state_at(1, [0.0; 6])),
        );
    }
    // "r" and the first MAX_ROBOTS - 1 others.
    assert_eq!(d.stats().robots_over_bound, 3);
}

#[test]
fn a_log_line_is_a_foxglove_log() {
    let mut d = Deriver::new(reference_system());
    let line = LogLine {
        header: header(0, 2_000_000_003),
        level: "WARN".into(),
        target: "planner::node".into(),
        message: "late forecast k=3".into(),
        file: Some("planner/src/node.rs".into()),
        line: Some(42),
        dropped: 0,
    };
    let out = on(&mut d, "auvms/r/log/planner/planner", &encode(&line));
    assert_eq!(out.len(), 1);
    assert_eq!(
        (out[0].topic.as_str(), out[0].schema),
        ("auvms/r/logs", foxglove::LOG)
    );
    let v = json(&out[0]);
    assert_eq!(v["level"], 3);
    assert_eq!(v["name"], "planner/planner");
    assert_eq!(v["message"], "planner::node: late forecast k=3");
    assert_eq!(v["file"], "planner/src/node.rs");
    assert_eq!(v["line"], 42);
    assert_eq!(v["timestamp"]["sec"], 2);
    assert_eq!(v["timestamp"]["nsec"], 3);
    assert!(on(&mut d, "auvms/r/log/planner/planner", b"{\"level\":1}").is_empty());
}
