//! Shared helpers of the workspace tests.
#![allow(dead_code)]
#![allow(clippy::expect_used, clippy::unwrap_used)]

pub mod bus;
pub mod fake;
pub mod procs;
pub mod up;

pub use up::{read_json, Up};

use std::path::PathBuf;
use std::process::{Child, Command, Output};
use std::sync::{PoisonError, RwLock, RwLockReadGuard, RwLockWriteGuard};

/// The one lock of the system tests. They run as threads of one process (one binary), and
/// those that run in real time or measure time would be disturbed by any other test on a
/// 2-core machine: such a test holds it alone (`let _one = common::serial();`), every other
/// test holds it shared (`let _any = common::parallel();`), so that a realtime test runs by
/// itself while the others run side by side. Hold the guard for the whole test.
static SERIAL: RwLock<()> = RwLock::new(());

/// The lock held alone: for a test that runs in real time or measures time.
pub fn serial() -> RwLockWriteGuard<'static, ()> {
    // A failed test poisons it; the next one runs all the same.
    SERIAL.write().unwrap_or_else(PoisonError::into_inner)
}

/// The lock held shared: for every other test.
pub fn parallel() -> RwLockReadGuard<'static, ()> {
    SERIAL.read().unwrap_or_else(PoisonError::into_inner)
}

/// A child process killed (and reaped) when dropped, so that a failing test leaves none.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    /// Kills it with -9 now and reaps it.
    pub fn kill9(mut self) {
        self.0.kill().unwrap();
        self.0.wait().unwrap();
    }

    /// Waits for it to exit (at most `timeout`: then kills it and fails with its standard
    /// error), and returns its output (of the streams that were piped).
    pub fn finish(mut self, timeout: std::time::Duration) -> Output {
        let deadline = std::time::Instant::now() + timeout;
        let exited = loop {
            match self.0.try_wait() {
                Ok(Some(_)) => break true,
                Ok(None) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                _ => {
                    let _ = self.0.kill();
                    break false;
                }
            }
        };
        // The child out of the guard, a placeholder in its place.
        let child = std::mem::replace(
            &mut self.0,
            Command::new("true").spawn().expect("a placeholder child"),
        );
        let out = child.wait_with_output().expect("output");
        assert!(exited, "timed out after {timeout:?}: {}", stderr(&out));
        out
    }
}

/// The workspace root (this package's manifest directory).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Whether this is a CI run (CI=true), where a missing prerequisite fails instead of skipping.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Whether python3 can import `modules` (comma-separated); when it cannot, the test skips
/// with the reason and how to `install` them, except under CI=true, where it fails.
pub fn python_has(modules: &str, install: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            !in_ci(),
            "CI=true and python3 cannot import {modules} (.ci/run installs them)"
        );
        println!("SKIP: python3 cannot import {modules} ({install})");
    }
    ok
}

/// The Zenoh that ROS 2 Jazzy and Kilted ship in rmw_zenoh.
pub const ROS_HOST_ZENOH: &str = "1.6.2";

/// Where `.ci/run` installs the Python package of [`ROS_HOST_ZENOH`] (put first on
/// PYTHONPATH), if it is there; when it is not, skips with the reason printed, except under
/// CI=true, where it fails.
pub fn ros_host_zenoh() -> Option<std::path::PathBuf> {
    let dir = workspace_root().join(format!("target/ros-zenoh-{ROS_HOST_ZENOH}"));
    let version = Command::new("python3")
        .env("PYTHONPATH", &dir)
        .args([
            "-c",
            "import importlib.metadata as m, zenoh; print(m.version('eclipse-zenoh'))",
        ])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if version.as_deref() == Some(ROS_HOST_ZENOH) {
        return Some(dir);
    }
    let install = format!(
        "python3 -m pip install --target {} --no-deps eclipse-zenoh=={ROS_HOST_ZENOH}",
        dir.display()
    );
    assert!(
        !in_ci(),
        "CI=true and eclipse-zenoh {ROS_HOST_ZENOH} is not in {} (.ci/run installs it: {install})",
        dir.display()
    );
    println!("SKIP: eclipse-zenoh {ROS_HOST_ZENOH} is not there ({install})");
    None
}

/// Whether zenohd (the Zenoh router) is on PATH; when it is not, `what` skips with the reason
/// printed, except under CI=true, where it fails.
pub fn has_zenohd(what: &str) -> bool {
    let ok = Command::new("zenohd")
        .arg("--help")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    let install = "cargo install zenohd --version =1.10.2 --locked";
    if !ok {
        assert!(
            !in_ci(),
            "CI=true and zenohd is not on PATH (.ci/run installs it: {install})"
        );
        println!("SKIP ({what}): zenohd is not on PATH ({install})");
    }
    ok
}

/// Starts zenohd with `args` and waits (up to 30 s) until it accepts connections on
/// 127.0.0.1:`port`.
pub fn zenohd(args: &[&std::ffi::OsStr], port: u16) -> Proc {
    let child = Command::new("zenohd")
        .args(args)
        .env("RUST_LOG", "warn")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .expect("zenohd starts");
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            std::time::Instant::now() < until,
            "zenohd does not listen on {port}"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    Proc(child)
}

/// A plain zenohd on a free loopback port (a ROS host's or BlueOS's router), and its endpoint.
pub fn plain_router() -> (Proc, String) {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let args = ["--listen", &endpoint, "--no-multicast-scouting"].map(std::ffi::OsStr::new);
    (zenohd(&args, port), endpoint)
}

/// The messages of one topic of a recording, decoded, in the file's order.
pub fn recorded<M: protocol::Message>(bytes: &[u8], topic: &str) -> Vec<M> {
    mcap::MessageStream::new(bytes)
        .expect("an MCAP file")
        .map(|m| m.expect("a message"))
        .filter(|m| m.channel.topic == topic)
        .map(|m| protocol::decode(&m.data).expect("decodes"))
        .collect()
}

/// A file of `../shared/data/` beside the workspace, or `None` (with the reason printed) when
/// it is absent. Under CI (CI=true) a missing file is a failure, never a skip.
pub fn shared_data(name: &str) -> Option<PathBuf> {
    let path = workspace_root()
        .parent()
        .map(|p| p.join("shared").join("data").join(name));
    match path {
        Some(p) if p.is_file() => Some(p),
        other => {
            let shown = other.map_or_else(|| "../shared/data".into(), |p| p.display().to_string());
            if in_ci() {
                panic!("CI=true and the shared data file {shown} is missing");
            }
            println!("SKIP: {shown} is absent (the shared data sits beside the workspace)");
            None
        }
    }
}

/// Runs the auvms binary with `args`.
pub fn auvms(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_auvms"))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("the auvms binary runs")
}

/// Runs the auvms binary with `args` and requires success (else fails with its standard error).
pub fn auvms_ok(args: &[&str]) -> Output {
    let out = auvms(args);
    assert!(out.status.success(), "auvms {args:?}: {}", stderr(&out));
    out
}

/// Runs `auvms <args> --json <json>`, requires success, and returns the `--json` it wrote.
pub fn auvms_json(args: &[&str], json: &std::path::Path) -> serde_json::Value {
    let mut all = args.to_vec();
    all.extend(["--json", json.to_str().expect("a UTF-8 path")]);
    auvms_ok(&all);
    read_json(json)
}

/// Runs `python3 -c <script> <args>`, requires success, and returns its standard output as
/// JSON.
pub fn python_json(script: &str, args: &[&str]) -> serde_json::Value {
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(out.status.success(), "python3: {}", stderr(&out));
    serde_json::from_slice(&out.stdout).expect("python3 prints JSON")
}

/// Standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `out` is a failure that says each of `says` on stderr, and is not a panic; returns its
/// stderr.
#[track_caller]
pub fn assert_fails_saying(out: &Output, says: &[&str]) -> String {
    let err = stderr(out);
    assert!(!out.status.success(), "expected a failure; stderr: {err}");
    for s in says {
        assert!(err.contains(s), "stderr should say {s:?}: {err}");
    }
    assert!(!err.contains("panicked"), "a panic, not an error: {err}");
    err
}

/// Standard output as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `out` is a success (else fails with its stderr) whose stdout says each of `says`; returns
/// its stdout.
#[track_caller]
pub fn assert_succeeds_saying(out: &Output, says: &[&str]) -> String {
    assert!(out.status.success(), "expected a success: {}", stderr(out));
    let text = stdout(out);
    for s in says {
        assert!(text.contains(s), "stdout should say {s:?}: {text}");
    }
    text
}

/// Waits for `child` for at most `timeout` (then kills it and fails), returning its output.
pub fn wait_output(child: Child, timeout: std::time::Duration) -> Output {
    Proc(child).finish(timeout)
}

/// A free TCP port on loopback.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("address")
        .port()
}

/// A free UDP port on loopback.
pub fn free_port_udp() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("address")
        .port()
}

/// A Zenoh session of the test itself, listening on a free loopback port (multicast scouting
/// off), with its runtime; the endpoint is what the processes under test `--connect` to.
pub struct TestSession {
    /// The runtime the session runs on.
    pub rt: tokio::runtime::Runtime,
    /// The session.
    pub session: zenoh::Session,
    /// Its endpoint, `tcp/127.0.0.1:<port>`.
    pub endpoint: String,
}

/// The one-thread runtime a test's session runs on.
fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("runtime")
}

impl TestSession {
    /// Opens it.
    pub fn listen() -> Self {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        Self::open("listen/endpoints", endpoint)
    }

    /// A session on a runtime of its own, with `endpoint` as its `which` endpoints.
    fn open(which: &str, endpoint: String) -> Self {
        let rt = runtime();
        let mut cfg = zenoh::Config::default();
        cfg.insert_json5("scouting/multicast/enabled", "false")
            .expect("config");
        cfg.insert_json5(which, &format!("[\"{endpoint}\"]"))
            .expect("config");
        let session = rt
            .block_on(async { zenoh::open(cfg).await })
            .expect("session");
        Self {
            rt,
            session,
            endpoint,
        }
    }

    /// Opens one that connects to `endpoint` (retrying until it is up, at most 30 s) and
    /// listens on no port.
    #[allow(dead_code)]
    pub fn connect(endpoint: &str) -> Self {
        let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
        let addr = endpoint.trim_start_matches("tcp/");
        while std::net::TcpStream::connect(addr).is_err() {
            assert!(
                std::time::Instant::now() < until,
                "nothing listens on {endpoint}"
            );
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        Self::open("connect/endpoints", endpoint.to_string())
    }

    /// A session of `cfg` on a runtime of its own (the endpoint: `endpoint`, for messages),
    /// or the error opening it.
    #[allow(dead_code)]
    pub fn with_config(cfg: zenoh::Config, endpoint: &str) -> Result<Self, String> {
        let rt = runtime();
        let session = rt
            .block_on(async { zenoh::open(cfg).await })
            .map_err(|e| e.to_string())?;
        Ok(Self {
            rt,
            session,
            endpoint: endpoint.to_string(),
        })
    }

    /// A subscriber with a deep queue.
    pub fn subscribe(
        &self,
        key: &str,
    ) -> zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>> {
        self.rt
            .block_on(async {
                self.session
                    .declare_subscriber(key.to_string())
                    .with(zenoh::handlers::FifoChannel::new(100_000))
                    .await
            })
            .expect("subscriber")
    }

    /// Closes it.
    pub fn close(self) {
        let _ = self.rt.block_on(async { self.session.close().await });
    }
}

impl TestSession {
    /// Whether a liveliness token on `key` appears within `timeout`.
    pub fn wait_alive(&self, key: &str, timeout: std::time::Duration) -> bool {
        let until = std::time::Instant::now() + timeout;
        self.rt.block_on(async {
            while std::time::Instant::now() < until {
                if let Ok(replies) = self.session.liveliness().get(key.to_string()).await {
                    if replies.recv_async().await.is_ok() {
                        return true;
                    }
                }
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            }
            false
        })
    }
}

/// A lockstep `up` of `secs` on robot `robot`, recorded into `rec`; extra flags appended.
/// Returns the recording.
pub fn up_recorded(robot: &str, rec: &std::path::Path, secs: &str, extra: &[&str]) -> Vec<u8> {
    let up = Up::new(robot)
        .lockstep()
        .duration(secs)
        .record(rec)
        .args(extra);
    let out = up.output();
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::read(rec).expect("the recording written")
}

/// [`up_recorded`] without flags into `name` in a temporary directory of its own; returns the
/// directory (removed when dropped), the recording's path and the recording.
pub fn recorded_in_temp(
    robot: &str,
    name: &str,
    secs: &str,
) -> (tempfile::TempDir, PathBuf, Vec<u8>) {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join(name);
    let bytes = up_recorded(robot, &rec, secs, &[]);
    (dir, rec, bytes)
}

/// Rewrites the recording `src` as a recording of schema version 1 would hold it (the shape
/// before the viewer rules: `header.stamp_ns`, rotations and tables as arrays of arrays
/// without `row_len`, absent optional fields as `null`), into `dst`; returns the messages
/// rewritten. Readers must still read such files.
#[allow(dead_code)]
pub fn downgrade_to_v1(src: &std::path::Path, dst: &std::path::Path) -> usize {
    use serde_json::{json, Value};
    let bytes = std::fs::read(src).unwrap();
    let rec = recorder::read_recording(&src.display().to_string(), &bytes).unwrap();
    let nest = |v: &mut Value, n: usize| {
        let flat: Vec<Value> = v.as_array().unwrap().clone();
        *v = Value::Array(flat.chunks(n).map(|c| Value::Array(c.to_vec())).collect());
    };
    let mut w = mcap::WriteOptions::new()
        .profile("auvms")
        .create(std::io::BufWriter::new(std::fs::File::create(dst).unwrap()))
        .unwrap();
    w.write_metadata(&mcap::records::Metadata {
        name: "auvms".into(),
        metadata: rec.metadata.clone(),
    })
    .unwrap();
    let mut channels = std::collections::BTreeMap::new();
    let mut rewritten = 0;
    for (seq, m) in rec.messages.iter().enumerate() {
        let typed = m
            .schema
            .as_deref()
            .filter(|s| protocol::MESSAGE_TYPES.contains(s));
        let data = match typed {
            Some(type_name) => {
                let mut v: Value = serde_json::from_slice(&m.data).unwrap();
                let h = v["header"].as_object_mut().unwrap();
                let stamp = h.remove("stamp").unwrap();
                let ns = stamp["sec"].as_u64().unwrap() * 1_000_000_000
                    + stamp["nsec"].as_u64().unwrap();
                h.insert("stamp_ns".into(), json!(ns));
                h.insert("schema".into(), json!(1));
                for field in ["vehicle_rotation", "rotation", "ee_rotation"] {
                    if v.get(field).is_some_and(Value::is_array) {
                        nest(&mut v[field], 3);
                    }
                }
                for field in ["steps", "rmse"] {
                    if type_name.starts_with("Forecast")
                        && v.get(field).is_some_and(Value::is_array)
                    {
                        nest(&mut v[field], 6);
                        v.as_object_mut().unwrap().remove("row_len");
                    }
                }
                if type_name == "Disturbance" {
                    for field in ["sample_step", "sample_t_secs", "nu"] {
                        v.as_object_mut()
                            .unwrap()
                            .entry(field)
                            .or_insert(Value::Null);
                    }
                }
                rewritten += 1;
                serde_json::to_vec(&v).unwrap()
            }
            None => m.data.clone(),
        };
        let key = (m.topic.clone(), m.schema.clone());
        let id = *channels.entry(key).or_insert_with(|| {
            let schema_id = match &m.schema {
                Some(name) => w.add_schema(name, "jsonschema", b"{}").unwrap(),
                None => 0,
            };
            let encoding = if m.schema.is_some() { "json" } else { "" };
            w.add_channel(schema_id, &m.topic, encoding, &Default::default())
                .unwrap()
        });
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: seq as u32,
                log_time: m.log_time_ns,
                publish_time: m.publish_time_ns,
            },
            &data,
        )
        .unwrap();
    }
    w.finish().unwrap();
    rewritten
}

/// The resident set size of process `pid`, KiB.
#[allow(dead_code)]
pub fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The fields of a lockstep run that must not change under an attack.
pub const SAME_UNDER_ATTACK: &[&str] = &[
    "pos_mean_mm",
    "pos_std_mm",
    "ang_mean_deg",
    "ang_std_deg",
    "steps",
    "limit_violations",
    "guard_trips",
    "missed_ticks",
    "fallback_ticks",
    "safe_stops",
    "fresh_ticks",
    "reanchored_ticks",
    "shifted_ticks",
    "arm_stopped_ticks",
];

/// The control figures of a run, in its `--json` (`up`, `sweep`, `report`, `evaluate`).
pub const FIGURES: [&str; 4] = ["pos_mean_mm", "pos_std_mm", "ang_mean_deg", "ang_std_deg"];

/// The control figures of `a` and `b` are the same, bit for bit.
pub fn assert_same_figures(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    for f in FIGURES {
        let (x, y) = (a[f].as_f64(), b[f].as_f64());
        let bits = |v: Option<f64>| {
            v.unwrap_or_else(|| panic!("{f} {what}: {a}\n{b}"))
                .to_bits()
        };
        assert_eq!(bits(x), bits(y), "{f} {what}: {x:?} vs {y:?}");
    }
}

/// The control figures of an in-process run, as its `--json` would hold them.
pub fn figures_of(m: &auvms::lab::closed_loop::RunMetrics) -> serde_json::Value {
    serde_json::json!({
        "pos_mean_mm": m.pos_mean_mm,
        "pos_std_mm": m.pos_std_mm,
        "ang_mean_deg": m.ang_mean_deg,
        "ang_std_deg": m.ang_std_deg,
    })
}

/// Every one of `fields` of a run's `--json` `m` is 0.
pub fn assert_zero(m: &serde_json::Value, fields: &[&str], what: &str) {
    for f in fields {
        assert_eq!(m[*f], 0, "{what}: {f} in {m}");
    }
}

/// A counter of a run's `--json`.
pub fn n(m: &serde_json::Value, field: &str) -> u64 {
    m[field]
        .as_u64()
        .unwrap_or_else(|| panic!("{field} in {m}"))
}

/// Every field of [`SAME_UNDER_ATTACK`] is the same in `clean` and `attacked`.
pub fn assert_same_run(clean: &serde_json::Value, attacked: &serde_json::Value, what: &str) {
    for f in SAME_UNDER_ATTACK {
        assert_eq!(
            clean[*f], attacked[*f],
            "{f} under {what}: clean {clean}\nattacked {attacked}"
        );
    }
}

/// A Zenoh client configuration for `endpoint` in plain TCP; it gives up connecting after 3 s.
pub fn tcp_client(endpoint: &str) -> zenoh::Config {
    let mut cfg = zenoh::Config::default();
    let set = |cfg: &mut zenoh::Config, k: &str, v: String| cfg.insert_json5(k, &v).unwrap();
    set(&mut cfg, "mode", "\"client\"".into());
    set(&mut cfg, "scouting/multicast/enabled", "false".into());
    set(&mut cfg, "connect/endpoints", format!("[\"{endpoint}\"]"));
    set(&mut cfg, "connect/timeout_ms", "3000".into());
    set(
        &mut cfg,
        "connect/retry",
        "{ period_init_ms: 50, period_max_ms: 200 }".into(),
    );
    cfg
}

/// A Zenoh client configuration for `endpoint` over TLS with the CA `ca` and, if given, the
/// certificate and key it presents (mutual authentication); it gives up connecting after 3 s.
pub fn tls_client(
    endpoint: &str,
    ca: &std::path::Path,
    identity: Option<(&std::path::Path, &std::path::Path)>,
) -> zenoh::Config {
    let mut cfg = tcp_client(endpoint);
    let set = |cfg: &mut zenoh::Config, k: &str, v: String| cfg.insert_json5(k, &v).unwrap();
    let q = |p: &std::path::Path| serde_json::to_string(p.to_str().unwrap()).unwrap();
    set(&mut cfg, "transport/link/tls/root_ca_certificate", q(ca));
    if let Some((cert, key)) = identity {
        set(&mut cfg, "transport/link/tls/connect_certificate", q(cert));
        set(&mut cfg, "transport/link/tls/connect_private_key", q(key));
        set(&mut cfg, "transport/link/tls/enable_mtls", "true".into());
    }
    cfg
}
