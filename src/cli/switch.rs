//! `auvms switch`: the planner's predictor, changed from the next tick on.

use std::time::Duration;

use anyhow::bail;
use clap::Args;
use node_kit::CommonArgs;

/// Make the planner use another predictor's forecasts from the next tick on.
#[derive(Args, Debug)]
pub struct SwitchArgs {
    #[command(flatten)]
    net: CommonArgs,
    /// The predictor id to use.
    #[arg(long)]
    predictor: String,
    /// How long to wait for the planner's answer, ms.
    #[arg(long, default_value_t = 3000)]
    wait_ms: u64,
}

/// Runs `auvms switch`.
pub fn run(a: SwitchArgs) -> anyhow::Result<()> {
    let keys = a.net.keys()?;
    super::with_operator_session(&a.net, |session| async move {
        let wait = Duration::from_millis(a.wait_ms);
        let reply = crate::launch::switch(&session, &keys, &a.predictor, wait).await;
        let reply = reply?;
        if !reply.ok {
            bail!("{}", reply.message);
        }
        println!("{} (selected: {})", reply.message, reply.selected);
        Ok(())
    })
}
