//! `auvms vehicle-sim`: the simulated vehicle and arm as a Zenoh process.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use node_kit::ClockKind;
use protocol::Component;
use vehicle_sim::node::{self, SimNodeOptions};

use super::onboard::Part;
use super::ComponentArgs;

/// Run the simulated vehicle and arm as a Zenoh process.
#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub(super) base: ComponentArgs,
    #[command(flatten)]
    rt: node_kit::rt::RtArgs,
    /// realtime or lockstep.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockKind,
    /// Component id.
    #[arg(long, default_value = "sim")]
    id: String,
    /// Stop the arm after this many periods without a command [default:
    /// runtime.command_timeout_periods, 2].
    #[arg(long)]
    command_timeout_periods: Option<u32>,
    /// Seconds to wait for a planner before the first step.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout: f64,
    /// Lockstep: poll for the command this many microseconds before parking the task (lower
    /// latency and more ticks per second for more CPU); 0 parks at once. Realtime never polls.
    #[arg(long, default_value_t = 1000)]
    spin_us: u64,
    /// The arm is a process of its own (`up --arm reach:...`): take the joints from
    /// `arm/joints` and move the vehicle only (realtime only).
    #[arg(long)]
    external_arm: bool,
    /// Write the run's summary (the sim/summary message) as JSON to this file at the end.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
}

/// Runs `auvms vehicle-sim`.
pub fn run(a: SimArgs) -> anyhow::Result<()> {
    let net = a.base.net.clone();
    a.rt.apply_or_warn("auvms vehicle-sim");
    part(a)?.run_alone(&net)
}

/// The simulator as a component, ready to run on a session.
pub fn part(a: SimArgs) -> anyhow::Result<Part> {
    let (scn, keys) = a.base.start()?;
    if a.external_arm && a.clock == ClockKind::Lockstep {
        anyhow::bail!("--external-arm with --clock lockstep: an arm of its own paces itself; use --clock realtime");
    }
    let (_, disturbance) = a.base.scenario.sea(&scn)?;
    let rt = &scn.runtime;
    let opts = SimNodeOptions {
        sim: scn.sim_config()?,
        disturbance,
        metrics_from_secs: scn.timing.metrics_from_secs,
        clock: a.clock,
        id: a.id,
        command_timeout_periods: a
            .command_timeout_periods
            .unwrap_or(rt.command_timeout_periods)
            .max(1),
        resend: Duration::from_secs_f64(rt.resend_period_secs),
        lockstep_timeout: Duration::from_secs_f64(rt.lockstep_timeout_secs),
        startup_timeout: Duration::from_secs_f64(a.startup_timeout.max(0.0)),
        spin: Duration::from_micros(a.spin_us),
        external_arm: a.external_arm,
        sensing: scn.sensing.model(),
    };
    let id = opts.id.clone();
    Ok(Part::new(
        Component::VehicleSim,
        &id,
        keys,
        move |session, keys, shutdown| async move {
            let summary = node::run(opts, &session, &keys, shutdown).await?;
            tracing::info!(
                ticks = summary.ticks,
                pos_mean_mm = summary.pos_mean_mm,
                "vehicle-sim done"
            );
            if let Some(path) = &a.summary_json {
                std::fs::write(path, protocol::encode(&summary))
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(())
        },
    ))
}
