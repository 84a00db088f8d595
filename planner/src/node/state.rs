//! The planner process's state and its message handlers: the wiring between the inbox, the
//! [`ForecastSupervisor`], the [`Controller`] and the publishers. Handlers run in the
//! subscribers' callbacks, on the thread that received the message.

use std::time::Instant;

use kinematics::Transform;
use node_kit::{publish, Clock, Inbox, Source};
use predictor::{ForecastGuard, GuardParams, Score, ShadowScorer};
use protocol::{
    ArmCommand, Disturbance, DropKind, Forecast, ForecastSource, PlannerStatus, Target,
    VehicleState,
};
use zenoh::pubsub::Publisher;

use super::{PlannerNodeOptions, PlannerReport};
use crate::supervisor::{
    state_action, Choice, FallbackReason, ForecastUse, HeldForecast, HeldModel, StateAction,
};
use crate::{Controller, ForecastSupervisor, SupervisorConfig};

// The supervisor's ring holds the samples of the highest order the decoder accepts.
const _: () = assert!(crate::supervisor::SAMPLE_RING_LEN == protocol::MAX_RECURSION_ORDER as usize);

/// Subscriptions with a sequence tracker of their own.
const STATE: usize = 0;
const SAMPLE: usize = 1;
const FORECAST: usize = 2;

/// The planner's publishers, shared with the subscriber callbacks.
pub(super) struct Outputs {
    pub src: Source,
    pub cmd: Publisher<'static>,
    pub status: Publisher<'static>,
    pub source: Publisher<'static>,
    pub task: Publisher<'static>,
}

pub(super) struct NodeState {
    pub opts: PlannerNodeOptions,
    pub sup: ForecastSupervisor,
    pub report: PlannerReport,
    /// Scores computed at their tick, waiting to be published: (tick, id, score).
    pub scores_due: Vec<(u64, String, Score)>,
    clock: Clock,
    controller: Option<Controller>,
    scorer: ShadowScorer,
    inbox: Inbox<3>,
    guard: ForecastGuard,
    /// When a guard trip was last logged (at most once a second).
    trip_logged: Option<Instant>,
    /// When a stream eviction was last logged (at most once a second).
    evict_logged: Option<Instant>,
    pending: Option<(VehicleState, Instant)>,
    last_command: Option<ArmCommand>,
    forecast_buf: Vec<f64>,
}

impl NodeState {
    pub fn new(opts: PlannerNodeOptions) -> anyhow::Result<Self> {
        let n = opts.mpc.horizon;
        let clock = Clock::start(opts.clock, opts.mpc.dt_secs);
        let sup = ForecastSupervisor::new(
            SupervisorConfig {
                horizon: n,
                waits_for_forecast: clock.waits_for_inputs(),
                forecast_wait: opts.forecast_wait,
                stale_periods: opts.stale_periods,
                model_stale_periods: opts.model_stale_periods,
            },
            &opts.predictor,
        );
        Ok(Self {
            scorer: ShadowScorer::new(n, opts.score_window),
            forecast_buf: vec![0.0; n * 6],
            sup,
            clock,
            controller: None,
            inbox: Inbox::default(),
            guard: ForecastGuard::new(6, GuardParams::default())?,
            trip_logged: None,
            evict_logged: None,
            pending: None,
            last_command: None,
            report: PlannerReport::default(),
            scores_due: Vec::new(),
            opts,
        })
    }

    /// Plans the pending state if its forecast is there (or will not come).
    fn try_plan(
        &mut self,
        src: &Source,
    ) -> Option<(ArmCommand, PlannerStatus, Option<protocol::TaskReference>)> {
        let (state, arrived) = self.pending.as_ref()?;
        self.controller.as_ref()?;
        let k = state.header.k;
        let choice = self.sup.choose(k, arrived.elapsed());
        match choice {
            Choice::Wait => return None,
            Choice::Fallback(FallbackReason::Short { rows, need }) => self.inbox.drop(
                DropKind::ShortForecast,
                self.sup.selected(),
                &format!("{rows} steps after alignment, the horizon needs {need}"),
            ),
            _ => {}
        }
        let forecast_use = self.sup.fill(choice, &mut self.forecast_buf);
        let used = self.sup.source_of(forecast_use).to_string();
        // The same guard as the in-process loop's: a forecast beyond the bound of the recent
        // samples, or not finite (an unstable recursion, re-anchored or not), is planned as last
        // value (and counted).
        let n = self.opts.mpc.horizon;
        if let Ok(Some(trip)) = self.guard.check(n, &mut self.forecast_buf) {
            let now = Instant::now();
            if self
                .trip_logged
                .is_none_or(|t| now.duration_since(t).as_secs() >= 1)
            {
                self.trip_logged = Some(now);
                tracing::warn!(step = k, source = %used, ?trip, "forecast beyond the guard's bound: planning on last value");
            }
        }
        let shift = match choice {
            Choice::Use { shift } | Choice::Reanchor { shift } => shift,
            _ => 0,
        };
        let (state, _) = self.pending.take()?;
        let vehicle = Transform::from_arrays(&state.vehicle_position_m, &state.vehicle_rotation);
        let started = Instant::now();
        let controller = self.controller.as_mut()?;
        let was_recovering = controller.is_recovering();
        let outcome = match controller.plan(k, &state.q_rad, &vehicle, &self.forecast_buf) {
            Ok(o) => o,
            Err(e) => {
                tracing::error!(step = k, "planning failed: {e}");
                return None;
            }
        };
        let recovering = outcome.source == crate::PlanSource::Recovering;
        if recovering && !was_recovering {
            tracing::warn!(
                step = k,
                "the end effector is far from its target and the MPC cannot bring it back: \
                 returning the arm to its nominal configuration (plan_source recovering)"
            );
        } else if was_recovering && !recovering {
            tracing::info!(step = k, "recovery done: the MPC plans again");
        }
        let step_time_us = started.elapsed().as_secs_f64() * 1e6;
        let fallback = forecast_use == ForecastUse::Fallback;
        let r = &mut self.report;
        r.steps += 1;
        *r.used_sources.entry(used.clone()).or_insert(0) += 1;
        match forecast_use {
            ForecastUse::Fresh => r.fresh_ticks += 1,
            ForecastUse::Reanchored => r.reanchored_ticks += 1,
            ForecastUse::Shifted => r.shifted_ticks += 1,
            ForecastUse::Fallback => r.fallback_ticks += 1,
        }
        r.safe_stops += u64::from(outcome.source == crate::PlanSource::SafeStop);
        r.recovering_steps += u64::from(recovering);
        let stamp = self.clock.answer_stamp(state.header.stamp_ns);
        let cmd = ArmCommand {
            header: src.header(k, stamp),
            qdot_rad_s: outcome.qdot_rad_s,
        };
        let drops = self.inbox.counts();
        r.dropped = drops.total();
        let status = PlannerStatus {
            header: src.header(k, stamp),
            horizon: self.opts.mpc.horizon as u64,
            selected_source: self.sup.selected().to_string(),
            used_source: used,
            fallback,
            forecast_shift_steps: shift,
            forecast_use: forecast_use.as_str().to_string(),
            plan_source: outcome.source.as_str().to_string(),
            primary_status: outcome.primary_status.as_str().to_string(),
            iterations: outcome.iterations,
            solve_time_us: outcome.solve_time_us,
            step_time_us,
            steps: r.steps,
            fresh_ticks: r.fresh_ticks,
            reanchored_ticks: r.reanchored_ticks,
            shifted_ticks: r.shifted_ticks,
            fallback_ticks: r.fallback_ticks,
            safe_stops: r.safe_stops,
            guard_trips: self.guard.trips(),
            conflicting_sources: drops.foreign,
            evicted_streams: self.sup.evicted_streams(),
            dropped: drops,
        };
        self.last_command = Some(cmd.clone());
        let controller = self.controller.as_ref()?;
        let reference = match (controller.reference(), controller.task()) {
            (Some(r), Some(t)) => Some(crate::task::wire::reference_message(
                src.header(k, stamp),
                r,
                t,
                self.opts.mpc.horizon,
            )),
            _ => None,
        };
        Some((cmd, status, reference))
    }

    /// Plans if it can and publishes the command, the status and a changed source.
    pub fn plan_and_publish(&mut self, out: &Outputs) {
        let Some((cmd, status, reference)) = self.try_plan(&out.src) else {
            return;
        };
        publish(&out.cmd, &cmd);
        if let Some(r) = &reference {
            publish(&out.task, r);
        }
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
        if self.sup.take_source_changed() {
            let header = out.src.header(k, cmd.header.stamp_ns);
            let predictor_id = self.sup.selected().to_string();
            publish(
                &out.source,
                &ForecastSource {
                    header,
                    predictor_id,
                },
            );
        }
        publish(&out.status, &status);
    }

    pub fn on_state(&mut self, key: &str, bytes: &[u8], out: &Outputs) {
        let Some(st) = self.inbox.take::<VehicleState>(STATE, key, bytes) else {
            return;
        };
        let k = st.header.k;
        match state_action(self.last_command.as_ref().map(|c| c.header.k), k) {
            StateAction::Resend => {
                if let Some(c) = &self.last_command {
                    let mut again = c.clone();
                    again.header = out.src.header(k, c.header.stamp_ns);
                    publish(&out.cmd, &again);
                }
            }
            StateAction::Ignore => {}
            StateAction::Plan => {
                self.pending = Some((st, Instant::now()));
                self.plan_and_publish(out);
            }
        }
    }

    pub fn on_sample(&mut self, key: &str, bytes: &[u8]) {
        let Some(d) = self.inbox.take::<Disturbance>(SAMPLE, key, bytes) else {
            return;
        };
        if let (Some(step), Some(nu), Some(t)) = (d.sample_step, d.nu, d.sample_t_secs) {
            if self.sup.sample(step, nu) {
                self.scorer.add_actual(step, &nu);
                // The guard sees the samples the in-process loop's sees, in the same order:
                // disturbance k leaves the simulator before state k, on the same priority.
                let _ = self.guard.observe(t, &nu);
            }
        }
    }

    /// Counts a drop decided before decoding (an oversized payload, a rate limit).
    /// Answers one task request (`planner/task`): start the scenario's task from the next
    /// step, stop it, or say how it stands.
    pub fn task_reply(&mut self, src: &Source, request: &[u8]) -> protocol::TaskReply {
        let next_step = self.last_command.as_ref().map_or(0, |c| c.header.k + 1);
        let (ok, message) = match protocol::decode::<protocol::TaskRequest>(request) {
            Err(e) => (false, format!("bad request: {e}")),
            Ok(r) => match (r.action.as_str(), self.controller.as_mut()) {
                ("status", _) => (true, "status".to_string()),
                (_, None) => (
                    false,
                    "the planner has no target yet: try again".to_string(),
                ),
                ("start", Some(c)) => match (&self.opts.task, c.reference()) {
                    (_, Some(r)) if r.at(next_step).phase != crate::task::Phase::Done => (
                        false,
                        "a task is running: stop it first (auvms task stop)".to_string(),
                    ),
                    (Err(why), _) => (false, format!("no task to start: {why}")),
                    (Ok(task), _) => {
                        let mut task = task.clone();
                        task.start_step = next_step;
                        match c.set_task(task) {
                            Ok(()) => {
                                tracing::info!(step = next_step, "task started by request");
                                (true, format!("pile-raster starts at step {next_step}"))
                            }
                            Err(e) => (false, e.to_string()),
                        }
                    }
                },
                ("stop", Some(c)) => {
                    if c.task().is_some() {
                        c.stop_task();
                        tracing::info!(step = next_step, "task stopped by request");
                        (true, "stopped: the tool holds where it is".to_string())
                    } else {
                        (false, "no task is running".to_string())
                    }
                }
                (other, _) => (false, format!("unknown action {other}")),
            },
        };
        let c = self.controller.as_ref();
        let reference = c.and_then(Controller::reference);
        let now = reference.map(|r| r.at(next_step.saturating_sub(1)));
        protocol::TaskReply {
            header: src.header(0, node_kit::epoch_ns()),
            ok,
            message,
            task: match c.and_then(Controller::task) {
                Some(_) => "pile-raster".into(),
                None => "hold".into(),
            },
            phase: now.map(|r| r.phase.as_str().to_string()),
            path_m: now.map_or(0.0, |r| r.path_m),
            path_length_m: reference.map_or(0.0, |r| r.path().length_m()),
        }
    }

    pub fn drop_message(&mut self, kind: DropKind, key: &str, why: &dyn std::fmt::Display) {
        self.inbox.drop(kind, key, why);
    }

    /// A predictor's token appeared.
    pub fn announce(&mut self, id: &str, incarnation: u64) {
        if let Some(evicted) = self.sup.announce(id, incarnation) {
            self.scorer.remove(&evicted);
            let now = Instant::now();
            if self
                .evict_logged
                .is_none_or(|t| now.duration_since(t).as_secs() >= 1)
            {
                self.evict_logged = Some(now);
                tracing::warn!(
                    stream = %evicted,
                    evicted = self.sup.evicted_streams(),
                    "more than {} forecast streams: forgot the one inactive longest (logged at most once a second)",
                    crate::supervisor::MAX_STREAMS
                );
            }
        }
    }

    /// A predictor's token went; returns whether the selected stream lost its publisher.
    pub fn withdraw(&mut self, id: &str, incarnation: u64) -> bool {
        let selected_gone = self.sup.withdraw(id, incarnation);
        if !self.sup.has_stream(id) {
            self.scorer.remove(id);
        }
        selected_gone
    }

    pub fn on_forecast(&mut self, id: &str, key: &str, bytes: &[u8], out: &Outputs) {
        if !self.sup.has_stream(id) {
            // No live token announces this stream: dropped on its key alone, not decoded.
            let why = "no predictor token announces this stream";
            self.inbox.drop(DropKind::Foreign, key, &why);
            return;
        }
        let sup = &self.sup;
        let from_publisher =
            |h: &protocol::Header| sup.from_publisher(id, &h.source, h.incarnation);
        let Some(f) = self
            .inbox
            .take_from::<Forecast>(FORECAST, key, bytes, from_publisher)
        else {
            return;
        };
        let most = self.opts.mpc.horizon + super::MAX_FORECAST_EXTRA_ROWS;
        if f.steps.len() > most {
            let why = format!("{} rows, at most {most} are taken", f.steps.len());
            self.inbox.drop(DropKind::Oversize, key, &why);
            return;
        }
        self.scorer.add_forecast(id, f.start_step, &f.steps);
        // The decoder checked the recursion (order, number of coefficients, finite).
        let model = f.recursion.map(|r| HeldModel {
            model: predictor::LinearModel {
                order: r.order as usize,
                coefficients: r.coefficients,
                periods_steps: r.periods_steps.unwrap_or_default(),
            },
            fit_step: r.fit_step,
        });
        let held = HeldForecast {
            start_step: f.start_step,
            incarnation: f.header.incarnation,
            rows: f.steps,
            model,
        };
        if self.sup.forecast(id, held) {
            self.plan_and_publish(out);
        }
    }

    pub fn on_target(&mut self, key: &str, bytes: &[u8], out: &Outputs) {
        let Some(t) = self.inbox.decode::<Target>(key, bytes) else {
            return;
        };
        if self.controller.is_none() {
            let target = Transform::from_arrays(&t.position_m, &t.rotation);
            match Controller::new(self.opts.system.clone(), self.opts.mpc.clone(), target) {
                Ok(mut c) => {
                    if let (true, Ok(task)) = (self.opts.task_at_start, self.opts.task.clone()) {
                        if let Err(e) = c.set_task(task) {
                            tracing::error!("cannot run the task: {e}");
                        }
                    }
                    self.controller = Some(c);
                }
                Err(e) => tracing::error!("cannot build the controller: {e}"),
            }
            self.plan_and_publish(out);
        }
    }
}
