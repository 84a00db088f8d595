//! `auvms bench`: per-call latency percentiles of the hot paths, measured on this machine:
//! the AR update and forecast, the MPC solve at several horizons (both backends), and the whole
//! control step (observe, forecast, QP build, solve).

use std::time::Instant;

use planner::Backend;
use predictor::PredictorSpec;
use serde::Serialize;

use super::closed_loop::{self, RunSpec};
use crate::scenario::{Scenario, SensingPreset};
use vehicle_sim::metrics::percentile;

/// One measured quantity.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// What was measured.
    pub name: String,
    /// Calls measured.
    pub samples: usize,
    /// Median, us.
    pub p50_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
}

/// Runs the benchmark over `steps` control steps of `disturbance` per configuration.
pub fn run(
    scn: &Scenario,
    disturbance: &[[f64; 6]],
    horizons: &[usize],
    progress: &dyn Fn(&str),
) -> anyhow::Result<Vec<BenchRow>> {
    let mut rows = Vec::new();
    let steps = scn.steps().min(disturbance.len());

    for spec in [
        PredictorSpec::Ar(2),
        PredictorSpec::Rls(16),
        PredictorSpec::MultiRate(6),
    ] {
        progress(&format!("{spec} update + forecast"));
        let mut pred = spec.build_with(6, &scn.predictor_params())?;
        let mut out = vec![0.0; 3 * 6];
        let mut times = Vec::with_capacity(steps);
        for (k, nu) in disturbance.iter().take(steps).enumerate() {
            let t0 = Instant::now();
            pred.observe(k as f64 * scn.timing.dt_secs, nu)?;
            pred.forecast(3, &mut out)?;
            times.push(t0.elapsed().as_secs_f64() * 1e6);
            std::hint::black_box(&out);
        }
        let params = match spec {
            PredictorSpec::Rls(_) | PredictorSpec::MultiRate(_) => {
                format!("lambda={}", scn.predictor.forgetting)
            }
            _ => format!("n={}", scn.predictor.window),
        };
        rows.push(BenchRow {
            name: match spec {
                PredictorSpec::Ar(p) => {
                    format!("AR({p}) observe + forecast, N=3, 6 axes, {params}")
                }
                _ => format!("{spec} observe + forecast, N=3, 6 axes, {params}"),
            },
            samples: times.len(),
            p50_us: percentile(&mut times, 50.0),
            p99_us: percentile(&mut times, 99.0),
        });
    }

    progress("ROS 2 bridge: one state's messages");
    rows.push(ros_bridge_row(scn, steps)?);

    for (backend, label) in [
        (Backend::ActiveSet, "active-set"),
        (Backend::Clarabel, "clarabel"),
    ] {
        let mut s = scn.clone();
        s.mpc.backend = backend;
        for &n in horizons {
            if backend == Backend::Clarabel && n > 5 {
                continue;
            }
            progress(&format!("MPC N={n} ({label})"));
            let r = closed_loop::run(
                &s,
                disturbance,
                RunSpec::new(PredictorSpec::Ar(2), n),
                false,
                |_| {},
            )?;
            let m = &r.metrics;
            rows.push(BenchRow {
                name: format!("MPC solve, N={n}, {label}"),
                samples: steps,
                p50_us: m.solve_p50_us,
                p99_us: m.solve_p99_us,
            });
            rows.push(BenchRow {
                name: format!("whole control step, N={n}, {label}, AR(2)"),
                samples: steps,
                p50_us: m.step_p50_us,
                p99_us: m.step_p99_us,
            });
        }
    }
    // The long-memory predictor's whole step, at the paper's horizon.
    progress("whole control step, N=3, rls16");
    let spec = RunSpec::new(PredictorSpec::Rls(16), 3);
    let m = closed_loop::run(scn, disturbance, spec, false, |_| {})?.metrics;
    rows.push(BenchRow {
        name: "whole control step, N=3, active-set, rls16".into(),
        samples: steps,
        p50_us: m.step_p50_us,
        p99_us: m.step_p99_us,
    });
    // mrP refits a channel at each of its fresh measurements: under exact sensing (every step,
    // its most work) and under the small ROV's (`rov-dvl`, what it is for).
    for preset in [SensingPreset::Exact, SensingPreset::RovDvl] {
        progress(&format!("whole control step, N=3, mr6, {preset} sensing"));
        let mut s = scn.clone();
        s.sensing = preset.section();
        let spec = RunSpec::new(PredictorSpec::MultiRate(6), 3);
        let m = closed_loop::run(&s, disturbance, spec, false, |_| {})?.metrics;
        rows.push(BenchRow {
            name: format!("whole control step, N=3, active-set, mr6, {preset} sensing"),
            samples: steps,
            p50_us: m.step_p50_us,
            p99_us: m.step_p99_us,
        });
    }
    Ok(rows)
}

/// The ROS 2 bridge's own work per vehicle state: its `/tf`, odometry and joint-state messages
/// built in ROS's conventions and CDR-encoded (what it does before its three puts).
fn ros_bridge_row(scn: &Scenario, steps: usize) -> anyhow::Result<BenchRow> {
    use ros2::msgs::{Header, JointState, RosMessage, Time};
    let system = scn.system()?;
    let names = ros2::node::FrameNames::default();
    let joint_names: Vec<String> = (1..=6).map(|i| format!("joint{i}")).collect();
    let mut times = Vec::with_capacity(steps);
    for k in 0..steps {
        let mut q_rad = scn.arm.q0_rad;
        q_rad[0] += 1e-4 * k as f64;
        let s = protocol::VehicleState {
            header: protocol::Header {
                schema: protocol::SCHEMA_VERSION,
                k: k as u64,
                stamp_ns: k as u64 * 50_000_000,
                source: "bench".into(),
                incarnation: 0,
                seq: k as u64,
            },
            t_secs: k as f64 * scn.timing.dt_secs,
            q_rad,
            vehicle_position_m: [0.01 * k as f64, 0.0, 1.0],
            vehicle_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            vehicle_eta: [0.0; 6],
            arm_stopped: false,
        };
        let t0 = Instant::now();
        let tf = ros2::node::transforms_of(&system, &names, &s).encode();
        let odom = ros2::node::odometry_of(&names, &s, Some([0.1; 6])).encode();
        let joints = JointState {
            header: Header {
                stamp: Time::from_ns(s.header.stamp_ns),
                frame_id: String::new(),
            },
            name: joint_names.clone(),
            position: s.q_rad.to_vec(),
            velocity: Vec::new(),
            effort: Vec::new(),
        }
        .encode();
        times.push(t0.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box((tf, odom, joints));
    }
    Ok(BenchRow {
        name: "ROS 2 bridge: /tf, odometry, joint states of one state, built and CDR-encoded"
            .into(),
        samples: times.len(),
        p50_us: percentile(&mut times, 50.0),
        p99_us: percentile(&mut times, 99.0),
    })
}
