//! Stalls seen by `up`: a component that is alive (it holds its liveliness token) but publishes
//! nothing it should for more than [`STALL_PERIODS`] periods of the run's clock. Pure logic with
//! an explicit "now", unit-tested without processes; `up` feeds it the tokens and outputs it
//! receives and asks it, every few milliseconds, what started.
//!
//! What each component should publish: the simulator a `vehicle/state` of a new step each step,
//! the planner a `planner/status` each step (beside its `arm/command`), the selected predictor a
//! `forecast/<id>` each step, the recorder a `recorder/status` once a second (its own period,
//! [`RECORDER_STATUS_PERIOD`], on both clocks).
//!
//! **Realtime** (the simulator is the clock):
//! - the simulator is stalled when it has published no new step for more than 2 periods;
//! - the planner and the selected predictor answer the simulator's states; one of them is
//!   stalled when it owes an answer (the simulator's newest step is newer than its own newest)
//!   and has published nothing for more than 2 periods, counted from its last output or, when
//!   later, from one period before the first state it owes (for its first output: from that
//!   state). So a component is never stalled because the simulator was: when the simulator
//!   steps again after a stall of its own, the others have a period to answer.
//!
//! **Lockstep** (each step waits on the loop): the whole loop making no progress (no new step in
//! the simulator's state, the selected predictor's forecast or the planner's status) for more
//! than 2 periods of wall time is a stall of the component whose output for the current step
//! is missing: the selected predictor, when it is alive and has not answered the newest state;
//! else the planner, when it has not; else (the command is there) the simulator. A component
//! is not stalled while the loop legitimately waits on another: the predictor waits for the
//! state's sample, the planner for the forecast, the simulator for the command.
//!
//! On both clocks a component without its token is never stalled (it is gone: supervision
//! restarts it), and a token that appears or goes (a restart) gives the loop
//! [`StallRules::newcomer_grace`] more (`up` gives it 1 s: a restarted planner plans once it has
//! the target, which a realtime simulator sends every 20 steps, a lockstep one with every resend
//! of a waiting step's state). An episode starts when the rule first holds and ends when the component publishes
//! again (or its token goes); each start is counted.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Periods without the output a component owes that make a stall.
pub const STALL_PERIODS: u32 = 2;

/// The recorder's status period (`recorder/status`, once a second).
pub const RECORDER_STATUS_PERIOD: Duration = Duration::from_secs(1);

/// Tokens followed at most (a flood of tokens is not remembered).
const MAX_TOKENS: usize = 256;

/// A watched component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Part {
    /// The simulator (`vehicle/state`).
    Simulator,
    /// The planner (`planner/status`).
    Planner,
    /// The selected predictor (`forecast/<id>`).
    Predictor,
    /// The recorder (`recorder/status`).
    Recorder,
}

impl Part {
    const ALL: [Part; 4] = [
        Part::Simulator,
        Part::Planner,
        Part::Predictor,
        Part::Recorder,
    ];

    /// Its name in `up --json`'s `stalls` (the component of its liveliness token).
    pub fn name(self) -> &'static str {
        match self {
            Part::Simulator => "vehicle-sim",
            Part::Planner => "planner",
            Part::Predictor => "predictor",
            Part::Recorder => "recorder",
        }
    }

    fn of_component(component: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == component)
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// The rules of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StallRules {
    /// Lockstep (the loop's progress) or realtime (each component's own outputs).
    pub lockstep: bool,
    /// The control period.
    pub period: Duration,
    /// The recorder's status period.
    pub recorder_period: Duration,
    /// More time for the loop after a token of the loop appears or goes (a restarted planner
    /// waits for the simulator's next target).
    pub newcomer_grace: Duration,
}

/// An output `up` received.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output<'a> {
    /// The simulator's state of step `k`.
    State {
        /// Its step.
        k: u64,
    },
    /// The planner's status of step `k`.
    PlannerStatus {
        /// The step planned.
        k: u64,
        /// The predictor it selected.
        selected: &'a str,
    },
    /// A predictor's forecast for step `k`.
    Forecast {
        /// The predictor's id.
        id: &'a str,
        /// The step it is for.
        k: u64,
    },
    /// A recorder's status.
    RecorderStatus,
}

/// The start or end of a stall episode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StallEvent {
    /// `part` (for the predictor: `id`) has published nothing it owes for `silent`.
    Started {
        /// The component.
        part: Part,
        /// The predictor's id (empty for the others).
        id: String,
        /// Since its silence began.
        silent: Duration,
        /// Its episodes so far, this one included.
        episodes: u64,
    },
    /// It published again (or, `gone`, its token went) after `silent`.
    Ended {
        /// The component.
        part: Part,
        /// The predictor's id (empty for the others).
        id: String,
        /// The whole silence.
        silent: Duration,
        /// Its token went (or the planner selected another predictor) rather than an output.
        gone: bool,
    },
}

/// What is known of one component.
#[derive(Debug, Clone, Default)]
struct Track {
    /// Since when its token is held (`None`: not alive).
    alive_since: Option<Instant>,
    /// Its newest new output.
    last_out: Option<Instant>,
    /// The step of its newest output.
    last_k: Option<u64>,
    /// Realtime: since when it owes an answer to the simulator's state.
    owed_since: Option<Instant>,
    /// The start of the silence of its open episode.
    stalled: Option<Instant>,
}

/// The stall detector of one run.
#[derive(Debug, Clone)]
pub struct StallWatch {
    rules: StallRules,
    tracks: [Track; 4],
    episodes: [u64; 4],
    /// The predictor the planner selected.
    selected: String,
    /// Every token held: its key, its component and id, since when.
    tokens: BTreeMap<String, (Part, String, Instant)>,
    /// Lockstep: the newest new step of the loop.
    last_progress: Option<Instant>,
    /// The newest appearance or loss of a loop component's token.
    loop_changed: Option<Instant>,
}

impl StallWatch {
    /// Nothing seen yet; the planner starts on predictor `selected`.
    pub fn new(rules: StallRules, selected: &str) -> Self {
        Self {
            rules,
            tracks: Default::default(),
            episodes: [0; 4],
            selected: selected.to_string(),
            tokens: BTreeMap::new(),
            last_progress: None,
            loop_changed: None,
        }
    }

    /// A liveliness token `key` of `component`/`id` appeared (`alive`) or went.
    pub fn token(
        &mut self,
        component: &str,
        id: &str,
        key: &str,
        alive: bool,
        now: Instant,
    ) -> Option<StallEvent> {
        let part = Part::of_component(component)?;
        if alive {
            if !self.tokens.contains_key(key) && self.tokens.len() >= MAX_TOKENS {
                return None;
            }
            self.tokens
                .insert(key.to_string(), (part, id.to_string(), now));
        } else {
            self.tokens.remove(key)?;
        }
        if part == Part::Predictor && id != self.selected {
            return None;
        }
        if part != Part::Recorder {
            self.loop_changed = Some(now);
        }
        let still = self.is_alive(part);
        let t = &mut self.tracks[part.index()];
        if alive {
            // A new token (a restarted process): its own time starts now.
            t.alive_since = Some(now);
            None
        } else if !still {
            t.alive_since = None;
            t.owed_since = None;
            self.end(part, now, true)
        } else {
            None
        }
    }

    /// Whether a token of `part` (the selected predictor's) is held.
    fn is_alive(&self, part: Part) -> bool {
        self.tokens
            .values()
            .any(|(p, id, _)| *p == part && (part != Part::Predictor || *id == self.selected))
    }

    /// Since when the selected predictor's oldest token is held.
    fn selected_since(&self) -> Option<Instant> {
        (self.tokens.values())
            .filter(|(p, id, _)| *p == Part::Predictor && *id == self.selected)
            .map(|(_, _, since)| *since)
            .min()
    }

    /// An output received at `now`; returns the episodes it ends.
    pub fn output(&mut self, out: Output<'_>, now: Instant) -> Vec<StallEvent> {
        let mut events = Vec::new();
        let (part, k) = match out {
            Output::State { k } => (Part::Simulator, Some(k)),
            Output::PlannerStatus { k, selected } => {
                if selected != self.selected {
                    events.extend(self.select(selected, now));
                }
                (Part::Planner, Some(k))
            }
            Output::Forecast { id, k } => {
                if id != self.selected {
                    return events;
                }
                (Part::Predictor, Some(k))
            }
            Output::RecorderStatus => (Part::Recorder, None),
        };
        let t = &mut self.tracks[part.index()];
        // A new step; or any output of a component (re)started since its last one.
        let restarted = t
            .last_out
            .is_none_or(|last| t.alive_since.is_some_and(|a| last < a));
        let new = match (k, t.last_k) {
            (Some(k), Some(last)) => k > last || restarted,
            _ => true,
        };
        if !new {
            return events;
        }
        t.last_out = Some(now);
        t.last_k = k.max(t.last_k);
        let sim_k = self.tracks[Part::Simulator.index()].last_k;
        match part {
            Part::Simulator => {
                for d in [Part::Planner, Part::Predictor] {
                    let t = &mut self.tracks[d.index()];
                    if t.owed_since.is_none() && t.last_k < sim_k {
                        t.owed_since = Some(now);
                    }
                }
            }
            Part::Planner | Part::Predictor => {
                let t = &mut self.tracks[part.index()];
                t.owed_since = (t.last_k < sim_k).then_some(now);
            }
            Part::Recorder => {}
        }
        if part == Part::Recorder || !self.rules.lockstep {
            events.extend(self.end(part, now, false));
        } else {
            // Lockstep: the loop moved on; whichever of it was stalled, is no longer.
            self.last_progress = Some(now);
            for p in [Part::Simulator, Part::Planner, Part::Predictor] {
                events.extend(self.end(p, now, false));
            }
        }
        events
    }

    /// The planner selected another predictor: its predecessor's episode ends, and the new one
    /// is followed from now.
    fn select(&mut self, id: &str, now: Instant) -> Option<StallEvent> {
        let ended = self.end(Part::Predictor, now, true);
        self.selected = id.to_string();
        let sim_k = self.tracks[Part::Simulator.index()].last_k;
        self.tracks[Part::Predictor.index()] = Track {
            alive_since: self.selected_since(),
            owed_since: sim_k.map(|_| now),
            ..Track::default()
        };
        ended
    }

    fn end(&mut self, part: Part, now: Instant, gone: bool) -> Option<StallEvent> {
        let since = self.tracks[part.index()].stalled.take()?;
        Some(StallEvent::Ended {
            part,
            id: self.id_of(part),
            silent: now.saturating_duration_since(since),
            gone,
        })
    }

    fn id_of(&self, part: Part) -> String {
        match part {
            Part::Predictor => self.selected.clone(),
            _ => String::new(),
        }
    }

    /// The episodes that start at `now`.
    pub fn check(&mut self, now: Instant) -> Vec<StallEvent> {
        let mut started = Vec::new();
        let limit = self.rules.period * STALL_PERIODS;
        let newcomer_grace = self.rules.newcomer_grace;
        let grace = move |at: Option<Instant>| at.map(|a| a + newcomer_grace);
        // The recorder, on its own period.
        let rec = &self.tracks[Part::Recorder.index()];
        if let Some(alive) = rec.alive_since {
            let since = rec.last_out.max(Some(alive)).unwrap_or(alive);
            started.extend(self.start(
                Part::Recorder,
                since,
                self.rules.recorder_period * STALL_PERIODS,
                now,
            ));
        }
        let sim = &self.tracks[Part::Simulator.index()];
        let Some(sim_k) = sim.last_k else {
            // The run has not started.
            return started;
        };
        if self.rules.lockstep {
            let behind = |p: Part| {
                let t = &self.tracks[p.index()];
                t.alive_since.is_some() && t.last_k < Some(sim_k)
            };
            let culprit = if behind(Part::Predictor) {
                Part::Predictor
            } else if self.tracks[Part::Planner.index()].last_k < Some(sim_k) {
                Part::Planner
            } else {
                Part::Simulator
            };
            let t = &self.tracks[culprit.index()];
            if t.alive_since.is_some() {
                let since = self
                    .last_progress
                    .max(grace(self.loop_changed))
                    .max(grace(t.alive_since));
                if let Some(since) = since {
                    started.extend(self.start(culprit, since, limit, now));
                }
            }
        } else {
            if let Some(alive) = sim.alive_since {
                let since = sim.last_out.max(grace(Some(alive))).unwrap_or(alive);
                started.extend(self.start(Part::Simulator, since, limit, now));
            }
            for p in [Part::Planner, Part::Predictor] {
                let t = &self.tracks[p.index()];
                let (Some(alive), Some(owed)) = (t.alive_since, t.owed_since) else {
                    continue;
                };
                let owed = match t.last_out {
                    // One period before the state it owes: the period it had to answer it.
                    Some(_) => owed.checked_sub(self.rules.period).unwrap_or(owed),
                    None => owed,
                };
                let since = t.last_out.max(Some(owed)).max(grace(Some(alive)));
                if let Some(since) = since {
                    started.extend(self.start(p, since, limit, now));
                }
            }
        }
        started
    }

    /// Starts an episode of `part` if it has been silent since `since` for more than `limit`.
    fn start(
        &mut self,
        part: Part,
        since: Instant,
        limit: Duration,
        now: Instant,
    ) -> Option<StallEvent> {
        let silent = now.checked_duration_since(since)?;
        let t = &mut self.tracks[part.index()];
        if silent <= limit || t.stalled.is_some() {
            return None;
        }
        t.stalled = Some(since);
        self.episodes[part.index()] += 1;
        Some(StallEvent::Started {
            part,
            id: self.id_of(part),
            silent,
            episodes: self.episodes[part.index()],
        })
    }

    /// Stall episodes of each component that had any (`up --json`'s `stalls`).
    pub fn episodes(&self) -> BTreeMap<String, u64> {
        Part::ALL
            .into_iter()
            .filter(|p| self.episodes[p.index()] > 0)
            .map(|p| (p.name().to_string(), self.episodes[p.index()]))
            .collect()
    }

    /// Every episode so far.
    pub fn total(&self) -> u64 {
        self.episodes.iter().sum()
    }

    /// The components stalled now.
    pub fn stalled_now(&self) -> Vec<Part> {
        Part::ALL
            .into_iter()
            .filter(|p| self.tracks[p.index()].stalled.is_some())
            .collect()
    }

    /// The predictor the planner selected.
    pub fn selected(&self) -> &str {
        &self.selected
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]

    use super::*;

    const P: Duration = Duration::from_millis(50);

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    fn watch(lockstep: bool) -> (StallWatch, Instant) {
        let mut w = StallWatch::new(
            StallRules {
                lockstep,
                period: P,
                recorder_period: RECORDER_STATUS_PERIOD,
                newcomer_grace: ms(1000),
            },
            "ar2",
        );
        // The tokens 2 s before the run (a newcomer's grace is over by then).
        let tokens = Instant::now();
        let t0 = tokens + ms(2000);
        for (c, id) in [
            ("vehicle-sim", "sim"),
            ("planner", "planner"),
            ("predictor", "ar2"),
            ("predictor", "last"),
            ("view", "view"),
        ] {
            assert_eq!(
                w.token(c, id, &format!("alive/{c}/{id}"), true, tokens),
                None
            );
        }
        (w, t0)
    }

    /// One realtime step k at `at`: the state, then the forecast and the status a few ms later.
    fn step(w: &mut StallWatch, k: u64, at: Instant, planner: bool, predictor: bool) {
        assert_eq!(w.output(Output::State { k }, at), vec![]);
        if predictor {
            w.output(Output::Forecast { id: "ar2", k }, at + ms(1));
            // Another predictor's forecasts are not the selected stream's.
            w.output(Output::Forecast { id: "last", k }, at + ms(1));
        }
        if planner {
            w.output(Output::PlannerStatus { k, selected: "ar2" }, at + ms(2));
        }
    }

    /// Checks every 10 ms in [from, to); returns the events with their times.
    fn checks(w: &mut StallWatch, from: Instant, to: Instant) -> Vec<(Instant, StallEvent)> {
        let mut out = Vec::new();
        let mut t = from;
        while t < to {
            out.extend(w.check(t).into_iter().map(|e| (t, e)));
            t += ms(10);
        }
        out
    }

    fn started(part: Part, e: &StallEvent) -> bool {
        matches!(e, StallEvent::Started { part: p, .. } if *p == part)
    }

    fn recorder_alive(w: &mut StallWatch, at: Instant) {
        w.token("recorder", "recorder", "alive/recorder/recorder", true, at);
    }

    #[test]
    fn a_clean_realtime_run_has_no_stall() {
        let (mut w, t0) = watch(false);
        recorder_alive(&mut w, t0);
        for k in 0..200 {
            let at = t0 + P * k as u32;
            step(&mut w, k, at, true, true);
            if k % 20 == 0 {
                w.output(Output::RecorderStatus, at);
            }
            assert_eq!(checks(&mut w, at, at + P), vec![]);
        }
        assert_eq!(w.total(), 0);
        assert!(w.episodes().is_empty());
    }

    #[test]
    fn before_the_first_state_nothing_is_stalled_but_the_recorder() {
        let (mut w, t0) = watch(false);
        recorder_alive(&mut w, t0);
        w.output(Output::RecorderStatus, t0);
        assert_eq!(checks(&mut w, t0, t0 + ms(1990)), vec![]);
        let e = checks(&mut w, t0 + ms(1990), t0 + ms(2100));
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(started(Part::Recorder, &e[0].1));
        assert_eq!(e[0].0, t0 + ms(2010), "more than 2 of its periods");
        let ended = w.output(Output::RecorderStatus, t0 + ms(3000));
        assert_eq!(
            ended,
            vec![StallEvent::Ended {
                part: Part::Recorder,
                id: String::new(),
                silent: ms(3000),
                gone: false
            }]
        );
        assert_eq!(w.episodes()["recorder"], 1);
    }

    #[test]
    fn a_stopped_realtime_planner_is_stalled_within_2_periods_and_only_it() {
        let (mut w, t0) = watch(false);
        for k in 0..10 {
            step(&mut w, k, t0 + P * k as u32, true, true);
        }
        // The planner answered step 9 at 452 ms and then stops; the simulator goes on.
        let stop = t0 + ms(452);
        let mut events = Vec::new();
        for k in 10..30 {
            let at = t0 + P * k as u32;
            step(&mut w, k, at, false, true);
            events.extend(checks(&mut w, at, at + P));
        }
        assert_eq!(events.len(), 1, "{events:?}");
        let (at, e) = &events[0];
        assert!(started(Part::Planner, e), "{e:?}");
        assert!(
            *at - stop > 2 * P && *at - stop <= 2 * P + ms(10),
            "{:?}",
            *at - stop
        );
        assert_eq!(w.stalled_now(), vec![Part::Planner]);
        // It answers again: the episode ends with the silence's length.
        let back = t0 + ms(1502);
        let ended = w.output(
            Output::PlannerStatus {
                k: 30,
                selected: "ar2",
            },
            back,
        );
        assert!(
            matches!(&ended[..], [StallEvent::Ended { part: Part::Planner, silent, gone: false, .. }] if *silent == back - stop),
            "{ended:?}"
        );
        assert!(w.stalled_now().is_empty());
        for k in 31..60 {
            let at = t0 + P * k as u32;
            step(&mut w, k, at, true, true);
            assert_eq!(checks(&mut w, at, at + P), vec![]);
        }
        assert_eq!(w.episodes(), BTreeMap::from([("planner".to_string(), 1)]));
    }

    #[test]
    fn a_stopped_realtime_simulator_stalls_only_itself() {
        let (mut w, t0) = watch(false);
        for k in 0..10 {
            step(&mut w, k, t0 + P * k as u32, true, true);
        }
        // Step 9 at 450 ms was the last; nothing for 1 s.
        let last = t0 + ms(450);
        let events = checks(&mut w, last, last + ms(1000));
        assert_eq!(events.len(), 1, "{events:?}");
        assert!(started(Part::Simulator, &events[0].1));
        assert_eq!(events[0].0, last + ms(110));
        // It steps again (catching up quickly): the planner and predictor answer at once and
        // are not stalled for the simulator's silence.
        let mut t = last + ms(1000);
        let mut after = Vec::new();
        for k in 10..40 {
            let ended = w.output(Output::State { k }, t);
            if k == 10 {
                assert!(matches!(
                    &ended[..],
                    [StallEvent::Ended {
                        part: Part::Simulator,
                        ..
                    }]
                ));
            }
            after.extend(checks(&mut w, t, t + ms(1)));
            w.output(Output::Forecast { id: "ar2", k }, t + ms(1));
            w.output(Output::PlannerStatus { k, selected: "ar2" }, t + ms(2));
            after.extend(checks(&mut w, t + ms(2), t + ms(10)));
            t += ms(10);
        }
        assert_eq!(after, vec![]);
        assert_eq!(
            w.episodes(),
            BTreeMap::from([("vehicle-sim".to_string(), 1)])
        );
    }

    #[test]
    fn a_stopped_selected_predictor_is_stalled_and_another_one_is_not_watched() {
        let (mut w, t0) = watch(false);
        for k in 0..10 {
            step(&mut w, k, t0 + P * k as u32, true, true);
        }
        let mut events = Vec::new();
        for k in 10..20 {
            let at = t0 + P * k as u32;
            // The planner plans on its re-anchored or shifted forecast meanwhile.
            step(&mut w, k, at, true, false);
            events.extend(checks(&mut w, at, at + P));
        }
        assert_eq!(events.len(), 1, "{events:?}");
        assert!(
            matches!(&events[0].1, StallEvent::Started { part: Part::Predictor, id, .. } if id == "ar2")
        );
        // Its token goes: the episode ends (supervision's business now), no new one.
        let gone = w.token(
            "predictor",
            "ar2",
            "alive/predictor/ar2",
            false,
            t0 + ms(1000),
        );
        assert!(
            matches!(gone, Some(StallEvent::Ended { gone: true, .. })),
            "{gone:?}"
        );
        let mut t = t0 + ms(1000);
        for k in 20..40 {
            step(&mut w, k, t, true, false);
            assert_eq!(checks(&mut w, t, t + P), vec![]);
            t += P;
        }
        // The planner switches to `last`, which answers: no stall; then `last` stops.
        w.output(
            Output::PlannerStatus {
                k: 40,
                selected: "last",
            },
            t,
        );
        assert_eq!(w.selected(), "last");
        let mut events = Vec::new();
        for k in 41..50 {
            w.output(Output::State { k }, t);
            if k < 45 {
                w.output(Output::Forecast { id: "last", k }, t + ms(1));
            }
            w.output(
                Output::PlannerStatus {
                    k,
                    selected: "last",
                },
                t + ms(2),
            );
            events.extend(checks(&mut w, t, t + P));
            t += P;
        }
        assert_eq!(events.len(), 1, "{events:?}");
        assert!(
            matches!(&events[0].1, StallEvent::Started { part: Part::Predictor, id, episodes: 2, .. } if id == "last")
        );
    }

    #[test]
    fn a_restarted_realtime_planner_is_not_a_stall() {
        let (mut w, t0) = watch(false);
        for k in 0..10 {
            step(&mut w, k, t0 + P * k as u32, true, true);
        }
        // Killed: its token goes at once; a new one appears 1.5 s later and answers from the
        // first state after the next target, 0.9 s after its token.
        assert_eq!(
            w.token(
                "planner",
                "planner",
                "alive/planner/planner",
                false,
                t0 + ms(460)
            ),
            None
        );
        let mut t = t0 + ms(500);
        let mut events = Vec::new();
        for k in 10..80 {
            if k == 40 {
                w.token(
                    "planner",
                    "planner",
                    "alive/planner/planner",
                    true,
                    t - ms(10),
                );
            }
            step(&mut w, k, t, k >= 58, true);
            events.extend(checks(&mut w, t, t + P));
            t += P;
        }
        assert_eq!(events, vec![]);
    }

    #[test]
    fn in_lockstep_the_loops_missing_output_is_the_stall() {
        let (mut w, t0) = watch(true);
        // A fast loop: a step every 2 ms.
        let mut t = t0;
        for k in 0..100 {
            w.output(Output::State { k }, t);
            w.output(Output::Forecast { id: "ar2", k }, t + ms(1));
            w.output(Output::PlannerStatus { k, selected: "ar2" }, t + ms(1));
            assert_eq!(w.check(t + ms(1)), vec![]);
            t += ms(2);
        }
        // The planner stops at step 100: the state is resent every 200 ms (no progress), the
        // forecast is there. A stall of the planner after 2 periods, and of nobody else.
        w.output(Output::State { k: 100 }, t);
        w.output(Output::Forecast { id: "ar2", k: 100 }, t + ms(1));
        let mut events = Vec::new();
        for i in 0..100 {
            let now = t + ms(1) + ms(10) * i;
            if i % 20 == 0 {
                w.output(Output::State { k: 100 }, now);
                w.output(Output::Forecast { id: "ar2", k: 100 }, now);
            }
            events.extend(w.check(now).into_iter().map(|e| (now, e)));
        }
        assert_eq!(events.len(), 1, "{events:?}");
        assert!(started(Part::Planner, &events[0].1));
        assert_eq!(events[0].0 - (t + ms(1)), ms(110));
        let ended = w.output(
            Output::PlannerStatus {
                k: 100,
                selected: "ar2",
            },
            t + ms(1100),
        );
        assert!(
            matches!(
                &ended[..],
                [StallEvent::Ended {
                    part: Part::Planner,
                    ..
                }]
            ),
            "{ended:?}"
        );
        // The simulator stops after the command of step 101; then the predictor before its
        // forecast of step 102.
        let t = t + ms(1100);
        w.output(Output::State { k: 101 }, t);
        w.output(Output::Forecast { id: "ar2", k: 101 }, t);
        w.output(
            Output::PlannerStatus {
                k: 101,
                selected: "ar2",
            },
            t,
        );
        let e = checks(&mut w, t, t + ms(500));
        assert!(
            matches!(
                &e[..],
                [(
                    _,
                    StallEvent::Started {
                        part: Part::Simulator,
                        ..
                    }
                )]
            ),
            "{e:?}"
        );
        let t = t + ms(500);
        w.output(Output::State { k: 102 }, t);
        let e = checks(&mut w, t, t + ms(500));
        assert!(
            matches!(
                &e[..],
                [(
                    _,
                    StallEvent::Started {
                        part: Part::Predictor,
                        ..
                    }
                )]
            ),
            "{e:?}"
        );
        assert_eq!(
            w.episodes(),
            BTreeMap::from([
                ("planner".to_string(), 1),
                ("predictor".to_string(), 1),
                ("vehicle-sim".to_string(), 1)
            ])
        );
    }

    #[test]
    fn in_lockstep_a_gone_component_is_waited_for_not_stalled() {
        let (mut w, t0) = watch(true);
        w.output(Output::State { k: 0 }, t0);
        w.output(Output::Forecast { id: "ar2", k: 0 }, t0);
        w.output(
            Output::PlannerStatus {
                k: 0,
                selected: "ar2",
            },
            t0,
        );
        w.output(Output::State { k: 1 }, t0 + ms(1));
        w.output(Output::Forecast { id: "ar2", k: 1 }, t0 + ms(1));
        // The planner is killed before its answer; its restart takes 2 s.
        w.token(
            "planner",
            "planner",
            "alive/planner/planner",
            false,
            t0 + ms(2),
        );
        assert_eq!(checks(&mut w, t0, t0 + ms(2000)), vec![]);
        w.token(
            "planner",
            "planner",
            "alive/planner/planner",
            true,
            t0 + ms(2000),
        );
        // The state of step 1 is resent within 200 ms; the new planner answers at once.
        assert_eq!(checks(&mut w, t0 + ms(2000), t0 + ms(2290)), vec![]);
        w.output(
            Output::PlannerStatus {
                k: 1,
                selected: "ar2",
            },
            t0 + ms(2200),
        );
        // The predictor's token goes before its forecast of step 2: the planner falls back at
        // once, and the loop goes on.
        w.output(Output::State { k: 2 }, t0 + ms(2201));
        w.token(
            "predictor",
            "ar2",
            "alive/predictor/ar2",
            false,
            t0 + ms(2202),
        );
        assert_eq!(checks(&mut w, t0 + ms(2201), t0 + ms(2205)), vec![]);
        w.output(
            Output::PlannerStatus {
                k: 2,
                selected: "ar2",
            },
            t0 + ms(2205),
        );
        assert_eq!(checks(&mut w, t0 + ms(2205), t0 + ms(2210)), vec![]);
        assert_eq!(w.total(), 0);
    }

    #[test]
    fn tokens_of_unknown_components_and_a_flood_are_bounded() {
        let (mut w, t0) = watch(false);
        // A second token of the planner (a restart seen before the old token's loss): alive
        // until both are gone.
        w.token("planner", "planner", "alive/planner/planner/2", true, t0);
        w.token("planner", "planner", "alive/planner/planner", false, t0);
        assert!(w.is_alive(Part::Planner));
        for i in 0..1000 {
            w.token(
                "predictor",
                &format!("p{i}"),
                &format!("alive/predictor/p{i}"),
                true,
                t0,
            );
        }
        assert!(w.tokens.len() <= MAX_TOKENS);
        assert_eq!(w.token("nobody", "x", "alive/nobody/x", true, t0), None);
        assert!(!w.tokens.contains_key("alive/nobody/x"));
    }
}
