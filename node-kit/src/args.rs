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
    /// Secure tether: TLS with mutual authentication and the key table's access control, with
    /// the certificates `auvms certs --out DIR` made. Every endpoint is then tls/HOST:PORT
    /// [default: connect to tls/127.0.0.1:7447; a peer listens on tls/127.0.0.1:0].
    #[arg(long, value_name = "DIR")]
    pub secure: Option<PathBuf>,
    /// With --secure: the certificate of DIR to use (DIR/NAME.pem, DIR/NAME.key) [default: the
    /// component's own: vehicle-sim, planner, recorder, predictor-<id>, operator for ps, switch
    /// and play, viewer for view, router for up].
    #[arg(long, value_name = "NAME", requires = "secure")]
    pub cert: Option<String>,
    /// The certificate a component uses under --secure unless --cert names another (set by
    /// the command, see [`CommonArgs::as_component`]).
    #[arg(skip)]
    pub default_cert: Option<String>,
}

impl CommonArgs {
    /// The robot's keys.
    pub fn keys(&self) -> anyhow::Result<Keys> {
        Keys::new(&self.robot).map_err(|e| anyhow::anyhow!("--robot: {e}"))
    }

    /// These flags, for a component whose own certificate is `cert` (under --secure, unless
    /// --cert names another).
    pub fn as_component(&self, cert: impl Into<String>) -> Self {
        Self {
            default_cert: Some(cert.into()),
            ..self.clone()
        }
    }

    /// The certificate this component uses under --secure.
    pub fn cert_name(&self) -> anyhow::Result<String> {
        (self.cert.clone())
            .or_else(|| self.default_cert.clone())
            .ok_or_else(|| {
                anyhow::anyhow!("--secure: give the certificate to use with --cert NAME")
            })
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
        let secure = self.secure.is_some();
        let (default_listen, default_connect) = if secure {
            ("tls/127.0.0.1:0", crate::secure::DEFAULT_SECURE_ENDPOINT)
        } else {
            ("tcp/127.0.0.1:0", DEFAULT_ENDPOINT)
        };
        let listen: Vec<String> = if !self.listen.is_empty() {
            self.listen.clone()
        } else if self.zenoh_config.is_none() && self.mode == Mode::Peer {
            vec![default_listen.into()]
        } else {
            Vec::new()
        };
        let connect: Vec<String> = if !self.connect.is_empty() {
            self.connect.clone()
        } else if self.zenoh_config.is_none() && self.listen.is_empty() {
            vec![default_connect.into()]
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
        if let Some(dir) = &self.secure {
            for e in &self.listen {
                crate::secure::check_tls_endpoint("--listen", e)?;
            }
            for e in &self.connect {
                crate::secure::check_tls_endpoint("--connect", e)?;
            }
            let dir = crate::secure::CertDir::open(dir)?;
            let what = (self.zenoh_config.as_ref()).map_or_else(
                || "zenoh configuration".to_string(),
                |p| format!("--zenoh-config {}", p.display()),
            );
            // Refuses any non-TLS endpoint the file brought.
            crate::secure::apply(&mut cfg, &dir, &self.cert_name()?, &self.keys()?, &what)?;
        }
        Ok(cfg)
    }
}

fn set(cfg: &mut zenoh::Config, key: &str, value: &str) -> anyhow::Result<()> {
    cfg.insert_json5(key, value)
        .map_err(|e| anyhow::anyhow!("zenoh configuration {key} = {value}: {e}"))
}
