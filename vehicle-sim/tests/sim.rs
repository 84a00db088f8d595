//! The simulator and its disturbance sources.

#![allow(clippy::expect_used, clippy::unwrap_used)]
// q0 = 1.5708 rad is the scenario's literal value, not an approximation of pi/2.
#![allow(clippy::approx_constant)]

use kinematics::eta_from_transform;
use nalgebra::{Vector3, Vector6};
use vehicle_sim::{read_motion_csv, MotionPipeline, SeaState, SimConfig, VehicleSim};

fn config() -> SimConfig {
    SimConfig {
        dt_secs: 0.05,
        system: kinematics::fixtures::reference_system(),
        q0_rad: [0.0, -1.2, 1.6, -0.4, 1.5708, 0.0],
        eta0: Vector6::zeros(),
        q_initial_rad: [0.0, -1.2, 1.6, -0.4, 1.5708, 0.0],
        eta_initial: Vector6::zeros(),
        qdot_max_rad_s: [1.2; 6],
        q_min_rad: [-std::f64::consts::PI; 6],
        q_max_rad: [std::f64::consts::PI; 6],
        station_keeping_tau_secs: None,
        joint_rate_noise_rad_s: 0.0,
        position_noise_m: 0.0,
        attitude_noise_rad: 0.0,
        noise_seed: 0,
    }
}

#[test]
fn constant_body_velocity_is_integrated_exactly() {
    // A constant yaw rate with forward speed traces a circle: after a full turn the vehicle is
    // back at its start with its heading restored, whatever the step.
    let mut sim = VehicleSim::new(config()).unwrap();
    let r = 0.5; // rad/s
    let steps = (std::f64::consts::TAU / r / 0.05).round() as usize; // 251 steps ~ 2 pi / r
    let t = steps as f64 * 0.05;
    let nu = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, r);
    for _ in 0..steps {
        sim.step(&[0.0; 6], &nu);
    }
    // Exact pose after time t on the circle of radius 1/r.
    let psi = r * t;
    let expected = Vector3::new(psi.sin() / r, (1.0 - psi.cos()) / r, 0.0);
    let got = sim.vehicle().translation;
    assert!((got - expected).norm() < 1e-12, "{got} vs {expected}");
    let eta = eta_from_transform(sim.vehicle());
    assert!((kinematics::so3::wrap_angle(eta[5] - psi)).abs() < 1e-12);
}

#[test]
fn the_driver_clamps_speed_and_joint_limits_and_rejects_non_finite_commands() {
    let mut cfg = config();
    cfg.q_max_rad[0] = 0.01;
    let mut sim = VehicleSim::new(cfg).unwrap();
    let rep = sim.step(&[5.0, -5.0, 0.0, 0.0, 0.0, 0.0], &Vector6::zeros());
    assert!(rep.clamped);
    // Joint 1: speed clamp 1.2 -> 0.06 rad, then the limit at 0.01 rad.
    assert!(
        (rep.qdot_applied_rad_s[0] - 0.2).abs() < 1e-12,
        "{:?}",
        rep.qdot_applied_rad_s
    );
    assert!((rep.qdot_applied_rad_s[1] + 1.2).abs() < 1e-12);
    assert!((sim.joints()[0] - 0.01).abs() < 1e-15);
    let q = *sim.joints();
    let rep = sim.step(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], &Vector6::zeros());
    assert!(rep.rejected);
    assert_eq!(*sim.joints(), q, "a non-finite command holds the arm");
}

#[test]
fn station_keeping_pulls_the_vehicle_back() {
    let mut cfg = config();
    cfg.station_keeping_tau_secs = Some(2.0);
    let mut sim = VehicleSim::new(cfg).unwrap();
    // Push the vehicle off for 1 s, then let station keeping act alone for 10 s (5 tau).
    let push = Vector6::new(0.3, -0.2, 0.1, 0.05, -0.05, 0.1);
    for _ in 0..20 {
        sim.step(&[0.0; 6], &push);
    }
    let off = eta_from_transform(sim.vehicle()).norm();
    for _ in 0..200 {
        sim.step(&[0.0; 6], &Vector6::zeros());
    }
    let back = eta_from_transform(sim.vehicle()).norm();
    assert!(off > 0.2, "{off}");
    assert!(back < off * 0.02, "{back} vs {off}: exp(-5) ~ 0.007");
}

#[test]
fn the_motion_pipeline_resamples_removes_the_mean_and_scales() {
    // 10 Hz ramp on every axis, columns in another order and an extra column.
    let mut text = String::from("# a comment\nr,t,extra,u,v,w,p,q\n");
    for k in 0..=20 {
        let t = k as f64 * 0.1;
        text += &format!("{},{t},9,{},{},{},{},{}\n", 2.0 * t, t, t, t, t, t);
    }
    let raw = read_motion_csv(text.as_bytes(), "ramp.csv").unwrap();
    assert_eq!(raw.t_secs.len(), 21);
    let p = MotionPipeline {
        dt_secs: 0.05,
        yaw_scale: 0.2,
        amplitude_scale: 3.0,
    };
    let s = p.apply(&raw).unwrap();
    assert_eq!(s.samples.len(), 41, "0..=2 s at 20 Hz");
    // Linear interpolation of a ramp is the ramp; mean over [0, 2] is 1.
    for (k, v) in s.samples.iter().enumerate() {
        let t = k as f64 * 0.05;
        for a in 0..5 {
            assert!(
                (v[a] - 3.0 * (t - 1.0)).abs() < 1e-12,
                "k {k} axis {a}: {}",
                v[a]
            );
        }
        assert!(
            (v[5] - 3.0 * 0.2 * 2.0 * (t - 1.0)).abs() < 1e-12,
            "yaw scaled after mean removal"
        );
    }
    assert!(s.window(0.0, 2.05).is_ok());
    let err = s.window(1.0, 2.0).unwrap_err().to_string();
    assert!(
        err.contains("ramp.csv") && err.contains("covers only"),
        "{err}"
    );
}

#[test]
fn the_synthetic_sea_is_deterministic_and_scaled() {
    let sea = SeaState {
        peak_period_secs: 2.5,
        gamma: 3.3,
        std: [0.08, 0.05, 0.10, 0.12, 0.10, 0.20],
        white_std_fraction: 0.1,
        components: 256,
        f_min_factor: 0.5,
        f_max_factor: 4.0,
    };
    let a = sea.generate(1, 0.05, 2400).unwrap();
    let b = sea.generate(1, 0.05, 2400).unwrap();
    let c = sea.generate(2, 0.05, 2400).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    for axis in 0..6 {
        let xs: Vec<f64> = a.iter().map(|s| s[axis]).collect();
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(
            (sd - sea.std[axis]).abs() < 0.05 * sea.std[axis],
            "axis {axis}: {sd}"
        );
        // Mostly wave, little white noise: neighbouring samples are strongly correlated.
        let lag1 = xs
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (n * sd * sd);
        assert!(lag1 > 0.9, "axis {axis}: lag-1 autocorrelation {lag1}");
    }
    let mut bad = sea;
    bad.f_max_factor = 100.0;
    assert!(bad
        .generate(1, 0.05, 10)
        .unwrap_err()
        .to_string()
        .contains("Nyquist"));
}

#[test]
fn a_run_starts_at_its_initial_configuration_and_holds_the_nominal_target() {
    let nominal = VehicleSim::new(config()).unwrap();
    assert_eq!(
        nominal.target(),
        nominal.ee(),
        "started at nominal, the target is the start"
    );
    let mut cfg = config();
    cfg.q_initial_rad = [1.0, -2.0, 0.5, 3.0, -3.1, 2.0];
    cfg.eta_initial = Vector6::new(0.1, -0.05, 0.02, 0.05, -0.03, 0.08);
    let moved = VehicleSim::new(cfg.clone()).unwrap();
    assert_eq!(moved.joints(), &cfg.q_initial_rad);
    assert_eq!(
        moved.target(),
        nominal.target(),
        "the target stays the nominal pose's"
    );
    assert!((moved.ee().translation - moved.target().translation).norm() > 0.1);
    // An initial joint outside its limits is refused, naming the field.
    cfg.q_initial_rad[4] = 3.2;
    let e = VehicleSim::new(cfg).unwrap_err().to_string();
    assert!(e.contains("initial.q_rad") && e.contains("joint 5"), "{e}");
}
