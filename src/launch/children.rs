//! The children of `up` as processes: started in the plan's order (the recorder and the live
//! view waited for), restarted when they exit (the restart policy of [`super::restart`]), and
//! stopped at the end (SIGTERM, then SIGKILL after [`STOP_GRACE`], counted).

use std::collections::BTreeMap;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use indicatif::ProgressBar;
use node_kit::ClockKind;
use protocol::{Component, Keys};
use tokio::process::{Child as Process, Command};

use super::live::say;
use super::plan::{self, Child, SessionPredictor, UpOptions};
use super::ps::ps;
use super::restart::{Decision, RestartPolicy, Restarts};

/// How long a child has to exit after its SIGTERM before it is killed.
pub const STOP_GRACE: Duration = Duration::from_secs(1);

/// How long `up` waits for the token of a child it waits for (the recorder, the live view).
const TOKEN_WAIT: Duration = Duration::from_secs(15);

/// A child process of `up`, and how to start it again.
pub struct Proc {
    /// For messages: `predictor ar2`, `planner`, ...
    name: String,
    /// The component, as `--json`'s `restarts` counts it.
    kind: Component,
    args: Vec<String>,
    /// `None` while it waits for its restart (or after a clean exit).
    child: Option<Process>,
    restarts: Restarts,
    restart_at: Option<Instant>,
    /// When it was sent SIGTERM at the end of the session.
    term_sent: Option<Instant>,
    /// Killed for not exiting within [`STOP_GRACE`] of its SIGTERM.
    killed: u64,
    /// How it exited when the session stopped it.
    stopped_with: Option<std::process::ExitStatus>,
}

impl Proc {
    /// Whether it is the vehicle source (the simulator or a real vehicle's), whose exit ends
    /// the run.
    fn is_sim(&self) -> bool {
        self.kind.is_vehicle_source()
    }
}

fn spawn(opts: &UpOptions, child: &Child<'_>) -> anyhow::Result<Proc> {
    let (name, args) = (child.name(), child.args(opts));
    let process = start(opts, &name, &args)?;
    Ok(Proc {
        name,
        kind: child.kind(),
        args,
        child: Some(process),
        restarts: Restarts::new(RestartPolicy::default()),
        restart_at: None,
        term_sent: None,
        killed: 0,
        stopped_with: None,
    })
}

fn start(opts: &UpOptions, name: &str, args: &[String]) -> anyhow::Result<Process> {
    let mut cmd = Command::new(&opts.exe);
    cmd.args(plan::command_line(opts, args, std::process::id()))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .kill_on_drop(true);
    cmd.spawn()
        .with_context(|| format!("cannot start {name} ({})", opts.exe.display()))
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

/// Sends SIGTERM to the simulator (it then sends the summary of the steps it ran); returns
/// when it was sent.
pub fn terminate_sim(procs: &mut [Proc]) -> Instant {
    let mut sent = Instant::now();
    for p in procs.iter_mut().filter(|p| p.is_sim()) {
        terminate(p);
        sent = p.term_sent.unwrap_or(sent);
    }
    sent
}

/// Stops every child: SIGTERM, then SIGKILL (counted) for any that has not exited within
/// `grace` of its SIGTERM. A stopped (SIGSTOP) or wedged child does not hold the session up.
pub async fn stop_all(procs: &mut [Proc], grace: Duration) {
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
                p.stopped_with = status.as_ref().ok().copied();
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
    (component, id): (Component, Option<&str>),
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
            .any(|(c, i)| c == component.as_str() && id.is_none_or(|id| id == i))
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

/// Before the planner, with a remote predictor selected: says so and, in lockstep, waits for
/// it to join (so that step 0 is planned on it, as in every lockstep run).
async fn await_remote(
    opts: &UpOptions,
    session: &zenoh::Session,
    keys: &Keys,
) -> anyhow::Result<()> {
    let Some(SessionPredictor::Remote(id)) = opts.predictors.first() else {
        return Ok(());
    };
    let hint = plan::remote_hint(opts, id);
    if opts.clock == ClockKind::Lockstep {
        eprintln!(
            "auvms up: waiting up to {} s for the remote predictor '{id}' ({hint})",
            opts.remote_wait.as_secs()
        );
        let who = (Component::Predictor, Some(id.as_str()));
        wait_for_token(session, keys, who, None, opts.remote_wait, &hint).await
    } else {
        eprintln!(
            "auvms up: planning on the fallback until the remote predictor '{id}' joins ({hint})"
        );
        Ok(())
    }
}

/// Starts every child in the plan's order: the recorder and the live view first (waiting for
/// their tokens, so that nothing of the run is missed), the predictors, the planner, the
/// simulator.
pub async fn start_children(
    opts: &UpOptions,
    session: &zenoh::Session,
    keys: &Keys,
) -> anyhow::Result<Vec<Proc>> {
    let mut procs = Vec::new();
    for c in plan::children(opts) {
        if let Child::Planner = c {
            await_remote(opts, session, keys).await?;
        }
        let mut p = spawn(opts, &c)?;
        if let Some(hint) = plan::ready_hint(c.kind()) {
            let who = (c.kind(), None);
            wait_for_token(session, keys, who, Some(&mut p), TOKEN_WAIT, hint).await?;
        }
        procs.push(p);
        if let Child::View(addr) = c {
            eprintln!("{}", recorder::node::view::connect_line(addr));
        }
    }
    Ok(procs)
}

/// Looks after the children: a child other than the simulator that exits is logged, counted
/// and started again (on failure, with backoff, at most 5 times a minute); the recorder into
/// the next part of the session's file. Returns an error that ends the session, if any.
pub fn supervise(
    opts: &UpOptions,
    procs: &mut [Proc],
    parts: &mut u32,
    bar: &ProgressBar,
) -> Option<String> {
    let now = Instant::now();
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
                    "the {} exited ({status}) before the run ended",
                    p.name
                ));
            }
            match p.restarts.exited(now, !status.success()) {
                Decision::RestartAt(at) => {
                    tracing::warn!(child = %p.name, %status, "exited: restarting");
                    say(
                        bar,
                        format!(
                        "auvms up: the {} exited ({status}); restarting it in {} ms (restart {})",
                        p.name,
                        at.duration_since(now).as_millis(),
                        p.restarts.total()
                    ),
                    );
                    p.restart_at = Some(at);
                }
                Decision::LeaveStopped => {
                    say(
                        bar,
                        format!("auvms up: the {} exited ({status}); not restarted", p.name),
                    );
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
            if let Err(e) = restart(opts, p, parts, bar) {
                return Some(format!("{e:#}"));
            }
        }
    }
    None
}

/// Starts `p` again; the recorder into the next part of the session's recording
/// (`<name>.1.mcap`, `<name>.2.mcap`, ...).
fn restart(
    opts: &UpOptions,
    p: &mut Proc,
    parts: &mut u32,
    bar: &ProgressBar,
) -> anyhow::Result<()> {
    if let (Component::Recorder, Some(out)) = (p.kind, &opts.record) {
        *parts += 1;
        let part = recorder::part_path(out, *parts);
        say(
            bar,
            format!(
                "auvms up: recording the rest of the session into {}",
                part.display()
            ),
        );
        p.args = Child::Recorder(&part).args(opts);
    }
    p.child = Some(start(opts, &p.name, &p.args)?);
    Ok(())
}

/// The composed onboard process's failure, if it exited with one when the session stopped
/// it (a component in it failed, and it sent the figures of the steps it ran first).
pub fn failed_onboard(procs: &[Proc]) -> Option<String> {
    let p = procs.iter().find(|p| p.kind == Component::Onboard)?;
    let status = p.stopped_with.filter(|s| !s.success())?;
    Some(format!(
        "the {} exited ({status}): a component in it failed (see its error above); the figures \
         are of the steps it ran",
        p.name
    ))
}

/// The restarts and the kills (SIGKILL at the end) of each kind of child that had any, as
/// `up --json`'s `restarts` and `killed_children`.
pub fn tallies(procs: &[Proc]) -> (BTreeMap<String, u64>, BTreeMap<String, u64>) {
    let mut restarts = BTreeMap::new();
    for p in procs.iter().filter(|p| p.restarts.total() > 0) {
        *restarts.entry(p.kind.as_str().to_string()).or_insert(0) += p.restarts.total();
    }
    let mut killed = BTreeMap::new();
    for p in procs.iter().filter(|p| p.killed > 0) {
        *killed.entry(p.kind.as_str().to_string()).or_insert(0) += p.killed;
    }
    (restarts, killed)
}
