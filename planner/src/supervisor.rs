//! The planner's forecast supervisor: which forecast a step is planned on. Pure logic with an
//! explicit "now" (how long the step has waited), so that every rule has a unit test without a
//! Zenoh session.
//!
//! For each step the planner takes the selected predictor's forecast for that step (`fresh`).
//! When the clock waits for inputs (lockstep) it waits for it (deterministic); otherwise
//! (realtime) it waits at most `forecast_wait`, then uses the newest forecast, late by some
//! steps: if it carries its model (a linear recursion) and is at most `model_stale_periods`
//! late, the model is run on the supervisor's own newest samples (`re-anchored`: the forecast
//! the predictor would have made now with that model); otherwise, if it is at most
//! `stale_periods` late, its past rows are dropped (`shifted`). When the selected predictor's
//! liveliness token is gone, or its newest forecast is too old, or too short after alignment,
//! the step is planned on the supervisor's own last-value forecast (`fallback`), and on the
//! selected stream again once it returns. A switch takes effect from the next step on, and only
//! to a live predictor that has delivered a forecast.
//!
//! A stream's forecasts are taken only from the source and incarnation its liveliness token
//! (`alive/predictor/<id>/<incarnation>`) announces ([`protocol::Binding`]); at most
//! [`MAX_STREAMS`] streams are tracked, the one inactive longest makes room for a new one.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::time::Duration;

use predictor::{forecast_from_model, LinearModel};

/// The `used_source` of a step planned on the supervisor's own last-value forecast.
pub const FALLBACK_SOURCE: &str = "fallback-last";

/// Samples the supervisor keeps for re-anchoring: the highest model order it accepts (the
/// wire's `MAX_RECURSION_ORDER`; the planner process checks that they agree).
pub const SAMPLE_RING_LEN: usize = 64;

/// Body-velocity axes of a sample.
const AXES: usize = 6;

/// Forecast streams (predictor ids with a live token) tracked at most: a token of a new id
/// beyond them evicts the stream inactive longest (never the selected one).
pub const MAX_STREAMS: usize = 16;

/// One forecast stream: who may publish it, and when it was last active.
#[derive(Debug, Clone, Default)]
struct Stream {
    binding: protocol::Binding,
    /// The supervisor's event count at its last announcement or forecast.
    active: u64,
}

/// The supervisor's rules.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorConfig {
    /// MPC horizon N (rows a plan needs).
    pub horizon: usize,
    /// Wait for the forecast of the step however long it takes (lockstep).
    pub waits_for_forecast: bool,
    /// Otherwise: how long a step waits for its forecast before using an older one.
    pub forecast_wait: Duration,
    /// A forecast without a model more than this many steps late is stale.
    pub stale_periods: u64,
    /// A forecast with its model may be re-anchored up to this many steps late.
    pub model_stale_periods: u64,
}

/// The model a forecast came with, as the supervisor keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldModel {
    /// The per-axis recursion (6 channels).
    pub model: LinearModel,
    /// The step of the newest sample the forecast used.
    pub fit_step: u64,
}

/// A forecast as the supervisor keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldForecast {
    /// The step of its first row.
    pub start_step: u64,
    /// The incarnation of the process that made it.
    pub incarnation: u64,
    /// Body velocity rows from `start_step` on.
    pub rows: Vec<[f64; 6]>,
    /// The model that made it, if it came with one.
    pub model: Option<HeldModel>,
}

/// Why a step is planned on the fallback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallbackReason {
    /// The selected predictor's liveliness token is gone (or never came).
    NotAlive,
    /// Its newest forecast is missing or too late to use.
    Stale,
    /// Its forecast has fewer rows than the horizon needs after alignment.
    Short {
        /// Rows left after the shift.
        rows: usize,
        /// Rows needed.
        need: usize,
    },
}

/// What to plan a step on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// Not yet: the selected forecast for this step may still come.
    Wait,
    /// The selected stream's newest forecast, shifted by this many steps (0 = on time).
    Use {
        /// Steps shifted.
        shift: u64,
    },
    /// The selected stream's newest model, run on the supervisor's own newest samples for a
    /// forecast this many steps late.
    Reanchor {
        /// Steps late.
        shift: u64,
    },
    /// The supervisor's own last-value forecast.
    Fallback(FallbackReason),
}

/// How a step's forecast was made (`PlannerStatus.forecast_use`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForecastUse {
    /// The selected stream's forecast for this step.
    Fresh,
    /// A late forecast's model on the supervisor's newest samples.
    Reanchored,
    /// A late forecast with its past rows dropped.
    Shifted,
    /// The supervisor's last value.
    Fallback,
}

impl ForecastUse {
    /// As `PlannerStatus.forecast_use` spells it (one of the wire's `FORECAST_USES`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fresh => "fresh",
            Self::Reanchored => "re-anchored",
            Self::Shifted => "shifted",
            Self::Fallback => "fallback",
        }
    }
}

/// What to do with a state of step k.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateAction {
    /// A new step: plan it.
    Plan,
    /// The step already planned (a resent state): send the same command again, never solve
    /// twice.
    Resend,
    /// An older step than the one planned: nothing.
    Ignore,
}

/// What a state of step `k` asks for, given the last step planned.
pub fn state_action(last_planned: Option<u64>, k: u64) -> StateAction {
    match last_planned {
        Some(p) if p == k => StateAction::Resend,
        Some(p) if p > k => StateAction::Ignore,
        _ => StateAction::Plan,
    }
}

/// A switch that cannot be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no live predictor '{id}' with a forecast (alive: {alive})")]
pub struct SwitchRefused {
    /// The id asked for.
    pub id: String,
    /// The live ids that have delivered a forecast, comma-separated, or `none`.
    pub alive: String,
}

/// The newest disturbance samples, by step (at most [`SAMPLE_RING_LEN`]).
#[derive(Debug, Clone, Default)]
struct SampleRing {
    samples: VecDeque<(u64, [f64; 6])>,
}

impl SampleRing {
    /// Takes a sample newer than the newest; returns whether it was taken.
    fn push(&mut self, step: u64, nu: [f64; 6]) -> bool {
        if self.samples.back().is_some_and(|(last, _)| step <= *last) {
            return false;
        }
        if self.samples.len() == SAMPLE_RING_LEN {
            self.samples.pop_front();
        }
        self.samples.push_back((step, nu));
        true
    }

    fn newest(&self) -> Option<&(u64, [f64; 6])> {
        self.samples.back()
    }

    /// The index of the first of the `p` samples of consecutive steps ending at `end`, if the
    /// ring holds them all.
    fn window_start(&self, end: u64, p: usize) -> Option<usize> {
        let (newest, _) = self.newest()?;
        let back = usize::try_from(newest.checked_sub(end)?).ok()?;
        let last = self.samples.len().checked_sub(back + 1)?;
        let first = (last + 1).checked_sub(p).filter(|_| p > 0)?;
        // A gap (a sample that never arrived) breaks the run of steps.
        (first..=last)
            .all(|i| self.samples[i].0 == end - (last - i) as u64)
            .then_some(first)
    }

    /// Writes the `p` samples of consecutive steps ending at `end` into `out` (oldest first,
    /// `p * 6` values); `false` if the ring does not hold them all.
    fn window(&self, end: u64, p: usize, out: &mut [f64]) -> bool {
        let Some(first) = self.window_start(end, p).filter(|_| out.len() == p * AXES) else {
            return false;
        };
        for (row, (_, nu)) in out.chunks_exact_mut(AXES).zip(self.samples.range(first..)) {
            row.copy_from_slice(nu);
        }
        true
    }
}

/// The forecast supervisor.
#[derive(Debug, Clone)]
pub struct ForecastSupervisor {
    cfg: SupervisorConfig,
    selected: String,
    streams: BTreeMap<String, Stream>,
    /// Events so far (announcements and forecasts): the streams' activity clock.
    events: u64,
    evicted: u64,
    latest: HashMap<String, HeldForecast>,
    samples: SampleRing,
    /// Scratch for a re-anchoring's history (`SAMPLE_RING_LEN` samples).
    history: Vec<f64>,
    source_changed: bool,
}

impl ForecastSupervisor {
    /// A supervisor that starts on `selected`.
    pub fn new(cfg: SupervisorConfig, selected: &str) -> Self {
        Self {
            cfg,
            selected: selected.to_string(),
            streams: BTreeMap::new(),
            events: 0,
            evicted: 0,
            latest: HashMap::new(),
            samples: SampleRing::default(),
            history: vec![0.0; SAMPLE_RING_LEN * AXES],
            source_changed: true,
        }
    }

    /// The selected predictor id.
    pub fn selected(&self) -> &str {
        &self.selected
    }

    /// Whether the selected predictor is alive.
    pub fn selected_alive(&self) -> bool {
        self.is_alive(&self.selected)
    }

    fn is_alive(&self, id: &str) -> bool {
        self.streams.get(id).is_some_and(|s| !s.binding.is_empty())
    }

    /// A predictor's liveliness token appeared, announcing stream `id` published by the
    /// source `id` of `incarnation`. Returns the stream evicted to make room for it, if any.
    pub fn announce(&mut self, id: &str, incarnation: u64) -> Option<String> {
        self.events += 1;
        let mut evicted = None;
        if !self.streams.contains_key(id) && self.streams.len() >= MAX_STREAMS {
            let oldest = (self.streams.iter())
                .filter(|(sid, _)| **sid != self.selected)
                .min_by_key(|(_, s)| s.active)
                .map(|(sid, _)| sid.clone());
            if let Some(old) = oldest {
                self.streams.remove(&old);
                self.latest.remove(&old);
                self.evicted += 1;
                evicted = Some(old);
            }
        }
        let stream = self.streams.entry(id.to_string()).or_default();
        stream.active = self.events;
        stream.binding.announce(protocol::Announced {
            id: id.to_string(),
            incarnation,
        });
        evicted
    }

    /// A predictor's liveliness token went. If it was its stream's publisher, the stream's
    /// forecasts are forgotten (the next waiting publisher, if any, takes over). Returns whether
    /// the selected stream is left without a publisher.
    pub fn withdraw(&mut self, id: &str, incarnation: u64) -> bool {
        let Some(stream) = self.streams.get_mut(id) else {
            return false;
        };
        let who = protocol::Announced {
            id: id.to_string(),
            incarnation,
        };
        if stream.binding.withdraw(&who) {
            self.latest.remove(id);
        }
        if stream.binding.is_empty() {
            self.streams.remove(id);
        }
        id == self.selected && !self.selected_alive()
    }

    /// Whether a forecast on stream `id` with this header source and incarnation comes from
    /// the publisher the stream's token announces.
    pub fn from_publisher(&self, id: &str, source: &str, incarnation: u64) -> bool {
        self.streams
            .get(id)
            .is_some_and(|s| s.binding.holds(source, incarnation))
    }

    /// Streams evicted so far to keep at most [`MAX_STREAMS`].
    pub fn evicted_streams(&self) -> u64 {
        self.evicted
    }

    /// Whether a live token announces stream `id`.
    pub fn has_stream(&self, id: &str) -> bool {
        self.streams.contains_key(id)
    }

    /// The ids of the streams tracked now.
    pub fn stream_ids(&self) -> impl Iterator<Item = &str> {
        self.streams.keys().map(String::as_str)
    }

    /// A forecast of stream `id` (from its publisher: [`Self::from_publisher`]); kept if it is
    /// the stream's newest (or of a new incarnation). Returns whether `id` is the selected
    /// stream.
    pub fn forecast(&mut self, id: &str, f: HeldForecast) -> bool {
        self.events += 1;
        if let Some(s) = self.streams.get_mut(id) {
            s.active = self.events;
        }
        let newer = self
            .latest
            .get(id)
            .is_none_or(|old| f.start_step >= old.start_step || f.incarnation != old.incarnation);
        if newer {
            self.latest.insert(id.to_string(), f);
        }
        id == self.selected
    }

    /// A disturbance sample of step `step`: kept if it is newer than the newest (the fallback
    /// holds the newest; re-anchoring reads the newest [`SAMPLE_RING_LEN`]).
    pub fn sample(&mut self, step: u64, nu: [f64; 6]) -> bool {
        self.samples.push(step, nu)
    }

    /// Whether `f`'s model can be re-anchored `shift` steps late for step `k`: a 6-axis model
    /// whose samples (up to `fit_step + shift`, known before step `k`) are all held.
    fn can_reanchor(&self, f: &HeldForecast, k: u64, shift: u64) -> bool {
        let Some(m) = &f.model else { return false };
        let p = m.model.order;
        let end = m.fit_step.checked_add(shift);
        shift <= self.cfg.model_stale_periods
            && m.model.validate() == Ok(AXES)
            && p <= SAMPLE_RING_LEN
            && end.is_some_and(|end| end < k && self.samples.window_start(end, p).is_some())
    }

    /// What step `k` is planned on, after it has waited `waited` for its forecast.
    pub fn choose(&self, k: u64, waited: Duration) -> Choice {
        let n = self.cfg.horizon;
        if !self.selected_alive() {
            return Choice::Fallback(FallbackReason::NotAlive);
        }
        let latest = self.latest.get(&self.selected);
        if let Some(f) = latest.filter(|f| f.start_step == k) {
            return if f.rows.len() >= n {
                Choice::Use { shift: 0 }
            } else {
                Choice::Fallback(FallbackReason::Short {
                    rows: f.rows.len(),
                    need: n,
                })
            };
        }
        if self.cfg.waits_for_forecast || waited < self.cfg.forecast_wait {
            return Choice::Wait;
        }
        match latest {
            Some(f) if f.start_step < k => {
                let shift = k - f.start_step;
                if self.can_reanchor(f, k, shift) {
                    return Choice::Reanchor { shift };
                }
                if shift > self.cfg.stale_periods {
                    return Choice::Fallback(FallbackReason::Stale);
                }
                let rows = f.rows.len().saturating_sub(shift as usize);
                if rows >= n {
                    Choice::Use { shift }
                } else {
                    Choice::Fallback(FallbackReason::Short { rows, need: n })
                }
            }
            _ => Choice::Fallback(FallbackReason::Stale),
        }
    }

    /// Writes the N rows of `choice` into `buf` (N x 6 values); returns how they were made
    /// (the source is the selected id unless [`ForecastUse::Fallback`]: [`FALLBACK_SOURCE`]).
    /// `Wait` writes the fallback.
    pub fn fill(&mut self, choice: Choice, buf: &mut [f64]) -> ForecastUse {
        let f = self.latest.get(&self.selected);
        match (choice, f) {
            (Choice::Use { shift }, Some(f)) if f.rows.len() > shift as usize => {
                for (row, src) in buf.chunks_exact_mut(AXES).zip(&f.rows[shift as usize..]) {
                    row.copy_from_slice(src);
                }
                if shift == 0 {
                    return ForecastUse::Fresh;
                }
                return ForecastUse::Shifted;
            }
            (Choice::Reanchor { shift }, Some(f)) => {
                if let Some(m) = &f.model {
                    let p = m.model.order.min(SAMPLE_RING_LEN);
                    let hist = &mut self.history[..p * AXES];
                    let steps = buf.len() / AXES;
                    let ok = m.fit_step.checked_add(shift).is_some_and(|end| {
                        self.samples.window(end, p, hist)
                            && forecast_from_model(&m.model, hist, steps, buf).is_ok()
                    });
                    if ok {
                        return ForecastUse::Reanchored;
                    }
                }
            }
            _ => {}
        }
        let last = self.samples.newest().map_or([0.0; 6], |(_, nu)| *nu);
        for row in buf.chunks_exact_mut(AXES) {
            row.copy_from_slice(&last);
        }
        ForecastUse::Fallback
    }

    /// The source of a step whose forecast was made as `used`: the selected id, or
    /// [`FALLBACK_SOURCE`].
    pub fn source_of(&self, used: ForecastUse) -> &str {
        match used {
            ForecastUse::Fallback => FALLBACK_SOURCE,
            _ => &self.selected,
        }
    }

    /// Selects `id` from the next step on, if it is alive. Returns whether the selection
    /// changed.
    pub fn switch(&mut self, id: &str) -> Result<bool, SwitchRefused> {
        if !self.is_alive(id) || !self.latest.contains_key(id) {
            let alive: Vec<&str> = (self.streams.keys())
                .filter(|s| self.is_alive(s) && self.latest.contains_key(*s))
                .map(String::as_str)
                .collect();
            return Err(SwitchRefused {
                id: id.to_string(),
                alive: if alive.is_empty() {
                    "none".into()
                } else {
                    alive.join(", ")
                },
            });
        }
        let changed = id != self.selected;
        if changed {
            self.selected = id.to_string();
            self.source_changed = true;
        }
        Ok(changed)
    }

    /// Whether the selection changed since the last call (the first call: true).
    pub fn take_source_changed(&mut self) -> bool {
        std::mem::take(&mut self.source_changed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    fn sup(lockstep: bool) -> ForecastSupervisor {
        let cfg = SupervisorConfig {
            horizon: 3,
            waits_for_forecast: lockstep,
            forecast_wait: 25 * MS,
            stale_periods: 2,
            model_stale_periods: 10,
        };
        let mut s = ForecastSupervisor::new(cfg, "ar2");
        s.announce("ar2", 1);
        s
    }

    fn f(start_step: u64, rows: usize) -> HeldForecast {
        HeldForecast {
            start_step,
            incarnation: 1,
            rows: (0..rows)
                .map(|i| [start_step as f64 + i as f64; 6])
                .collect(),
            model: None,
        }
    }

    #[test]
    fn an_on_time_forecast_is_used_as_it_is() {
        let mut s = sup(false);
        assert!(s.forecast("ar2", f(7, 5)));
        assert_eq!(s.choose(7, Duration::ZERO), Choice::Use { shift: 0 });
        let mut buf = [0.0; 18];
        assert_eq!(
            s.fill(Choice::Use { shift: 0 }, &mut buf),
            ForecastUse::Fresh
        );
        assert_eq!((buf[0], buf[6], buf[12]), (7.0, 8.0, 9.0));
    }

    #[test]
    fn a_late_forecast_is_waited_for_then_shifted() {
        let mut s = sup(false);
        s.forecast("ar2", f(5, 5));
        assert_eq!(s.choose(6, 10 * MS), Choice::Wait, "within the wait");
        assert_eq!(s.choose(6, 30 * MS), Choice::Use { shift: 1 });
        let mut buf = [0.0; 18];
        assert_eq!(
            s.fill(Choice::Use { shift: 1 }, &mut buf),
            ForecastUse::Shifted
        );
        assert_eq!((buf[0], buf[12]), (6.0, 8.0), "the past row is discarded");
        assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 2 });
        assert_eq!(
            s.choose(8, 30 * MS),
            Choice::Fallback(FallbackReason::Stale),
            "3 steps old"
        );
    }

    #[test]
    fn a_forecast_too_short_after_the_shift_falls_back() {
        let mut s = sup(false);
        s.forecast("ar2", f(5, 3));
        assert_eq!(
            s.choose(6, 30 * MS),
            Choice::Fallback(FallbackReason::Short { rows: 2, need: 3 })
        );
        s.forecast("ar2", f(6, 2));
        assert_eq!(
            s.choose(6, Duration::ZERO),
            Choice::Fallback(FallbackReason::Short { rows: 2, need: 3 })
        );
    }

    #[test]
    fn lockstep_waits_however_long_it_takes() {
        let mut s = sup(true);
        s.forecast("ar2", f(5, 5));
        assert_eq!(s.choose(6, Duration::from_secs(60)), Choice::Wait);
        s.forecast("ar2", f(6, 5));
        assert_eq!(s.choose(6, Duration::ZERO), Choice::Use { shift: 0 });
    }

    #[test]
    fn a_stream_is_taken_from_its_announced_publisher_only() {
        let mut s = sup(true);
        assert!(s.from_publisher("ar2", "ar2", 1));
        assert!(!s.from_publisher("ar2", "ar2", 2), "another incarnation");
        assert!(!s.from_publisher("ar2", "rogue", 1), "another source");
        assert!(!s.from_publisher("nosuch", "nosuch", 1), "no token");
        // A second process with the same id waits until the first one's token is gone.
        s.announce("ar2", 2);
        assert!(!s.from_publisher("ar2", "ar2", 2));
        s.forecast("ar2", f(5, 5));
        assert!(!s.withdraw("ar2", 1), "the next publisher takes over");
        assert!(s.from_publisher("ar2", "ar2", 2));
        assert_eq!(
            s.choose(5, Duration::ZERO),
            Choice::Wait,
            "the old publisher's forecasts are forgotten"
        );
        assert!(s.withdraw("ar2", 2));
        assert!(!s.selected_alive());
    }

    #[test]
    fn streams_are_bounded_and_the_selected_one_is_never_evicted() {
        let mut s = sup(true);
        s.forecast("ar2", f(1, 5));
        let mut evicted = Vec::new();
        for i in 0..100 {
            let id = format!("flood{i}");
            evicted.extend(s.announce(&id, 1));
            s.forecast(&id, f(1, 5));
            assert!(s.stream_ids().count() <= MAX_STREAMS);
        }
        assert_eq!(s.evicted_streams(), 100 + 1 - MAX_STREAMS as u64);
        assert_eq!(evicted.len() as u64, s.evicted_streams());
        assert!(!evicted.iter().any(|e| e == "ar2"));
        assert!(s.selected_alive());
        assert_eq!(s.choose(1, Duration::ZERO), Choice::Use { shift: 0 });
        assert!(
            s.latest.len() <= MAX_STREAMS,
            "forecasts of evicted streams are forgotten"
        );
        // The inactive ones went first: the newest flood streams are kept.
        assert!(s.stream_ids().any(|id| id == "flood99"));
        assert!(!s.stream_ids().any(|id| id == "flood0"));
    }

    #[test]
    fn a_gone_stream_falls_back_at_once_and_is_taken_back_when_it_returns() {
        let mut s = sup(true);
        s.sample(4, [0.5; 6]);
        s.forecast("ar2", f(5, 5));
        assert!(s.withdraw("ar2", 1));
        let c = s.choose(5, Duration::ZERO);
        assert_eq!(
            c,
            Choice::Fallback(FallbackReason::NotAlive),
            "no wait, even in lockstep"
        );
        let mut buf = [0.0; 18];
        let used = s.fill(c, &mut buf);
        assert_eq!(s.source_of(used), FALLBACK_SOURCE);
        assert_eq!(buf, [0.5; 18], "last value held over the horizon");
        // Its forecasts were forgotten with it: the returning stream starts afresh.
        s.announce("ar2", 1);
        assert_eq!(s.choose(6, Duration::ZERO), Choice::Wait);
        s.forecast(
            "ar2",
            HeldForecast {
                incarnation: 2,
                ..f(6, 5)
            },
        );
        assert_eq!(s.choose(6, Duration::ZERO), Choice::Use { shift: 0 });
    }

    #[test]
    fn a_stale_stream_in_realtime_falls_back_and_returns_with_a_fresh_forecast() {
        let mut s = sup(false);
        s.forecast("ar2", f(1, 5));
        assert_eq!(
            s.choose(9, 30 * MS),
            Choice::Fallback(FallbackReason::Stale)
        );
        s.forecast("ar2", f(10, 5));
        assert_eq!(s.choose(10, Duration::ZERO), Choice::Use { shift: 0 });
    }

    #[test]
    fn an_older_forecast_of_the_same_incarnation_does_not_replace_a_newer_one() {
        let mut s = sup(false);
        s.forecast("ar2", f(8, 5));
        s.forecast("ar2", f(7, 5));
        assert_eq!(s.choose(8, Duration::ZERO), Choice::Use { shift: 0 });
        // A restarted predictor (new incarnation) is taken whatever its step.
        s.forecast(
            "ar2",
            HeldForecast {
                incarnation: 9,
                ..f(7, 5)
            },
        );
        assert_eq!(s.choose(8, 30 * MS), Choice::Use { shift: 1 });
    }

    #[test]
    fn a_switch_to_an_unknown_id_is_refused_and_changes_nothing() {
        let mut s = sup(false);
        assert!(s.take_source_changed(), "the first source is announced");
        let e = s.switch("topside").unwrap_err();
        assert_eq!(
            e.to_string(),
            "no live predictor 'topside' with a forecast (alive: none)"
        );
        assert_eq!(s.selected(), "ar2");
        assert!(!s.take_source_changed());
        s.announce("topside", 4);
        s.forecast("ar2", f(2, 5));
        let e = s.switch("topside").unwrap_err();
        assert_eq!(
            e.to_string(),
            "no live predictor 'topside' with a forecast (alive: ar2)",
            "alive, but no forecast yet"
        );
        s.forecast("topside", f(2, 5));
        assert_eq!(s.switch("topside"), Ok(true));
        assert!(s.take_source_changed());
        assert_eq!(s.switch("topside"), Ok(false));
        assert!(
            !s.forecast("ar2", f(3, 5)),
            "ar2 is no longer the selected stream"
        );
    }

    #[test]
    fn the_fallback_holds_the_newest_sample_only() {
        let mut s = sup(false);
        let mut buf = [1.0; 18];
        s.fill(Choice::Fallback(FallbackReason::NotAlive), &mut buf);
        assert_eq!(buf, [0.0; 18], "zero before any sample");
        assert!(s.sample(3, [0.3; 6]));
        assert!(!s.sample(2, [0.2; 6]), "an older sample is ignored");
        assert!(!s.sample(3, [0.9; 6]), "a resent sample is the same sample");
        s.fill(Choice::Fallback(FallbackReason::Stale), &mut buf);
        assert_eq!(buf, [0.3; 18]);
    }

    #[test]
    fn resent_and_old_states_are_not_planned_twice() {
        assert_eq!(state_action(None, 0), StateAction::Plan);
        assert_eq!(state_action(Some(4), 5), StateAction::Plan);
        assert_eq!(state_action(Some(5), 5), StateAction::Resend);
        assert_eq!(state_action(Some(6), 5), StateAction::Ignore);
    }

    /// A fixed 6-axis AR(2) model, different on each axis.
    fn ar2() -> LinearModel {
        let coefficients = (0..6)
            .flat_map(|j| [1.6 - 0.05 * j as f64, -0.7 + 0.03 * j as f64])
            .collect();
        LinearModel {
            order: 2,
            coefficients,
        }
    }

    /// The sea of step `s`.
    fn sea(s: u64) -> [f64; 6] {
        std::array::from_fn(|j| (0.3 * s as f64 + j as f64).sin() * 0.2)
    }

    /// The forecast an onboard predictor with `model` makes at step `k` (after sample k - 1),
    /// carrying its model.
    fn forecast_at(model: &LinearModel, k: u64, rows: usize) -> HeldForecast {
        let p = model.order as u64;
        let hist: Vec<f64> = (k - p..k).flat_map(sea).collect();
        let mut out = vec![0.0; rows * 6];
        forecast_from_model(model, &hist, rows, &mut out).expect("valid model");
        HeldForecast {
            start_step: k,
            incarnation: 1,
            rows: out
                .chunks_exact(6)
                .map(|c| std::array::from_fn(|i| c[i]))
                .collect(),
            model: Some(HeldModel {
                model: model.clone(),
                fit_step: k - 1,
            }),
        }
    }

    #[test]
    fn a_late_forecast_with_its_model_is_re_anchored_on_the_newest_samples() {
        let mut s = sup(false);
        for step in 0..8 {
            s.sample(step, sea(step));
        }
        s.forecast("ar2", forecast_at(&ar2(), 5, 5));
        assert_eq!(s.choose(8, 10 * MS), Choice::Wait, "within the wait");
        assert_eq!(s.choose(8, 30 * MS), Choice::Reanchor { shift: 3 });
        let mut buf = [0.0; 18];
        assert_eq!(
            s.fill(Choice::Reanchor { shift: 3 }, &mut buf),
            ForecastUse::Reanchored
        );
        let fresh = forecast_at(&ar2(), 8, 3);
        assert_eq!(
            buf.to_vec(),
            fresh.rows.as_flattened().to_vec(),
            "bit for bit"
        );
        // Beyond the shift's 2 steps, the model keeps it usable up to 10 steps late, as long
        // as the samples are there.
        assert_eq!(
            s.choose(9, 30 * MS),
            Choice::Fallback(FallbackReason::Stale),
            "sample 8 missing: too late to shift"
        );
        for step in 8..15 {
            s.sample(step, sea(step));
        }
        assert_eq!(s.choose(15, 30 * MS), Choice::Reanchor { shift: 10 });
        s.sample(15, sea(15));
        assert_eq!(
            s.choose(16, 30 * MS),
            Choice::Fallback(FallbackReason::Stale),
            "11 steps late"
        );
    }

    #[test]
    fn a_model_that_cannot_be_re_anchored_is_shifted() {
        let mut s = sup(false);
        for step in 0..6 {
            s.sample(step, sea(step));
        }
        // Its samples are not there: the newest sample the model would need is 5 + 1 = 6.
        s.forecast("ar2", forecast_at(&ar2(), 5, 5));
        assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 2 });
        // A model of 3 axes (a peer's mistake) is not run.
        let mut bad = forecast_at(&ar2(), 6, 5);
        bad.model = Some(HeldModel {
            model: LinearModel {
                order: 2,
                coefficients: vec![1.0; 6],
            },
            fit_step: 5,
        });
        s.forecast("ar2", bad);
        assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 1 });
        // A fit step after the samples known at the step (a sample from the future) is not.
        let mut future = forecast_at(&ar2(), 6, 5);
        if let Some(m) = future.model.as_mut() {
            m.fit_step = 6;
        }
        s.sample(6, sea(6));
        s.forecast("ar2", future);
        assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 1 });
        // A gap in the samples (one never arrived) is not filled in.
        let mut g = sup(false);
        for step in [0, 1, 2, 4, 5, 6] {
            g.sample(step, sea(step));
        }
        g.forecast("ar2", forecast_at(&ar2(), 3, 6));
        assert_eq!(
            g.choose(5, 30 * MS),
            Choice::Use { shift: 2 },
            "needs 3 and 4: 3 is missing"
        );
    }

    /// A predictor whose forecasts arrive d steps late, with its model, gives the same forecasts
    /// (and so the same commands) as an onboard predictor with the same coefficients whose
    /// forecasts are on time, scripted step by step for d = 1 to 10.
    #[test]
    fn a_delayed_predictor_with_its_model_plans_as_the_same_model_onboard() {
        let model = ar2();
        for d in 1..=10u64 {
            let (mut onboard, mut topside) = (sup(false), sup(false));
            for k in 2..60u64 {
                for s in [&mut onboard, &mut topside] {
                    s.sample(k - 1, sea(k - 1));
                }
                onboard.forecast("ar2", forecast_at(&model, k, 5));
                if k >= 2 + d {
                    topside.forecast("ar2", forecast_at(&model, k - d, 5));
                }
                let (mut a, mut b) = ([0.0; 18], [0.0; 18]);
                let ca = onboard.choose(k, 30 * MS);
                assert_eq!(onboard.fill(ca, &mut a), ForecastUse::Fresh);
                if k >= 2 + d {
                    let cb = topside.choose(k, 30 * MS);
                    assert_eq!(cb, Choice::Reanchor { shift: d }, "d {d} k {k}");
                    assert_eq!(topside.fill(cb, &mut b), ForecastUse::Reanchored);
                    assert_eq!(a, b, "d {d} k {k}: the same rows bit for bit");
                }
            }
        }
    }
}
