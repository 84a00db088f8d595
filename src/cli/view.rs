//! `auvms view`: a running system, live, in Foxglove or Lichtblick.

use std::net::SocketAddr;

use clap::Args;
use node_kit::shutdown_signal;
use protocol::Component;
use recorder::live::{LiveLimits, DEFAULT_MAX_CHANNELS, DEFAULT_MAX_PAYLOAD_BYTES};
use recorder::node::view::{self, ViewOptions, DEFAULT_CLIENT_BACKLOG};

use super::{run_component, ComponentArgs};

/// Serve a running system live over the Foxglove WebSocket protocol: the channels a recording
/// holds (one per key, with its JSON Schema) and the frames derived from each vehicle state,
/// for Foxglove or Lichtblick (Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765).
///
/// Subscribe-only (no publishing, services, parameters or assets from the viewer). The server
/// has NO authentication: anyone who reaches the address sees the data, so it listens on
/// loopback unless --foxglove names another address.
#[derive(Args, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    base: ComponentArgs,
    /// Address of the WebSocket server (no authentication: keep it on loopback unless the
    /// network is trusted; port 0 picks a free port).
    #[arg(long, value_name = "ADDR", default_value = view::DEFAULT_ADDR)]
    foxglove: SocketAddr,
    /// Messages the view may fall behind by before a message is dropped (and counted).
    #[arg(long, default_value_t = 4096)]
    queue: usize,
    /// Messages queued per viewer before its oldest are dropped (a slow viewer loses
    /// messages, it never slows the view).
    #[arg(long, value_name = "MESSAGES", default_value_t = DEFAULT_CLIENT_BACKLOG)]
    client_backlog: usize,
    /// Channels shown at most; messages on further keys are counted and dropped.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_CHANNELS)]
    max_channels: usize,
    /// Payloads larger than this are counted and dropped, bytes.
    #[arg(long, value_name = "BYTES", default_value_t = DEFAULT_MAX_PAYLOAD_BYTES)]
    max_payload_bytes: usize,
    /// Component id.
    #[arg(long, default_value = "view")]
    id: String,
}

/// Runs `auvms view`.
pub fn run(a: ViewArgs) -> anyhow::Result<()> {
    let (scn, keys) = a.base.start()?;
    protocol::validate_chunk("--id", &a.id).map_err(|e| anyhow::anyhow!("{e}"))?;
    if !a.foxglove.ip().is_loopback() {
        eprintln!(
            "warning: the live view listens on {} without authentication: anyone who reaches \
             it sees the run",
            a.foxglove
        );
    }
    let opts = ViewOptions {
        addr: a.foxglove,
        keys: keys.all(),
        robot: a.base.net.robot.clone(),
        queue: a.queue,
        client_backlog: a.client_backlog,
        limits: LiveLimits {
            max_channels: a.max_channels,
            max_payload_bytes: a.max_payload_bytes,
        },
        id: a.id.clone(),
        frames: Some(scn.system()?),
    };
    run_component(
        &a.base.net,
        None,
        Component::View,
        &a.id,
        |session| async move {
            let listening = |addr| println!("{}", view::connect_line(addr));
            let r = view::run(opts, &session, &keys, listening, shutdown_signal()).await?;
            let c = r.counts;
            eprintln!(
                "live view: sent {} messages and {} derived frames on {} channels; dropped {} \
             ({} oversize, {} on unknown keys, {} invalid, {} beyond the channel limit, {} \
             behind)",
                c.messages,
                c.frames,
                c.channels,
                c.dropped() + r.queue_dropped,
                c.oversize,
                c.unknown_key,
                c.invalid,
                c.over_channel_limit,
                r.queue_dropped
            );
            Ok(())
        },
    )
}
