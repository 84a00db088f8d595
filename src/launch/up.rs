//! `auvms up`: every component as its own OS process on one Zenoh session, a live summary, the
//! metrics table at the end, and a clean stop of every child. This is the loop and its finish;
//! the plan of the children's command lines is [`super::plan`], the processes
//! [`super::children`], what is seen of the run [`super::monitor`].

use std::borrow::Cow;
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

use anyhow::bail;
use indicatif::ProgressBar;
use protocol::{decode, Keys, SimSummary};

use super::children::{self, Proc, STOP_GRACE};
use super::live;
use super::monitor::Monitor;

pub use super::metrics::UpMetrics;
pub use super::plan::{PredictorLaunch, SessionPredictor, UpOptions};

/// How often `up` looks for stalls.
const STALL_CHECK: Duration = Duration::from_millis(10);

type Subscriber =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// A sample's payload.
fn bytes(s: &zenoh::sample::Sample) -> Cow<'_, [u8]> {
    s.payload().to_bytes()
}

async fn subscribe(session: &zenoh::Session, key: String) -> anyhow::Result<Subscriber> {
    (session.declare_subscriber(key.clone()).await)
        .map_err(|e| anyhow::anyhow!("subscribe {key}: {e}"))
}

/// Everything `up` receives.
struct Inbound {
    statuses: Subscriber,
    truths: Subscriber,
    summaries: Subscriber,
    scores: Subscriber,
    recorders: Subscriber,
    tasks: Subscriber,
    /// For the stall detector: what the simulator and the predictors publish each step, and
    /// who is alive.
    states: Subscriber,
    forecasts: Subscriber,
    tokens: Subscriber,
}

impl Inbound {
    async fn new(session: &zenoh::Session, keys: &Keys) -> anyhow::Result<Self> {
        Ok(Self {
            statuses: subscribe(session, keys.planner_status()).await?,
            truths: subscribe(session, keys.sim_truth()).await?,
            summaries: subscribe(session, keys.sim_summary()).await?,
            scores: subscribe(session, keys.forecast_score_all()).await?,
            recorders: subscribe(session, keys.recorder_status()).await?,
            tasks: subscribe(session, keys.task_reference()).await?,
            states: subscribe(session, keys.vehicle_state()).await?,
            forecasts: subscribe(session, keys.forecast_all()).await?,
            tokens: (session
                .liveliness()
                .declare_subscriber(keys.alive_all())
                .history(true)
                .await)
                .map_err(|e| anyhow::anyhow!("liveliness subscriber {}: {e}", keys.alive_all()))?,
        })
    }

    /// Every summary waiting, the newest kept.
    fn pending_summary(&self) -> Option<SimSummary> {
        let mut summary = None;
        while let Ok(Some(s)) = self.summaries.try_recv() {
            if let Ok(sm) = decode::<SimSummary>(&bytes(&s)) {
                summary = Some(sm);
            }
        }
        summary
    }
}

/// How a session ended.
#[derive(Debug)]
pub struct UpOutcome {
    /// The run's metrics, when the simulator sent its summary (at the end of the run, or when
    /// it was stopped).
    pub metrics: Option<UpMetrics>,
    /// Whether it was stopped by a signal (Ctrl-C) before its end.
    pub interrupted: bool,
    /// A failure found after the figures: the composed onboard process exited with an error
    /// (a component in it failed; its figures are of the steps it ran).
    pub failure: Option<String>,
}

/// How the loop ended.
#[derive(Default)]
struct Ending {
    summary: Option<SimSummary>,
    failure: Option<String>,
    interrupted: bool,
    /// Further parts of the recording (a restarted recorder's).
    parts: u32,
}

/// Runs the whole system until the simulator's summary, Ctrl-C or a failure that supervision
/// cannot mend (the simulator's exit before its summary, a child that keeps failing).
pub async fn run(
    opts: UpOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<UpOutcome> {
    tokio::pin!(shutdown);
    if opts.predictors.is_empty() {
        bail!("--predictor needs at least one predictor");
    }
    let inbound = Inbound::new(session, keys).await?;
    let mut procs = tokio::select! {
        p = children::start_children(&opts, session, keys) => p?,
        _ = &mut shutdown => return Ok(UpOutcome { metrics: None, interrupted: true, failure: None }),
    };
    let bar = live::bar(opts.live, opts.steps);
    let mut mon = Monitor::new(&opts, keys);
    let mut end = Ending::default();
    watch(
        &opts, &inbound, &mut procs, &mut mon, &bar, shutdown, &mut end,
    )
    .await;
    bar.finish_and_clear();
    finish(&opts, &inbound, &mut procs, &mut mon, &bar, &mut end).await;
    if let Some(f) = end.failure {
        bail!("{f}");
    }
    let tallies = children::tallies(&procs);
    let metrics = end
        .summary
        .map(|sm| mon.metrics(&opts, sm, tallies, end.interrupted));
    Ok(UpOutcome {
        metrics,
        interrupted: end.interrupted,
        failure: children::failed_onboard(&procs),
    })
}

/// The loop of the run: what arrives goes to the monitor, the children are looked after, the
/// stalls looked for and the live line drawn, until the simulator's summary, Ctrl-C or a
/// failure.
async fn watch(
    opts: &UpOptions,
    inb: &Inbound,
    procs: &mut [Proc],
    mon: &mut Monitor,
    bar: &ProgressBar,
    mut shutdown: Pin<&mut impl Future<Output = ()>>,
    end: &mut Ending,
) {
    let mut redraw = tokio::time::interval(Duration::from_millis(250));
    let mut supervision = tokio::time::interval(Duration::from_millis(50));
    let mut stall_check = tokio::time::interval(STALL_CHECK);
    stall_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            // A Ctrl-C from the terminal reaches the children too: it is seen before their
            // exits, so that it ends the session rather than looking like a crash.
            biased;
            _ = &mut shutdown => {
                end.interrupted = true;
                break;
            }
            s = inb.tokens.recv_async() => if let Ok(s) = s { mon.token(&s, bar) },
            s = inb.states.recv_async() => if let Ok(s) = s { mon.state(&bytes(&s), bar) },
            s = inb.forecasts.recv_async() => if let Ok(s) = s {
                mon.forecast(s.key_expr().as_str(), &bytes(&s), bar)
            },
            s = inb.statuses.recv_async() => if let Ok(s) = s { mon.planner_status(&bytes(&s), bar) },
            s = inb.truths.recv_async() => if let Ok(s) = s { mon.truth(&bytes(&s), bar) },
            s = inb.tasks.recv_async() => if let Ok(s) = s { mon.task_reference(&bytes(&s)) },
            s = inb.scores.recv_async() => if let Ok(s) = s { mon.score(&bytes(&s)) },
            s = inb.recorders.recv_async() => if let Ok(s) = s { mon.recorder(&bytes(&s), bar) },
            s = inb.summaries.recv_async() => if let Ok(s) = s {
                if let Ok(sm) = decode::<SimSummary>(&bytes(&s)) {
                    end.summary = Some(sm);
                    break;
                }
            },
            _ = supervision.tick() => {
                end.failure = children::supervise(opts, procs, &mut end.parts, bar);
                if end.failure.is_some() {
                    break;
                }
            }
            _ = stall_check.tick() => mon.check_stalls(bar),
            _ = redraw.tick() => bar.set_message(mon.line()),
        }
    }
}

/// After the loop: the summary of an interrupted run, the planner's last statuses, the stop
/// of every child, the recorder's last status, and where the recording is.
async fn finish(
    opts: &UpOptions,
    inb: &Inbound,
    procs: &mut [Proc],
    mon: &mut Monitor,
    bar: &ProgressBar,
    end: &mut Ending,
) {
    if end.interrupted && end.summary.is_none() {
        end.summary = summary_of_stopped_sim(inb, procs, mon).await;
    }
    if let Some(sm) = &end.summary {
        last_statuses(inb, mon, sm.ticks.saturating_sub(1), end.interrupted).await;
    }
    // Give the recorder the last messages, then stop everyone; it writes its summary on SIGTERM.
    if opts.record.is_some() {
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    children::stop_all(procs, STOP_GRACE).await;
    if end.summary.is_none() {
        // A simulator that exited just as its grace ended: its summary may be here.
        end.summary = inb.pending_summary();
    }
    // The recorder's last status, sent as it stopped, has its final counts.
    while let Ok(Some(s)) = inb.recorders.try_recv() {
        mon.recorder(&bytes(&s), bar);
    }
    if let Some(out) = &opts.record {
        eprintln!("{}", recording_line(out, end.parts, mon.recording.note()));
    }
}

/// Ctrl-C before the summary: stops the simulator first, which sends the summary of the steps
/// it ran (and exits within [`STOP_GRACE`], or is killed with the rest).
async fn summary_of_stopped_sim(
    inb: &Inbound,
    procs: &mut [Proc],
    mon: &mut Monitor,
) -> Option<SimSummary> {
    let sent = children::terminate_sim(procs);
    let grace = tokio::time::Instant::from_std(sent + STOP_GRACE);
    loop {
        tokio::select! {
            s = inb.summaries.recv_async() => {
                let Ok(s) = s else { return None };
                if let Ok(sm) = decode::<SimSummary>(&bytes(&s)) {
                    return Some(sm);
                }
            }
            s = inb.statuses.recv_async() => if let Ok(s) = s { mon.status(&bytes(&s)); },
            _ = tokio::time::sleep_until(grace) => return None,
        }
    }
}

/// The planner's last statuses may still be on their way: waits (at most 1 s, not after
/// Ctrl-C) for that of step `last`, then takes every one waiting.
async fn last_statuses(inb: &Inbound, mon: &mut Monitor, last: u64, interrupted: bool) {
    let grace = tokio::time::Instant::now() + Duration::from_secs(1);
    while !interrupted && mon.last_planned().is_none_or(|k| k < last) {
        tokio::select! {
            s = inb.statuses.recv_async() => {
                let Ok(s) = s else { break };
                if !mon.status(&bytes(&s)) { break }
            }
            _ = tokio::time::sleep_until(grace) => break,
        }
    }
    while let Ok(Some(s)) = inb.statuses.try_recv() {
        mon.status(&bytes(&s));
    }
}

/// Where the session was recorded (its first file and any further parts), with the
/// recording's failure, if any.
fn recording_line(out: &std::path::Path, parts: u32, note: Option<String>) -> String {
    let more = match parts {
        0 => String::new(),
        n => format!(
            " and {n} further part{} ({} ...; every reader finds them from the first)",
            if n == 1 { "" } else { "s" },
            recorder::part_path(out, 1).display()
        ),
    };
    match note {
        None => format!("recorded the session into {}{more}", out.display()),
        Some(note) => format!(
            "recorded the session into {}{more} ({note}; `auvms recover {} FIXED.mcap` makes a \
             cut-off file complete)",
            out.display(),
            out.display()
        ),
    }
}
