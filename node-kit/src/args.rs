//! The flags every component shares, and the Zenoh configuration they make.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use protocol::Keys;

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
    /// Zenoh endpoint(s) to listen on [default: tcp/127.0.0.1:0, a free loopback port; `up`:
    /// tcp/127.0.0.1:7447 unless --connect is given].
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

    /// Whether the session listens on an endpoint the user named (for the "port in use"
    /// advice).
    pub fn listens(&self) -> bool {
        !self.listen.is_empty()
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
