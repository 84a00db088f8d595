//! `auvms report`: the figures of a session from its recording alone: the Table 2 metrics
//! (position and angle error mean and std over t >= metrics_from_secs), solve and step time
//! percentiles, missed ticks and fallbacks, and the forecast RMSE of every predictor id per
//! horizon step, scored offline against the recorded disturbance.

use std::collections::BTreeMap;

use anyhow::Context;
use predictor::ShadowScorer;
use protocol::{decode, Disturbance, Forecast, PlannerStatus, SimSummary, SimTruth, VehicleState};
use recorder::Recording;
use serde::Serialize;

use crate::closed_loop::RunMetrics;
use crate::config::Scenario;
use crate::stats::{mean_std, percentile};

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
    /// Forecast RMSE per predictor id, per horizon step, per axis `[u v w p q r]`.
    pub forecast_rmse: BTreeMap<String, Vec<[f64; 6]>>,
    /// Whether the recording ended cleanly (false: cut off, read to its last chunk).
    pub complete: bool,
}

fn by_step<T>(mut v: Vec<(u64, T)>) -> Vec<T> {
    v.sort_by_key(|(k, _)| *k);
    v.dedup_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, t)| t).collect()
}

/// Reads the recording at `path` (tolerantly: see [`recorder::read_recording`]); returns the
/// name errors use for it, and the recording.
pub fn read_recording_file(path: &std::path::Path) -> anyhow::Result<(String, Recording)> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {name}"))?;
    let rec = recorder::read_recording(&name, &bytes)?;
    Ok((name, rec))
}

/// The configuration recorded with `rec` (its `configuration` metadata), if it has one.
pub fn recorded_scenario(name: &str, rec: &Recording) -> anyhow::Result<Option<Scenario>> {
    rec.metadata
        .get("configuration")
        .map(|text| Scenario::from_toml_str(text, &format!("{name} (its configuration metadata)")))
        .transpose()
        .map_err(Into::into)
}

/// A session's messages by type, in step order (resends removed), as read from its recording.
#[derive(Debug, Clone)]
pub struct Session {
    /// The configuration recorded with it (the reference scenario if none was).
    pub scenario: Scenario,
    /// `sim/truth`, one per step.
    pub truths: Vec<SimTruth>,
    /// `planner/status`, one per step.
    pub statuses: Vec<PlannerStatus>,
    /// `disturbance`, one per step.
    pub samples: Vec<Disturbance>,
    /// `vehicle/state`, one per step.
    pub states: Vec<VehicleState>,
    /// `forecast/<id>`: (id, forecast), in file order.
    pub forecasts: Vec<(String, Forecast)>,
    /// `sim/summary`, if the run ended.
    pub summary: Option<SimSummary>,
}

impl Session {
    /// The session of `rec`; `name` is used in errors.
    pub fn from_recording(name: &str, rec: &Recording) -> anyhow::Result<Self> {
        let scenario = recorded_scenario(name, rec)?.unwrap_or_else(Scenario::reference);
        let ends = |topic: &str, suffix: &str| topic.ends_with(suffix);
        let mut truths = Vec::new();
        let mut statuses = Vec::new();
        let mut samples = Vec::new();
        let mut states = Vec::new();
        let mut forecasts: Vec<(String, Forecast)> = Vec::new();
        let mut summary: Option<SimSummary> = None;
        for m in &rec.messages {
            let t = m.topic.as_str();
            if m.schema.is_none() {
                continue; // raw channels: payloads that did not decode
            }
            if ends(t, "/sim/truth") {
                if let Ok(x) = decode::<SimTruth>(&m.data) {
                    truths.push((x.header.k, x));
                }
            } else if ends(t, "/planner/status") {
                if let Ok(x) = decode::<PlannerStatus>(&m.data) {
                    statuses.push((x.header.k, x));
                }
            } else if ends(t, "/disturbance") {
                if let Ok(x) = decode::<Disturbance>(&m.data) {
                    samples.push((x.header.k, x));
                }
            } else if ends(t, "/vehicle/state") {
                if let Ok(x) = decode::<VehicleState>(&m.data) {
                    states.push((x.header.k, x));
                }
            } else if ends(t, "/sim/summary") {
                summary = decode::<SimSummary>(&m.data).ok();
            } else if let Some(id) = t.rsplit_once("/forecast/").map(|(_, id)| id) {
                if let Ok(x) = decode::<Forecast>(&m.data) {
                    forecasts.push((id.to_string(), x));
                }
            }
        }
        let truths = by_step(truths);
        if truths.is_empty() {
            anyhow::bail!(
                "{name}: no sim/truth messages: nothing to measure (was the simulator running?)"
            );
        }
        Ok(Self {
            scenario,
            truths,
            statuses: by_step(statuses),
            samples: by_step(samples),
            states: by_step(states),
            forecasts,
            summary,
        })
    }

    /// The session's figures; `complete` is the recording's.
    pub fn report(&self, complete: bool) -> Report {
        let scn = &self.scenario;
        let (truths, statuses, samples, summary) =
            (&self.truths, &self.statuses, &self.samples, &self.summary);
        let mut forecasts: Vec<&(String, Forecast)> = self.forecasts.iter().collect();
        // The same window and order as the simulator's own metrics.
        let dt = scn.timing.dt_secs;
        let first = (scn.timing.metrics_from_secs / dt - 1e-9).ceil().max(0.0) as u64;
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
        // Forecast RMSE over the whole recording, in step order.
        let mut scorer = ShadowScorer::new(horizon, usize::MAX / 2);
        forecasts.sort_by_key(|(_, f)| f.start_step);
        let mut fi = 0;
        for s in samples {
            // Every forecast made before this sample's step was known.
            while fi < forecasts.len() && forecasts[fi].1.start_step <= s.header.k {
                let (id, f) = &forecasts[fi];
                scorer.add_forecast(id, f.start_step, &f.steps);
                fi += 1;
            }
            if let (Some(step_k), Some(nu)) = (s.sample_step, s.nu) {
                scorer.add_actual(step_k, &nu);
            }
        }
        let forecast_rmse = scorer
            .ids()
            .map(str::to_string)
            .collect::<Vec<_>>()
            .into_iter()
            .filter_map(|id| scorer.score(&id).map(|s| (id, s.rmse)))
            .collect();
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
            },
            missed_ticks: summary.as_ref().map_or_else(
                || truths.iter().filter(|t| t.missed_tick).count() as u64,
                |s| s.missed_ticks,
            ),
            fallback_ticks: statuses.iter().filter(|s| s.fallback).count() as u64,
            forecast_rmse,
            complete,
        }
    }
}

/// Computes the report of `rec`; `name` is used in errors.
pub fn report(name: &str, rec: &Recording) -> anyhow::Result<Report> {
    Ok(Session::from_recording(name, rec)?.report(rec.complete))
}
