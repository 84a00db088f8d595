//! `auvms record`: every sample on the robot's keys into an MCAP file.

use std::path::PathBuf;

use clap::Args;
use node_kit::shutdown_signal;
use protocol::Component;
use recorder::node::record::{self, RecordOptions};

use super::{run_component, ComponentArgs};

/// Record every sample on the robot's keys into an MCAP file (Foxglove and the Python mcap
/// library read it).
#[derive(Args, Debug)]
pub struct RecordArgs {
    #[command(flatten)]
    base: ComponentArgs,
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
    /// The run's clock: realtime (log time = receive time) or lockstep (log time = the
    /// recorder's start + k dT from each message's step k, so that the recording plays at
    /// the speed of its sea however fast the run went).
    #[arg(long, value_enum, default_value = "realtime")]
    clock: node_kit::ClockKind,
    /// The flags the session was started with, for the metadata (`up` passes the user's, as
    /// its children get one resolved scenario file instead).
    #[arg(long, hide = true, allow_hyphen_values = true)]
    session_flags: Option<String>,
}

/// Runs `auvms record`.
pub fn run(a: RecordArgs) -> anyhow::Result<()> {
    let (scn, keys) = a.base.start()?;
    let out = (a.out.clone()).unwrap_or_else(|| record::default_path(&a.base.net.robot));
    let metadata = [
        ("auvms_version", env!("CARGO_PKG_VERSION").to_string()),
        ("git_commit", env!("AUVMS_GIT_COMMIT").to_string()),
        ("robot", a.base.net.robot.clone()),
        ("configuration", toml::to_string(&scn).unwrap_or_default()),
        (
            "scenario_flags",
            (a.session_flags.clone()).unwrap_or_else(|| a.base.scenario.to_flags().join(" ")),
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
        time_base: match a.clock {
            node_kit::ClockKind::Realtime => recorder::TimeBase::Receive,
            node_kit::ClockKind::Lockstep => recorder::TimeBase::Steps {
                start_ns: node_kit::epoch_ns(),
                dt_ns: (scn.timing.dt_secs * 1e9).round() as u64,
            },
        },
    };
    run_component(
        &a.base.net,
        Some(keys.clone()),
        Component::Recorder,
        &a.id,
        |session| async move {
            let r = record::run(opts, &session, &keys, shutdown_signal()).await?;
            let s = r.stats;
            let out = out.display();
            match &r.failure {
                None => {
                    eprintln!(
                "recorded {} messages ({} raw, {} derived frames, {} bytes, {} channels) into \
                 {out}; {} dropped, {} not written",
                s.messages, s.raw_messages, s.frames, s.bytes, s.channels, r.dropped, r.unwritten
            )
                }
                // Not an error of the process: the run went on, and the file is readable.
                Some(f) => eprintln!(
                    "recorded {} messages into {out}, then the recording failed{}: {} messages \
                 could not be written ({} after the failure or refused, {} dropped); the \
                 file is readable to its last complete chunk, and `auvms recover {out} \
                 FIXED.mcap` makes it complete",
                    s.messages_in_closed_chunks,
                    if f.disk_full {
                        " (the disk is full)"
                    } else {
                        ""
                    },
                    r.unwritten + r.dropped,
                    r.unwritten,
                    r.dropped
                ),
            }
            Ok(())
        },
    )
}
