//! `auvms up`: every component as its own OS process on one Zenoh session, a live summary, the
//! metrics table at the end, and a clean stop of every child (SIGTERM, then SIGKILL after
//! [`STOP_GRACE`], counted). The monitor also feeds what it receives to the stall detector
//! ([`super::stall`]). Each child is a direct
//! `auvms <subcommand>` process that gets one resolved scenario file (`--config`), the sea
//! (`--motion`), the robot and the endpoints to connect to.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use protocol::{
    decode, Forecast, ForecastScore, Keys, PlannerStatus, RecorderStatus, SimSummary, SimTruth,
    VehicleState,
};
use serde::Serialize;
use tokio::process::{Child, Command};

use node_kit::ClockKind;
use vehicle_sim::metrics::percentile;

use super::ps::ps;
use super::recorder_watch::{RecorderWatch, RecordingHealth};
use super::restart::{Decision, RestartPolicy, Restarts};
use super::stall::{Output, Part, StallEvent, StallRules, StallWatch, RECORDER_STATUS_PERIOD};
use crate::lab::closed_loop::RunMetrics;

/// The result of `up`, with the fields of `sweep --json` and the runtime's own.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UpMetrics {
    /// The fields of `sweep --json`.
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// Ticks whose command was missing.
    pub missed_ticks: u64,
    /// Steps planned on the fallback forecast.
    pub fallback_ticks: u64,
    /// Steps that ended in the safe command.
    pub safe_stops: u64,
    /// Messages dropped by the simulator and the planner.
    pub dropped_messages: u64,
    /// State publish to command arrival at the simulator, median, us.
    pub latency_p50_us: f64,
    /// State publish to command arrival at the simulator, 99th percentile, us.
    pub latency_p99_us: f64,
    /// State publish to command arrival at the simulator, maximum, us.
    pub latency_max_us: f64,
    /// Simulated ticks per second of wall time (the simulator's run, startup excluded).
    pub ticks_per_sec: f64,
    /// Steps planned on the selected stream's forecast for that step.
    pub fresh_ticks: u64,
    /// Steps planned on a late forecast's model re-anchored on the planner's own samples.
    pub reanchored_ticks: u64,
    /// Steps planned on a late forecast shifted (no usable model).
    pub shifted_ticks: u64,
    /// Ticks the simulator held the arm stopped for lack of a command.
    pub arm_stopped_ticks: u64,
    /// Commands the simulator dropped because they were not from the planner it is bound to.
    pub foreign_commands: u64,
    /// Forecasts the planner dropped because they were not from their stream's announced
    /// predictor.
    pub conflicting_sources: u64,
    /// Forecast streams the planner forgot to stay within its bound on tracked streams.
    pub evicted_streams: u64,
    /// Restarts of each component that exited during the run (`predictor`, `planner`,
    /// `recorder`, `view`), only those restarted.
    pub restarts: BTreeMap<String, u64>,
    /// Stall episodes of each component that had any (`vehicle-sim`, `planner`, `predictor`:
    /// the selected one, `recorder`): alive (its liveliness token held) but publishing nothing
    /// it owed for more than 2 periods (realtime: of its own outputs; lockstep: of wall time
    /// while the loop waited on it; the recorder: 2 of its 1 s status periods). The rules are
    /// in `src/launch/stall.rs`.
    pub stalls: BTreeMap<String, u64>,
    /// Children that had not exited within 1 s of their SIGTERM at the end of the session and
    /// were killed (SIGKILL), by component (as in `restarts`).
    pub killed_children: BTreeMap<String, u64>,
    /// Whether the run was stopped (Ctrl-C) before its end.
    pub interrupted: bool,
    /// The recording's errors (a full disk, dropped messages), from the recorder's status.
    #[serde(flatten)]
    pub recording: RecordingHealth,
}

impl UpMetrics {
    /// The faults of the run that `up --fail-on-faults` fails on, those that occurred, with
    /// their counts: missed ticks, safe stops, ticks with the arm stopped, stall episodes.
    pub fn faults(&self) -> Vec<(&'static str, u64)> {
        [
            ("missed ticks", self.missed_ticks),
            ("safe stops", self.safe_stops),
            ("arm-stopped ticks", self.arm_stopped_ticks),
            ("stalls", self.stalls.values().sum()),
        ]
        .into_iter()
        .filter(|(_, n)| *n > 0)
        .collect()
    }
}

/// How long a child has to exit after its SIGTERM before it is killed.
pub const STOP_GRACE: Duration = Duration::from_secs(1);

/// The simulator sends the target at step 0 and every 20 steps (`vehicle-sim/src/node.rs`).
const TARGET_EVERY_STEPS: u32 = 20;

/// How often `up` looks for stalls.
const STALL_CHECK: Duration = Duration::from_millis(10);

/// One predictor to start: its spec and id.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PredictorLaunch {
    /// `none`, `last`, `arP`.
    pub spec: predictor::PredictorSpec,
    /// Its id (default: the spec).
    pub id: String,
}

/// A predictor of the session: started by `up`, or expected to join over the network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SessionPredictor {
    /// A child process of `up`.
    Local(PredictorLaunch),
    /// No process: a predictor with this id joins from another host.
    Remote(String),
}

impl SessionPredictor {
    /// Its id.
    pub fn id(&self) -> &str {
        match self {
            Self::Local(p) => &p.id,
            Self::Remote(id) => id,
        }
    }
}

impl std::str::FromStr for PredictorLaunch {
    type Err = String;
    /// `SPEC` or `SPEC:ID` (`ar2`, `ar3:topside-ar3`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (spec, id) = s.split_once(':').unwrap_or((s, s));
        let spec: predictor::PredictorSpec = spec.parse().map_err(|e| format!("{e}"))?;
        let id = if id == s {
            spec.to_string()
        } else {
            id.to_string()
        };
        protocol::validate_chunk("predictor id", &id)?;
        Ok(Self { spec, id })
    }
}

/// Options of `up`.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// The auvms executable to start the components with.
    pub exe: PathBuf,
    /// The resolved scenario every component is started with (`--config FILE`).
    pub config_file: PathBuf,
    /// The sea (`--motion FILE`), if not the built-in one.
    pub motion: Option<PathBuf>,
    /// The user's scenario flags, for the recording's metadata.
    pub scenario_flags: String,
    /// Robot id.
    pub robot: String,
    /// Which clock.
    pub clock: ClockKind,
    /// Horizon N.
    pub horizon: usize,
    /// Predictors, local and remote; the planner starts on the first.
    pub predictors: Vec<SessionPredictor>,
    /// Lockstep with a remote predictor selected: how long to wait for it to join.
    pub remote_wait: Duration,
    /// Endpoints the children connect to (up's own listen endpoint, or --connect).
    pub child_connect: Vec<String>,
    /// A secure tether: the certificate directory every child is started with (`--secure
    /// DIR`; each child uses its own certificate of it).
    pub secure: Option<PathBuf>,
    /// Steps in the run (for the progress display).
    pub steps: u64,
    /// The control period (stalls are counted in it).
    pub period: Duration,
    /// The simulator's resend period of a waiting lockstep step (a restarted component has at
    /// least that long more before it can stall).
    pub resend: Duration,
    /// Draw the live summary.
    pub live: bool,
    /// Record the session into this file (the recorder starts first).
    pub record: Option<PathBuf>,
    /// Serve the session live over the Foxglove WebSocket protocol on this address (the live
    /// view starts before the components, like the recorder).
    pub foxglove: Option<std::net::SocketAddr>,
}

/// A child process of `up`, and how to start it again.
struct Proc {
    /// For messages: `predictor ar2`, `planner`, ...
    name: String,
    /// The component, as `--json`'s `restarts` counts it.
    kind: &'static str,
    args: Vec<String>,
    /// `None` while it waits for its restart (or after a clean exit).
    child: Option<Child>,
    restarts: Restarts,
    restart_at: Option<Instant>,
    /// When it was sent SIGTERM at the end of the session.
    term_sent: Option<Instant>,
    /// Killed for not exiting within [`STOP_GRACE`] of its SIGTERM.
    killed: u64,
}

impl Proc {
    /// Whether it is the simulator, whose exit ends the run.
    fn is_sim(&self) -> bool {
        self.kind == "vehicle-sim"
    }
}

fn spawn(
    opts: &UpOptions,
    name: &str,
    kind: &'static str,
    args: Vec<String>,
) -> anyhow::Result<Proc> {
    let child = start(opts, name, &args)?;
    Ok(Proc {
        name: name.to_string(),
        kind,
        args,
        child: Some(child),
        restarts: Restarts::new(RestartPolicy::default()),
        restart_at: None,
        term_sent: None,
        killed: 0,
    })
}

fn start(opts: &UpOptions, name: &str, args: &[String]) -> anyhow::Result<Child> {
    let mut cmd = Command::new(&opts.exe);
    cmd.args(command_line(opts, args, std::process::id()))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .kill_on_drop(true);
    cmd.spawn()
        .with_context(|| format!("cannot start {name} ({})", opts.exe.display()))
}

/// A child's whole command line (after the executable): its own arguments, then what every
/// child gets: the resolved scenario, the sea, the robot, the parent's pid, the endpoints and
/// the certificate directory.
fn command_line(opts: &UpOptions, args: &[String], parent_pid: u32) -> Vec<String> {
    let mut v: Vec<String> = args.to_vec();
    v.push("--config".into());
    v.push(opts.config_file.display().to_string());
    if let Some(m) = &opts.motion {
        v.push("--motion".into());
        v.push(m.display().to_string());
    }
    v.extend(["--robot".into(), opts.robot.clone()]);
    v.extend(["--parent-pid".into(), parent_pid.to_string()]);
    for e in &opts.child_connect {
        v.extend(["--connect".into(), e.clone()]);
    }
    if let Some(dir) = &opts.secure {
        v.extend(["--secure".into(), dir.display().to_string()]);
    }
    v
}

/// Sends SIGTERM to a child (once), noting when.
fn terminate(p: &mut Proc) {
    let Some(child) = p.child.as_ref() else {
        return;
    };
    if p.term_sent.is_some() {
        return;
    }
    if let Some(pid) = child.id() {
        // SAFETY: kill(2) on a child we started and have not reaped.
        unsafe {
            libc::kill(pid as i32, libc::SIGTERM);
        }
    }
    p.term_sent = Some(Instant::now());
}

/// Stops every child: SIGTERM, then SIGKILL (counted) for any that has not exited within
/// `grace` of its SIGTERM. A stopped (SIGSTOP) or wedged child does not hold the session up.
async fn stop_all(procs: &mut [Proc], grace: Duration) {
    for p in procs.iter_mut() {
        terminate(p);
    }
    for p in procs.iter_mut() {
        let Some(child) = p.child.as_mut() else {
            continue;
        };
        let sent = p.term_sent.unwrap_or_else(Instant::now);
        let left = (sent + grace).saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, child.wait()).await {
            Ok(status) => {
                let status = status.map_or_else(|e| e.to_string(), |s| s.to_string());
                tracing::info!(
                    child = %p.name,
                    %status,
                    stop_ms = sent.elapsed().as_millis() as u64,
                    "stopped"
                );
            }
            Err(_) => {
                tracing::warn!(
                    child = %p.name,
                    grace_ms = grace.as_millis() as u64,
                    "did not exit within {} ms of SIGTERM: killing it",
                    grace.as_millis()
                );
                let _ = child.kill().await;
                p.killed += 1;
            }
        }
        p.child = None;
    }
}

/// Waits until `component` has its liveliness token (for at most `wait`), failing at once if
/// its process `proc` (if any) has exited.
async fn wait_for_token(
    session: &zenoh::Session,
    keys: &Keys,
    (component, id): (&str, Option<&str>),
    mut proc: Option<&mut Proc>,
    wait: Duration,
    hint: &str,
) -> anyhow::Result<()> {
    let deadline = Instant::now() + wait;
    let what = proc.as_ref().map_or_else(
        || format!("{component} {}", id.unwrap_or("")),
        |p| p.name.clone(),
    );
    loop {
        let live = ps(session, keys, Duration::from_millis(200)).await?;
        if live
            .iter()
            .any(|(c, i)| c == component && id.is_none_or(|id| id == i))
        {
            return Ok(());
        }
        if let Some(p) = proc.as_mut() {
            if let Some(Ok(Some(status))) = p.child.as_mut().map(|c| c.try_wait()) {
                bail!(
                    "the {} exited ({status}) before it started: see its error above ({hint})",
                    p.name
                );
            }
        }
        if Instant::now() > deadline {
            bail!(
                "the {what} did not start within {} s ({hint})",
                wait.as_secs()
            );
        }
    }
}

/// The recorder's arguments, recording into `out`.
fn recorder_args(out: &std::path::Path, clock: &str) -> Vec<String> {
    vec![
        "record".to_string(),
        "--out".into(),
        out.display().to_string(),
        "--clock".into(),
        clock.to_string(),
    ]
}

/// One child to start: who (for messages), its kind, its own arguments.
#[derive(Debug, Clone, PartialEq, Eq)]
struct ChildCommand {
    name: String,
    kind: &'static str,
    args: Vec<String>,
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

/// Every child's own arguments, in start order: the recorder, the live view, the local
/// predictors, the planner, the simulator.
fn child_commands(opts: &UpOptions) -> Vec<ChildCommand> {
    let clock = opts.clock.as_str().to_string();
    let mut v = Vec::new();
    let mut push = |name: &str, kind: &'static str, args: Vec<String>| {
        v.push(ChildCommand {
            name: name.to_string(),
            kind,
            args,
        })
    };
    if let Some(out) = &opts.record {
        push("recorder", "recorder", recorder_args(out, &clock));
    }
    if let Some(addr) = opts.foxglove {
        let args = vec!["view".to_string(), "--foxglove".into(), addr.to_string()];
        push("live view", "view", args);
    }
    let predictor_steps = (opts.horizon + 2).to_string();
    for p in &opts.predictors {
        let SessionPredictor::Local(p) = p else {
            continue;
        };
        let args = [
            "predictor",
            "--model",
            &p.spec.to_string(),
            "--id",
            &p.id,
            "--steps",
            &predictor_steps,
            "--clock",
            &clock,
        ];
        push(&format!("predictor {}", p.id), "predictor", strings(&args));
    }
    let selected = &opts.predictors[0];
    let mut planner_args = strings(&[
        "planner",
        "--horizon",
        &opts.horizon.to_string(),
        "--predictor",
        selected.id(),
        "--clock",
        &clock,
    ]);
    if matches!(selected, SessionPredictor::Remote(_)) && opts.clock != ClockKind::Lockstep {
        // Realtime: the planner starts at once on its fallback and takes the remote stream
        // when it arrives.
        planner_args.extend(["--startup-timeout".to_string(), "0".into()]);
    }
    push("planner", "planner", planner_args);
    push("vehicle-sim", "vehicle-sim", strings(&["vehicle-sim", "--clock", &clock]));
    v
}

/// The hint for starting the selected remote predictor `id` on the topside host.
fn remote_hint(opts: &UpOptions, id: &str) -> String {
    // The endpoint a topside host connects to (an unspecified address: this host's).
    let listen = opts.child_connect.first().map_or_else(
        || "tcp/<onboard host>:7447".to_string(),
        |e| {
            e.replace("0.0.0.0", "<onboard host>")
                .replace("[::]", "<onboard host>")
        },
    );
    match &opts.secure {
        None => format!(
            "start it on the topside host: auvms predictor --model ar2 --id {id} --mode \
             client --connect {listen} --robot {} (and --listen tcp/0.0.0.0:7447 here)",
            opts.robot
        ),
        Some(dir) => format!(
            "start it on the topside host: auvms predictor --model ar2 --id {id} --mode \
             client --connect {listen} --robot {} --secure DIR, DIR holding ca.pem and \
             predictor-{id}.pem/.key from {} (and --listen tls/0.0.0.0:7447 here)",
            opts.robot,
            dir.display()
        ),
    }
}

/// Starts every child: the recorder and the live view first (and waits for their tokens, so
/// that nothing of the run is missed), the predictors, the planner, the simulator. In
/// lockstep with a remote predictor selected, the planner and the simulator start once that
/// predictor has joined (so that step 0 is planned on it, as in every lockstep run).
async fn start_children(
    opts: &UpOptions,
    session: &zenoh::Session,
    keys: &Keys,
) -> anyhow::Result<Vec<Proc>> {
    let mut procs = Vec::new();
    let token_wait = Duration::from_secs(15);
    for c in child_commands(opts) {
        if c.kind == "planner" {
            if let SessionPredictor::Remote(id) = &opts.predictors[0] {
                let hint = remote_hint(opts, id);
                if opts.clock == ClockKind::Lockstep {
                    eprintln!(
                        "auvms up: waiting up to {} s for the remote predictor '{id}' ({hint})",
                        opts.remote_wait.as_secs()
                    );
                    wait_for_token(
                        session,
                        keys,
                        ("predictor", Some(id)),
                        None,
                        opts.remote_wait,
                        &hint,
                    )
                    .await?;
                } else {
                    eprintln!("auvms up: planning on the fallback until the remote predictor '{id}' joins ({hint})");
                }
            }
        }
        let mut p = spawn(opts, &c.name, c.kind, c.args)?;
        let hint = match c.kind {
            "recorder" => "pass --no-record to run without it",
            "view" => "pass --foxglove HOST:PORT with a free port, or leave --foxglove out",
            _ => {
                procs.push(p);
                continue;
            }
        };
        wait_for_token(session, keys, (c.kind, None), Some(&mut p), token_wait, hint).await?;
        procs.push(p);
        if let (Some(addr), "view") = (opts.foxglove, c.kind) {
            eprintln!("{}", recorder::node::view::connect_line(addr));
        }
    }
    Ok(procs)
}

/// Looks after the children: a child other than the simulator that exits is logged, counted
/// and started again (on failure, with backoff, at most 5 times a minute); the recorder into
/// the next part of the session's file. Returns an error that ends the session, if any.
fn supervise(
    opts: &UpOptions,
    procs: &mut [Proc],
    parts: &mut u32,
    bar: &ProgressBar,
) -> Option<String> {
    let now = Instant::now();
    let say = |line: String| {
        if bar.is_hidden() {
            eprintln!("{line}");
        } else {
            bar.println(line);
        }
    };
    for p in procs.iter_mut() {
        let exited = match p.child.as_mut().map(|c| c.try_wait()) {
            Some(Ok(Some(status))) => Some(status),
            Some(Err(e)) => return Some(format!("cannot watch the {}: {e}", p.name)),
            _ => None,
        };
        if let Some(status) = exited {
            p.child = None;
            if p.is_sim() {
                return Some(format!(
                    "the vehicle-sim exited ({status}) before the run ended"
                ));
            }
            match p.restarts.exited(now, !status.success()) {
                Decision::RestartAt(at) => {
                    tracing::warn!(child = %p.name, %status, "exited: restarting");
                    say(format!(
                        "auvms up: the {} exited ({status}); restarting it in {} ms (restart {})",
                        p.name,
                        at.duration_since(now).as_millis(),
                        p.restarts.total()
                    ));
                    p.restart_at = Some(at);
                }
                Decision::LeaveStopped => {
                    say(format!(
                        "auvms up: the {} exited ({status}); not restarted",
                        p.name
                    ));
                }
                Decision::GiveUp { restarts } => {
                    return Some(format!(
                        "the {} exited ({status}) after {restarts} restarts within a minute: \
                         giving up (see its errors above)",
                        p.name
                    ));
                }
            }
        }
        if p.restart_at.is_some_and(|at| now >= at) {
            p.restart_at = None;
            if p.kind == "recorder" {
                // The next part of the session's recording: <name>.1.mcap, <name>.2.mcap, ...
                if let Some(out) = &opts.record {
                    *parts += 1;
                    let part = recorder::part_path(out, *parts);
                    say(format!(
                        "auvms up: recording the rest of the session into {}",
                        part.display()
                    ));
                    p.args = recorder_args(&part, opts.clock.as_str());
                }
            }
            match start(opts, &p.name, &p.args) {
                Ok(c) => p.child = Some(c),
                Err(e) => return Some(format!("{e:#}")),
            }
        }
    }
    None
}

/// Planner incarnations whose counters `up` sums (a flood of sources is not remembered).
const MAX_PLANNER_INCARNATIONS: usize = 64;

/// What `up` sees of the run.
struct Monitor {
    solve_us: Vec<f64>,
    step_us: Vec<f64>,
    last_status: Option<PlannerStatus>,
    /// The newest status of each planner incarnation: the run's counters are their sums.
    planners: BTreeMap<u64, PlannerStatus>,
    last_truth: Option<SimTruth>,
    missed: u64,
    score_line: BTreeMap<String, f64>,
    recording: RecorderWatch,
    /// The stall detector, fed the tokens and outputs received.
    stalls: StallWatch,
    keys: Keys,
}

/// Counters summed over every incarnation of the planner.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct PlannerCounts {
    fresh: u64,
    reanchored: u64,
    shifted: u64,
    fallback: u64,
    safe_stops: u64,
    guard_trips: u64,
    dropped: u64,
    conflicting: u64,
    evicted: u64,
}

impl Monitor {
    fn new(opts: &UpOptions, keys: &Keys) -> Self {
        let rules = StallRules {
            lockstep: opts.clock == ClockKind::Lockstep,
            period: opts.period,
            recorder_period: RECORDER_STATUS_PERIOD,
            // A restarted planner plans once it has the target, which a realtime simulator
            // sends every 20 steps, a lockstep one with every resend of a waiting step.
            newcomer_grace: opts.resend.max(opts.period * TARGET_EVERY_STEPS),
        };
        Self {
            solve_us: Vec::new(),
            step_us: Vec::new(),
            last_status: None,
            planners: BTreeMap::new(),
            last_truth: None,
            missed: 0,
            score_line: BTreeMap::new(),
            recording: RecorderWatch::default(),
            stalls: StallWatch::new(rules, opts.predictors[0].id()),
            keys: keys.clone(),
        }
    }

    /// The output a component published (for the stall detector).
    fn output(&mut self, out: Output<'_>, bar: &ProgressBar) {
        let events = self.stalls.output(out, Instant::now());
        self.report(events, bar);
    }

    /// A simulator's state.
    fn state(&mut self, bytes: &[u8], bar: &ProgressBar) {
        if let Ok(st) = decode::<VehicleState>(bytes) {
            self.output(Output::State { k: st.header.k }, bar);
        }
    }

    /// A predictor's forecast on `key`.
    fn forecast(&mut self, key: &str, bytes: &[u8], bar: &ProgressBar) {
        let Some(id) = self.keys.forecast_id(key) else {
            return;
        };
        if id != self.stalls.selected() {
            return;
        }
        if let Ok(f) = decode::<Forecast>(bytes) {
            let id = id.to_string();
            self.output(
                Output::Forecast {
                    id: &id,
                    k: f.header.k,
                },
                bar,
            );
        }
    }

    /// A liveliness token that appeared or went.
    fn token(&mut self, sample: &zenoh::sample::Sample, bar: &ProgressBar) {
        let key = sample.key_expr().as_str();
        let Some((component, id)) = self.keys.parse_alive(key) else {
            return;
        };
        let alive = sample.kind() == zenoh::sample::SampleKind::Put;
        let event = self.stalls.token(component, id, key, alive, Instant::now());
        self.report(event.into_iter().collect(), bar);
    }

    /// Looks for stalls.
    fn check_stalls(&mut self, bar: &ProgressBar) {
        let events = self.stalls.check(Instant::now());
        self.report(events, bar);
    }

    /// Who a part is, in messages, and the key it publishes on.
    fn subject(&self, part: Part, id: &str) -> (String, String) {
        match part {
            Part::Simulator => ("vehicle-sim".into(), self.keys.vehicle_state()),
            Part::Planner => ("planner".into(), self.keys.planner_status()),
            Part::Predictor => (format!("predictor {id}"), self.keys.forecast(id)),
            Part::Recorder => ("recorder".into(), self.keys.recorder_status()),
        }
    }

    /// Logs the start (a warning) and the end (info, and a line) of stall episodes.
    fn report(&self, events: Vec<StallEvent>, bar: &ProgressBar) {
        for e in events {
            match e {
                StallEvent::Started {
                    part,
                    id,
                    silent,
                    episodes,
                } => {
                    let (who, key) = self.subject(part, &id);
                    let silent_ms = silent.as_millis() as u64;
                    bar.suspend(|| {
                        tracing::warn!(
                            component = part.name(),
                            %key,
                            silent_ms,
                            episodes,
                            "STALL: the {who} is alive but has published nothing on {key} for \
                             {silent_ms} ms (stall {episodes} of the {})",
                            part.name()
                        );
                    });
                }
                StallEvent::Ended {
                    part,
                    id,
                    silent,
                    gone,
                } => {
                    let (who, key) = self.subject(part, &id);
                    let silent_ms = silent.as_millis() as u64;
                    let line = if gone {
                        format!(
                            "auvms up: the stalled {who} is gone after {silent_ms} ms without \
                             {key}"
                        )
                    } else {
                        format!(
                            "auvms up: the {who} published on {key} again after {silent_ms} ms: \
                             its stall ended"
                        )
                    };
                    tracing::info!(component = part.name(), %key, silent_ms, gone, "stall ended");
                    if bar.is_hidden() {
                        eprintln!("{line}");
                    } else {
                        bar.println(line);
                    }
                }
            }
        }
    }

    fn status(&mut self, bytes: &[u8]) -> bool {
        let Ok(st) = decode::<PlannerStatus>(bytes) else {
            return false;
        };
        self.solve_us.push(st.solve_time_us);
        self.step_us.push(st.step_time_us);
        let inc = st.header.incarnation;
        if self.planners.contains_key(&inc) || self.planners.len() < MAX_PLANNER_INCARNATIONS {
            let newer = self
                .planners
                .get(&inc)
                .is_none_or(|old| st.header.seq > old.header.seq);
            if newer {
                self.planners.insert(inc, st.clone());
            }
        }
        self.last_status = Some(st);
        true
    }

    fn counts(&self) -> PlannerCounts {
        let mut c = PlannerCounts::default();
        for s in self.planners.values() {
            c.fresh += s.fresh_ticks;
            c.reanchored += s.reanchored_ticks;
            c.shifted += s.shifted_ticks;
            c.fallback += s.fallback_ticks;
            c.safe_stops += s.safe_stops;
            c.guard_trips += s.guard_trips;
            c.dropped += s.dropped.total();
            c.conflicting += s.conflicting_sources;
            c.evicted += s.evicted_streams;
        }
        c
    }

    fn truth(&mut self, bytes: &[u8], bar: &ProgressBar) {
        if let Ok(t) = decode::<SimTruth>(bytes) {
            bar.set_position(t.header.k + 1);
            self.missed += u64::from(t.missed_tick);
            self.last_truth = Some(t);
        }
    }

    fn score(&mut self, bytes: &[u8]) {
        if let Ok(sc) = decode::<ForecastScore>(bytes) {
            if let Some(first) = sc.rmse.first() {
                self.score_line
                    .insert(sc.predictor_id.clone(), first.iter().sum::<f64>() / 6.0);
            }
        }
    }

    /// A recorder's status; a failure is shown at once (above the live line, or on stderr).
    fn recorder(&mut self, bytes: &[u8], bar: &ProgressBar) {
        if decode::<RecorderStatus>(bytes).is_ok() {
            self.output(Output::RecorderStatus, bar);
        }
        if let Some(warning) = self.recording.take(bytes) {
            let line = format!("auvms up: {warning}");
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
        }
    }

    /// The live summary line.
    fn line(&self) -> String {
        let p99 = percentile(&mut self.solve_us.clone(), 99.0);
        let (pos, ang) = self
            .last_truth
            .as_ref()
            .map_or((f64::NAN, f64::NAN), |t| (t.pos_error_mm, t.ang_error_deg));
        let src = self.last_status.as_ref().map_or("-".to_string(), |s| {
            format!("{} ({})", s.used_source, s.forecast_use)
        });
        let c = self.counts();
        let scores: Vec<String> = self
            .score_line
            .iter()
            .map(|(id, v)| format!("{id} {v:.4}"))
            .collect();
        let scores = if scores.is_empty() {
            "-".into()
        } else {
            scores.join(", ")
        };
        let rec = self
            .recording
            .note()
            .map_or_else(String::new, |n| format!(" | {n}"));
        let now: Vec<&str> = self.stalls.stalled_now().iter().map(|p| p.name()).collect();
        let stalled = if now.is_empty() {
            String::new()
        } else {
            format!(" (STALLED: {})", now.join(", "))
        };
        format!(
            "err {pos:.3} mm {ang:.4} deg | solve p99 {p99:.1} us | source {src} | missed {} | stalls {}{stalled} | re-anchored {} shifted {} fallbacks {} | 1-step forecast RMSE {scores}{rec}",
            self.missed, self.stalls.total(), c.reanchored, c.shifted, c.fallback
        )
    }

    /// The metrics of the run that ended with `sm`.
    fn metrics(
        mut self,
        opts: &UpOptions,
        sm: SimSummary,
        procs: &[Proc],
        interrupted: bool,
    ) -> UpMetrics {
        let c = self.counts();
        let mut restarts = BTreeMap::new();
        for p in procs.iter().filter(|p| p.restarts.total() > 0) {
            *restarts.entry(p.kind.to_string()).or_insert(0) += p.restarts.total();
        }
        let mut killed_children = BTreeMap::new();
        for p in procs.iter().filter(|p| p.killed > 0) {
            *killed_children.entry(p.kind.to_string()).or_insert(0) += p.killed;
        }
        UpMetrics {
            metrics: RunMetrics {
                horizon: opts.horizon,
                predictor: opts.predictors[0].id().to_string(),
                pos_mean_mm: sm.pos_mean_mm,
                pos_std_mm: sm.pos_std_mm,
                ang_mean_deg: sm.ang_mean_deg,
                ang_std_deg: sm.ang_std_deg,
                steps: sm.steps as usize,
                solve_p50_us: percentile(&mut self.solve_us, 50.0),
                solve_p99_us: percentile(&mut self.solve_us, 99.0),
                step_p50_us: percentile(&mut self.step_us, 50.0),
                step_p99_us: percentile(&mut self.step_us, 99.0),
                limit_violations: sm.limit_violations as usize,
                guard_trips: c.guard_trips,
                oracle_gain_share: None,
            },
            missed_ticks: sm.missed_ticks,
            fallback_ticks: c.fallback,
            safe_stops: c.safe_stops,
            dropped_messages: sm.dropped.total() + c.dropped,
            latency_p50_us: sm.latency_p50_us,
            latency_p99_us: sm.latency_p99_us,
            latency_max_us: sm.latency_max_us,
            ticks_per_sec: sm.ticks as f64 / sm.wall_secs,
            fresh_ticks: c.fresh,
            reanchored_ticks: c.reanchored,
            shifted_ticks: c.shifted,
            arm_stopped_ticks: sm.stopped_ticks,
            foreign_commands: sm.foreign_commands,
            conflicting_sources: c.conflicting,
            evicted_streams: c.evicted,
            restarts,
            stalls: self.stalls.episodes(),
            killed_children,
            interrupted,
            recording: self.recording.health(),
        }
    }
}

type Inbound =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

async fn subscribe(session: &zenoh::Session, key: String) -> anyhow::Result<Inbound> {
    (session.declare_subscriber(key.clone()).await)
        .map_err(|e| anyhow::anyhow!("subscribe {key}: {e}"))
}

/// How a session ended.
#[derive(Debug)]
pub struct UpOutcome {
    /// The run's metrics, when the simulator sent its summary (at the end of the run, or when
    /// it was stopped).
    pub metrics: Option<UpMetrics>,
    /// Whether it was stopped by a signal (Ctrl-C) before its end.
    pub interrupted: bool,
}

/// Runs the whole system until the simulator's summary, Ctrl-C or a failure that supervision
/// cannot mend (the simulator's exit before its summary, a child that keeps failing).
pub async fn run(
    opts: UpOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<UpOutcome> {
    tokio::pin!(shutdown);
    if opts.predictors.is_empty() {
        bail!("--predictor needs at least one predictor");
    }
    let statuses = subscribe(session, keys.planner_status()).await?;
    let truths = subscribe(session, keys.sim_truth()).await?;
    let summaries = subscribe(session, keys.sim_summary()).await?;
    let scores = subscribe(session, keys.forecast_score_all()).await?;
    let recorders = subscribe(session, keys.recorder_status()).await?;
    // For the stall detector: what the simulator and the predictors publish each step, and
    // who is alive.
    let states = subscribe(session, keys.vehicle_state()).await?;
    let forecasts = subscribe(session, keys.forecast_all()).await?;
    let tokens = (session
        .liveliness()
        .declare_subscriber(keys.alive_all())
        .history(true)
        .await)
        .map_err(|e| anyhow::anyhow!("liveliness subscriber {}: {e}", keys.alive_all()))?;
    let mut procs = tokio::select! {
        p = start_children(&opts, session, keys) => p?,
        _ = &mut shutdown => return Ok(UpOutcome { metrics: None, interrupted: true }),
    };
    let bar = if opts.live {
        let b = ProgressBar::new(opts.steps);
        if let Ok(style) = ProgressStyle::with_template("{bar:25.cyan/blue} {pos}/{len} {msg}") {
            b.set_style(style.progress_chars("=> "));
        }
        b
    } else {
        ProgressBar::hidden()
    };
    let mut mon = Monitor::new(&opts, keys);
    let mut summary: Option<SimSummary> = None;
    let mut redraw = tokio::time::interval(Duration::from_millis(250));
    let mut watch = tokio::time::interval(Duration::from_millis(50));
    let mut stall_check = tokio::time::interval(STALL_CHECK);
    stall_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let (mut failure, mut interrupted, mut parts) = (None::<String>, false, 0u32);
    loop {
        tokio::select! {
            // A Ctrl-C from the terminal reaches the children too: it is seen before their
            // exits, so that it ends the session rather than looking like a crash.
            biased;
            _ = &mut shutdown => {
                interrupted = true;
                break;
            }
            s = tokens.recv_async() => if let Ok(s) = s { mon.token(&s, &bar) },
            s = states.recv_async() => if let Ok(s) = s { mon.state(&s.payload().to_bytes(), &bar) },
            s = forecasts.recv_async() => if let Ok(s) = s {
                mon.forecast(s.key_expr().as_str(), &s.payload().to_bytes(), &bar)
            },
            s = statuses.recv_async() => if let Ok(s) = s {
                if mon.status(&s.payload().to_bytes()) {
                    if let Some((k, selected)) = mon.last_status.as_ref().map(|st| (st.header.k, st.selected_source.clone())) {
                        mon.output(Output::PlannerStatus { k, selected: &selected }, &bar);
                    }
                }
            },
            s = truths.recv_async() => if let Ok(s) = s { mon.truth(&s.payload().to_bytes(), &bar) },
            s = scores.recv_async() => if let Ok(s) = s { mon.score(&s.payload().to_bytes()) },
            s = recorders.recv_async() => if let Ok(s) = s { mon.recorder(&s.payload().to_bytes(), &bar) },
            s = summaries.recv_async() => if let Ok(s) = s {
                if let Ok(sm) = decode::<SimSummary>(&s.payload().to_bytes()) {
                    summary = Some(sm);
                    break;
                }
            },
            _ = watch.tick() => {
                failure = supervise(&opts, &mut procs, &mut parts, &bar);
                if failure.is_some() {
                    break;
                }
            }
            _ = stall_check.tick() => mon.check_stalls(&bar),
            _ = redraw.tick() => bar.set_message(mon.line()),
        }
    }
    bar.finish_and_clear();
    if interrupted && summary.is_none() {
        // Stop the simulator first: it sends the summary of the steps it ran (and exits within
        // STOP_GRACE, or is killed with the rest below).
        let mut sim_term = Instant::now();
        for p in procs.iter_mut().filter(|p| p.is_sim()) {
            terminate(p);
            sim_term = p.term_sent.unwrap_or(sim_term);
        }
        let grace = tokio::time::Instant::from_std(sim_term + STOP_GRACE);
        loop {
            tokio::select! {
                s = summaries.recv_async() => {
                    let Ok(s) = s else { break };
                    if let Ok(sm) = decode::<SimSummary>(&s.payload().to_bytes()) {
                        summary = Some(sm);
                        break;
                    }
                }
                s = statuses.recv_async() => if let Ok(s) = s { mon.status(&s.payload().to_bytes()); },
                _ = tokio::time::sleep_until(grace) => break,
            }
        }
    }
    if let Some(sm) = &summary {
        // The planner's last statuses may still be on their way.
        let last = sm.ticks.saturating_sub(1);
        let grace = tokio::time::Instant::now() + Duration::from_secs(1);
        while !interrupted && mon.last_status.as_ref().is_none_or(|x| x.header.k < last) {
            tokio::select! {
                s = statuses.recv_async() => {
                    let Ok(s) = s else { break };
                    if !mon.status(&s.payload().to_bytes()) { break }
                }
                _ = tokio::time::sleep_until(grace) => break,
            }
        }
        while let Ok(Some(s)) = statuses.try_recv() {
            mon.status(&s.payload().to_bytes());
        }
    }
    // Give the recorder the last messages, then stop everyone; it writes its summary on SIGTERM.
    if opts.record.is_some() {
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    stop_all(&mut procs, STOP_GRACE).await;
    if summary.is_none() {
        // A simulator that exited just as its grace ended: its summary may be here.
        while let Ok(Some(s)) = summaries.try_recv() {
            if let Ok(sm) = decode::<SimSummary>(&s.payload().to_bytes()) {
                summary = Some(sm);
            }
        }
    }
    // The recorder's last status, sent as it stopped, has its final counts.
    while let Ok(Some(s)) = recorders.try_recv() {
        mon.recorder(&s.payload().to_bytes(), &bar);
    }
    if let Some(out) = &opts.record {
        let more = match parts {
            0 => String::new(),
            n => format!(
                " and {n} further part{} ({} ...; every reader finds them from the first)",
                if n == 1 { "" } else { "s" },
                recorder::part_path(out, 1).display()
            ),
        };
        match mon.recording.note() {
            None => eprintln!("recorded the session into {}{more}", out.display()),
            Some(note) => eprintln!(
                "recorded the session into {}{more} ({note}; `auvms recover {} FIXED.mcap` makes a \
                 cut-off file complete)",
                out.display(),
                out.display()
            ),
        }
    }
    if let Some(f) = failure {
        bail!("{f}");
    }
    let metrics = summary.map(|sm| mon.metrics(&opts, sm, &procs, interrupted));
    Ok(UpOutcome {
        metrics,
        interrupted,
    })
}

#[cfg(test)]
mod golden;

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]

    use super::*;

    fn opts(clock: ClockKind) -> UpOptions {
        UpOptions {
            exe: PathBuf::from("auvms"),
            config_file: PathBuf::from("scenario.toml"),
            motion: None,
            scenario_flags: String::new(),
            robot: "spir".into(),
            clock,
            horizon: 3,
            predictors: vec![SessionPredictor::Local("ar2".parse().unwrap())],
            remote_wait: Duration::from_secs(30),
            child_connect: Vec::new(),
            secure: None,
            steps: 200,
            period: Duration::from_millis(50),
            resend: Duration::from_millis(200),
            live: false,
            record: None,
            foxglove: None,
        }
    }

    #[test]
    fn the_live_line_shows_the_stalls_and_who_is_stalled() {
        let keys = Keys::new("spir").unwrap();
        let o = opts(ClockKind::Realtime);
        let mut mon = Monitor::new(&o, &keys);
        let bar = ProgressBar::hidden();
        assert!(mon.line().contains("| stalls 0 |"), "{}", mon.line());
        let t0 = Instant::now();
        for (c, id) in [("vehicle-sim", "sim"), ("planner", "planner")] {
            let key = keys.alive(c, id, 1);
            mon.stalls.token(c, id, &key, true, t0);
        }
        mon.stalls.output(Output::State { k: 0 }, t0);
        let answer = Output::PlannerStatus {
            k: 0,
            selected: "ar2",
        };
        mon.stalls.output(answer, t0);
        mon.stalls.check(t0 + Duration::from_millis(1500));
        let line = mon.line();
        assert!(
            line.contains("| stalls 1 (STALLED: vehicle-sim) |"),
            "{line}"
        );
        mon.output(Output::State { k: 1 }, &bar);
        assert!(mon.line().contains("| stalls 1 |"), "{}", mon.line());
    }

    #[test]
    fn the_faults_of_fail_on_faults() {
        let keys = Keys::new("spir").unwrap();
        let o = opts(ClockKind::Lockstep);
        let mon = Monitor::new(&o, &keys);
        let summary = SimSummary {
            header: protocol::Header {
                schema: protocol::SCHEMA_VERSION,
                k: 0,
                stamp_ns: 0,
                source: "sim".into(),
                incarnation: 1,
                seq: 0,
            },
            pos_mean_mm: 0.2,
            pos_std_mm: 0.1,
            ang_mean_deg: 0.01,
            ang_std_deg: 0.01,
            steps: 180,
            ticks: 200,
            missed_ticks: 0,
            stopped_ticks: 0,
            limit_violations: 0,
            foreign_commands: 0,
            dropped: Default::default(),
            latency_p50_us: 1.0,
            latency_p99_us: 2.0,
            latency_max_us: 3.0,
            wall_secs: 1.0,
        };
        let clean = mon.metrics(&o, summary, &[], false);
        assert_eq!(clean.faults(), vec![]);
        let json = serde_json::to_value(&clean).unwrap();
        assert_eq!(json["stalls"], serde_json::json!({}));
        assert_eq!(json["killed_children"], serde_json::json!({}));
        let mut m = clean.clone();
        m.missed_ticks = 3;
        m.safe_stops = 1;
        m.arm_stopped_ticks = 2;
        m.stalls.insert("planner".into(), 2);
        m.stalls.insert("recorder".into(), 1);
        m.killed_children.insert("planner".into(), 1);
        assert_eq!(
            m.faults(),
            vec![
                ("missed ticks", 3),
                ("safe stops", 1),
                ("arm-stopped ticks", 2),
                ("stalls", 3)
            ]
        );
        // A killed child alone is not a fault of the run.
        let mut k = clean;
        k.killed_children.insert("planner".into(), 1);
        assert_eq!(k.faults(), vec![]);
    }
}
