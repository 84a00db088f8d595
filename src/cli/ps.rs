//! `auvms ps`: the live components of a robot.

use std::time::Duration;

use clap::Args;
use node_kit::CommonArgs;

use crate::table::Table;

/// List the live components of a robot (from their liveliness tokens).
#[derive(Args, Debug)]
pub struct PsArgs {
    #[command(flatten)]
    net: CommonArgs,
    /// How long to collect answers, ms.
    #[arg(long, default_value_t = 1000)]
    wait_ms: u64,
}

/// Runs `auvms ps`.
pub fn run(a: PsArgs) -> anyhow::Result<()> {
    let keys = a.net.keys()?;
    let robot = a.net.robot.clone();
    super::with_operator_session(&a.net, |session| async move {
        let live = crate::launch::ps(&session, &keys, Duration::from_millis(a.wait_ms)).await?;
        if live.is_empty() {
            println!(
                "no live components of robot '{}' (is `auvms up` running? --connect to reach it)",
                robot
            );
        } else {
            let mut t = Table::new(["component", "id"]);
            for (c, id) in live {
                t.row([c, id]);
            }
            print!("{t}");
        }
        Ok(())
    })
}
