//! `auvms planner`: the MPC as a Zenoh process.
//!
//! For each state the planner takes the selected predictor's forecast for that step. In
//! lockstep it waits for it (deterministic); in realtime it waits at most `forecast_wait`, then
//! shifts the newest forecast to the current step, discarding what is past. When the selected
//! predictor's liveliness token is gone, or its newest forecast is older than `stale_periods`,
//! or too short after alignment, the planner uses its own last-value forecast at once, flags it
//! in its status, and goes back when the predictor returns. `auvms switch` changes the
//! selected predictor from the next tick on. Every forecast stream is scored against what then
//! happened (`forecast-score/<id>`).

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use kinematics::Transform;
use nalgebra::{Matrix3, Vector3};
use predictor::{LastValuePredictor, Predictor, ShadowScorer};
use protocol::{
    decode, encode, ArmCommand, Disturbance, DropCounter, DropKind, Forecast, ForecastScore,
    ForecastSource, Keys, PlannerStatus, SeqTracker, SwitchReply, SwitchRequest, Target,
    VehicleState,
};
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::closed_loop::Controller;
use crate::config::Scenario;
use crate::node::{
    control_publisher, data_publisher, drop_message, epoch_ns, put, ClockKind, Source,
};

/// The `used_source` of a step planned on the planner's own last-value forecast.
pub const FALLBACK_SOURCE: &str = "fallback-last";

/// Options of the planner process.
#[derive(Debug, Clone)]
pub struct PlannerOptions {
    /// The scenario.
    pub scenario: Scenario,
    /// MPC horizon N.
    pub horizon: usize,
    /// Component id.
    pub id: String,
    /// Which clock.
    pub clock: ClockKind,
    /// The predictor id to use first.
    pub predictor: String,
    /// Realtime: how long to wait for the forecast of the current step.
    pub forecast_wait: Duration,
    /// A forecast older than this many periods is stale.
    pub stale_periods: u64,
    /// Forecasts per horizon step in the shadow score's window.
    pub score_window: usize,
    /// Publish scores every this many steps.
    pub score_every: u64,
    /// How long to wait for the selected predictor before announcing the planner.
    pub startup_timeout: Duration,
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
    /// Messages dropped.
    pub dropped: u64,
    /// Steps planned on a forecast shifted because it arrived late.
    pub shifted_ticks: u64,
    /// Steps per forecast source used.
    pub used_sources: std::collections::BTreeMap<String, u64>,
}

fn transform(position: &[f64; 3], rotation: &[[f64; 3]; 3]) -> Transform {
    Transform {
        rotation: Matrix3::from_fn(|r, c| rotation[r][c]),
        translation: Vector3::from(*position),
    }
}

struct Planner {
    opts: PlannerOptions,
    controller: Option<Controller>,
    selected: String,
    alive: HashSet<String>,
    latest: HashMap<String, Forecast>,
    fallback: LastValuePredictor,
    fallback_last_step: Option<u64>,
    scorer: ShadowScorer,
    drops: DropCounter,
    /// Sequence trackers per subscription: state, disturbance, forecasts.
    seq: [SeqTracker; 3],
    pending: Option<(VehicleState, Instant)>,
    last_command: Option<ArmCommand>,
    report: PlannerReport,
    forecast_buf: Vec<f64>,
    source_changed: bool,
    /// Scores computed at their tick, waiting to be published: (tick, id, score).
    scores_due: Vec<(u64, String, predictor::Score)>,
}

enum Choice {
    Wait,
    Use { id: String, shift: u64 },
    Fallback,
}

impl Planner {
    fn choose(&mut self, k: u64, arrived: Instant) -> Choice {
        let n = self.opts.horizon;
        let selected_alive = self.alive.contains(&self.selected);
        let latest = self.latest.get(&self.selected);
        if selected_alive {
            if let Some(f) = latest {
                if f.start_step == k {
                    if f.steps.len() >= n {
                        return Choice::Use {
                            id: self.selected.clone(),
                            shift: 0,
                        };
                    }
                    drop_message(
                        &mut self.drops,
                        DropKind::ShortForecast,
                        &self.selected,
                        &format!("{} steps, the horizon needs {n}", f.steps.len()),
                    );
                    return Choice::Fallback;
                }
            }
            let waiting = match self.opts.clock {
                ClockKind::Lockstep => true,
                ClockKind::Realtime => arrived.elapsed() < self.opts.forecast_wait,
            };
            if waiting {
                return Choice::Wait;
            }
            if let Some(f) = latest {
                if f.start_step < k && k - f.start_step <= self.opts.stale_periods {
                    let shift = k - f.start_step;
                    if f.steps.len() as u64 >= n as u64 + shift {
                        return Choice::Use {
                            id: self.selected.clone(),
                            shift,
                        };
                    }
                    drop_message(
                        &mut self.drops,
                        DropKind::ShortForecast,
                        &self.selected,
                        &format!(
                            "{} steps shifted by {shift}, the horizon needs {n}",
                            f.steps.len()
                        ),
                    );
                }
            }
        }
        Choice::Fallback
    }

    /// Plans the pending state if its forecast is there (or will not come); returns the
    /// command and status to publish.
    fn try_plan(&mut self, src: &Source) -> Option<(ArmCommand, PlannerStatus)> {
        let (state, arrived) = self.pending.as_ref()?;
        let k = state.header.k;
        self.controller.as_ref()?;
        let n = self.opts.horizon;
        let choice = self.choose(k, *arrived);
        let (used, shift) = match choice {
            Choice::Wait => return None,
            Choice::Use { id, shift } => {
                let f = &self.latest[&id];
                for (row, src_row) in self
                    .forecast_buf
                    .chunks_exact_mut(6)
                    .zip(&f.steps[shift as usize..])
                {
                    row.copy_from_slice(src_row);
                }
                (id, shift)
            }
            Choice::Fallback => {
                // The planner's own last-value forecast.
                if self.fallback.forecast(n, &mut self.forecast_buf).is_err() {
                    self.forecast_buf.fill(0.0);
                }
                (FALLBACK_SOURCE.to_string(), 0)
            }
        };
        let (state, _) = self.pending.take()?;
        let controller = self.controller.as_mut()?;
        let vehicle = transform(&state.vehicle_position_m, &state.vehicle_rotation);
        let started = Instant::now();
        let outcome = match controller.plan(&state.q_rad, &vehicle, &self.forecast_buf) {
            Ok(o) => o,
            Err(e) => {
                tracing::error!(step = k, "planning failed: {e}");
                return None;
            }
        };
        let step_time_us = started.elapsed().as_secs_f64() * 1e6;
        let fallback = used == FALLBACK_SOURCE;
        self.report.steps += 1;
        *self.report.used_sources.entry(used.clone()).or_insert(0) += 1;
        if shift > 0 {
            self.report.shifted_ticks += 1;
        }
        if fallback {
            self.report.fallback_ticks += 1;
        }
        if outcome.source == planner::PlanSource::SafeStop {
            self.report.safe_stops += 1;
        }
        let stamp = match self.opts.clock {
            ClockKind::Lockstep => state.header.stamp_ns,
            ClockKind::Realtime => epoch_ns(),
        };
        let cmd = ArmCommand {
            header: src.header(k, stamp),
            qdot_rad_s: outcome.qdot_rad_s,
        };
        let drops = self.drops.counts();
        self.report.dropped = drops.total();
        let status = PlannerStatus {
            header: src.header(k, stamp),
            horizon: n as u64,
            selected_source: self.selected.clone(),
            used_source: used,
            fallback,
            forecast_shift_steps: shift,
            plan_source: serde_json::to_value(outcome.source)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            primary_status: format!("{:?}", outcome.primary_status),
            iterations: outcome.iterations,
            solve_time_us: outcome.solve_time_us,
            step_time_us,
            steps: self.report.steps,
            fallback_ticks: self.report.fallback_ticks,
            safe_stops: self.report.safe_stops,
            dropped: drops,
        };
        self.last_command = Some(cmd.clone());
        Some((cmd, status))
    }
}

/// The planner's publishers, shared with the subscriber callbacks.
struct Outputs {
    src: Source,
    cmd: zenoh::pubsub::Publisher<'static>,
    status: zenoh::pubsub::Publisher<'static>,
    source: zenoh::pubsub::Publisher<'static>,
}

fn publish<M: protocol::Message>(publisher: &zenoh::pubsub::Publisher<'_>, msg: &M) {
    if let Err(e) = publisher.put(encode(msg)).wait() {
        tracing::warn!(key = %publisher.key_expr(), "publish failed: {e}");
    }
}

impl Planner {
    /// Plans if it can and publishes the command, the status and a changed source.
    fn plan_and_publish(&mut self, out: &Outputs) {
        if let Some((cmd, status)) = self.try_plan(&out.src) {
            publish(&out.cmd, &cmd);
            let k = cmd.header.k;
            if k > 0 && k % self.opts.score_every.max(1) == 0 {
                // Scores describe a defined tick: computed here, published by the async loop.
                let ids: Vec<String> = self.scorer.ids().map(str::to_string).collect();
                for id in ids {
                    if let Some(score) = self.scorer.score(&id) {
                        self.scores_due.push((k, id, score));
                    }
                }
            }
            if self.source_changed {
                self.source_changed = false;
                publish(
                    &out.source,
                    &ForecastSource {
                        header: out.src.header(cmd.header.k, cmd.header.stamp_ns),
                        predictor_id: self.selected.clone(),
                    },
                );
            }
            publish(&out.status, &status);
        }
    }

    fn on_state(&mut self, key: &str, bytes: &[u8], out: &Outputs) {
        match decode::<VehicleState>(bytes) {
            Err(e) => drop_message(&mut self.drops, e.kind(), key, &e),
            Ok(st) if !self.seq[0].accept(&st.header) => drop_message(
                &mut self.drops,
                DropKind::StaleSequence,
                key,
                &"repeated or old sequence number",
            ),
            Ok(st) => {
                let k = st.header.k;
                match &self.last_command {
                    // A resent state: the same command again, never solved twice.
                    Some(c) if c.header.k == k => {
                        let mut again = c.clone();
                        again.header = out.src.header(k, c.header.stamp_ns);
                        publish(&out.cmd, &again);
                    }
                    Some(c) if c.header.k > k => {}
                    _ => {
                        self.pending = Some((st, Instant::now()));
                        self.plan_and_publish(out);
                    }
                }
            }
        }
    }

    fn on_sample(&mut self, key: &str, bytes: &[u8]) {
        match decode::<Disturbance>(bytes) {
            Err(e) => drop_message(&mut self.drops, e.kind(), key, &e),
            Ok(d) if !self.seq[1].accept(&d.header) => drop_message(
                &mut self.drops,
                DropKind::StaleSequence,
                key,
                &"repeated or old sequence number",
            ),
            Ok(d) => {
                if let (Some(step), Some(nu), Some(t)) = (d.sample_step, d.nu, d.sample_t_secs) {
                    if self.fallback_last_step.is_none_or(|last| step > last) {
                        self.fallback_last_step = Some(step);
                        let _ = self.fallback.observe(t, &nu);
                        self.scorer.add_actual(step, &nu);
                    }
                }
            }
        }
    }

    fn on_forecast(&mut self, id: &str, key: &str, bytes: &[u8], out: &Outputs) {
        match decode::<Forecast>(bytes) {
            Err(e) => drop_message(&mut self.drops, e.kind(), key, &e),
            Ok(f) if !self.seq[2].accept(&f.header) => drop_message(
                &mut self.drops,
                DropKind::StaleSequence,
                key,
                &"repeated or old sequence number",
            ),
            Ok(f) => {
                self.scorer.add_forecast(id, f.start_step, &f.steps);
                let newer = self.latest.get(id).is_none_or(|old| {
                    f.start_step >= old.start_step || f.header.incarnation != old.header.incarnation
                });
                if newer {
                    self.latest.insert(id.to_string(), f);
                }
                if id == self.selected {
                    self.plan_and_publish(out);
                }
            }
        }
    }

    fn on_target(&mut self, key: &str, bytes: &[u8], out: &Outputs) {
        match decode::<Target>(bytes) {
            Err(e) => drop_message(&mut self.drops, e.kind(), key, &e),
            Ok(t) => {
                if self.controller.is_none() {
                    let target = transform(&t.position_m, &t.rotation);
                    match Controller::new(&self.opts.scenario, self.opts.horizon, target) {
                        Ok(c) => self.controller = Some(c),
                        Err(e) => tracing::error!("cannot build the controller: {e}"),
                    }
                    self.plan_and_publish(out);
                }
            }
        }
    }
}

/// Runs until `shutdown`. States, forecasts, samples and targets are handled in their
/// subscribers' callbacks, on the thread that received them (no hand-off between threads on
/// the control path); liveliness, switch queries, the realtime deadline and the scores in
/// the async loop.
pub async fn run(
    opts: PlannerOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<PlannerReport> {
    tokio::pin!(shutdown);
    protocol::validate_chunk("--predictor", &opts.predictor).map_err(anyhow::Error::msg)?;
    opts.scenario.mpc_config(opts.horizon).validate()?;
    let out = Arc::new(Outputs {
        src: Source::new(&opts.id)?,
        cmd: control_publisher(session, keys.arm_command()).await?,
        status: data_publisher(session, keys.planner_status()).await?,
        source: data_publisher(session, keys.planner_forecast_source()).await?,
    });
    let startup_timeout = opts.startup_timeout;
    let planner = Arc::new(Mutex::new(Planner {
        selected: opts.predictor.clone(),
        controller: None,
        alive: HashSet::new(),
        latest: HashMap::new(),
        fallback: LastValuePredictor::new(6),
        fallback_last_step: None,
        scorer: ShadowScorer::new(opts.horizon, opts.score_window),
        drops: DropCounter::default(),
        seq: Default::default(),
        pending: None,
        last_command: None,
        report: PlannerReport::default(),
        forecast_buf: vec![0.0; opts.horizon * 6],
        source_changed: true,
        scores_due: Vec::new(),
        opts,
    }));
    macro_rules! callback_sub {
        ($key:expr, |$p:ident, $k:ident, $bytes:ident, $out:ident| $body:expr) => {{
            let (pl, o) = (planner.clone(), out.clone());
            let key = $key;
            session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let $k = sample.key_expr().as_str();
                    let $bytes = sample.payload().to_bytes();
                    let $out: &Outputs = &o;
                    if let Ok(mut guard) = pl.lock() {
                        let $p: &mut Planner = &mut guard;
                        $body;
                    }
                })
                .await
                .map_err(|e| anyhow::anyhow!("subscribe {key}: {e}"))?
        }};
    }
    let _states = callback_sub!(keys.vehicle_state(), |p, k, b, o| p.on_state(k, &b, o));
    let _samples = callback_sub!(keys.disturbance(), |p, k, b, _o| p.on_sample(k, &b));
    let keys_for_ids = keys.clone();
    let _forecasts = callback_sub!(keys.forecast_all(), |p, k, b, o| {
        if let Some(id) = keys_for_ids.forecast_id(k) {
            let id = id.to_string();
            p.on_forecast(&id, k, &b, o);
        }
    });
    let _targets = callback_sub!(keys.target(), |p, k, b, o| p.on_target(k, &b, o));
    let alive = session
        .liveliness()
        .declare_subscriber(keys.alive("predictor", "*"))
        .history(true)
        .await
        .map_err(|e| anyhow::anyhow!("liveliness subscriber: {e}"))?;
    let switch = session
        .declare_queryable(keys.planner_switch())
        .await
        .map_err(|e| anyhow::anyhow!("queryable {}: {e}", keys.planner_switch()))?;
    let mut score_pubs: HashMap<String, zenoh::pubsub::Publisher<'static>> = HashMap::new();
    // The planner's own token is declared once its selected predictor is alive (or after
    // `startup_timeout`): a simulator that waits for a planner then also has a forecast source,
    // and a lockstep run starts the same way every time.
    let mut token: Option<zenoh::liveliness::LivelinessToken> = None;
    let startup_deadline = Instant::now() + startup_timeout;
    let token_key = keys.alive("planner", &opts_id(&planner));
    let mut tick = tokio::time::interval(Duration::from_millis(5));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            s = alive.recv_async() => {
                let Ok(s) = s else { break };
                let key = s.key_expr().as_str().to_string();
                if let (Some((_, id)), Ok(mut p)) = (keys.parse_alive(&key), planner.lock()) {
                    match s.kind() {
                        SampleKind::Put => { p.alive.insert(id.to_string()); }
                        SampleKind::Delete => {
                            p.alive.remove(id);
                            p.latest.remove(id);
                            if id == p.selected {
                                tracing::warn!(predictor = id, "selected predictor gone: planning on the fallback");
                            }
                        }
                    }
                    p.plan_and_publish(&out);
                }
            }
            q = switch.recv_async() => {
                let Ok(q) = q else { break };
                let req = q.payload().map(|b| b.to_bytes().to_vec()).unwrap_or_default();
                let reply = match planner.lock() {
                    Ok(mut p) => {
                        let (ok, message) = match decode::<SwitchRequest>(&req) {
                            Err(e) => (false, format!("bad request: {e}")),
                            Ok(r) if p.alive.contains(&r.predictor_id) => {
                                if r.predictor_id != p.selected {
                                    p.selected = r.predictor_id.clone();
                                    p.source_changed = true;
                                }
                                (true, format!("using {} from the next tick on", r.predictor_id))
                            }
                            Ok(r) => {
                                let mut alive: Vec<&String> = p.alive.iter().collect();
                                alive.sort();
                                let list = if alive.is_empty() { "none".to_string() } else { alive.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ") };
                                (false, format!("no live predictor '{}' (alive: {list})", r.predictor_id))
                            }
                        };
                        SwitchReply { header: out.src.header(0, epoch_ns()), ok, message, selected: p.selected.clone() }
                    }
                    Err(_) => break,
                };
                if let Err(e) = q.reply(q.key_expr().clone(), encode(&reply)).await {
                    tracing::warn!("switch reply failed: {e}");
                }
            }
            _ = tick.tick() => {}
        }
        let (scores, ready) = {
            let Ok(mut p) = planner.lock() else { break };
            // The realtime deadline of a pending state.
            p.plan_and_publish(&out);
            (
                std::mem::take(&mut p.scores_due),
                p.alive.contains(&p.selected),
            )
        };
        if token.is_none() && (ready || Instant::now() >= startup_deadline) {
            if !ready {
                tracing::warn!("selected predictor not alive: starting on the fallback");
            }
            token = Some(
                session
                    .liveliness()
                    .declare_token(token_key.clone())
                    .await
                    .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?,
            );
        }
        for (k, id, score) in scores {
            if !score_pubs.contains_key(&id) {
                score_pubs.insert(
                    id.clone(),
                    data_publisher(session, keys.forecast_score(&id)).await?,
                );
            }
            if let Some(publisher) = score_pubs.get(&id) {
                put(
                    publisher,
                    &ForecastScore {
                        header: out.src.header(k, epoch_ns()),
                        predictor_id: id.clone(),
                        samples: score.samples,
                        rmse: score.rmse,
                    },
                )
                .await;
            }
        }
    }
    let report = planner.lock().map(|p| p.report.clone()).unwrap_or_default();
    Ok(report)
}

fn opts_id(planner: &Arc<Mutex<Planner>>) -> String {
    planner
        .lock()
        .map(|p| p.opts.id.clone())
        .unwrap_or_default()
}
