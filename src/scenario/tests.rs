//! The scenario: the reference file, overrides, checks.

use super::*;

#[test]
// q0 = 1.5708 rad is the scenario's literal value, not an approximation of pi/2.
#[allow(clippy::approx_constant)]
fn the_reference_file_is_the_reference_scenario() {
    // REFERENCE_SCENARIO.md, value by value.
    let s = Scenario::reference();
    assert_eq!(s.timing.dt_secs, 0.05);
    assert_eq!(s.timing.duration_secs, 60.0);
    assert_eq!(s.timing.metrics_from_secs, 1.0);
    assert_eq!(s.arm.dh[1], [-0.425, 0.0, 0.0, 0.0]);
    assert_eq!(s.arm.qdot_max_rad_s, [1.2; 6]);
    assert_eq!(s.arm.q0_rad, [0.0, -1.2, 1.6, -0.4, 1.5708, 0.0]);
    assert_eq!(s.mount.r_bo_m, [0.4, 0.0, 0.2]);
    assert_eq!(
        [
            s.mpc.w_position_per_mm2,
            s.mpc.w_attitude_per_deg2,
            s.mpc.w_acceleration_per_rad2_s4
        ],
        [1.0, 200.0, 1.0]
    );
    assert_eq!(s.predictor.window, 12);
    assert_eq!(s.disturbance.yaw_scale, 0.2);
    assert_eq!(s.disturbance.amplitude_scale, 1.0);
    assert_eq!(s.disturbance.station_keeping_tau_secs, 0.0);
    assert_eq!(s.noise.joint_rate_rad_s, 0.0);
    assert_eq!(s.steps(), 1200);
}

#[test]
fn a_file_overrides_only_the_fields_it_names() {
    let s = Scenario::from_toml_str("[mpc]\nhorizon = 5\n", "mine.toml").expect("valid");
    assert_eq!(s.mpc.horizon, 5);
    assert_eq!(s.mpc.w_attitude_per_deg2, 200.0);
    let e = Scenario::from_toml_str("[mpc]\nhorizonn = 5\n", "mine.toml").unwrap_err();
    assert!(
        e.to_string().contains("mine.toml") && e.to_string().contains("horizonn"),
        "{e}"
    );
    let e = Scenario::from_toml_str("[timing]\ndt_secs = 0.0\n", "mine.toml").unwrap_err();
    assert!(e.to_string().contains("timing.dt_secs"), "{e}");
}

#[test]
fn the_initial_section_sets_the_start_and_a_bad_value_names_its_field() {
    let s = Scenario::reference();
    assert_eq!(s.initial, InitialSection::default());
    assert_eq!(s.initial_q_rad(), s.arm.q0_rad);
    assert_eq!(s.initial_eta(), s.vehicle.eta0);
    let cfg = s.sim_config().expect("valid");
    assert_eq!((cfg.q_initial_rad, cfg.eta_initial), (cfg.q0_rad, cfg.eta0));

    let text = "[initial]\nq_rad = [0.5, -1.0, 1.0, 0.0, 1.0, 3.0]\neta = [0.1, 0.0, 0.0, 0.0, 0.05, 0.0]\n";
    let s = Scenario::from_toml_str(text, "start.toml").expect("valid");
    assert_eq!(s.initial_q_rad(), [0.5, -1.0, 1.0, 0.0, 1.0, 3.0]);
    assert_eq!(s.initial_eta(), [0.1, 0.0, 0.0, 0.0, 0.05, 0.0]);
    assert_eq!(
        s.arm.q0_rad,
        Scenario::reference().arm.q0_rad,
        "the nominal stays"
    );
    let cfg = s.sim_config().expect("valid");
    assert_eq!(cfg.q_initial_rad, [0.5, -1.0, 1.0, 0.0, 1.0, 3.0]);
    assert_eq!(cfg.q0_rad, Scenario::reference().arm.q0_rad);
    // Only one of the two: the other is the nominal.
    let s = Scenario::from_toml_str(
        "[initial]\neta = [0.0, 0.1, 0.0, 0.0, 0.0, 0.0]\n",
        "e.toml",
    )
    .expect("valid");
    assert_eq!(s.initial_q_rad(), s.arm.q0_rad);
    // It survives the resolved file every child of `up` reads.
    let again = Scenario::from_toml_str(&toml::to_string(&s).expect("serialises"), "r.toml")
        .expect("valid");
    assert_eq!(again, s);

    for (text, field, what) in [
        (
            "[initial]\nq_rad = [0.0, 0.0, 3.2, 0.0, 0.0, 0.0]\n",
            "initial.q_rad",
            "joint 3",
        ),
        (
            "[initial]\nq_rad = [0.0, 0.0, 0.0, 0.0, 0.0, nan]\n",
            "initial.q_rad",
            "joint 6",
        ),
        (
            "[initial]\neta = [0.0, inf, 0.0, 0.0, 0.0, 0.0]\n",
            "initial.eta",
            "value 2",
        ),
    ] {
        let e = Scenario::from_toml_str(text, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.toml") && e.contains(field) && e.contains(what),
            "{text}: {e}"
        );
    }
    let e = Scenario::from_toml_str("[initial]\nq = [0.0]\n", "bad.toml").unwrap_err();
    assert!(e.to_string().contains('q'), "{e}");
    let e = Scenario::from_toml_str("[initial]\nq_rad = [0.0, 1.0]\n", "bad.toml").unwrap_err();
    assert!(e.to_string().contains("bad.toml"), "{e}");
}

#[test]
fn a_configuration_without_runtime_or_forgetting_still_loads() {
    // A recording made before `[runtime]` and `predictor.forgetting` existed stores its
    // configuration without them: it loads with their defaults.
    let mut v = toml::Value::try_from(Scenario::reference()).expect("serialises");
    let t = v.as_table_mut().expect("a table");
    t.remove("runtime");
    t["predictor"]
        .as_table_mut()
        .expect("a table")
        .remove("forgetting");
    let old = toml::to_string(&v).expect("serialises");
    assert!(!old.contains("[runtime]") && !old.contains("forgetting"));
    let direct: Scenario = toml::from_str(&old).expect("deserialises without the merge");
    assert_eq!(direct.runtime, RuntimeSection::default());
    assert_eq!(direct.predictor.forgetting, predictor::DEFAULT_FORGETTING);
    assert_eq!(
        Scenario::from_toml_str(&old, "old.toml").expect("valid"),
        Scenario::reference()
    );
    // The shipped file says the same as the defaults.
    assert_eq!(Scenario::reference().runtime, RuntimeSection::default());
    let e = Scenario::from_toml_str("[runtime]\nscore_every_steps = 0\n", "rt.toml").unwrap_err();
    assert!(e.to_string().contains("runtime.score_every_steps"), "{e}");
}

#[test]
fn a_forecast_is_the_horizon_and_two_rows_more() {
    let s = Scenario::from_toml_str("[mpc]\nhorizon = 5\n", "mine.toml").expect("valid");
    assert_eq!(s.forecast_steps(), 7);
    assert_eq!(Scenario::reference().forecast_steps(), 5);
    assert_eq!(source_name(None), "the built-in reference scenario");
}

#[test]
fn the_100_hz_file_looks_as_far_ahead_and_back_as_the_reference() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/100hz.toml");
    let text = std::fs::read_to_string(path).expect("configs/100hz.toml");
    let fast = Scenario::from_toml_str(&text, path).expect("valid");
    let reference = Scenario::reference();
    assert_eq!(fast.timing.dt_secs, 0.01);
    let secs = |s: &Scenario, steps: usize| steps as f64 * s.timing.dt_secs;
    let (ahead, back) = (
        |s: &Scenario| secs(s, s.mpc.horizon),
        |s: &Scenario| secs(s, s.predictor.window),
    );
    assert!((ahead(&fast) - ahead(&reference)).abs() < 1e-12);
    assert!((back(&fast) - back(&reference)).abs() < 1e-12);
    assert_eq!(fast.steps(), 100 * reference.steps() / 20);
    for spec in ["ar2", "ar4", "rls16", "mr6"] {
        let p: predictor::PredictorSpec = spec.parse().expect("a spec");
        p.check_params(&fast.predictor_params()).expect(spec);
    }
}
