//! Recovery from anywhere: from any joint configuration inside the limits, with the vehicle
//! displaced by up to 0.1 m / 5 deg, the planner brings the end effector back to the target
//! (the end-effector pose at the nominal configuration), holding the limits at every step and
//! saying `recovering` while its recovery law plans; a normal run never engages it.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::f64::consts::PI;

use auvms::lab::closed_loop::{self, RunResult, RunSpec};
use auvms::scenario::Scenario;
use auvms::sea_source;
use planner::recovery::{ENGAGE_POSITION_MM, STALL_WINDOW_SECS};
use planner::PlanSource;
use predictor::PredictorSpec;

/// A small deterministic generator (splitmix64): the test's seeds are its own.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi].
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The 20 starts: 4 at or next to the joint limits, 16 uniform inside them; each with the
/// vehicle displaced by up to 0.1 m (the full 0.1 m on every fourth) and each Euler angle by
/// up to 5 deg (the full 5 deg on every fourth).
fn starts(scn: &Scenario) -> Vec<([f64; 6], [f64; 6])> {
    let mut rng = SplitMix(20_261_217);
    let (lo, hi) = (scn.arm.q_min_rad, scn.arm.q_max_rad);
    let near = |s: [f64; 6]| std::array::from_fn(|i| s[i] * (PI - 1e-3));
    let mut qs: Vec<[f64; 6]> = vec![
        hi,                                      // every joint at its +pi limit (today's 568 mm)
        lo,                                      // every joint at its -pi limit
        near([1.0, -1.0, 1.0, -1.0, 1.0, -1.0]), // alternating, just inside
        near([-1.0, 1.0, -1.0, 1.0, 1.0, 1.0]),
    ];
    while qs.len() < 20 {
        qs.push(std::array::from_fn(|i| rng.uniform(lo[i], hi[i])));
    }
    let five_deg = 5f64.to_radians();
    qs.into_iter()
        .enumerate()
        .map(|(n, q)| {
            let full = n % 4 == 0;
            let dir: [f64; 3] = std::array::from_fn(|_| rng.uniform(-1.0, 1.0));
            let norm = dir.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-9);
            let r = if full { 0.1 } else { rng.uniform(0.0, 0.1) };
            let ang = |rng: &mut SplitMix| match full {
                true => five_deg * rng.uniform(-1.0, 1.0).signum(),
                false => rng.uniform(-five_deg, five_deg),
            };
            let eta = [
                r * dir[0] / norm,
                r * dir[1] / norm,
                r * dir[2] / norm,
                ang(&mut rng),
                ang(&mut rng),
                ang(&mut rng),
            ];
            (q, eta)
        })
        .collect()
}

/// A run from `q`, `eta` over `disturbance`, with the plan source of every step.
fn run_from(
    scn: &Scenario,
    start: Option<([f64; 6], [f64; 6])>,
    disturbance: &[[f64; 6]],
) -> (RunResult, Vec<PlanSource>) {
    let mut s = scn.clone();
    if let Some((q, eta)) = start {
        s.initial.q_rad = Some(q);
        s.initial.eta = Some(eta);
    }
    s.validate("test").expect("a valid start");
    let mut sources = Vec::new();
    let r = closed_loop::run_inspected(
        &s,
        disturbance,
        RunSpec::new(PredictorSpec::Ar(2), 3),
        true,
        |_| {},
        |_, outcome| sources.push(outcome.source),
    )
    .expect("the run completes");
    (r, sources)
}

/// The limits at every step: joints inside theirs, every command within its speed limit and
/// ending the step inside the joint limits; and no step planned with a growing error beyond
/// the engage threshold for longer than the stall window without saying so (`recovering`).
fn check_every_step(scn: &Scenario, r: &RunResult, sources: &[PlanSource], what: &str) {
    assert_eq!(r.metrics.limit_violations, 0, "{what}");
    assert_eq!(r.counters.safe_stops, 0, "{what}");
    let dt = scn.timing.dt_secs;
    let rows = r.series.as_ref().expect("kept");
    assert_eq!(rows.len(), sources.len());
    for row in rows {
        for i in 0..6 {
            let (lo, hi) = (scn.arm.q_min_rad[i], scn.arm.q_max_rad[i]);
            let q = row.q_rad[i];
            let v = row.qdot_rad_s[i];
            assert!(lo <= q && q <= hi, "{what} t={} joint {i}: {q}", row.t_secs);
            assert!(
                v.abs() <= scn.arm.qdot_max_rad_s[i] + 1e-9,
                "{what} t={}",
                row.t_secs
            );
            let next = q + dt * v;
            assert!(
                lo - 1e-9 <= next && next <= hi + 1e-9,
                "{what} t={}",
                row.t_secs
            );
        }
    }
    // Two stall windows of MPC steps beyond the engage threshold: the error must have fallen.
    let w = 2 * (STALL_WINDOW_SECS / dt).round() as usize;
    for k in w..rows.len() {
        let mpc_all = sources[k - w..=k]
            .iter()
            .all(|s| *s != PlanSource::Recovering);
        if mpc_all && rows[k].pos_error_mm > ENGAGE_POSITION_MM {
            assert!(
                rows[k].pos_error_mm < rows[k - w].pos_error_mm,
                "{what}: the MPC planned {} s with a growing error ({} -> {} mm) and said nothing",
                w as f64 * dt,
                rows[k - w].pos_error_mm,
                rows[k].pos_error_mm
            );
        }
    }
}

#[test]
fn twenty_random_starts_in_calm_water_reach_the_target_within_10_s() {
    let _any = common::parallel();
    let mut scn = Scenario::reference();
    scn.timing.duration_secs = 15.0;
    let calm = vec![[0.0; 6]; scn.steps()];
    let dt = scn.timing.dt_secs;
    let mut worst_secs: f64 = 0.0;
    let mut engaged = 0;
    for (n, (q, eta)) in starts(&scn).into_iter().enumerate() {
        let what = format!("start {n} q={q:?} eta={eta:?}");
        let (r, sources) = run_from(&scn, Some((q, eta)), &calm);
        check_every_step(&scn, &r, &sources, &what);
        let rows = r.series.as_ref().expect("kept");
        // The first step from which the error stays below 1 mm to the end of the run.
        let settled = rows
            .iter()
            .rposition(|row| row.pos_error_mm >= 1.0)
            .map_or(0, |k| k + 1);
        let secs = settled as f64 * dt;
        let last = rows.last().expect("rows");
        println!(
            "start {n:2}: error {:8.1} mm {:6.1} deg at t = 0, below 1 mm from t = {secs:5.2} s, \
             {} recovering steps, at 15 s {:.2e} mm {:.2e} deg",
            rows[0].pos_error_mm,
            rows[0].ang_error_deg,
            r.counters.recovering,
            last.pos_error_mm,
            last.ang_error_deg
        );
        assert!(settled < rows.len(), "{what}: never below 1 mm");
        assert!(secs <= 10.0, "{what}: below 1 mm only from {secs} s");
        assert!(
            last.ang_error_deg < 0.1,
            "{what}: {} deg",
            last.ang_error_deg
        );
        // Recovering steps are counted, and reported as the plan's source.
        let said = sources
            .iter()
            .filter(|s| **s == PlanSource::Recovering)
            .count();
        assert_eq!(said as u64, r.counters.recovering);
        assert_eq!(r.counters.steps, rows.len() as u64);
        engaged += usize::from(said > 0);
        // It hands back: the run ends on the MPC.
        assert_ne!(sources.last(), Some(&PlanSource::Recovering), "{what}");
        worst_secs = worst_secs.max(secs);
    }
    println!("worst time to below 1 mm: {worst_secs:.2} s; {engaged} of 20 starts recovered");
    assert!(
        engaged >= 4,
        "the starts at the limits need the recovery law"
    );
}

#[test]
fn a_far_start_under_the_built_in_sea_ends_as_a_normal_run() {
    let _any = common::parallel();
    let mut scn = Scenario::reference();
    scn.timing.duration_secs = 30.0;
    let sea = &common::bus::built_in_sea(&scn, scn.disturbance.seed, 30.0);
    let last_10_s = |r: &RunResult| {
        let rows = r.series.as_ref().expect("kept");
        let tail = &rows[rows.len() - 200..];
        tail.iter().map(|row| row.pos_error_mm).sum::<f64>() / tail.len() as f64
    };
    let (normal, normal_sources) = run_from(&scn, None, sea);
    check_every_step(&scn, &normal, &normal_sources, "normal");
    assert_eq!(normal.counters.recovering, 0);
    let base = last_10_s(&normal);
    let starts = starts(&scn);
    for (n, start) in starts.iter().take(4).enumerate() {
        let what = format!("far start {n}");
        let (r, sources) = run_from(&scn, Some(*start), sea);
        check_every_step(&scn, &r, &sources, &what);
        let got = last_10_s(&r);
        println!(
            "{what}: mean error over the last 10 s {got:.3} mm vs {base:.3} mm from the nominal \
             start (x{:.3}), {} recovering steps",
            got / base,
            r.counters.recovering
        );
        assert!(r.counters.recovering > 0, "{what}");
        assert!(got <= 1.5 * base, "{what}: {got} mm vs {base} mm");
    }
}

#[test]
fn a_normal_run_never_recovers_and_its_figures_are_unchanged() {
    let _any = common::parallel();
    // The reference scenario's 60 s on the built-in sea (seed 1), N = 1, 3, 5: no step
    // recovers, and the figures are those of the planner before recovery existed, bit for bit.
    let scn = Scenario::reference();
    let sea = &common::bus::built_in_sea(&scn, scn.disturbance.seed, 60.0);
    let before: [(usize, PredictorSpec, [f64; 4]); 6] = [
        (
            1,
            PredictorSpec::None,
            [
                11.476990855802027,
                6.0845938972129,
                0.42604767248970493,
                0.22792016504904292,
            ],
        ),
        (
            3,
            PredictorSpec::None,
            [
                14.888274884247936,
                7.224657966706237,
                0.45909255018707273,
                0.23253086539356047,
            ],
        ),
        (
            3,
            PredictorSpec::Last,
            [
                4.2927726401853725,
                2.13914401130632,
                0.11842493833042024,
                0.057602138616782844,
            ],
        ),
        (
            3,
            PredictorSpec::Ar(2),
            [
                3.1210482357736797,
                1.3966943671454657,
                0.10187345809695664,
                0.04869587529547505,
            ],
        ),
        (
            5,
            PredictorSpec::Ar(3),
            [
                2.744978211666296,
                1.417230931450725,
                0.09750589023882483,
                0.04842648752926081,
            ],
        ),
        (
            5,
            PredictorSpec::Ar(4),
            [
                3.0166739503035767,
                1.6041653064913797,
                0.10425443071190012,
                0.05303293671398052,
            ],
        ),
    ];
    for (horizon, predictor, figures) in before {
        let mut sources = Vec::new();
        let r = closed_loop::run_inspected(
            &scn,
            sea,
            RunSpec::new(predictor, horizon),
            false,
            |_| {},
            |_, o| sources.push(o.source),
        )
        .expect("run");
        assert_eq!(r.counters.recovering, 0, "N={horizon} {predictor}");
        assert!(sources.iter().all(|s| *s == PlanSource::ActiveSet));
        let m = &r.metrics;
        let got = [m.pos_mean_mm, m.pos_std_mm, m.ang_mean_deg, m.ang_std_deg];
        for (g, b) in got.iter().zip(figures) {
            assert_eq!(
                g.to_bits(),
                b.to_bits(),
                "N={horizon} {predictor}: {got:?} vs {figures:?}"
            );
        }
    }
}

#[test]
fn the_readme_figures_on_morro_bay_are_unchanged() {
    let _any = common::parallel();
    // README's table, N = 3 on morro-bay-small-vehicle.csv: bit for bit as before recovery.
    let Some(path) = common::shared_data("morro-bay-small-vehicle.csv") else {
        return;
    };
    let scn = Scenario::reference();
    let series = sea_source::load(&scn, Some(&path), 0).expect("motion file loads");
    let window = series.window(0.0, 60.0).expect("60 s");
    for (predictor, pos_mean_mm, pos_std_mm) in [
        (
            PredictorSpec::None,
            10.34231663614098_f64,
            6.282965819738196_f64,
        ),
        (PredictorSpec::Ar(2), 0.2813000755075263, 0.2882861623589047),
        (PredictorSpec::Ar(4), 0.2641810272288312, 0.2786663373306884),
    ] {
        let r =
            closed_loop::run(&scn, window, RunSpec::new(predictor, 3), false, |_| {}).expect("run");
        assert_eq!(r.counters.recovering, 0, "{predictor}");
        assert_eq!(
            (
                r.metrics.pos_mean_mm.to_bits(),
                r.metrics.pos_std_mm.to_bits()
            ),
            (pos_mean_mm.to_bits(), pos_std_mm.to_bits()),
            "{predictor}: {} / {} mm",
            r.metrics.pos_mean_mm,
            r.metrics.pos_std_mm
        );
    }
}

#[test]
fn the_plan_source_says_recovering_while_the_recovery_law_plans() {
    let _any = common::parallel();
    let scn = Scenario::reference();
    let target = closed_loop::initial_target(&scn).expect("target");
    let mut c = scn.controller(3, target).expect("controller");
    let vehicle = kinematics::transform_from_eta(&nalgebra::Vector6::zeros());
    let forecast = vec![0.0; 18];
    // At the +pi limits: recovering at once, named so on the wire.
    let o = c.plan(0, &[PI; 6], &vehicle, &forecast).expect("plans");
    assert_eq!(o.source, PlanSource::Recovering);
    assert_eq!(o.source.as_str(), "recovering");
    assert_eq!(o.primary_status, planner::QpStatus::NotRun);
    assert!(o.qdot_rad_s.iter().all(|v| *v < 0.0), "towards q0: {o:?}");
    assert!(c.is_recovering());
    assert_eq!(c.counters().recovering, 1);
    assert_eq!(c.counters().steps, 1);
    // At the nominal configuration the MPC plans.
    let mut c = scn.controller(3, target).expect("controller");
    let o = c
        .plan(0, &scn.arm.q0_rad, &vehicle, &forecast)
        .expect("plans");
    assert_eq!(o.source, PlanSource::ActiveSet);
    assert_eq!(c.counters().recovering, 0);
}

#[test]
fn lockstep_up_from_the_limits_equals_the_in_process_loop_bit_for_bit() {
    // The planner process and the simulator process take `[initial]` from the scenario file
    // `up` hands them: the run starts at the +pi limits, the target is the nominal pose, and the
    // planner process recovers exactly as the in-process loop does.
    let _one = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("initial.toml");
    let start = "[initial]\nq_rad = [3.141592653589793, 3.141592653589793, 3.141592653589793, \
                 3.141592653589793, 3.141592653589793, 3.141592653589793]\n\
                 eta = [0.05, -0.05, 0.05, 0.05, -0.05, 0.05]\n";
    std::fs::write(&config, start).unwrap();
    let json = dir.path().join("up.json");
    let up = common::Up::new("recovery")
        .args(&["--config", config.to_str().unwrap()])
        .lockstep()
        .duration(15)
        .args(&["--horizon", "3", "--predictor", "ar2"])
        .json(&json)
        .no_record()
        .run();
    let mut scn = Scenario::from_toml_str(start, "initial.toml").unwrap();
    scn.timing.duration_secs = 15.0;
    let (r, _) = run_from(
        &scn,
        None,
        &common::bus::built_in_sea(&scn, scn.disturbance.seed, 15.0),
    );
    assert!(r.counters.recovering > 0, "the run starts far away");
    let m = &r.metrics;
    println!(
        "lockstep up from the limits: {} mm mean error, in-process {} mm ({} recovering steps)",
        up["pos_mean_mm"], m.pos_mean_mm, r.counters.recovering
    );
    common::assert_same_figures(&up, &common::figures_of(m), "up vs in-process");
    assert_eq!(up["limit_violations"], 0);
    assert_eq!(up["safe_stops"], 0);
}
