//! The closed loop in one process: simulator, predictor and MPC stepped in lockstep.
//!
//! Timing of step k (REFERENCE_SCENARIO.md): the simulator's state at t_k is measured; the
//! newest disturbance known is that of step k-1, observed after the fact; the predictor
//! forecasts steps k..k+N-1; the planner solves; the command is applied over [t_k, t_k + dT).

use std::time::Instant;

use kinematics::{Transform, JOINTS};
use nalgebra::Vector6;
use planner::{Mpc, PlanCounters, PlanSource};
use predictor::{ForecastGuard, GuardParams, PredictorSpec};
use serde::Serialize;
use vehicle_sim::metrics::{percentile, sample_known_at};
use vehicle_sim::VehicleSim;

use crate::scenario::Scenario;

/// One run of the grid: a predictor at a horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSpec {
    /// The predictor.
    pub predictor: PredictorSpec,
    /// The MPC horizon N.
    pub horizon: usize,
    /// Plan on the predictor's model of this many steps before, run on the newest samples (0:
    /// its own forecast): what a planner re-anchoring the forecasts of a predictor topside that
    /// arrive this many steps late plans on ([`predictor::DelayedModel`]).
    pub model_delay_steps: usize,
}

impl RunSpec {
    /// `predictor` at horizon `horizon`, its own forecasts.
    pub fn new(predictor: PredictorSpec, horizon: usize) -> Self {
        Self {
            predictor,
            horizon,
            model_delay_steps: 0,
        }
    }

    /// The predictor's label in tables: its spec, and the model's delay if any (`ar2+1`).
    pub fn label(&self) -> String {
        match self.model_delay_steps {
            0 => self.predictor.to_string(),
            d => format!("{}+{d}", self.predictor),
        }
    }
}

/// The metrics of one run, with exactly the fields of `auvms sweep --json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMetrics {
    /// MPC horizon N.
    pub horizon: usize,
    /// Predictor spec.
    pub predictor: String,
    /// Mean end-effector position error, mm.
    pub pos_mean_mm: f64,
    /// Population standard deviation of the position error, mm.
    pub pos_std_mm: f64,
    /// Mean angle error, deg.
    pub ang_mean_deg: f64,
    /// Population standard deviation of the angle error, deg.
    pub ang_std_deg: f64,
    /// Control steps the metrics cover (t >= metrics_from_secs).
    pub steps: usize,
    /// Median QP solve time, us.
    pub solve_p50_us: f64,
    /// 99th percentile QP solve time, us.
    pub solve_p99_us: f64,
    /// Median controller step time (observe, forecast, QP build, solve), us.
    pub step_p50_us: f64,
    /// 99th percentile controller step time, us.
    pub step_p99_us: f64,
    /// Planner outputs beyond a speed or joint limit by more than 1e-9.
    pub limit_violations: usize,
    /// Forecasts the forecast guard replaced by last value (beyond its bound or non-finite).
    pub guard_trips: u64,
    /// The share of the perfect forecast's gain this run reached, `(none - p) / (none -
    /// oracle)` in mean position error at the same horizon, when both ran (a sweep or an
    /// evaluation with `none` and `oracle`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub oracle_gain_share: Option<f64>,
    /// The task's metrics over its path (a `pile-raster` task only).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub task: Option<planner::task::TaskMetrics>,
}

/// The error fields of `--json` that a run on a real vehicle estimates, and the names they
/// then take (`up --json`, `report --json`).
pub const ESTIMATED_FIELDS: [(&str, &str); 4] = [
    ("pos_mean_mm", "ee_error_est_pos_mean_mm"),
    ("pos_std_mm", "ee_error_est_pos_std_mm"),
    ("ang_mean_deg", "ee_error_est_ang_mean_deg"),
    ("ang_std_deg", "ee_error_est_ang_std_deg"),
];

/// `value` (a run's JSON object) with its error fields named `ee_error_est_*` when
/// `estimated`.
pub fn name_estimated(mut value: serde_json::Value, estimated: bool) -> serde_json::Value {
    if let (true, Some(obj)) = (estimated, value.as_object_mut()) {
        for (from, to) in ESTIMATED_FIELDS {
            if let Some(x) = obj.remove(from) {
                obj.insert(to.to_string(), x);
            }
        }
    }
    value
}

impl RunMetrics {
    /// The error a run is ranked by: the task's tracking error over its path when it ran a
    /// task, else the mean position error against the held target, mm.
    pub fn headline_mm(&self) -> f64 {
        self.task
            .as_ref()
            .map_or(self.pos_mean_mm, |t| t.track_pos_mean_mm)
    }
}

/// One row of a run's time series (`--csv-dir`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeriesRow {
    /// Time of the measured state, s.
    pub t_secs: f64,
    /// Position error at t, mm.
    pub pos_error_mm: f64,
    /// Angle error at t, deg.
    pub ang_error_deg: f64,
    /// End-effector position in {I}, m.
    pub ee_m: [f64; 3],
    /// The predictor's forecast of this step's disturbance (made from samples up to k-1).
    pub forecast: [f64; 6],
    /// The disturbance that this step actually applied (total body velocity).
    pub actual: [f64; 6],
    /// Joint angles at t, rad.
    pub q_rad: [f64; JOINTS],
    /// Joint rates commanded over [t, t + dT), rad/s.
    pub qdot_rad_s: [f64; JOINTS],
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// What ran.
    pub spec: RunSpec,
    /// Its metrics.
    pub metrics: RunMetrics,
    /// Planner outcome counts.
    pub counters: PlanCounters,
    /// The time series, when asked for.
    pub series: Option<Vec<SeriesRow>>,
    /// A task's steps on its path and its coverage map, with the time series.
    pub task_detail: Option<(Vec<planner::task::TaskStep>, planner::task::CoverageGrid)>,
}

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Building a component failed.
    #[error("{0}")]
    Setup(String),
    /// The disturbance window is too short.
    #[error("the disturbance series has {got} steps, the run needs {need}")]
    TooShort {
        /// Steps available.
        got: usize,
        /// Steps needed.
        need: usize,
    },
}

/// The perfect forecast of step k: the disturbance of steps k..k+N-1 (`future` starts at
/// step k; past its end the last row is held) plus the station keeping at the measured pose,
/// held over the horizon. Without station keeping it is exactly the body velocity each step
/// will apply.
fn oracle_forecast(future: &[[f64; 6]], station_keeping: &nalgebra::Vector6<f64>, out: &mut [f64]) {
    for (j, row) in out.chunks_exact_mut(6).enumerate() {
        let d = future.get(j).or(future.last()).copied().unwrap_or([0.0; 6]);
        for (i, v) in row.iter_mut().enumerate() {
            *v = d[i] + station_keeping[i];
        }
    }
}

/// Fills `oracle_gain_share` of every run that has a `none` and an `oracle` run at its
/// horizon.
pub fn add_oracle_gain_shares(metrics: &mut [RunMetrics]) {
    let find = |ms: &[RunMetrics], n: usize, p: &str| {
        ms.iter()
            .find(|m| m.horizon == n && m.predictor == p)
            .map(RunMetrics::headline_mm)
    };
    let base: Vec<(Option<f64>, Option<f64>)> = metrics
        .iter()
        .map(|m| {
            (
                find(metrics, m.horizon, "none"),
                find(metrics, m.horizon, "oracle"),
            )
        })
        .collect();
    for (m, (none, oracle)) in metrics.iter_mut().zip(base) {
        if let (Some(z), Some(o)) = (none, oracle) {
            if z - o > 0.0 {
                m.oracle_gain_share = Some((z - m.headline_mm()) / (z - o));
            }
        }
    }
}

/// The end-effector target: its pose at the nominal configuration (`arm.q0_rad`,
/// `vehicle.eta0`), wherever `[initial]` starts the run.
pub fn initial_target(scn: &Scenario) -> Result<Transform, RunError> {
    let sim = VehicleSim::new(
        scn.sim_config()
            .map_err(|e| RunError::Setup(e.to_string()))?,
    )
    .map_err(|e| RunError::Setup(e.to_string()))?;
    Ok(sim.target())
}

/// Runs one closed loop over `disturbance` (one body velocity per step, already through the
/// motion pipeline and windowed). `on_step` is called every 256 steps with the steps done.
pub fn run(
    scn: &Scenario,
    disturbance: &[[f64; 6]],
    spec: RunSpec,
    keep_series: bool,
    on_step: impl FnMut(usize),
) -> Result<RunResult, RunError> {
    run_inspected(scn, disturbance, spec, keep_series, on_step, |_, _| {})
}

/// [`run`], with `inspect` called after every planning step with the planner (its QP and
/// solution) and the outcome: for cross-checks of the solvers on recorded instances.
pub fn run_inspected(
    scn: &Scenario,
    disturbance: &[[f64; 6]],
    spec: RunSpec,
    keep_series: bool,
    mut on_step: impl FnMut(usize),
    mut inspect: impl FnMut(&Mpc, &planner::PlanOutcome),
) -> Result<RunResult, RunError> {
    let steps = scn.steps();
    if disturbance.len() < steps {
        return Err(RunError::TooShort {
            got: disturbance.len(),
            need: steps,
        });
    }
    let setup = |e: &dyn std::fmt::Display| RunError::Setup(e.to_string());
    let sim_cfg = scn.sim_config().map_err(|e| setup(&e))?;
    let mut sim = VehicleSim::new(sim_cfg).map_err(|e| setup(&e))?;
    // The nominal configuration's end-effector pose (the start's, unless `[initial]` moves it).
    let target = sim.target();
    // The oracle has no predictor: its forecast is the run's own future disturbance.
    let mut pred = match spec.predictor {
        PredictorSpec::Oracle => None,
        p => Some(
            p.build_with(6, &scn.predictor_params())
                .map_err(|e| setup(&e))?,
        ),
    };
    let mut guard = ForecastGuard::new(6, GuardParams::default()).map_err(|e| setup(&e))?;
    let mut delayed = (spec.model_delay_steps > 0)
        .then(|| predictor::DelayedModel::new(spec.model_delay_steps, 6));
    let mut controller = scn
        .controller(spec.horizon, target)
        .map_err(|e| setup(&e))?;
    let task = scn.pile_task().map_err(|e| setup(&e))?.map(|(t, _)| t);
    let mut task_score = match &task {
        Some(t) => {
            controller.set_task(t.clone()).map_err(|e| setup(&e))?;
            Some(planner::task::TaskScore::new(
                &t.geometry,
                t.cleaning,
                scn.timing.dt_secs,
                scn.arm.q_min_rad,
                scn.arm.q_max_rad,
            ))
        }
        None => None,
    };
    let system = scn.system().map_err(|e| setup(&e))?;
    let limits = scn.limits();
    let dt = scn.timing.dt_secs;
    let n = spec.horizon;
    let mut forecast = vec![0.0; n * 6];
    // What the sensors give of the step before (the predictors' sample; the truth without
    // sensing).
    let mut prev_nu: Option<[f64; 6]> = None;
    let mut sensor = vehicle_sim::Sensor::new(&scn.sensing.model(), dt);
    let mut metrics = scn.error_metrics(steps);
    let mut solve_us = Vec::with_capacity(steps);
    let mut step_us = Vec::with_capacity(steps);
    let mut violations = 0usize;
    let mut series = keep_series.then(|| Vec::with_capacity(steps));
    for (k, nu_k) in disturbance.iter().take(steps).enumerate() {
        let state = sim.measure();
        let started = Instant::now();
        if let (Some(nu), Some((_, t_secs))) = (prev_nu, sample_known_at(k as u64, dt)) {
            // A rejected sample (it cannot be, from the simulator) would leave the window as is.
            if let Some(p) = pred.as_mut() {
                let _ = p.observe(t_secs, &nu);
                if let Some(d) = delayed.as_mut() {
                    d.observe(&nu, p.model());
                }
            }
            let _ = guard.observe(t_secs, &nu);
        }
        match pred.as_mut() {
            Some(p) => {
                // The delayed model's forecast, else (not fitted then) the predictor's own.
                if !delayed
                    .as_mut()
                    .is_some_and(|d| d.forecast(n, &mut forecast))
                {
                    p.forecast(n, &mut forecast).map_err(|e| setup(&e))?;
                }
                guard.check(n, &mut forecast).map_err(|e| setup(&e))?;
            }
            None => oracle_forecast(&disturbance[k..], &sim.station_keeping(), &mut forecast),
        }
        let outcome = (controller.plan(k as u64, &state.q_rad, &state.vehicle, &forecast))
            .map_err(|e| setup(&e))?;
        step_us.push(started.elapsed().as_secs_f64() * 1e6);
        solve_us.push(outcome.solve_time_us);
        inspect(controller.mpc(), &outcome);
        if outcome.source != PlanSource::SafeStop
            && limits.violated_by(&state.q_rad, &outcome.qdot_rad_s)
        {
            violations += 1;
        }
        // Metrics on the true pose at t_k.
        let ee = sim.ee();
        let (pos, ang) = metrics.record(k, &ee, &target);
        if let (Some(score), Some(r)) = (task_score.as_mut(), controller.reference()) {
            let q = sim.joints();
            score.record(
                k as u64,
                &r.at(k as u64),
                &ee,
                q,
                system.arm.manipulability(q),
            );
        }
        let report = sim.step(&outcome.qdot_rad_s, &Vector6::from(*nu_k));
        let nu_total: [f64; 6] = report.nu_total.into();
        if let Some(rows) = series.as_mut() {
            rows.push(SeriesRow {
                t_secs: k as f64 * dt,
                pos_error_mm: pos,
                ang_error_deg: ang,
                ee_m: ee.translation.into(),
                forecast: std::array::from_fn(|i| forecast[i]),
                actual: nu_total,
                q_rad: state.q_rad,
                qdot_rad_s: outcome.qdot_rad_s,
            });
        }
        prev_nu = sensor.sample(k as u64, &nu_total);
        if k % 256 == 255 {
            on_step(k + 1);
        }
    }
    on_step(steps);
    let m = metrics.finish();
    Ok(RunResult {
        spec,
        metrics: RunMetrics {
            horizon: n,
            predictor: spec.label(),
            pos_mean_mm: m.pos_mean_mm,
            pos_std_mm: m.pos_std_mm,
            ang_mean_deg: m.ang_mean_deg,
            ang_std_deg: m.ang_std_deg,
            steps: m.steps,
            solve_p50_us: percentile(&mut solve_us, 50.0),
            solve_p99_us: percentile(&mut solve_us, 99.0),
            step_p50_us: percentile(&mut step_us, 50.0),
            step_p99_us: percentile(&mut step_us, 99.0),
            limit_violations: violations,
            guard_trips: guard.trips(),
            oracle_gain_share: None,
            task: task_score.as_ref().map(planner::task::TaskScore::finish),
        },
        counters: controller.counters(),
        task_detail: task_score
            .as_ref()
            .filter(|_| series.is_some())
            .map(|s| (s.steps().to_vec(), s.grid().clone())),
        series,
    })
}
