//! `auvms predictor`: one predictor as a Zenoh process.

use clap::Args;
use node_kit::ClockKind;
use predictor::node::{self, PredictorNodeOptions};
use predictor::PredictorSpec;
use protocol::acl::Role;
use protocol::Component;

use super::onboard::Part;
use super::{ComponentArgs, ScenarioArgs};

/// Run one predictor as a Zenoh process, publishing on forecast/<id>.
#[derive(Args, Debug)]
pub struct PredictorArgs {
    #[command(flatten)]
    pub(super) base: ComponentArgs,
    #[command(flatten)]
    rt: node_kit::rt::RtArgs,
    /// none, last, arP, rlsP or mrP [default: predictor.model].
    #[arg(long)]
    model: Option<PredictorSpec>,
    /// Component id; forecasts go to forecast/<id> [default: the model].
    #[arg(long)]
    id: Option<String>,
    /// Steps per forecast, for a predictor run by hand [default: mpc.horizon of the scenario
    /// + 2; `up` passes none: its resolved scenario file holds N].
    #[arg(long)]
    steps: Option<usize>,
    /// realtime or lockstep (for stamps).
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockKind,
}

/// The steps of each forecast: `--steps`, or the scenario's rule (N + 2); and where they come
/// from, to say.
fn forecast_steps(
    steps: Option<usize>,
    scn: &crate::scenario::Scenario,
    args: &ScenarioArgs,
) -> (usize, String) {
    match steps {
        Some(n) => (n, "--steps".to_string()),
        None => (
            scn.forecast_steps(),
            format!(
                "mpc.horizon {} + {} of {}",
                scn.mpc.horizon,
                crate::scenario::FORECAST_EXTRA_ROWS,
                crate::scenario::source_name(args.config.as_deref())
            ),
        ),
    }
}

/// Runs `auvms predictor`.
pub fn run(a: PredictorArgs) -> anyhow::Result<()> {
    let net = a.base.net.clone();
    a.rt.apply_or_warn("auvms predictor");
    part(a)?.run_alone(&net)
}

/// The predictor as a component, ready to run on a session.
pub fn part(a: PredictorArgs) -> anyhow::Result<Part> {
    let (scn, keys) = a.base.start()?;
    let spec = a.model.unwrap_or(scn.predictor.model);
    super::runtime_predictor("--model", spec, &scn)?;
    let (steps, from) = forecast_steps(a.steps, &scn, &a.base.scenario);
    let uses = format!("forecasts of {steps} steps ({from})");
    if a.base.child.parent_pid.is_none() {
        // Run by hand: say it (under `up`, whose resolved scenario holds N, nothing more is
        // said, so that a session and its recording are as before).
        eprintln!("auvms predictor: {uses}");
    }
    let opts = PredictorNodeOptions {
        spec,
        params: scn.predictor_params(),
        steps: steps.max(1),
        id: a.id.unwrap_or_else(|| spec.to_string()),
        dt_secs: scn.timing.dt_secs,
        clock: a.clock,
    };
    let kind = Component::Predictor;
    let own_cert = Role::of_component(kind, &opts.id).cert_name();
    if let Some(cert) = a.base.net.cert.as_deref().filter(|c| *c != own_cert) {
        anyhow::bail!(
            "--cert {cert}: the access control lets only {own_cert} publish the forecasts of \
             --id {}: leave --cert out, or make that certificate (auvms certs --out DIR --add \
             predictor:{})",
            opts.id,
            opts.id
        );
    }
    let id = opts.id.clone();
    Ok(Part::new(
        kind,
        &id,
        keys,
        move |session, keys, shutdown| async move {
            let n = node::run(opts, &session, &keys, shutdown).await?;
            tracing::info!(forecasts = n, "predictor done");
            Ok(())
        },
    ))
}
