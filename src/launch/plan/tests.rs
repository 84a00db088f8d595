//! Golden tests: every child's command line that `up` builds, pinned before the launcher was
//! split (the split changed none of them), then changed on purpose by the fixes of issue 20:
//! the recorder is given the user's flags (`--session-flags`), and the horizon reaches the
//! planner and the predictors only in the resolved scenario file (no `--horizon`, `--steps`).

#![allow(clippy::expect_used, clippy::unwrap_used)]

use super::*;

/// The pid the children are told is their parent's.
const PID: u32 = 4242;

fn base(clock: ClockKind) -> UpOptions {
    example(clock)
}

/// Each child as `name | kind | its whole command line`, in start order.
fn lines(opts: &UpOptions) -> Vec<String> {
    children(opts)
        .iter()
        .map(|c| {
            format!(
                "{} | {} | {}",
                c.name(),
                c.kind(),
                command_line(opts, &c.args(opts), PID).join(" ")
            )
        })
        .collect()
}

fn expect(got: Vec<String>, want: &[&str]) {
    let want: Vec<String> = want.iter().map(|s| s.to_string()).collect();
    assert_eq!(got, want, "\ngot:\n{}\n", got.join("\n"));
}

#[test]
fn lockstep_default_children() {
    let tail =
        "--config run/scenario.toml --robot spir --parent-pid 4242 --connect tcp/127.0.0.1:7447";
    expect(
        lines(&base(ClockKind::Lockstep)),
        &[
            &format!("predictor ar2 | predictor | predictor --model ar2 --id ar2 --clock lockstep {tail}"),
            &format!("planner | planner | planner --predictor ar2 --clock lockstep {tail}"),
            &format!("vehicle-sim | vehicle-sim | vehicle-sim --clock lockstep {tail}"),
        ],
    );
}

#[test]
fn realtime_secure_recorded_with_a_live_view_and_two_predictors() {
    let mut o = base(ClockKind::Realtime);
    o.horizon = 5;
    o.motion = Some(PathBuf::from("sea.csv"));
    o.predictors = vec![
        SessionPredictor::Local("ar2".parse().unwrap()),
        SessionPredictor::Local("last:backup".parse().unwrap()),
    ];
    o.child_connect = vec!["tls/127.0.0.1:7447".into()];
    o.secure = Some(PathBuf::from("certs"));
    o.record = Some(PathBuf::from("rec/run.mcap"));
    o.foxglove = Some("127.0.0.1:8765".parse().unwrap());
    let tail = "--config run/scenario.toml --motion sea.csv --robot spir --parent-pid 4242 \
                --connect tls/127.0.0.1:7447 --secure certs";
    expect(
        lines(&o),
        &[
            &format!("recorder | recorder | record --out rec/run.mcap --clock realtime --session-flags --seed 3 {tail}"),
            &format!("live view | view | view --foxglove 127.0.0.1:8765 {tail}"),
            &format!("predictor ar2 | predictor | predictor --model ar2 --id ar2 --clock realtime {tail}"),
            &format!("predictor backup | predictor | predictor --model last --id backup --clock realtime {tail}"),
            &format!("planner | planner | planner --predictor ar2 --clock realtime {tail}"),
            &format!("vehicle-sim | vehicle-sim | vehicle-sim --clock realtime {tail}"),
        ],
    );
}

#[test]
fn a_selected_remote_predictor_in_lockstep_and_in_realtime() {
    let mut o = base(ClockKind::Lockstep);
    o.predictors = vec![
        SessionPredictor::Remote("topside-x".into()),
        SessionPredictor::Local("rls16".parse().unwrap()),
    ];
    o.child_connect = vec!["tcp/127.0.0.1:17447".into(), "tcp/10.0.0.9:7447".into()];
    let tail = "--config run/scenario.toml --robot spir --parent-pid 4242 --connect \
                tcp/127.0.0.1:17447 --connect tcp/10.0.0.9:7447";
    expect(
        lines(&o),
        &[
            &format!("predictor rls16 | predictor | predictor --model rls16 --id rls16 --clock lockstep {tail}"),
            &format!("planner | planner | planner --predictor topside-x --clock lockstep {tail}"),
            &format!("vehicle-sim | vehicle-sim | vehicle-sim --clock lockstep {tail}"),
        ],
    );
    // Realtime: the planner starts at once on its fallback.
    o.clock = ClockKind::Realtime;
    o.record = Some(PathBuf::from("r.mcap"));
    expect(
        lines(&o),
        &[
            &format!("recorder | recorder | record --out r.mcap --clock realtime --session-flags --seed 3 {tail}"),
            &format!("predictor rls16 | predictor | predictor --model rls16 --id rls16 --clock realtime {tail}"),
            &format!("planner | planner | planner --predictor topside-x --clock realtime --startup-timeout 0 {tail}"),
            &format!("vehicle-sim | vehicle-sim | vehicle-sim --clock realtime {tail}"),
        ],
    );
}

#[test]
fn a_remote_predictor_that_is_not_selected_changes_no_command_line() {
    let mut o = base(ClockKind::Realtime);
    o.predictors
        .push(SessionPredictor::Remote("topside-x".into()));
    let tail =
        "--config run/scenario.toml --robot spir --parent-pid 4242 --connect tcp/127.0.0.1:7447";
    expect(
        lines(&o),
        &[
            &format!("predictor ar2 | predictor | predictor --model ar2 --id ar2 --clock realtime {tail}"),
            &format!("planner | planner | planner --predictor ar2 --clock realtime {tail}"),
            &format!("vehicle-sim | vehicle-sim | vehicle-sim --clock realtime {tail}"),
        ],
    );
}

#[test]
fn the_recording_keeps_the_flags_the_user_typed_not_the_resolved_file() {
    let mut o = base(ClockKind::Lockstep);
    o.record = Some(PathBuf::from("r.mcap"));
    o.scenario_flags = "--clock lockstep --seed 3 --config mine.toml".into();
    let rec = children(&o)[0];
    assert_eq!(rec.kind(), Component::Recorder);
    let args = rec.args(&o);
    let at = (args.iter().position(|a| a == "--session-flags"))
        .unwrap_or_else(|| panic!("the recorder is not given the session's flags: {args:?}"));
    assert_eq!(args[at + 1], "--clock lockstep --seed 3 --config mine.toml");
    // A restarted recorder (the next part of the recording) keeps them too.
    let part = recorder::part_path(Path::new("r.mcap"), 1);
    assert!(Child::Recorder(&part).args(&o).contains(&o.scenario_flags));
}

#[test]
fn the_topside_hint_names_the_port_listened_on_and_a_host_topside_reaches() {
    let mut o = base(ClockKind::Lockstep);
    o.predictors = vec![SessionPredictor::Remote("topside-x".into())];
    let hint = |o: &mut UpOptions, listen: &str| {
        o.listen = vec![listen.to_string()];
        o.child_connect = child_endpoints(&o.listen, &o.connect);
        remote_hint(o, "topside-x")
    };
    // Listening on every address: the topside host connects to this host's address there.
    let h = hint(&mut o, "tcp/0.0.0.0:17447");
    assert!(h.contains("--connect tcp/<onboard-host>:17447 "), "{h}");
    assert!(!h.contains("127.0.0.1") && !h.contains("--listen"), "{h}");
    // On one address: that one.
    let h = hint(&mut o, "tcp/10.0.0.2:17447");
    assert!(h.contains("--connect tcp/10.0.0.2:17447 "), "{h}");
    assert!(!h.contains("--listen"), "{h}");
    // On loopback only (the default): the topside host cannot join until up listens beyond
    // it, on the same port.
    let h = hint(&mut o, "tcp/127.0.0.1:7447");
    assert!(h.contains("--connect tcp/<onboard-host>:7447 "), "{h}");
    assert!(h.contains("--listen tcp/0.0.0.0:7447 here"), "{h}");
    // Secure: TLS on the port listened on.
    o.secure = Some(PathBuf::from("certs"));
    let h = hint(&mut o, "tls/0.0.0.0:17448");
    assert!(h.contains("--connect tls/<onboard-host>:17448 "), "{h}");
    assert!(
        h.contains("predictor-topside-x.pem") && !h.contains("--listen"),
        "{h}"
    );
    // Joining a system: the topside host joins the same one.
    o.secure = None;
    o.listen.clear();
    o.connect = vec!["tcp/10.0.0.5:7447".into()];
    o.child_connect = child_endpoints(&o.listen, &o.connect);
    let h = remote_hint(&o, "topside-x");
    assert!(h.contains("--connect tcp/10.0.0.5:7447 "), "{h}");
    assert!(!h.contains("--listen"), "{h}");
}

#[test]
fn the_horizon_reaches_the_children_only_in_the_resolved_scenario_file() {
    let mut o = base(ClockKind::Lockstep);
    o.record = Some(PathBuf::from("r.mcap"));
    for c in children(&o) {
        let args = c.args(&o);
        for flag in ["--horizon", "--steps"] {
            assert!(!args.iter().any(|a| a == flag), "{}: {args:?}", c.name());
        }
        let line = command_line(&o, &args, PID);
        assert!(line
            .windows(2)
            .any(|w| w == ["--config", "run/scenario.toml"]));
    }
}

#[test]
fn a_mavlink_vehicle_starts_the_simulated_arm_then_the_vehicle_source() {
    let mut opts = base(ClockKind::Realtime);
    opts.vehicle = VehicleChoice::Mavlink("udpin:0.0.0.0:14770".into());
    let got = lines(&opts);
    let names: Vec<&str> = got.iter().map(|l| l.split(" | ").next().unwrap()).collect();
    assert_eq!(
        names,
        ["predictor ar2", "planner", "arm-sim", "vehicle-mavlink"]
    );
    assert!(
        got[3].contains("vehicle-mavlink --address udpin:0.0.0.0:14770 --config"),
        "{}",
        got[3]
    );
    assert!(!got.iter().any(|l| l.contains("vehicle-sim")));
}

#[test]
fn a_reach_arm_with_the_simulated_vehicle_makes_the_simulator_take_its_joints() {
    let mut opts = base(ClockKind::Realtime);
    opts.arm = ArmChoice::Reach("udp:192.168.2.4:6789".into());
    let got = lines(&opts);
    let names: Vec<&str> = got.iter().map(|l| l.split(" | ").next().unwrap()).collect();
    assert_eq!(
        names,
        ["predictor ar2", "planner", "arm-reach", "vehicle-sim"]
    );
    assert!(
        got[2].contains("arm-reach --address udp:192.168.2.4:6789 --config"),
        "{}",
        got[2]
    );
    assert!(
        got[3].contains("vehicle-sim --clock realtime --external-arm"),
        "{}",
        got[3]
    );
}

#[test]
fn the_ros2_bridge_starts_before_the_predictors_and_only_when_asked() {
    let mut opts = base(ClockKind::Realtime);
    assert!(!lines(&opts).iter().any(|l| l.starts_with("ros2")));
    opts.ros2 = true;
    let got = lines(&opts);
    let names: Vec<&str> = got.iter().map(|l| l.split(" | ").next().unwrap()).collect();
    assert_eq!(names, ["ros2", "predictor ar2", "planner", "vehicle-sim"]);
    assert!(got[0].contains("| ros2 --config"), "{}", got[0]);
}

#[test]
fn a_ros_arm_is_the_bridge_and_the_simulator_takes_its_joints() {
    let mut opts = base(ClockKind::Realtime);
    opts.arm = ArmChoice::Ros2;
    let got = lines(&opts);
    let names: Vec<&str> = got.iter().map(|l| l.split(" | ").next().unwrap()).collect();
    assert_eq!(names, ["ros2", "predictor ar2", "planner", "vehicle-sim"]);
    assert!(got[0].contains("| ros2 --arm --config"), "{}", got[0]);
    assert!(got[3].contains("--external-arm"), "{}", got[3]);
}

#[test]
fn a_blueos_vehicle_is_the_mavlink_source_on_blueos_router() {
    let mut opts = base(ClockKind::Realtime);
    opts.vehicle = "blueos".parse().unwrap();
    let got = lines(&opts);
    assert!(
        got.iter()
            .any(|l| l.contains("vehicle-mavlink --address blueos:tcp/127.0.0.1:7447 --config")),
        "{got:?}"
    );
}

#[test]
fn composed_the_loop_is_one_child_with_its_components_and_rt_goes_to_the_control_processes() {
    let mut o = base(ClockKind::Realtime);
    o.compose = true;
    o.rt = node_kit::rt::RtArgs {
        rt: true,
        rt_priority: 30,
        rt_cpus: None,
    };
    o.predictors = vec![
        SessionPredictor::Local("ar2".parse().unwrap()),
        SessionPredictor::Remote("topside".into()),
    ];
    o.record = Some(PathBuf::from("run.mcap"));
    let tail =
        "--config run/scenario.toml --robot spir --parent-pid 4242 --connect tcp/127.0.0.1:7447";
    expect(
        lines(&o),
        &[
            &format!("recorder | recorder | record --out run.mcap --clock realtime --session-flags --seed 3 {tail}"),
            &format!(
                "onboard process | onboard | onboard --component predictor --model ar2 --id ar2 \
                 --clock realtime --component planner --predictor ar2 --clock realtime \
                 --component vehicle-sim --clock realtime --rt --rt-priority 30 {tail}"
            ),
        ],
    );
    check_compose(&o).unwrap();
    // Separate, --rt reaches each control process, and not the recorder.
    o.compose = false;
    let got = lines(&o);
    assert!(
        got[0].contains("record ") && !got[0].contains("--rt"),
        "{}",
        got[0]
    );
    for l in &got[1..] {
        assert!(l.contains("--rt --rt-priority 30"), "{l}");
    }
    // A component argument with a space cannot be composed.
    let mut m = base(ClockKind::Realtime);
    m.compose = true;
    m.vehicle = "mavlink:udpin:0.0.0.0:14770".parse().unwrap();
    check_compose(&m).unwrap();
    m.vehicle = VehicleChoice::Mavlink("udpin:0.0.0.0:14770 x".into());
    let e = check_compose(&m).unwrap_err();
    assert!(
        e.contains("vehicle-mavlink's argument") && e.contains("holds a space"),
        "{e}"
    );
}
