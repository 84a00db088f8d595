//! `auvms view`: the channels a recording holds, live, over the Foxglove WebSocket protocol
//! (the `foxglove` crate's server), so that Foxglove or Lichtblick shows a running system.
//!
//! Subscribe-only: the server advertises no capability (no client publishing, services,
//! parameters or assets) and has no authentication, so it listens on loopback unless told
//! otherwise. What each sample becomes is [`crate::live::LiveView`]'s; this is the shell:
//!
//! - The Zenoh callback only checks the payload's size and hands the key and the
//!   reference-counted payload to a bounded queue (a full queue is a counted drop), so that
//!   the view never slows the publishers (the control path's are blocking ones).
//! - A thread decodes, derives the frames and logs to the server's channels. Logging never
//!   blocks: each client has a queue of `client_backlog` messages from which the oldest is
//!   dropped when a client falls behind (and a client whose control queue fills is
//!   disconnected), so a stuck client holds at most `client_backlog` messages of at most
//!   `max_payload_bytes` each.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use foxglove::{Context, PartialMetadata, RawChannel, Schema};
use protocol::Keys;

use crate::live::{ChannelSpec, LiveCounts, LiveDrop, LiveLimits, LiveMessage, LiveView};

/// The address the live view listens on unless told otherwise.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// The default of [`ViewOptions::client_backlog`]: about 1.5 s of a run's messages, so that a
/// stuck viewer holds at most 256 x [`crate::live::DEFAULT_MAX_PAYLOAD_BYTES`] (16 MiB) in
/// the view, besides what its socket buffers.
pub const DEFAULT_CLIENT_BACKLOG: usize = 256;

/// Options of the live view.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// Where the WebSocket server listens (port 0: a free one).
    pub addr: SocketAddr,
    /// The key expression to show (`auvms/<robot>/**`).
    pub keys: String,
    /// The robot's name, for the server's name.
    pub robot: String,
    /// Messages the logging thread may fall behind by before one is dropped (and counted).
    pub queue: usize,
    /// Messages queued per WebSocket client before its oldest are dropped.
    pub client_backlog: usize,
    /// Channel and payload-size bounds.
    pub limits: LiveLimits,
    /// Component id (liveliness token `alive/view/<id>`).
    pub id: String,
    /// The vehicle-manipulator whose frames to derive from each `vehicle/state`; `None`: none.
    pub frames: Option<kinematics::Auvms>,
}

/// What a live view did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ViewReport {
    /// Sent, advertised and dropped by the view's core.
    pub counts: LiveCounts,
    /// Dropped because the logging thread fell behind.
    pub queue_dropped: u64,
}

/// The line that tells the user where to connect.
pub fn connect_line(addr: SocketAddr) -> String {
    format!(
        "live view: ws://{addr} (Foxglove or Lichtblick: Open connection -> Foxglove WebSocket)"
    )
}

/// At most one warning a second per reason, with how many were not logged.
#[derive(Default)]
struct Throttle {
    /// Per reason: when it was last logged, and how many since.
    last: HashMap<LiveDrop, (Instant, u64)>,
}

impl Throttle {
    fn warn(&mut self, why: LiveDrop, key: &str) {
        let now = Instant::now();
        match self.last.get_mut(&why) {
            Some((at, n)) if now.duration_since(*at) < Duration::from_secs(1) => *n += 1,
            last => {
                let suppressed = last.map_or(0, |(_, n)| *n);
                tracing::warn!(
                    key,
                    suppressed,
                    "live view: dropped a message: {}",
                    why.describe()
                );
                self.last.insert(why, (now, 0));
            }
        }
    }
}

type Item = (Arc<str>, zenoh::bytes::ZBytes);

/// The logging thread's side: the view's core and the server's channels.
struct Feed {
    view: LiveView,
    context: Arc<Context>,
    channels: HashMap<String, Arc<RawChannel>>,
    throttle: Throttle,
}

impl Feed {
    fn send(
        context: &Arc<Context>,
        channels: &mut HashMap<String, Arc<RawChannel>>,
        m: LiveMessage,
    ) {
        if let Some(spec) = m.new_channel {
            let ChannelSpec {
                topic,
                schema_name,
                schema_encoding,
                schema,
                message_encoding,
                metadata,
            } = spec;
            let built = context
                .channel_builder(topic.clone())
                .schema(Schema::new(schema_name, schema_encoding, schema))
                .message_encoding(message_encoding)
                .metadata(metadata)
                .build_raw();
            match built {
                Ok(ch) => {
                    channels.insert(topic, ch);
                }
                Err(e) => tracing::warn!(topic, "live view: cannot make the channel: {e}"),
            }
        }
        if let Some(ch) = channels.get(m.topic) {
            ch.log_with_meta(m.payload, PartialMetadata::with_log_time(m.log_time_ns));
        }
    }

    fn handle(&mut self, key: &str, payload: &[u8]) {
        let (context, channels) = (&self.context, &mut self.channels);
        let r = self
            .view
            .handle(key, payload, |m| Self::send(context, channels, m));
        if let Err(why) = r {
            self.throttle.warn(why, key);
        }
    }

    fn spawn(
        mut self,
        rx: Receiver<Item>,
        stop: Arc<AtomicBool>,
    ) -> anyhow::Result<JoinHandle<LiveCounts>> {
        let body = move || {
            loop {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok((key, payload)) => self.handle(&key, &payload.to_bytes()),
                    Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Acquire) => break,
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
            self.view.counts()
        };
        let thread = std::thread::Builder::new().name("live-view".into());
        thread
            .spawn(body)
            .context("cannot start the live view's thread")
    }
}

/// The subscriber's callback: refuses an oversize payload (counted), hands over the key
/// (shared through a bounded cache) and the payload as received; a full queue is a counted
/// drop. It never waits.
fn hand_over(
    tx: SyncSender<Item>,
    max_payload_bytes: usize,
    oversize: Arc<AtomicU64>,
    dropped: Arc<AtomicU64>,
    max_keys: usize,
) -> impl FnMut(zenoh::sample::Sample) + Send + Sync + 'static {
    let mut known: HashMap<String, Arc<str>> = HashMap::new();
    move |sample| {
        if sample.payload().len() > max_payload_bytes {
            oversize.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let key = sample.key_expr().as_str();
        let shared = match known.get(key) {
            Some(k) => k.clone(),
            None => {
                let k: Arc<str> = Arc::from(key);
                if known.len() < max_keys {
                    known.insert(key.to_string(), k.clone());
                }
                k
            }
        };
        if tx.try_send((shared, sample.payload().clone())).is_err() {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Serves the live view until `shutdown`; `listening` is told the address once the server
/// listens, the subscriber is declared and the liveliness token is up.
pub async fn run(
    opts: ViewOptions,
    session: &zenoh::Session,
    keys: &Keys,
    listening: impl FnOnce(SocketAddr),
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<ViewReport> {
    let context = Context::new();
    let server = foxglove::WebSocketServer::new()
        .context(&context)
        .name(format!("auvms {}", opts.robot))
        .bind(opts.addr.ip().to_string(), opts.addr.port())
        .message_backlog_size(opts.client_backlog.max(1))
        .start()
        .await
        .map_err(|e| {
            anyhow::anyhow!(
                "cannot serve the live view on {}: {e} (pass --foxglove HOST:PORT with a free \
                 port)",
                opts.addr
            )
        })?;
    let addr = SocketAddr::new(opts.addr.ip(), server.port());
    let (tx, rx) = sync_channel::<Item>(opts.queue.max(1));
    let oversize = Arc::new(AtomicU64::new(0));
    let dropped = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let feed = Feed {
        view: LiveView::new(opts.frames.clone(), opts.limits),
        context: context.clone(),
        channels: HashMap::new(),
        throttle: Throttle::default(),
    };
    let worker = feed.spawn(rx, stop.clone())?;
    let callback = hand_over(
        tx,
        opts.limits.max_payload_bytes,
        oversize.clone(),
        dropped.clone(),
        opts.limits.max_channels.saturating_mul(2),
    );
    let subscriber = session
        .declare_subscriber(opts.keys.clone())
        .callback_mut(callback)
        .await
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {}: {e}", opts.keys))?;
    let _token = session
        .liveliness()
        .declare_token(
            node_kit::Source::new(&opts.id)?.token_key(keys, protocol::Component::View.as_str()),
        )
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    listening(addr);
    shutdown.await;
    if let Err(e) = subscriber.undeclare().await {
        tracing::warn!("undeclaring the subscriber: {e}");
    }
    stop.store(true, Ordering::Release);
    let counts = worker
        .join()
        .map_err(|_| anyhow::anyhow!("the live view's thread panicked"))?;
    let stopping = server.stop();
    if tokio::time::timeout(Duration::from_secs(2), stopping.wait())
        .await
        .is_err()
    {
        tracing::warn!("the WebSocket server did not stop within 2 s");
    }
    let mut counts = counts;
    counts.oversize += oversize.load(Ordering::Relaxed);
    let report = ViewReport {
        counts,
        queue_dropped: dropped.load(Ordering::Relaxed),
    };
    if report.queue_dropped > 0 {
        tracing::warn!(
            dropped = report.queue_dropped,
            "the live view fell behind: messages dropped"
        );
    }
    Ok(report)
}
