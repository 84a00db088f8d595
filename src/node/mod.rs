//! The Zenoh processes: a thin shell per component over the core libraries. Each component's
//! `run` takes its options, an open Zenoh session and a shutdown signal, so that tests can call
//! it with their own session.

pub mod planner;
pub mod play;
pub mod predictor;
pub mod record;
pub mod up;
pub mod vehicle_sim;

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use protocol::{Header, Keys, SCHEMA_VERSION};
use zenoh::qos::{CongestionControl, Priority};

/// The endpoint `auvms up` listens on by default, and components connect to by default.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Peer: connects to the given endpoints and to the peers it learns of from them.
    Peer,
    /// Client: connects to a router (or a peer) only.
    Client,
}

/// The flags every component shares.
#[derive(Args, Debug, Clone)]
pub struct CommonArgs {
    /// Robot id: the key space is auvms/<robot>/...
    #[arg(long, default_value = "spir")]
    pub robot: String,
    /// Zenoh endpoint(s) to connect to, e.g. tcp/192.0.2.10:7447 [default: tcp/127.0.0.1:7447
    /// unless --listen is given].
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh endpoint(s) to listen on [default: tcp/127.0.0.1:0, a free loopback port].
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh session mode.
    #[arg(long, value_enum, default_value = "peer")]
    pub mode: Mode,
    /// A Zenoh configuration file (JSON5, see configs/zenoh/); the flags above override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl CommonArgs {
    /// The robot's keys.
    pub fn keys(&self) -> anyhow::Result<Keys> {
        Keys::new(&self.robot).map_err(|e| anyhow::anyhow!("--robot: {e}"))
    }

    /// The Zenoh configuration: the file if given, then mode, endpoints and scouting from the
    /// flags. Multicast scouting is off unless the file turns it on.
    pub fn zenoh_config(&self) -> anyhow::Result<zenoh::Config> {
        let mut cfg = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| anyhow::anyhow!("--zenoh-config {}: {e}", path.display()))?,
            None => {
                let mut c = zenoh::Config::default();
                set(&mut c, "scouting/multicast/enabled", "false")?;
                c
            }
        };
        let mode = match self.mode {
            Mode::Peer => "\"peer\"",
            Mode::Client => "\"client\"",
        };
        set(&mut cfg, "mode", mode)?;
        let listen: Vec<String> = if !self.listen.is_empty() {
            self.listen.clone()
        } else if self.zenoh_config.is_none() && self.mode == Mode::Peer {
            vec!["tcp/127.0.0.1:0".into()]
        } else {
            Vec::new()
        };
        let connect: Vec<String> = if !self.connect.is_empty() {
            self.connect.clone()
        } else if self.zenoh_config.is_none() && self.listen.is_empty() {
            vec![DEFAULT_ENDPOINT.into()]
        } else {
            Vec::new()
        };
        if !listen.is_empty() {
            set(
                &mut cfg,
                "listen/endpoints",
                &serde_json::to_string(&listen)?,
            )?;
        }
        if !connect.is_empty() {
            set(
                &mut cfg,
                "connect/endpoints",
                &serde_json::to_string(&connect)?,
            )?;
            // Keep trying while the other side starts.
            set(&mut cfg, "connect/timeout_ms", "-1")?;
        }
        Ok(cfg)
    }
}

fn set(cfg: &mut zenoh::Config, key: &str, value: &str) -> anyhow::Result<()> {
    cfg.insert_json5(key, value)
        .map_err(|e| anyhow::anyhow!("zenoh configuration {key} = {value}: {e}"))
}

/// Opens a Zenoh session, with an error that says what to do when a port is taken.
pub async fn open_session(
    cfg: zenoh::Config,
    listen_flag_hint: bool,
) -> anyhow::Result<zenoh::Session> {
    match zenoh::open(cfg).await {
        Ok(s) => Ok(s),
        Err(e) => {
            let text = e.to_string();
            if listen_flag_hint && (text.contains("in use") || text.contains("AddrInUse")) {
                bail!(
                    "cannot listen: {text}. Another auvms (or Zenoh router) already uses that \
                     port: pass --listen tcp/127.0.0.1:<free port> to start a separate system, or \
                     --connect <endpoint> to join the running one"
                );
            }
            Err(anyhow::anyhow!("cannot open the Zenoh session: {text}"))
        }
    }
}

/// Caps the threads of Zenoh's own runtimes on these 2-core machines, unless the user set
/// ZENOH_RUNTIME. Call before any session opens.
pub fn cap_zenoh_threads() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // Before any thread is spawned (first thing in main).
        std::env::set_var("ZENOH_RUNTIME", "(rx: (worker_threads: 1))");
    }
}

/// The tokio runtime of a component: one worker thread.
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// Ends this process when its parent dies (Linux `PR_SET_PDEATHSIG`), for components that
/// `auvms up` spawned.
pub fn die_with_parent(parent_pid: u32) {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_PDEATHSIG) takes a signal number and changes only this process's
    // own parent-death signal; getppid has no preconditions.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        if libc::getppid() as u32 != parent_pid {
            // The parent died before the prctl took effect.
            libc::_exit(0);
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = parent_pid;
}

/// Which clock a run follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClockKind {
    /// 20 Hz of wall time; a missing command is held and counted.
    Realtime,
    /// Step k+1 only once the command for step k has arrived: deterministic, as fast as the
    /// loop allows.
    Lockstep,
}

impl ClockKind {
    /// As spelt on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Realtime => "realtime",
            Self::Lockstep => "lockstep",
        }
    }
}

/// Nanoseconds since the Unix epoch.
pub fn epoch_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// A message source: id, incarnation and sequence numbers.
#[derive(Debug)]
pub struct Source {
    id: String,
    incarnation: u64,
    seq: AtomicU64,
}

impl Source {
    /// A source with a fresh incarnation id.
    pub fn new(id: &str) -> anyhow::Result<Self> {
        protocol::validate_chunk("component id", id).map_err(anyhow::Error::msg)?;
        let incarnation = epoch_ns() ^ (u64::from(std::process::id()) << 40);
        Ok(Self {
            id: id.to_string(),
            incarnation,
            seq: AtomicU64::new(0),
        })
    }

    /// The id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The next header for step `k` stamped `stamp_ns`.
    pub fn header(&self, k: u64, stamp_ns: u64) -> Header {
        Header {
            schema: SCHEMA_VERSION,
            k,
            stamp_ns,
            source: self.id.clone(),
            incarnation: self.incarnation,
            seq: self.seq.fetch_add(1, Ordering::Relaxed),
        }
    }
}

/// The run's clock for stamps: wall-clock epoch time in realtime, start epoch + k dT in
/// lockstep.
#[derive(Debug, Clone, Copy)]
pub struct Stamps {
    /// Which clock.
    pub kind: ClockKind,
    /// Epoch ns at step 0.
    pub start_ns: u64,
    /// Period, ns.
    pub dt_ns: u64,
}

impl Stamps {
    /// The stamp of step `k` (now, in realtime).
    pub fn at(&self, k: u64) -> u64 {
        match self.kind {
            ClockKind::Realtime => epoch_ns(),
            ClockKind::Lockstep => self.start_ns + k * self.dt_ns,
        }
    }
}

/// Declares a publisher on the control path: express, real-time priority, blocking congestion
/// control (never drop a control message).
pub async fn control_publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .express(true)
        .priority(Priority::RealTime)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare a publisher on {key}: {e}"))
}

/// Declares a publisher for status and telemetry (data priority).
pub async fn data_publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .priority(Priority::Data)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare a publisher on {key}: {e}"))
}

/// Publishes a message, logging (not failing on) a transport error.
pub async fn put<M: protocol::Message>(publisher: &zenoh::pubsub::Publisher<'_>, msg: &M) {
    if let Err(e) = publisher.put(protocol::encode(msg)).await {
        tracing::warn!(key = %publisher.key_expr(), "publish failed: {e}");
    }
}

/// A shutdown signal: resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut term = match signal(SignalKind::terminate()) {
            Ok(s) => s,
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
                return;
            }
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// A short pause used while waiting for peers.
pub const POLL: Duration = Duration::from_millis(20);

/// Records a dropped message and logs it at most once a second per kind.
pub fn drop_message(
    counter: &mut protocol::DropCounter,
    kind: protocol::DropKind,
    key: &str,
    why: &dyn std::fmt::Display,
) {
    if counter.record(kind, std::time::Instant::now()) {
        tracing::warn!(%key, "dropped a message ({kind:?}): {why}");
    }
}
