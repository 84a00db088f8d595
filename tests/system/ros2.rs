//! ROS 2 over rmw_zenoh, against a checker written from rmw_zenoh's documented rules on code
//! that is not auvms's own (`tests/fakes/ros2_checker.py`: eclipse-zenoh, rosbags for CDR
//! and the type hashes, xxhash for the GIDs), through a real zenohd standing for the ROS
//! host's `rmw_zenohd`: `up --ros2` is a ROS node whose tokens parse by rmw_zenoh's rules,
//! whose every sample carries a valid attachment and decodes, and whose messages are the run's
//! own, step by step, in ROS's frame conventions (under `--secure`: the bridge on the run's
//! TLS tether with its own certificate); and with `--arm ros2` it drives a forward command
//! controller the checker plays.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::collections::HashMap;
use std::time::Duration;

use crate::common::{self, fake::FakePeer, recorded, up::Up};

/// The ROS host's router in a run.
#[derive(Clone, Copy)]
enum RosHost {
    /// zenohd, on auvms's own Zenoh; the checker its client.
    Zenohd,
    /// The checker itself, on the Zenoh that ROS 2 Jazzy and Kilted ship
    /// ([`common::ROS_HOST_ZENOH`]), as rmw_zenohd would be.
    RosZenoh,
}

/// A ROS host: its router and the checker on it (`None`: a prerequisite is missing, said).
struct Host {
    _zenohd: Option<common::Proc>,
    router: String,
    checker: FakePeer,
}

fn ros_host(host: RosHost, checker_args: &[&str]) -> Option<Host> {
    let python = "pip install eclipse-zenoh==1.10.2 rosbags xxhash";
    if !common::python_has("zenoh, rosbags, xxhash", python) {
        return None;
    }
    let (zenohd, router, args, path) = match host {
        RosHost::Zenohd => {
            if !common::has_zenohd("the ROS host's router") {
                return None;
            }
            let (z, router) = common::plain_router();
            (
                Some(z),
                router.clone(),
                vec!["--router".into(), router],
                None,
            )
        }
        RosHost::RosZenoh => {
            let path = common::ros_host_zenoh()?;
            let router = format!("tcp/127.0.0.1:{}", common::free_port());
            (
                None,
                router.clone(),
                vec!["--listen".into(), router],
                Some(path),
            )
        }
    };
    let mut all: Vec<&str> = args.iter().map(String::as_str).collect();
    all.extend_from_slice(checker_args);
    let checker = FakePeer::start_with_path("ros2_checker.py", &all, path.as_deref());
    let ready = checker.wait_event("ready", Duration::from_secs(30));
    if let RosHost::RosZenoh = host {
        assert_eq!(ready["zenoh"], common::ROS_HOST_ZENOH, "{ready}");
    }
    Some(Host {
        _zenohd: zenohd,
        router,
        checker,
    })
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// NED -> ENU.
fn enu(p: &[f64; 3]) -> [f64; 3] {
    [p[1], p[0], -p[2]]
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn up_ros2_is_a_ros_node_whose_messages_are_the_runs_own() {
    is_a_ros_node_whose_messages_are_the_runs_own(RosHost::Zenohd);
}

#[test]
fn up_ros2_is_the_same_ros_node_on_a_router_of_the_zenoh_ros_ships() {
    is_a_ros_node_whose_messages_are_the_runs_own(RosHost::RosZenoh);
}

fn is_a_ros_node_whose_messages_are_the_runs_own(host: RosHost) {
    let _serial = common::serial();
    let Some(Host {
        _zenohd,
        router,
        checker,
    }) = ros_host(host, &["--seconds", "60"])
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ros.toml");
    std::fs::write(&config, format!("[ros2]\nrouter = \"{router}\"\n")).unwrap();
    let rec = dir.path().join("run.mcap");
    let robot = "ros2-fig";
    // Under --secure: the bridge holds its own certificate on the run's TLS tether, and its
    // ROS session is a plain client of the ROS host's router.
    let certs = dir.path().join("certs");
    common::auvms_ok(&["certs", "--out", certs.to_str().unwrap()]);
    let tls = format!("tls/127.0.0.1:{}", common::free_port());
    let m = Up::listening(robot, &tls)
        .duration(6)
        .record(&rec)
        .json(&dir.path().join("up.json"))
        .args(&["--secure", certs.to_str().unwrap()])
        .args(&["--config", config.to_str().unwrap(), "--ros2"])
        .run_within(Duration::from_secs(60), "up --secure --ros2");
    assert_eq!(m["missed_ticks"], 0, "{m}");
    std::thread::sleep(Duration::from_millis(500));
    let events = checker.stop();
    let errors: Vec<_> = events.iter().filter(|e| e["event"] == "error").collect();
    assert!(errors.is_empty(), "the checker found: {errors:?}");

    // The graph: one node, three publishers on it, as rmw_zenoh's rules read them.
    let tokens: Vec<_> = events.iter().filter(|e| e["event"] == "token").collect();
    let node = tokens
        .iter()
        .find(|t| t["kind"] == "NN")
        .unwrap_or_else(|| panic!("a node token: {tokens:?}"));
    assert_eq!(
        (&node["node"], &node["namespace"], &node["enclave"]),
        (&"auvms".into(), &"/".into(), &"/".into())
    );
    // (topic, type, depth, reliability, durability: 2 volatile, 1 transient local)
    for (topic, ty, depth, reliability, durability) in [
        ("/tf", "tf2_msgs/msg/TFMessage", 100, 1, 2),
        ("/auvms/odometry", "nav_msgs/msg/Odometry", 10, 1, 2),
        ("/joint_states", "sensor_msgs/msg/JointState", 10, 1, 2),
    ] {
        let p = tokens
            .iter()
            .find(|t| t["kind"] == "MP" && t["topic"] == topic)
            .unwrap_or_else(|| panic!("a publisher of {topic}: {tokens:?}"));
        assert_eq!(p["type"], ty);
        assert_eq!(p["qos"]["depth"], depth, "{p}");
        assert_eq!(p["qos"]["reliability"], reliability, "{p}");
        assert_eq!(p["qos"]["durability"], durability, "{p}");
        assert_eq!(
            (&p["zid"], &p["nid"]),
            (&node["zid"], &node["nid"]),
            "on the node"
        );
    }

    // Every message is the run's own: the recorded state of its stamp, in ROS's conventions.
    let bytes = std::fs::read(&rec).unwrap();
    let states: Vec<protocol::VehicleState> =
        recorded(&bytes, &format!("auvms/{robot}/vehicle/state"));
    let truths: Vec<protocol::SimTruth> = recorded(&bytes, &format!("auvms/{robot}/sim/truth"));
    let by_stamp: HashMap<u64, &protocol::VehicleState> =
        states.iter().map(|s| (s.header.stamp_ns, s)).collect();
    let truth_of: HashMap<u64, &protocol::SimTruth> =
        truths.iter().map(|t| (t.header.k, t)).collect();
    let msgs: Vec<_> = events.iter().filter(|e| e["event"] == "msg").collect();
    let mut checked: HashMap<&str, usize> = HashMap::new();
    for e in &msgs {
        let topic = e["topic"].as_str().unwrap();
        let stamp = e["stamp_ns"].as_u64().unwrap();
        let s = by_stamp
            .get(&stamp)
            .unwrap_or_else(|| panic!("{topic} at {stamp}: no recorded state of that stamp"));
        match topic {
            "/joint_states" => {
                let names: Vec<String> = (1..=6).map(|i| format!("joint{i}")).collect();
                assert_eq!(e["name"], serde_json::json!(names));
                assert_eq!(f64s(&e["position"]), s.q_rad.to_vec(), "bit for bit");
            }
            "/auvms/odometry" => {
                assert_eq!(
                    (&e["frame"], &e["child"]),
                    (&"map".into(), &"base_link".into())
                );
                assert!(close(
                    &f64s(&e["position"]),
                    &enu(&s.vehicle_position_m),
                    1e-12
                ));
            }
            "/tf" => {
                // The end effector composed through map -> base_link -> arm_base -> links,
                // by the checker, is the recorded end effector seen in ENU.
                let t = truth_of.get(&s.header.k).expect("the truth of the step");
                let ee = f64s(&e["ee_in_map"]);
                assert!(
                    close(&ee, &enu(&t.ee_position_m), 1e-9),
                    "step {}: {ee:?} vs {:?}",
                    s.header.k,
                    enu(&t.ee_position_m)
                );
            }
            other => panic!("a message on {other}"),
        }
        *checked.entry(topic).or_default() += 1;
    }
    // No latched topic: the fixed transforms are on /tf (no transient-local publisher).
    assert!(
        !tokens.iter().any(|t| t["topic"] == "/tf_static"),
        "{tokens:?}"
    );
    for topic in ["/tf", "/auvms/odometry", "/joint_states"] {
        let n = checked.get(topic).copied().unwrap_or(0);
        assert!(n >= 100, "{n} messages on {topic} in 6 s at 20 Hz");
    }
}

/// The scenario's initial joints (configs/reference.toml `arm.q0_rad`).
const Q0: &str = "0.0,-1.2,1.6,-0.4,1.5708,0.0";

#[test]
fn up_arm_ros2_drives_a_forward_command_controller_and_stops_it_with_the_planner() {
    drives_a_forward_command_controller_and_stops_it_with_the_planner(RosHost::Zenohd);
}

#[test]
fn up_arm_ros2_drives_the_same_controller_on_a_router_of_the_zenoh_ros_ships() {
    drives_a_forward_command_controller_and_stops_it_with_the_planner(RosHost::RosZenoh);
}

fn drives_a_forward_command_controller_and_stops_it_with_the_planner(host: RosHost) {
    let _serial = common::serial();
    let args = ["--seconds", "60", "--play-arm", "--q0", Q0];
    let Some(Host {
        _zenohd,
        router,
        checker: arm,
    }) = ros_host(host, &args)
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ros.toml");
    std::fs::write(&config, format!("[ros2]\nrouter = \"{router}\"\n")).unwrap();
    let rec = dir.path().join("run.mcap");
    let robot = "ros2-arm";
    let up = Up::new(robot)
        .duration(9)
        .record(&rec)
        .json(&dir.path().join("up.json"))
        .args(&["--config", config.to_str().unwrap(), "--arm", "ros2"]);
    let child = up.spawn();
    let pid = child.0.id();
    let planner = common::procs::wait_child(pid, "planner", Duration::from_secs(20));
    std::thread::sleep(Duration::from_secs(4));
    // SAFETY: kill(2) on a process of this test's own tree.
    unsafe {
        libc::kill(planner as i32, libc::SIGKILL);
    }
    let stopped = arm.wait_event("stopped", Duration::from_secs(5));
    let gap = stopped["after_last_motion"].as_f64().unwrap();
    assert!(
        gap <= 0.1 + 0.03,
        "zeros {gap} s after the last command (2 periods: 0.1 s)"
    );
    let out = child.finish(Duration::from_secs(60));
    assert!(out.status.success(), "{}", common::stderr(&out));
    let m = common::up::read_json(&dir.path().join("up.json"));
    std::thread::sleep(Duration::from_millis(300));
    let events = arm.stop();
    let errors: Vec<_> = events.iter().filter(|e| e["event"] == "error").collect();
    assert!(errors.is_empty(), "the checker found: {errors:?}");

    // One command per period, in order, six values each; the planner's commands are the
    // recorded ones, in joint order.
    let commands: Vec<_> = events.iter().filter(|e| e["event"] == "command").collect();
    assert!(commands.len() >= 150, "{} commands in 9 s", commands.len());
    for w in commands.windows(2) {
        assert_eq!(
            w[1]["seq"].as_i64().unwrap(),
            w[0]["seq"].as_i64().unwrap() + 1,
            "every command arrives, in order"
        );
    }
    let bytes = std::fs::read(&rec).unwrap();
    let planned: Vec<protocol::ArmCommand> =
        recorded(&bytes, &format!("auvms/{robot}/arm/command"));
    let sent: Vec<Vec<f64>> = commands.iter().map(|c| f64s(&c["data"])).collect();
    let relayed = planned
        .iter()
        .filter(|c| sent.contains(&c.qdot_rad_s.to_vec()))
        .count();
    assert!(
        relayed * 10 >= planned.len() * 9,
        "{relayed} of {} planned commands reached the controller as sent",
        planned.len()
    );
    // The arm's joints came back from ROS and closed the loop: until the planner was killed,
    // the end effector was held as the simulated arm holds it on the same sea (5 % or 0.2 mm).
    let joints: Vec<protocol::ArmJoints> = recorded(&bytes, &format!("auvms/{robot}/arm/joints"));
    assert!(joints.len() > 200, "{} joint states from ROS", joints.len());
    assert!(m["restarts"].get("ros2").is_none(), "{m}");
    let truths: Vec<protocol::SimTruth> = recorded(&bytes, &format!("auvms/{robot}/sim/truth"));
    const FROM: u64 = 20;
    let stop = truths
        .iter()
        .filter(|t| t.header.k > FROM && t.arm_stopped)
        .map(|t| t.header.k)
        .min()
        .expect("the arm stopped when the planner was killed");
    assert!(stop > FROM + 40, "the planner was killed at step {stop}");
    let sim_rec = dir.path().join("sim.mcap");
    Up::new("ros2-arm-sim")
        .duration(9)
        .record(&sim_rec)
        .json(&dir.path().join("sim.json"))
        .run_within(Duration::from_secs(60), "up --arm sim");
    let sim_bytes = std::fs::read(&sim_rec).unwrap();
    let sim: Vec<protocol::SimTruth> = recorded(&sim_bytes, "auvms/ros2-arm-sim/sim/truth");
    let mean = |v: &[protocol::SimTruth]| {
        let e: Vec<f64> = v
            .iter()
            .filter(|t| (FROM..stop).contains(&t.header.k))
            .map(|t| t.pos_error_mm)
            .collect();
        assert_eq!(e.len() as u64, stop - FROM, "every step of the window");
        e.iter().sum::<f64>() / e.len() as f64
    };
    let (ros, simulated) = (mean(&truths), mean(&sim));
    println!("steps {FROM}..{stop}: {ros} mm with the ROS arm, {simulated} mm simulated");
    assert!(
        (ros - simulated).abs() <= (0.05 * simulated).max(0.2),
        "steps {FROM}..{stop}: {ros} mm with the ROS arm, {simulated} mm with the simulated arm"
    );
}
