//! `auvms up`: every component as its own OS process on one Zenoh session, a live summary, the
//! metrics table at the end, and a clean stop of every child. Each child is a direct
//! `auvms <subcommand>` process that gets one resolved scenario file (`--config`), the sea
//! (`--motion`), the robot and the endpoints to connect to.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use protocol::{decode, ForecastScore, Keys, PlannerStatus, SimSummary, SimTruth};
use serde::Serialize;
use tokio::process::{Child, Command};

use node_kit::ClockKind;
use vehicle_sim::metrics::percentile;

use super::ps::ps;
use super::recorder_watch::{RecorderWatch, RecordingHealth};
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
    /// The recording's errors (a full disk, dropped messages), from the recorder's status.
    #[serde(flatten)]
    pub recording: RecordingHealth,
}

/// One predictor to start: its spec and id.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PredictorLaunch {
    /// `none`, `last`, `arP`.
    pub spec: predictor::PredictorSpec,
    /// Its id (default: the spec).
    pub id: String,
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
    /// Predictors; the planner starts on the first.
    pub predictors: Vec<PredictorLaunch>,
    /// Endpoints the children connect to (up's own listen endpoint, or --connect).
    pub child_connect: Vec<String>,
    /// Steps in the run (for the progress display).
    pub steps: u64,
    /// Draw the live summary.
    pub live: bool,
    /// Record the session into this file (the recorder starts first).
    pub record: Option<PathBuf>,
    /// Serve the session live over the Foxglove WebSocket protocol on this address (the live
    /// view starts before the components, like the recorder).
    pub foxglove: Option<std::net::SocketAddr>,
}

/// A child process of `up`.
struct Proc {
    name: String,
    child: Child,
}

async fn spawn(opts: &UpOptions, name: &str, args: Vec<String>) -> anyhow::Result<Proc> {
    let mut cmd = Command::new(&opts.exe);
    cmd.args(&args).arg("--config").arg(&opts.config_file);
    if let Some(m) = &opts.motion {
        cmd.arg("--motion").arg(m);
    }
    cmd.arg("--robot")
        .arg(&opts.robot)
        .arg("--parent-pid")
        .arg(std::process::id().to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .kill_on_drop(true);
    for e in &opts.child_connect {
        cmd.arg("--connect").arg(e);
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("cannot start {name} ({})", opts.exe.display()))?;
    Ok(Proc {
        name: name.to_string(),
        child,
    })
}

/// Stops every child: SIGTERM, then SIGKILL after `grace`.
async fn stop_all(procs: &mut [Proc], grace: Duration) {
    for p in procs.iter() {
        if let Some(pid) = p.child.id() {
            // SAFETY: kill(2) on a child we started and have not reaped.
            unsafe {
                libc::kill(pid as i32, libc::SIGTERM);
            }
        }
    }
    let deadline = Instant::now() + grace;
    for p in procs.iter_mut() {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, p.child.wait()).await {
            Ok(_) => {}
            Err(_) => {
                tracing::warn!(child = %p.name, "did not stop in time: killing it");
                let _ = p.child.kill().await;
            }
        }
    }
}

/// Waits until `component` has its liveliness token (for at most 15 s), failing at once if
/// its process `proc` has exited.
async fn wait_for_token(
    session: &zenoh::Session,
    keys: &Keys,
    component: &str,
    proc: &mut Proc,
    hint: &str,
) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let live = ps(session, keys, Duration::from_millis(200)).await?;
        if live.iter().any(|(c, _)| c == component) {
            return Ok(());
        }
        if let Ok(Some(status)) = proc.child.try_wait() {
            bail!(
                "the {} exited ({status}) before it started: see its error above ({hint})",
                proc.name
            );
        }
        if Instant::now() > deadline {
            bail!("the {} did not start within 15 s ({hint})", proc.name);
        }
    }
}

/// Starts every child: the recorder and the live view first (and waits for their tokens, so
/// that nothing of the run is missed), the predictors, the planner, the simulator.
async fn start_children(
    opts: &UpOptions,
    session: &zenoh::Session,
    keys: &Keys,
) -> anyhow::Result<Vec<Proc>> {
    let clock = opts.clock.as_str().to_string();
    let mut procs = Vec::new();
    if let Some(out) = &opts.record {
        let args = vec![
            "record".to_string(),
            "--out".into(),
            out.display().to_string(),
            "--clock".into(),
            clock.clone(),
        ];
        let mut p = spawn(opts, "recorder", args).await?;
        let hint = "pass --no-record to run without it";
        wait_for_token(session, keys, "recorder", &mut p, hint).await?;
        procs.push(p);
    }
    if let Some(addr) = opts.foxglove {
        let args = vec!["view".to_string(), "--foxglove".into(), addr.to_string()];
        let mut p = spawn(opts, "live view", args).await?;
        let hint = "pass --foxglove HOST:PORT with a free port, or leave --foxglove out";
        wait_for_token(session, keys, "view", &mut p, hint).await?;
        procs.push(p);
        eprintln!("{}", recorder::node::view::connect_line(addr));
    }
    let predictor_steps = (opts.horizon + 2).to_string();
    for p in &opts.predictors {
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
        let args = args.iter().map(|a| a.to_string()).collect();
        procs.push(spawn(opts, &format!("predictor {}", p.id), args).await?);
    }
    let horizon = opts.horizon.to_string();
    let args = [
        "planner",
        "--horizon",
        &horizon,
        "--predictor",
        &opts.predictors[0].id,
        "--clock",
        &clock,
    ];
    procs.push(
        spawn(
            opts,
            "planner",
            args.iter().map(|a| a.to_string()).collect(),
        )
        .await?,
    );
    let args = ["vehicle-sim", "--clock", &clock];
    procs.push(
        spawn(
            opts,
            "vehicle-sim",
            args.iter().map(|a| a.to_string()).collect(),
        )
        .await?,
    );
    Ok(procs)
}

/// What `up` sees of the run.
#[derive(Default)]
struct Monitor {
    solve_us: Vec<f64>,
    step_us: Vec<f64>,
    last_status: Option<PlannerStatus>,
    last_truth: Option<SimTruth>,
    missed: u64,
    score_line: BTreeMap<String, f64>,
    recording: RecorderWatch,
}

impl Monitor {
    fn status(&mut self, bytes: &[u8]) -> bool {
        let Ok(st) = decode::<PlannerStatus>(bytes) else {
            return false;
        };
        self.solve_us.push(st.solve_time_us);
        self.step_us.push(st.step_time_us);
        self.last_status = Some(st);
        true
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
        let (src, fb) = self.last_status.as_ref().map_or(("-".to_string(), 0), |s| {
            (s.used_source.clone(), s.fallback_ticks)
        });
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
        format!(
            "err {pos:.3} mm {ang:.4} deg | solve p99 {p99:.1} us | source {src} | missed {} | fallbacks {fb} | 1-step forecast RMSE {scores}{rec}",
            self.missed
        )
    }

    /// The metrics of the run that ended with `sm`.
    fn metrics(mut self, opts: &UpOptions, sm: SimSummary) -> UpMetrics {
        let (fallback_ticks, safe_stops, planner_drops) =
            self.last_status.as_ref().map_or((0, 0, 0), |s| {
                (s.fallback_ticks, s.safe_stops, s.dropped.total())
            });
        UpMetrics {
            metrics: RunMetrics {
                horizon: opts.horizon,
                predictor: opts.predictors[0].id.clone(),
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
                guard_trips: self.last_status.as_ref().map_or(0, |s| s.guard_trips),
                oracle_gain_share: None,
            },
            missed_ticks: sm.missed_ticks,
            fallback_ticks,
            safe_stops,
            dropped_messages: sm.dropped.total() + planner_drops,
            latency_p50_us: sm.latency_p50_us,
            latency_p99_us: sm.latency_p99_us,
            latency_max_us: sm.latency_max_us,
            ticks_per_sec: sm.ticks as f64 / sm.wall_secs,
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

/// Runs the whole system until the simulator's summary, Ctrl-C or a child's failure.
pub async fn run(
    opts: UpOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<Option<UpMetrics>> {
    tokio::pin!(shutdown);
    if opts.predictors.is_empty() {
        bail!("--predictor needs at least one predictor");
    }
    let statuses = subscribe(session, keys.planner_status()).await?;
    let truths = subscribe(session, keys.sim_truth()).await?;
    let summaries = subscribe(session, keys.sim_summary()).await?;
    let scores = subscribe(session, keys.forecast_score_all()).await?;
    let recorders = subscribe(session, keys.recorder_status()).await?;
    let mut procs = start_children(&opts, session, keys).await?;
    let bar = if opts.live {
        let b = ProgressBar::new(opts.steps);
        if let Ok(style) = ProgressStyle::with_template("{bar:25.cyan/blue} {pos}/{len} {msg}") {
            b.set_style(style.progress_chars("=> "));
        }
        b
    } else {
        ProgressBar::hidden()
    };
    let mut mon = Monitor::default();
    let mut summary: Option<SimSummary> = None;
    let mut redraw = tokio::time::interval(Duration::from_millis(250));
    let mut failure: Option<String> = None;
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            s = statuses.recv_async() => if let Ok(s) = s { mon.status(&s.payload().to_bytes()); },
            s = truths.recv_async() => if let Ok(s) = s { mon.truth(&s.payload().to_bytes(), &bar) },
            s = scores.recv_async() => if let Ok(s) = s { mon.score(&s.payload().to_bytes()) },
            s = recorders.recv_async() => if let Ok(s) = s { mon.recorder(&s.payload().to_bytes(), &bar) },
            s = summaries.recv_async() => if let Ok(s) = s {
                if let Ok(sm) = decode::<SimSummary>(&s.payload().to_bytes()) {
                    // The planner's last statuses may still be on their way.
                    let last = sm.ticks.saturating_sub(1);
                    let grace = tokio::time::Instant::now() + Duration::from_secs(1);
                    while mon.last_status.as_ref().is_none_or(|x| x.header.k < last) {
                        tokio::select! {
                            s = statuses.recv_async() => {
                                let Ok(s) = s else { break };
                                if !mon.status(&s.payload().to_bytes()) { break }
                            }
                            _ = tokio::time::sleep_until(grace) => break,
                        }
                    }
                    summary = Some(sm);
                    break;
                }
            },
            _ = redraw.tick() => {
                for p in procs.iter_mut() {
                    if let Ok(Some(status)) = p.child.try_wait() {
                        failure = Some(format!("{} exited ({status}) before the run ended", p.name));
                    }
                }
                if failure.is_some() {
                    break;
                }
                bar.set_message(mon.line());
            }
        }
    }
    bar.finish_and_clear();
    // Give the recorder the last messages, then stop everyone; it writes its summary on SIGTERM.
    if opts.record.is_some() {
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    stop_all(&mut procs, Duration::from_secs(10)).await;
    // The recorder's last status, sent as it stopped, has its final counts.
    while let Ok(Some(s)) = recorders.try_recv() {
        mon.recorder(&s.payload().to_bytes(), &bar);
    }
    if let Some(out) = &opts.record {
        match mon.recording.note() {
            None => eprintln!("recorded the session into {}", out.display()),
            Some(note) => eprintln!(
                "recorded the session into {} ({note}; `auvms recover {} FIXED.mcap` makes a \
                 cut-off file complete)",
                out.display(),
                out.display()
            ),
        }
    }
    if let Some(f) = failure {
        bail!("{f}");
    }
    Ok(summary.map(|sm| mon.metrics(&opts, sm)))
}
