//! `auvms task`: start, stop or ask after the planner's task on a running system.

use std::time::Duration;

use anyhow::bail;
use clap::{Args, ValueEnum};
use node_kit::CommonArgs;

/// What to ask of the planner's task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TaskAction {
    /// Start the scenario's `[task]` (the pile raster) from the next step, with an approach
    /// from wherever the tool is.
    Start,
    /// Stop the task: the tool holds where it is.
    Stop,
    /// Say which task runs and how far along its path it is.
    Status,
}

/// Start or stop the planner's task on a running system, or ask how it stands. Under
/// --secure it takes the operator's certificate.
#[derive(Args, Debug)]
pub struct TaskArgs {
    /// start, stop or status.
    #[arg(value_enum)]
    action: TaskAction,
    #[command(flatten)]
    net: CommonArgs,
    /// How long to wait for the planner's answer, ms.
    #[arg(long, default_value_t = 3000)]
    wait_ms: u64,
}

/// Runs `auvms task`.
pub fn run(a: TaskArgs) -> anyhow::Result<()> {
    let keys = a.net.keys()?;
    let action = match a.action {
        TaskAction::Start => "start",
        TaskAction::Stop => "stop",
        TaskAction::Status => "status",
    };
    super::with_operator_session(&a.net, |session| async move {
        let wait = Duration::from_millis(a.wait_ms);
        let reply = crate::launch::switch::task(&session, &keys, action, wait).await?;
        if !reply.ok {
            bail!("{}", reply.message);
        }
        let phase = reply.phase.as_deref().unwrap_or("-");
        println!(
            "{}: task {}, phase {phase}, {:.3} of {:.3} m of its path",
            reply.message, reply.task, reply.path_m, reply.path_length_m
        );
        Ok(())
    })
}
