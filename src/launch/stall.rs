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

use protocol::Component;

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

    /// The component it is (its name in `up --json`'s `stalls` and in its liveliness token).
    pub fn component(self) -> Component {
        match self {
            Part::Simulator => Component::VehicleSim,
            Part::Planner => Component::Planner,
            Part::Predictor => Component::Predictor,
            Part::Recorder => Component::Recorder,
        }
    }

    /// Its name in `up --json`'s `stalls` (the component of its liveliness token).
    pub fn name(self) -> &'static str {
        self.component().as_str()
    }

    /// The part a component plays in the stall rules, if it is watched: a new kind of
    /// component says here what it owes.
    pub fn of(component: Component) -> Option<Self> {
        match component {
            Component::VehicleSim => Some(Part::Simulator),
            Component::Planner => Some(Part::Planner),
            Component::Predictor => Some(Part::Predictor),
            Component::Recorder => Some(Part::Recorder),
            // A real vehicle source owes a state each step, as the simulator does.
            Component::VehicleMavlink => Some(Part::Simulator),
            // The live view owes nothing: a viewer's pace is its own. An arm owes its joints to
            // the vehicle source, which stops publishing states when they are stale (the
            // planner then stops, and that stall is the vehicle source's to see).
            // The ROS 2 bridge's outputs go to ROS, not to the bus: nothing to watch here.
            // The composed onboard process is watched through its components, each of which
            // holds its own token and publishes its own outputs.
            Component::View
            | Component::ArmSim
            | Component::ArmReach
            | Component::Ros2
            | Component::Onboard => None,
        }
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
        component: Component,
        id: &str,
        key: &str,
        alive: bool,
        now: Instant,
    ) -> Option<StallEvent> {
        let part = Part::of(component)?;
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
mod tests;
