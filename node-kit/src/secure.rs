//! A secure tether: Zenoh's TLS transport with mutual authentication, the certificates that
//! `auvms certs` writes, and the access control of the key table
//! ([`protocol::acl::access_control`]) in every session.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use protocol::acl::{Role, PREDICTOR_PREFIX};
use protocol::Keys;

/// The endpoint a secure `auvms up` listens on by default, and secure components connect to.
pub const DEFAULT_SECURE_ENDPOINT: &str = "tls/127.0.0.1:7447";

/// The file name of the project CA's certificate in a certificate directory.
pub const CA_FILE: &str = "ca.pem";

/// A certificate directory (`ca.pem`, `<name>.pem` and `<name>.key`), checked.
#[derive(Debug, Clone)]
pub struct CertDir {
    dir: PathBuf,
}

impl CertDir {
    /// Opens `dir`: it must exist and hold a readable `ca.pem`.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let meta = std::fs::metadata(dir).map_err(|e| {
            anyhow::anyhow!(
                "--secure {}: {e} (make the certificates with `auvms certs --out {}`)",
                dir.display(),
                dir.display()
            )
        })?;
        if !meta.is_dir() {
            bail!(
                "--secure {}: not a directory (give the directory `auvms certs --out DIR` wrote)",
                dir.display()
            );
        }
        // Absolute (children and routers may run elsewhere), as the user named it.
        let dir =
            std::path::absolute(dir).with_context(|| format!("--secure {}", dir.display()))?;
        let d = Self { dir };
        read_pem(&d.dir.join(CA_FILE), "CERTIFICATE")?;
        Ok(d)
    }

    /// The directory (absolute).
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// The CA's certificate.
    pub fn ca(&self) -> PathBuf {
        self.dir.join(CA_FILE)
    }

    /// The certificate of `name` (without its key: a remote role's), checked.
    pub fn certificate(&self, name: &str) -> anyhow::Result<PathBuf> {
        let cert = self.dir.join(format!("{name}.pem"));
        read_pem(&cert, "CERTIFICATE").map_err(|e| self.advice(e, name))?;
        Ok(cert)
    }

    /// The certificate and key of `name`, both checked: readable PEM, the key not readable by
    /// group or others.
    pub fn identity(&self, name: &str) -> anyhow::Result<(PathBuf, PathBuf)> {
        let cert = self.dir.join(format!("{name}.pem"));
        let key = self.dir.join(format!("{name}.key"));
        read_pem(&cert, "CERTIFICATE").map_err(|e| self.advice(e, name))?;
        check_key_mode(&key).map_err(|e| self.advice(e, name))?;
        read_pem(&key, "PRIVATE KEY").map_err(|e| self.advice(e, name))?;
        Ok((cert, key))
    }

    /// `e`, with how to make the certificate `name` when it is missing.
    fn advice(&self, e: anyhow::Error, name: &str) -> anyhow::Error {
        let text = format!("{e:#}");
        if !text.contains("No such file") {
            return e;
        }
        let d = self.dir.display();
        match name.strip_prefix(PREDICTOR_PREFIX) {
            Some(id) => anyhow::anyhow!(
                "{text}: no certificate for predictor '{id}': add it with `auvms certs --out {d} \
                 --add predictor:{id}`"
            ),
            None => anyhow::anyhow!(
                "{text}: no certificate '{name}' (`auvms certs --out DIR` makes one for every \
                 role; --cert names one of them)"
            ),
        }
    }

    /// The predictor ids of the directory's `predictor-<id>.pem` certificates, sorted.
    pub fn predictor_ids(&self) -> anyhow::Result<Vec<String>> {
        let entries = std::fs::read_dir(&self.dir)
            .with_context(|| format!("cannot list {}", self.dir.display()))?;
        let mut ids = Vec::new();
        for e in entries {
            let e = e.with_context(|| format!("cannot list {}", self.dir.display()))?;
            let name = e.file_name();
            let Some(stem) = name.to_str().and_then(|n| n.strip_suffix(".pem")) else {
                continue;
            };
            if let (true, Ok(Role::Predictor(id))) =
                (stem.starts_with(PREDICTOR_PREFIX), Role::parse(stem))
            {
                ids.push(id);
            }
        }
        ids.sort();
        Ok(ids)
    }
}

/// Reads a PEM file and checks it holds a block whose label ends with `label`.
fn read_pem(path: &Path, label: &str) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    let ok = text
        .lines()
        .any(|l| l.starts_with("-----BEGIN ") && l.trim_end().ends_with(&format!("{label}-----")));
    if !ok {
        bail!("{}: not a PEM {label}", path.display());
    }
    Ok(())
}

/// A private key readable by group or others is refused.
fn check_key_mode(path: &Path) -> anyhow::Result<()> {
    let meta = std::fs::metadata(path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            bail!(
                "{}: the private key is readable by others (mode {mode:o}): chmod 600 {}",
                path.display(),
                path.display()
            );
        }
    }
    #[cfg(not(unix))]
    let _ = meta;
    Ok(())
}

/// Zenoh's `transport/link/tls` section of a secure session: its certificate for both
/// directions, mutual authentication against the CA, server names checked, a link closed when
/// its certificate expires.
pub fn tls_section(ca: &Path, cert: &Path, key: &Path) -> serde_json::Value {
    let p = |p: &Path| p.to_string_lossy().into_owned();
    serde_json::json!({
        "root_ca_certificate": p(ca),
        "listen_certificate": p(cert),
        "listen_private_key": p(key),
        "connect_certificate": p(cert),
        "connect_private_key": p(key),
        "enable_mtls": true,
        "verify_name_on_connect": true,
        "close_link_on_expiration": true,
    })
}

/// Refuses an endpoint that is not TLS.
pub fn check_tls_endpoint(flag: &str, endpoint: &str) -> anyhow::Result<()> {
    if !endpoint.starts_with("tls/") {
        bail!(
            "{flag} {endpoint}: under --secure every endpoint is tls/HOST:PORT (e.g. {}); a \
             non-TLS link would bypass the certificates and the access control",
            DEFAULT_SECURE_ENDPOINT
        );
    }
    Ok(())
}

/// The endpoints of `section` (`listen/endpoints` or `connect/endpoints`) that a session of
/// `cfg` uses: endpoints may be given per mode, and only the session's own mode counts.
pub fn session_endpoints(cfg: &zenoh::Config, section: &str) -> Vec<String> {
    let mode: String = (cfg.get_json("mode").ok())
        .and_then(|m| serde_json::from_str(&m).ok())
        .unwrap_or_else(|| "peer".to_string());
    let mut found = Vec::new();
    if let Ok(json) = cfg.get_json(section) {
        let mut v: serde_json::Value = serde_json::from_str(&json).unwrap_or_default();
        if let Some(for_mode) = v.get(&mode).cloned() {
            v = for_mode;
        } else if v.is_object() {
            v = serde_json::Value::Null;
        }
        endpoints_in(&v, &mut found);
    }
    found
}

/// Every endpoint string in a configuration value (a list, or lists per mode).
fn endpoints_in(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| endpoints_in(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| endpoints_in(x, out)),
        _ => {}
    }
}

/// Makes `cfg` secure: TLS links only, with mutual authentication by the certificate `cert`
/// of `dir` against the directory's CA (server names checked, a link closed when its
/// certificate expires), and the key table's access control for every role of the directory.
/// Refuses any non-TLS endpoint already in `cfg`, naming `what` (the file it came from).
pub fn apply(
    cfg: &mut zenoh::Config,
    dir: &CertDir,
    cert: &str,
    keys: &Keys,
    what: &str,
) -> anyhow::Result<()> {
    let role = Role::parse(cert).map_err(|e| anyhow::anyhow!("--cert {cert}: {e}"))?;
    for section in ["listen/endpoints", "connect/endpoints"] {
        for e in session_endpoints(cfg, section) {
            check_tls_endpoint(&format!("{what} {section}"), &e)?;
        }
    }
    let (cert_file, key_file) = dir.identity(&role.cert_name())?;
    let set = |cfg: &mut zenoh::Config, key: &str, value: &str| {
        cfg.insert_json5(key, value)
            .map_err(|e| anyhow::anyhow!("zenoh configuration {key}: {e}"))
    };
    set(cfg, "transport/link/protocols", "[\"tls\"]")?;
    let tls = tls_section(&dir.ca(), &cert_file, &key_file);
    set(cfg, "transport/link/tls", &tls.to_string())?;
    let roles = Role::all(&dir.predictor_ids()?);
    let acl = protocol::acl::access_control(keys, &roles);
    set(cfg, "access_control", &acl.to_string())?;
    Ok(())
}

/// TLS connections this process refused (a peer without a certificate of the tether's CA, with
/// an expired one, or failing the handshake otherwise).
static REFUSED_PEERS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The second (since the epoch) a refused peer was last said.
static LAST_SAID_S: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// How many TLS connections this process has refused so far.
pub fn refused_peers() -> u64 {
    REFUSED_PEERS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Zenoh's TLS listener reports a failed handshake as a warning with advice about open
/// files that does not apply; [`RefusedPeerLayer`] says it instead.
fn is_refused_handshake(meta: &tracing::Metadata<'_>) -> bool {
    meta.target() == "zenoh_link_tls::unicast" && *meta.level() == tracing::Level::WARN
}

/// Whether an event is one [`RefusedPeerLayer`] reports (for the standard error layer to
/// leave out).
pub fn is_refused_peer_event(meta: &tracing::Metadata<'_>) -> bool {
    is_refused_handshake(meta)
}

/// A tracing layer that counts every TLS connection Zenoh's listener refused and says so on
/// standard error, with the transport's reason: `refused a TLS peer: peer sent no
/// certificates`. Add it with [`refused_peer_layer`], which lets only those events reach it.
pub struct RefusedPeerLayer;

/// [`RefusedPeerLayer`] behind a filter that passes only the TLS link's warnings. Unfiltered,
/// a layer is interested in every event, which would switch on every `trace!` of Zenoh's hot
/// paths in the process.
pub fn refused_peer_layer<S>() -> impl tracing_subscriber::Layer<S>
where
    S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
{
    use tracing_subscriber::Layer;
    RefusedPeerLayer.with_filter(
        tracing_subscriber::filter::Targets::new()
            .with_target("zenoh_link_tls::unicast", tracing::Level::WARN),
    )
}

struct MessageText(String);

impl tracing::field::Visit for MessageText {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for RefusedPeerLayer {
    fn on_event(
        &self,
        event: &tracing::Event<'_>,
        _ctx: tracing_subscriber::layer::Context<'_, S>,
    ) {
        if !is_refused_handshake(event.metadata()) {
            return;
        }
        let mut text = MessageText(String::new());
        event.record(&mut text);
        let Some(reason) = text
            .0
            .strip_suffix(". Hint: increase the system open file limit.")
        else {
            // Another warning of the TLS link: shown as it is.
            eprintln!("warning: TLS: {}", text.0);
            return;
        };
        let n = REFUSED_PEERS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        // A peer that retries, or floods, is said at most once a second.
        let now_s = crate::epoch_ns() / 1_000_000_000;
        if LAST_SAID_S.swap(now_s, std::sync::atomic::Ordering::Relaxed) != now_s {
            eprintln!(
                "refused a TLS peer ({n} so far): {reason} (a peer needs a certificate of this \
                 tether's CA that has not expired: `auvms certs`)"
            );
        }
    }
}
