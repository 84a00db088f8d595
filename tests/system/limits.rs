//! The MPC holds the arm's speed and joint limits at every step of every sweep, and a tight
//! joint limit binds and is held.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use auvms::lab::closed_loop::{self, RunSpec};
use auvms::scenario::Scenario;
use auvms::sea_source;
use planner::{ClarabelSolver, QpSolver};
use predictor::PredictorSpec;

#[test]
fn every_sweep_run_respects_the_limits() {
    let _any = common::parallel();
    let scn = Scenario::reference();
    let window = &common::bus::built_in_sea(&scn, 1, 60.0);
    for horizon in [1, 3, 5] {
        for predictor in ["none", "last", "ar2", "ar3", "ar4"] {
            let predictor: PredictorSpec = predictor.parse().expect("spec");
            let spec = RunSpec::new(predictor, horizon);
            let r = closed_loop::run(&scn, window, spec, true, |_| {}).expect("run");
            assert_eq!(r.metrics.limit_violations, 0, "{spec:?}");
            assert_eq!(r.counters.safe_stops, 0, "{spec:?}");
            for row in r.series.as_ref().expect("kept") {
                for i in 0..6 {
                    assert!(
                        row.qdot_rad_s[i].abs() <= 1.2 + 1e-9,
                        "{spec:?} t={}",
                        row.t_secs
                    );
                    assert!(row.q_rad[i].abs() <= std::f64::consts::PI + 1e-9);
                }
            }
        }
    }
}

#[test]
fn a_tight_joint_limit_binds_and_is_held() {
    let _any = common::parallel();
    // REFERENCE_SCENARIO.md: +-0.05 rad around q0 on one joint, so that the limit can bind.
    let base = Scenario::reference();
    let window = &common::bus::built_in_sea(&base, 1, 60.0);
    let joint = 0;
    let q0 = base.arm.q0_rad[joint];
    let spec = RunSpec::new(PredictorSpec::Ar(2), 3);
    // Without the tight limit, the joint travels beyond +-0.05 rad.
    let free = closed_loop::run(&base, window, spec, true, |_| {}).expect("run");
    let travel = free
        .series
        .as_ref()
        .expect("kept")
        .iter()
        .map(|r| (r.q_rad[joint] - q0).abs())
        .fold(0.0, f64::max);
    assert!(
        travel > 0.05,
        "joint 1 travels {travel} rad without the limit"
    );

    let mut tight = base.clone();
    tight.arm.q_min_rad[joint] = q0 - 0.05;
    tight.arm.q_max_rad[joint] = q0 + 0.05;
    tight.validate("test").expect("valid");
    let r = closed_loop::run(&tight, window, spec, true, |_| {}).expect("run");
    assert_eq!(r.metrics.limit_violations, 0);
    let rows = r.series.as_ref().expect("kept");
    let mut at_limit = 0;
    for row in rows {
        let q = row.q_rad[joint];
        assert!(
            q >= q0 - 0.05 - 1e-9 && q <= q0 + 0.05 + 1e-9,
            "t={} q={q}",
            row.t_secs
        );
        // The planner's own command keeps q_{k+1} inside the limit.
        let q_next = q + tight.timing.dt_secs * row.qdot_rad_s[joint];
        assert!(q_next >= q0 - 0.05 - 1e-9 && q_next <= q0 + 0.05 + 1e-9);
        if (q - (q0 - 0.05)).abs() < 1e-6 || (q - (q0 + 0.05)).abs() < 1e-6 {
            at_limit += 1;
        }
    }
    println!(
        "joint 1 at its tight limit on {at_limit} of {} steps (free travel {travel:.3} rad)",
        rows.len()
    );
    assert!(at_limit > 10, "the limit binds: {at_limit} steps at it");
    // Holding the arm back costs accuracy: the limit really constrained the solution.
    assert!(r.metrics.pos_mean_mm > free.metrics.pos_mean_mm);
}

#[test]
fn the_backends_agree_on_recorded_instances() {
    let _any = common::parallel();
    // Every QP the closed loop builds, solved again by Clarabel: objectives within 1e-6
    // relative and solutions within Clarabel's tolerance.
    let scn = Scenario::reference();
    let mut sources = vec![sea_source::load(&scn, None, 1).expect("sea")];
    if let Some(p) = common::shared_data("morro-bay-small-vehicle.csv") {
        sources.push(sea_source::load(&scn, Some(&p), 0).expect("file"));
    }
    let mut checked = 0usize;
    for series in &sources {
        let window = series.window(0.0, 30.0).expect("30 s");
        let mut short = scn.clone();
        short.timing.duration_secs = 30.0;
        for horizon in [1, 3, 5] {
            for predictor in [PredictorSpec::None, PredictorSpec::Ar(2)] {
                let mut cl = ClarabelSolver::default();
                let mut x = Vec::new();
                closed_loop::run_inspected(
                    &short,
                    window,
                    RunSpec::new(predictor, horizon),
                    false,
                    |_| {},
                    |mpc, outcome| {
                        let qp = mpc.last_qp();
                        x.resize(qp.n, 0.0);
                        let out = cl.solve(qp, &mut x);
                        assert!(out.status.is_solved(), "{out:?}");
                        let z = mpc.last_solution();
                        let (f_gi, f_cl) = (qp.objective(z), qp.objective(&x));
                        let rel = (f_gi - f_cl).abs() / (1.0 + f_gi.abs().max(f_cl.abs()));
                        assert!(rel <= 1e-6, "objectives {f_gi} vs {f_cl}");
                        let dx = z
                            .iter()
                            .zip(&x)
                            .map(|(a, b)| (a - b).abs())
                            .fold(0.0, f64::max);
                        assert!(dx <= 1e-5, "solutions differ by {dx:e}");
                        assert_eq!(outcome.source, planner::PlanSource::ActiveSet);
                        checked += 1;
                    },
                )
                .expect("run");
            }
        }
    }
    println!("{checked} recorded instances cross-checked");
    assert!(checked >= 3600);
}
