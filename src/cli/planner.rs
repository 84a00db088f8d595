//! `auvms planner`: the MPC as a Zenoh process.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use node_kit::ClockKind;
use planner::node::{self, PlannerNodeOptions};
use protocol::Component;

use super::onboard::Part;
use super::{write_json, ComponentArgs};

/// Run the MPC planner as a Zenoh process.
#[derive(Args, Debug)]
pub struct PlannerArgs {
    #[command(flatten)]
    pub(super) base: ComponentArgs,
    #[command(flatten)]
    rt: node_kit::rt::RtArgs,
    /// MPC horizon N, for a planner run by hand [default: mpc.horizon of the scenario; `up`
    /// passes none: its resolved scenario file holds N].
    #[arg(long)]
    horizon: Option<usize>,
    /// The predictor id to start on [default: predictor.model].
    #[arg(long)]
    predictor: Option<String>,
    /// realtime or lockstep.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockKind,
    /// Component id.
    #[arg(long, default_value = "planner")]
    id: String,
    /// Seconds to wait for the selected predictor before starting on the fallback.
    #[arg(long, default_value_t = 10.0)]
    startup_timeout: f64,
    /// Write what the planner did (steps, fallbacks, shifted forecasts, sources used) as JSON to
    /// this file when it stops.
    #[arg(long, value_name = "FILE")]
    report_json: Option<PathBuf>,
}

/// Runs `auvms planner`.
pub fn run(a: PlannerArgs) -> anyhow::Result<()> {
    let net = a.base.net.clone();
    a.rt.apply_or_warn("auvms planner");
    part(a)?.run_alone(&net)
}

/// The planner as a component, ready to run on a session.
pub fn part(a: PlannerArgs) -> anyhow::Result<Part> {
    let (scn, keys) = a.base.start()?;
    let (horizon, from) = match a.horizon {
        Some(n) => (n, "--horizon".to_string()),
        None => (
            scn.mpc.horizon,
            format!(
                "mpc.horizon of {}",
                crate::scenario::source_name(a.base.scenario.config.as_deref())
            ),
        ),
    };
    let uses = format!("planning at horizon N = {horizon} ({from})");
    if a.base.child.parent_pid.is_none() {
        // Run by hand: say it (under `up`, whose resolved scenario holds N, nothing more is
        // said, so that a session and its recording are as before).
        eprintln!("auvms planner: {uses}");
    }
    let rt = &scn.runtime;
    let opts = PlannerNodeOptions {
        system: scn.system()?,
        mpc: scn.mpc_config(horizon),
        id: a.id,
        clock: a.clock,
        predictor: a
            .predictor
            .unwrap_or_else(|| scn.predictor.model.to_string()),
        forecast_wait: Duration::from_secs_f64(scn.timing.dt_secs * rt.forecast_wait_periods),
        stale_periods: rt.stale_forecast_periods,
        model_stale_periods: rt.model_stale_periods,
        score_window: rt.score_window,
        score_every: rt.score_every_steps,
        startup_timeout: Duration::from_secs_f64(a.startup_timeout.max(0.0)),
        task: scn
            .task_definition()
            .map(|(task, _)| task)
            .map_err(|e| e.to_string()),
        task_at_start: scn.task.kind == ::planner::task::TaskKind::PileRaster,
    };
    let id = opts.id.clone();
    Ok(Part::new(
        Component::Planner,
        &id,
        keys,
        move |session, keys, shutdown| async move {
            let r = node::run(opts, &session, &keys, shutdown).await?;
            tracing::info!(
                steps = r.steps,
                fallbacks = r.fallback_ticks,
                "planner done"
            );
            if let Some(path) = &a.report_json {
                write_json(path, &r)?;
            }
            Ok(())
        },
    ))
}
