//! `auvms play`: a recording sent again on its keys.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use node_kit::{shutdown_signal, with_session, CommonArgs};
use recorder::node::play::{self, PlayOptions};

use super::progress_bar;
use crate::recording::read_recording_file;

/// Send a recording's messages again on their keys (open loop), on their recorded timing or
/// scaled: for a viewer, another tool, or a predictor under test that only listens. Connects
/// to a running system (tcp/127.0.0.1:7447) unless told otherwise.
///
/// Messages go out on their recorded keys (`--robot` does not change them); `--remap` moves
/// them, e.g. `--remap auvms/spir=auvms/replay`, so that a live system is not disturbed. On a
/// secure tether (`--secure DIR`) the operator's certificate may publish only in the replay
/// sandbox `auvms/<robot>-replay/**` of the robot `--robot` names (its access control):
/// `--robot spir --remap auvms/spir=auvms/spir-replay`.
#[derive(Args, Debug)]
pub struct PlayArgs {
    /// The recording (.mcap).
    file: PathBuf,
    #[command(flatten)]
    net: CommonArgs,
    /// Speed factor on the recorded timing (2 = twice as fast).
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    speed: f64,
    /// Start again at the end, until stopped (Ctrl-C).
    #[arg(long = "loop")]
    looped: bool,
    /// Skip the first SECS of the recording (by publish time).
    #[arg(long, value_name = "SECS")]
    start: Option<f64>,
    /// Stop SECS after the recording's start (by publish time).
    #[arg(long, value_name = "SECS")]
    end: Option<f64>,
    /// Only the topics that intersect this key expression, e.g. 'auvms/*/disturbance'
    /// [default: every recorded key].
    #[arg(long, value_name = "SELECTOR")]
    keys: Option<String>,
    /// Send topics under FROM under TO instead, e.g. auvms/spir=auvms/replay (repeat the
    /// flag for several; the first that applies wins).
    #[arg(long, value_name = "FROM=TO")]
    remap: Vec<recorder::Remap>,
    /// Seconds to wait for a subscriber to any played key before the first message.
    #[arg(long, default_value_t = 2.0, value_name = "SECS")]
    wait: f64,
}

/// Runs `auvms play`.
pub fn run(a: PlayArgs) -> anyhow::Result<()> {
    let (name, rec) = read_recording_file(&a.file)?;
    let opts = PlayOptions {
        speed: a.speed,
        looped: a.looped,
        window: recorder::PlayWindow {
            start_secs: a.start,
            end_secs: a.end,
        },
        keys: a.keys.clone(),
        remap: a.remap.clone(),
        wait_for_subscriber: std::time::Duration::from_secs_f64(a.wait.max(0.0)),
    };
    let items = play::plan(&rec, &opts)?;
    if items.is_empty() {
        bail!(
            "{name}: nothing to play ({} messages; none in the --start/--end window that --keys selects)",
            rec.messages.len()
        );
    }
    let span_secs = items.last().map_or(0.0, |i| i.offset_ns as f64 * 1e-9);
    let looping = if a.looped { ", looping" } else { "" };
    eprintln!(
        "auvms play: {name}: {} messages over {span_secs:.1} s at {}x{looping}",
        items.len(),
        a.speed
    );
    let pb = progress_bar(items.len() as u64, "play", "messages");
    with_session(
        &a.net
            .as_component(protocol::acl::Role::Operator.cert_name()),
        |session| async move {
            let progress = |n| pb.set_position(n);
            let r = play::run(&rec, &items, &opts, &session, shutdown_signal(), progress).await;
            pb.finish_and_clear();
            let r = r?;
            eprintln!(
                "played {} messages in {} pass{}{}",
                r.published,
                r.passes,
                if r.passes == 1 { "" } else { "es" },
                if r.interrupted { " (stopped)" } else { "" }
            );
            Ok(())
        },
    )
}
