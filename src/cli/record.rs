//! `auvms record`: every sample on the robot's keys into an MCAP file.

use std::path::PathBuf;

use clap::Args;
use node_kit::{shutdown_signal, with_session, CommonArgs};
use recorder::node::record::{self, RecordOptions};

use super::{ChildArgs, ScenarioArgs};

/// Record every sample on the robot's keys into an MCAP file (Foxglove and the Python mcap
/// library read it).
#[derive(Args, Debug)]
pub struct RecordArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    net: CommonArgs,
    /// Output file [default: recordings/<robot>-<UTC time>.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    out: Option<PathBuf>,
    /// Key expression to record [default: auvms/<robot>/**].
    #[arg(long, value_name = "SELECTOR")]
    keys: Option<String>,
    /// Messages the writer may fall behind by before a message is dropped (and counted).
    #[arg(long, default_value_t = 65_536)]
    queue: usize,
    /// Component id.
    #[arg(long, default_value = "recorder")]
    id: String,
    /// The flags the session was started with, for the metadata (`up` passes the user's, as
    /// its children get one resolved scenario file instead).
    #[arg(long, hide = true, allow_hyphen_values = true)]
    session_flags: Option<String>,
    #[command(flatten)]
    child: ChildArgs,
}

/// Runs `auvms record`.
pub fn run(a: RecordArgs) -> anyhow::Result<()> {
    a.child.bind();
    let scn = a.scenario.scenario()?;
    let keys = a.net.keys()?;
    let out = (a.out.clone()).unwrap_or_else(|| record::default_path(&a.net.robot));
    let metadata = [
        ("auvms_version", env!("CARGO_PKG_VERSION").to_string()),
        ("git_commit", env!("AUVMS_GIT_COMMIT").to_string()),
        ("robot", a.net.robot.clone()),
        ("configuration", toml::to_string(&scn).unwrap_or_default()),
        (
            "scenario_flags",
            (a.session_flags.clone()).unwrap_or_else(|| a.scenario.to_flags().join(" ")),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let opts = RecordOptions {
        out: out.clone(),
        keys: a.keys.clone().unwrap_or_else(|| keys.all()),
        queue: a.queue,
        metadata,
        id: a.id.clone(),
        frames: Some(scn.system()?),
    };
    with_session(&a.net.clone(), |session| async move {
        let _logs = node_kit::log::publish_logs(&session, &keys, "recorder", &a.id).await?;
        let r = record::run(opts, &session, &keys, shutdown_signal()).await?;
        let s = r.stats;
        eprintln!(
            "recorded {} messages ({} raw, {} derived frames, {} bytes, {} channels) into {}; {} dropped",
            s.messages, s.raw_messages, s.frames, s.bytes, s.channels, out.display(), r.dropped
        );
        Ok(())
    })
}
