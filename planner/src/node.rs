//! `auvms planner`: the MPC as a Zenoh process (feature `node`). Which forecast a step is
//! planned on is the [`crate::ForecastSupervisor`]'s decision; this is the wiring. States,
//! forecasts, samples and targets are handled in their subscribers' callbacks, on the thread
//! that received them (no hand-off between threads on the control path); liveliness, switch
//! queries, the realtime deadline and the scores in the async loop. Every forecast stream is
//! scored against what then happened (`forecast-score/<id>`).

mod state;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use kinematics::Auvms;
use node_kit::{control_publisher, data_publisher, epoch_ns, put, ClockKind, RateLimit, Source};
use protocol::{decode, encode, DropKind, ForecastScore, Keys, SwitchReply, SwitchRequest};
use zenoh::handlers::RingChannel;
use zenoh::sample::SampleKind;

use crate::MpcConfig;
use state::{NodeState, Outputs};

/// Options of the planner process: the planner's own configuration, not the scenario.
#[derive(Debug, Clone)]
pub struct PlannerNodeOptions {
    /// The arm and its mount.
    pub system: Auvms,
    /// The MPC (its horizon N and period included).
    pub mpc: MpcConfig,
    /// Component id.
    pub id: String,
    /// Which clock.
    pub clock: ClockKind,
    /// The predictor id to use first.
    pub predictor: String,
    /// Realtime: how long to wait for the forecast of the current step.
    pub forecast_wait: Duration,
    /// A forecast without its model older than this many periods is stale.
    pub stale_periods: u64,
    /// A forecast with its model may be re-anchored up to this many periods late.
    pub model_stale_periods: u64,
    /// Forecasts per horizon step in the shadow score's window.
    pub score_window: usize,
    /// Publish scores every this many steps.
    pub score_every: u64,
    /// How long to wait for the selected predictor before announcing the planner.
    pub startup_timeout: Duration,
    /// The scenario's task, which `planner/task` starts (its start step is replaced by the
    /// request's), or why there is none.
    pub task: Result<crate::task::PileTask, String>,
    /// Whether the task runs from the start (its own start step), rather than on request.
    pub task_at_start: bool,
}

/// What the planner did over its run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PlannerReport {
    /// Steps planned.
    pub steps: u64,
    /// Steps on the fallback forecast.
    pub fallback_ticks: u64,
    /// Steps that ended in the safe command.
    pub safe_stops: u64,
    /// Steps planned by the recovery law (`plan_source` `recovering`), not the MPC.
    pub recovering_steps: u64,
    /// Messages dropped.
    pub dropped: u64,
    /// Steps planned on the selected stream's forecast for that step.
    pub fresh_ticks: u64,
    /// Steps planned on a late forecast's model re-anchored on the planner's own samples.
    pub reanchored_ticks: u64,
    /// Steps planned on a late forecast shifted (no usable model).
    pub shifted_ticks: u64,
    /// Steps per forecast source used.
    pub used_sources: std::collections::BTreeMap<String, u64>,
}

type Shared = (Arc<Mutex<NodeState>>, Arc<Outputs>);

/// A state, a sample or a target is a header and a few dozen numbers: a larger payload is
/// dropped before it is decoded.
const MAX_STATE_BYTES: usize = 16 * 1024;

/// Rows beyond the horizon a forecast may carry (a late one is shifted by at most
/// `stale_forecast_periods`); a forecast with more, or a payload larger than such a forecast
/// with a model of the highest order takes ([`protocol::forecast_size_bound`]), is dropped
/// before it is decoded in full.
pub const MAX_FORECAST_EXTRA_ROWS: usize = 64;

/// Switch requests taken at most: a burst of this many, then this many a second; the rest
/// are dropped unanswered (`rate_limited`), and at most [`SWITCH_QUEUE`] wait to be answered
/// (the oldest beyond them is dropped unanswered). Each answer costs one sequence number of the
/// planner's source: at this rate its commands stay well within [`protocol::SEQ_WINDOW`].
const SWITCH_BURST: u32 = 5;
const SWITCH_PER_SEC: f64 = 5.0;
const SWITCH_QUEUE: usize = 8;

/// Predictor token changes waiting to be taken at most.
const TOKEN_QUEUE: usize = 1024;

/// Subscribes `handle` to `key`, on the thread that receives (no hand-off). A payload of more
/// than `max_bytes` is counted and dropped before it is copied or decoded.
async fn subscribe(
    session: &zenoh::Session,
    key: String,
    max_bytes: usize,
    (st, out): Shared,
    handle: impl Fn(&mut NodeState, &str, &[u8], &Outputs) + Send + Sync + 'static,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let len = sample.payload().len();
            let Ok(mut s) = st.lock() else { return };
            if len > max_bytes {
                let why = format!("{len} bytes, the bound for this key is {max_bytes}");
                s.drop_message(DropKind::Oversize, key, &why);
                return;
            }
            let bytes = sample.payload().to_bytes();
            handle(&mut s, key, &bytes, &out);
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe {key}: {e}"))
}

/// A predictor's liveliness token came or went.
fn on_alive(st: &Mutex<NodeState>, out: &Outputs, keys: &Keys, s: &zenoh::sample::Sample) {
    let (Some((_, token)), Ok(mut p)) = (keys.parse_token(s.key_expr().as_str()), st.lock()) else {
        return;
    };
    match s.kind() {
        SampleKind::Put => p.announce(token.id, token.incarnation),
        SampleKind::Delete => {
            if p.withdraw(token.id, token.incarnation) {
                tracing::warn!(
                    predictor = token.id,
                    "selected predictor gone: planning on the fallback"
                );
            }
        }
    }
    p.plan_and_publish(out);
}

/// The shadow scores' publishers, one per stream.
struct Scores<'a> {
    session: &'a zenoh::Session,
    keys: &'a Keys,
    publishers: HashMap<String, zenoh::pubsub::Publisher<'static>>,
}

impl Scores<'_> {
    async fn publish(
        &mut self,
        src: &Source,
        due: Vec<(u64, String, predictor::Score)>,
        live: &std::collections::BTreeSet<String>,
    ) -> anyhow::Result<()> {
        if due.is_empty() {
            return Ok(());
        }
        // The publishers of streams no longer tracked go with them.
        self.publishers.retain(|id, _| live.contains(id));
        for (k, id, score) in due {
            if !self.publishers.contains_key(&id) {
                let p = data_publisher(self.session, self.keys.forecast_score(&id)).await?;
                self.publishers.insert(id.clone(), p);
            }
            if let Some(publisher) = self.publishers.get(&id) {
                let header = src.header(k, epoch_ns());
                let msg = ForecastScore {
                    header,
                    predictor_id: id,
                    samples: score.samples,
                    rmse: score.rmse,
                };
                put(publisher, &msg).await;
            }
        }
        Ok(())
    }
}

/// Answers one switch request.
fn switch_reply(st: &mut NodeState, src: &Source, request: &[u8]) -> SwitchReply {
    let (ok, message) = match decode::<SwitchRequest>(request) {
        Err(e) => (false, format!("bad request: {e}")),
        Ok(r) => match st.sup.switch(&r.predictor_id) {
            Ok(_) => (
                true,
                format!("using {} from the next tick on", r.predictor_id),
            ),
            Err(e) => (false, e.to_string()),
        },
    };
    let selected = st.sup.selected().to_string();
    SwitchReply {
        header: src.header(0, epoch_ns()),
        ok,
        message,
        selected,
    }
}

/// Runs until `shutdown`; returns what the planner did.
pub async fn run(
    opts: PlannerNodeOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<PlannerReport> {
    tokio::pin!(shutdown);
    protocol::validate_chunk("--predictor", &opts.predictor).map_err(anyhow::Error::msg)?;
    opts.mpc.validate()?;
    let out = Arc::new(Outputs {
        src: Source::new(&opts.id)?,
        cmd: control_publisher(session, keys.arm_command()).await?,
        status: data_publisher(session, keys.planner_status()).await?,
        source: data_publisher(session, keys.planner_forecast_source()).await?,
        task: data_publisher(session, keys.task_reference()).await?,
    });
    let (startup_deadline, token_key) = (
        Instant::now() + opts.startup_timeout,
        out.src
            .token_key(keys, protocol::Component::Planner.as_str()),
    );
    let horizon = opts.mpc.horizon;
    let st = Arc::new(Mutex::new(NodeState::new(opts)?));
    let shared = || (st.clone(), out.clone());
    let max_forecast_bytes = protocol::forecast_size_bound(horizon + MAX_FORECAST_EXTRA_ROWS);
    let (vs, ds, ts) = (keys.vehicle_state(), keys.disturbance(), keys.target());
    let _states = subscribe(session, vs, MAX_STATE_BYTES, shared(), |s, k, b, o| {
        s.on_state(k, b, o)
    })
    .await?;
    let _samples = subscribe(session, ds, MAX_STATE_BYTES, shared(), |s, k, b, _| {
        s.on_sample(k, b)
    })
    .await?;
    let ks = keys.clone();
    let fs = keys.forecast_all();
    let _forecasts = subscribe(
        session,
        fs,
        max_forecast_bytes,
        shared(),
        move |s, k, b, o| {
            if let Some(id) = ks.forecast_id(k) {
                s.on_forecast(id, k, b, o);
            }
        },
    )
    .await?;
    let _targets = subscribe(session, ts, MAX_STATE_BYTES, shared(), |s, k, b, o| {
        s.on_target(k, b, o)
    })
    .await?;
    // Token changes wait in a bounded queue (a flood of tokens holds the sender back, none is
    // lost) and are taken in batches by the loop below, never in Zenoh's callback: the state
    // lock is not taken on a thread that may hold Zenoh's own.
    let alive = (session.liveliness())
        .declare_subscriber(
            keys.alive_of(protocol::Component::Predictor.as_str(), protocol::keys::ANY),
        )
        .history(true)
        .with(zenoh::handlers::FifoChannel::new(TOKEN_QUEUE))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness subscriber: {e}"))?;
    // A bounded queue of switch requests: the oldest is dropped (unanswered) when it is full.
    let switch = (session.declare_queryable(keys.planner_switch()))
        .with(RingChannel::new(SWITCH_QUEUE))
        .await
        .map_err(|e| anyhow::anyhow!("queryable {}: {e}", keys.planner_switch()))?;
    let mut switch_rate = RateLimit::new(SWITCH_BURST, SWITCH_PER_SEC);
    // The task's queryable, bounded and rate-limited the same way.
    let task_q = (session.declare_queryable(keys.planner_task()))
        .with(RingChannel::new(SWITCH_QUEUE))
        .await
        .map_err(|e| anyhow::anyhow!("queryable {}: {e}", keys.planner_task()))?;
    let mut task_rate = RateLimit::new(SWITCH_BURST, SWITCH_PER_SEC);
    let mut scores = Scores {
        session,
        keys,
        publishers: HashMap::new(),
    };
    // The planner's own token is declared once its selected predictor is alive (or after
    // `startup_timeout`): a simulator that waits for a planner then also has a forecast source,
    // and a lockstep run starts the same way every time.
    let mut token: Option<zenoh::liveliness::LivelinessToken> = None;
    let mut tick = tokio::time::interval(Duration::from_millis(5));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            s = alive.recv_async() => {
                let Ok(s) = s else { break };
                on_alive(&st, &out, keys, &s);
                // The rest of a burst at once, a bounded batch at a time.
                for _ in 0..TOKEN_QUEUE {
                    let Ok(Some(s)) = alive.try_recv() else { break };
                    on_alive(&st, &out, keys, &s);
                }
            }
            q = switch.recv_async() => {
                let Ok(q) = q else { break };
                if !switch_rate.allow(Instant::now()) {
                    // Dropped unanswered (the querier sees no reply): an answer would cost a
                    // sequence number of the planner's source, and the loop's time.
                    let why = format!("more than {SWITCH_PER_SEC} switch requests a second");
                    let Ok(mut p) = st.lock() else { break };
                    p.drop_message(DropKind::RateLimited, q.key_expr().as_str(), &why);
                    continue;
                }
                let req = q.payload().map(|b| b.to_bytes().to_vec()).unwrap_or_default();
                let Ok(reply) = st.lock().map(|mut p| switch_reply(&mut p, &out.src, &req)) else { break };
                if let Err(e) = q.reply(q.key_expr().clone(), encode(&reply)).await {
                    tracing::warn!("switch reply failed: {e}");
                }
            }
            q = task_q.recv_async() => {
                let Ok(q) = q else { break };
                if !task_rate.allow(Instant::now()) {
                    let why = format!("more than {SWITCH_PER_SEC} task requests a second");
                    let Ok(mut p) = st.lock() else { break };
                    p.drop_message(DropKind::RateLimited, q.key_expr().as_str(), &why);
                    continue;
                }
                let req = q.payload().map(|b| b.to_bytes().to_vec()).unwrap_or_default();
                let Ok(reply) = st.lock().map(|mut p| p.task_reply(&out.src, &req)) else { break };
                if let Err(e) = q.reply(q.key_expr().clone(), encode(&reply)).await {
                    tracing::warn!("task reply failed: {e}");
                }
            }
            _ = tick.tick() => {}
        }
        let Ok((due, ready, live)) = st.lock().map(|mut p| {
            p.plan_and_publish(&out); // the realtime deadline of a pending state
            let live = match p.scores_due.is_empty() {
                true => Default::default(),
                false => p.sup.stream_ids().map(str::to_string).collect(),
            };
            (
                std::mem::take(&mut p.scores_due),
                p.sup.selected_alive(),
                live,
            )
        }) else {
            break;
        };
        if token.is_none() && (ready || Instant::now() >= startup_deadline) {
            if !ready {
                tracing::warn!("selected predictor not alive: starting on the fallback");
            }
            let t = session.liveliness().declare_token(token_key.clone()).await;
            token = Some(t.map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?);
        }
        scores.publish(&out.src, due, &live).await?;
    }
    let report = st.lock().map(|p| p.report.clone()).unwrap_or_default();
    Ok(report)
}
