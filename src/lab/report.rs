//! `auvms report`: the figures of a session from its recording alone: the Table 2 metrics
//! (position and angle error mean and std over t >= metrics_from_secs), solve and step time
//! percentiles, missed ticks and fallbacks, and the forecast RMSE of every predictor id per
//! horizon step, scored offline against the recorded disturbance (what the predictors saw) and,
//! for a simulated run under a sensing model, against the truth it measured.

use std::collections::BTreeMap;

use predictor::ShadowScorer;
use protocol::{Forecast, SimTruth};
use recorder::Recording;
use serde::Serialize;

use super::closed_loop::RunMetrics;
pub use crate::recording::Session;
use vehicle_sim::metrics::{first_metrics_step, mean_std, percentile};

/// A report, with the field names of `sweep --json` and the runtime's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The fields of `sweep --json` (`limit_violations` from the simulator's summary; 0
    /// without one).
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// Ticks whose command was missing.
    pub missed_ticks: u64,
    /// Steps planned on the fallback forecast.
    pub fallback_ticks: u64,
    /// Forecast RMSE per predictor id, per horizon step, per axis `[u v w p q r]`, against the
    /// recorded samples (what the predictors saw).
    pub forecast_rmse: BTreeMap<String, Vec<[f64; 6]>>,
    /// The same against the truth the samples measured, for a simulated run under a sensing
    /// model (`SimTruth.sample_nu_truth`); absent otherwise (the samples are the truth, or a
    /// real vehicle's recording has none).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub forecast_rmse_truth: BTreeMap<String, Vec<[f64; 6]>>,
    /// Whether the recording ended cleanly (false: cut off, read to its last chunk).
    pub complete: bool,
    /// The errors are estimated from the measured vehicle pose and joints (a real vehicle's
    /// recording): `--json` names them `ee_error_est_*`.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub estimated: bool,
}

impl Report {
    /// `--json`: the fields, the error figures named `ee_error_est_*` when estimated.
    pub fn to_json(&self) -> serde_json::Value {
        let v = serde_json::to_value(self).unwrap_or_default();
        crate::lab::closed_loop::name_estimated(v, self.estimated)
    }
}

impl Session {
    /// The session's figures; `complete` is the recording's.
    pub fn report(&self, complete: bool) -> Report {
        let scn = &self.scenario;
        let (truths, statuses, samples, summary) =
            (&self.truths, &self.statuses, &self.samples, &self.summary);
        let mut forecasts: Vec<&(String, Forecast)> = self.forecasts.iter().collect();
        // The same window and order as the simulator's own metrics.
        let dt = scn.timing.dt_secs;
        let first = first_metrics_step(scn.timing.metrics_from_secs, dt) as u64;
        let counted: Vec<&SimTruth> = truths.iter().filter(|t| t.header.k >= first).collect();
        let pos: Vec<f64> = counted.iter().map(|t| t.pos_error_mm).collect();
        let ang: Vec<f64> = counted.iter().map(|t| t.ang_error_deg).collect();
        let (pos_mean_mm, pos_std_mm) = mean_std(&pos);
        let (ang_mean_deg, ang_std_deg) = mean_std(&ang);
        let mut solve: Vec<f64> = statuses.iter().map(|s| s.solve_time_us).collect();
        let mut step: Vec<f64> = statuses.iter().map(|s| s.step_time_us).collect();
        let horizon = statuses
            .first()
            .map_or(scn.mpc.horizon, |s| s.horizon as usize)
            .max(1);
        // Forecast RMSE over the whole recording, in step order; against the truth too where
        // the simulator recorded it (truth k holds the truth of sample k - 1).
        let mut scorer = ShadowScorer::new(horizon, usize::MAX / 2);
        let mut truth_scorer = ShadowScorer::new(horizon, usize::MAX / 2);
        let truth_of: BTreeMap<u64, [f64; 6]> = truths
            .iter()
            .filter_map(|t| Some((t.header.k.checked_sub(1)?, t.sample_nu_truth?)))
            .collect();
        forecasts.sort_by_key(|(_, f)| f.start_step);
        let mut fi = 0;
        for s in samples {
            // Every forecast made before this sample's step was known.
            while fi < forecasts.len() && forecasts[fi].1.start_step <= s.header.k {
                let (id, f) = &forecasts[fi];
                scorer.add_forecast(id, f.start_step, &f.steps);
                if !truth_of.is_empty() {
                    truth_scorer.add_forecast(id, f.start_step, &f.steps);
                }
                fi += 1;
            }
            if let (Some(step_k), Some(nu)) = (s.sample_step, s.nu) {
                scorer.add_actual(step_k, &nu);
                if let Some(truth) = truth_of.get(&step_k) {
                    truth_scorer.add_actual(step_k, truth);
                }
            }
        }
        let rmse_of = |scorer: &ShadowScorer| {
            scorer
                .ids()
                .filter_map(|id| scorer.score(id).map(|s| (id.to_string(), s.rmse)))
                .collect::<BTreeMap<_, _>>()
        };
        let forecast_rmse = rmse_of(&scorer);
        let forecast_rmse_truth = rmse_of(&truth_scorer);
        Report {
            metrics: RunMetrics {
                horizon,
                predictor: statuses
                    .first()
                    .map(|s| s.selected_source.clone())
                    .unwrap_or_default(),
                pos_mean_mm,
                pos_std_mm,
                ang_mean_deg,
                ang_std_deg,
                steps: counted.len(),
                solve_p50_us: percentile(&mut solve, 50.0),
                solve_p99_us: percentile(&mut solve, 99.0),
                step_p50_us: percentile(&mut step, 50.0),
                step_p99_us: percentile(&mut step, 99.0),
                limit_violations: summary.as_ref().map_or(0, |s| s.limit_violations as usize),
                guard_trips: statuses.last().map_or(0, |s| s.guard_trips),
                oracle_gain_share: None,
                task: self.task_metrics(),
            },
            missed_ticks: summary.as_ref().map_or_else(
                || truths.iter().filter(|t| t.missed_tick).count() as u64,
                |s| s.missed_ticks,
            ),
            fallback_ticks: statuses.iter().filter(|s| s.fallback).count() as u64,
            forecast_rmse,
            forecast_rmse_truth,
            complete,
            estimated: truths.iter().any(|t| t.estimated),
        }
    }
}

impl Session {
    /// The task's metrics from the recorded references, truths and joints, as `up` computes
    /// them live (None without a task in the recorded scenario).
    pub fn task_metrics(&self) -> Option<planner::task::TaskMetrics> {
        if self.task_references.is_empty() {
            return None;
        }
        let mut join = self.scenario.task_join_any()?;
        let states: BTreeMap<u64, _> = self.states.iter().map(|s| (s.header.k, s)).collect();
        let truths: BTreeMap<u64, _> = self.truths.iter().map(|t| (t.header.k, t)).collect();
        // Step by step, as they were published (the join holds a bounded window).
        for r in &self.task_references {
            let k = r.header.k;
            if let Some(s) = states.get(&k) {
                join.joints(k, s.q_rad);
            }
            if let Some(t) = truths.get(&k) {
                let ee = kinematics::Transform::from_arrays(&t.ee_position_m, &t.ee_rotation);
                join.truth(k, ee);
            }
            join.reference(k, planner::task::wire::reference_of(r));
        }
        Some(join.finish())
    }
}

/// Computes the report of `rec`; `name` is used in errors.
pub fn report(name: &str, rec: &Recording) -> anyhow::Result<Report> {
    Ok(Session::from_recording(name, rec)?.report(rec.complete))
}
