//! The closed loop in one process: simulator, predictor and MPC stepped in lockstep.
//!
//! Timing of step k (REFERENCE_SCENARIO.md): the simulator's state at t_k is measured; the
//! newest disturbance known is that of step k-1, observed after the fact; the predictor
//! forecasts steps k..k+N-1; the planner solves; the command is applied over [t_k, t_k + dT).

use std::time::Instant;

use kinematics::{angle_error_rad, ErrorModel, Transform, JOINTS};
use nalgebra::Vector6;
use planner::{Mpc, PlanCounters, PlanSource};
use predictor::PredictorSpec;
use serde::Serialize;
use vehicle_sim::VehicleSim;

use crate::config::Scenario;
use crate::stats::{mean_std, percentile};

/// One run of the grid: a predictor at a horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSpec {
    /// The predictor.
    pub predictor: PredictorSpec,
    /// The MPC horizon N.
    pub horizon: usize,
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

/// The accuracy metrics of a run: position and angle error of the true end-effector pose
/// against the target at every step with t >= `metrics_from_secs`. The in-process loop and the
/// distributed simulator both use this, so that their figures agree bit for bit.
#[derive(Debug, Clone)]
pub struct ErrorMetrics {
    first_step: usize,
    pos_mm: Vec<f64>,
    ang_deg: Vec<f64>,
}

impl ErrorMetrics {
    /// Metrics for `steps` steps of a scenario.
    pub fn new(scn: &Scenario, steps: usize) -> Self {
        let first_step = (scn.timing.metrics_from_secs / scn.timing.dt_secs - 1e-9)
            .ceil()
            .max(0.0) as usize;
        let counted = steps.saturating_sub(first_step);
        Self {
            first_step,
            pos_mm: Vec::with_capacity(counted),
            ang_deg: Vec::with_capacity(counted),
        }
    }

    /// The errors of `ee` against `target` at step `k`: `(position mm, angle deg)`, recorded
    /// when `k` is inside the metrics window.
    pub fn record(&mut self, k: usize, ee: &Transform, target: &Transform) -> (f64, f64) {
        let pos = (ee.translation - target.translation).norm() * 1000.0;
        let ang = angle_error_rad(&ee.rotation, &target.rotation).to_degrees();
        if k >= self.first_step {
            self.pos_mm.push(pos);
            self.ang_deg.push(ang);
        }
        (pos, ang)
    }

    /// `(pos mean, pos std, ang mean, ang std, steps)`.
    pub fn finish(&self) -> (f64, f64, f64, f64, usize) {
        let (pm, ps) = mean_std(&self.pos_mm);
        let (am, asd) = mean_std(&self.ang_deg);
        (pm, ps, am, asd, self.pos_mm.len())
    }
}

/// The planning half of a control step, shared by the in-process loop and the planner
/// process: the error model at the measured state, then the MPC.
pub struct Controller {
    system: kinematics::Auvms,
    target: Transform,
    mpc: Mpc,
}

impl Controller {
    /// A controller holding `target` with the scenario's arm at horizon `horizon`.
    pub fn new(scn: &Scenario, horizon: usize, target: Transform) -> Result<Self, RunError> {
        let system = scn.system().map_err(|e| RunError::Setup(e.to_string()))?;
        let mpc = Mpc::new(scn.mpc_config(horizon)).map_err(|e| RunError::Setup(e.to_string()))?;
        Ok(Self {
            system,
            target,
            mpc,
        })
    }

    /// Plans step k from the measured joints and vehicle pose and a forecast of N rows.
    pub fn plan(
        &mut self,
        q_rad: &[f64; JOINTS],
        vehicle: &Transform,
        forecast: &[f64],
    ) -> Result<planner::PlanOutcome, RunError> {
        let ee_state = self.system.ee_state(vehicle, q_rad);
        let model = ErrorModel::new(&ee_state, &self.target);
        self.mpc
            .step(q_rad, &model, forecast)
            .map_err(|e| RunError::Setup(e.to_string()))
    }

    /// The planner.
    pub fn mpc(&self) -> &Mpc {
        &self.mpc
    }

    /// The target.
    pub fn target(&self) -> &Transform {
        &self.target
    }
}

/// Whether a command leaves a speed or joint limit by more than 1e-9.
pub fn violates_limits(scn: &Scenario, q_rad: &[f64; JOINTS], qdot: &[f64; JOINTS]) -> bool {
    const TOL: f64 = 1e-9;
    let dt = scn.timing.dt_secs;
    (0..JOINTS).any(|i| {
        let q_next = q_rad[i] + dt * qdot[i];
        qdot[i].abs() > scn.arm.qdot_max_rad_s[i] + TOL
            || q_next < scn.arm.q_min_rad[i] - TOL
            || q_next > scn.arm.q_max_rad[i] + TOL
            || !qdot[i].is_finite()
    })
}

/// The end-effector target: its pose at t = 0.
pub fn initial_target(scn: &Scenario) -> Result<Transform, RunError> {
    let sim = VehicleSim::new(
        scn.sim_config()
            .map_err(|e| RunError::Setup(e.to_string()))?,
    )
    .map_err(|e| RunError::Setup(e.to_string()))?;
    Ok(sim.ee())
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
    let target = sim.ee();
    let mut pred = spec
        .predictor
        .build(6, scn.predictor.window)
        .map_err(|e| setup(&e))?;
    let mut controller = Controller::new(scn, spec.horizon, target)?;
    let dt = scn.timing.dt_secs;
    let n = spec.horizon;
    let mut forecast = vec![0.0; n * 6];
    let mut prev_nu: Option<[f64; 6]> = None;
    let mut metrics = ErrorMetrics::new(scn, steps);
    let mut solve_us = Vec::with_capacity(steps);
    let mut step_us = Vec::with_capacity(steps);
    let mut violations = 0usize;
    let mut series = keep_series.then(|| Vec::with_capacity(steps));
    for (k, nu_k) in disturbance.iter().take(steps).enumerate() {
        let state = sim.measure();
        let started = Instant::now();
        if let Some(nu) = prev_nu {
            // A rejected sample (it cannot be, from the simulator) would leave the window as is.
            let _ = pred.observe((k as f64 - 1.0) * dt, &nu);
        }
        pred.forecast(n, &mut forecast).map_err(|e| setup(&e))?;
        let outcome = controller.plan(&state.q_rad, &state.vehicle, &forecast)?;
        step_us.push(started.elapsed().as_secs_f64() * 1e6);
        solve_us.push(outcome.solve_time_us);
        inspect(controller.mpc(), &outcome);
        if outcome.source != PlanSource::SafeStop
            && violates_limits(scn, &state.q_rad, &outcome.qdot_rad_s)
        {
            violations += 1;
        }
        // Metrics on the true pose at t_k.
        let ee = sim.ee();
        let (pos, ang) = metrics.record(k, &ee, &target);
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
        prev_nu = Some(nu_total);
        if k % 256 == 255 {
            on_step(k + 1);
        }
    }
    on_step(steps);
    let (pos_mean_mm, pos_std_mm, ang_mean_deg, ang_std_deg, counted) = metrics.finish();
    Ok(RunResult {
        spec,
        metrics: RunMetrics {
            horizon: n,
            predictor: spec.predictor.to_string(),
            pos_mean_mm,
            pos_std_mm,
            ang_mean_deg,
            ang_std_deg,
            steps: counted,
            solve_p50_us: percentile(&mut solve_us, 50.0),
            solve_p99_us: percentile(&mut solve_us, 99.0),
            step_p50_us: percentile(&mut step_us, 50.0),
            step_p99_us: percentile(&mut step_us, 99.0),
            limit_violations: violations,
        },
        counters: controller.mpc().counters(),
        series,
    })
}
