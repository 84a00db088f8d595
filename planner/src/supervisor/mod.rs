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
//!
//! Three parts: who may publish each stream (`binding.rs`), the planner's own ring of samples
//! (`ring.rs`) and the choice of forecast (`choice.rs`, the policy); [`ForecastSupervisor`]
//! holds them and the selection.

mod binding;
mod choice;
mod ring;

use std::collections::HashMap;
use std::time::Duration;

pub use binding::MAX_STREAMS;
pub use choice::{Choice, FallbackReason, ForecastUse, HeldForecast, HeldModel, SupervisorConfig};
pub use ring::SAMPLE_RING_LEN;

use binding::Bindings;
use ring::{SampleRing, AXES};

/// The `used_source` of a step planned on the supervisor's own last-value forecast.
pub const FALLBACK_SOURCE: &str = "fallback-last";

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

/// The forecast supervisor.
#[derive(Debug, Clone)]
pub struct ForecastSupervisor {
    cfg: SupervisorConfig,
    selected: String,
    bindings: Bindings,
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
            bindings: Bindings::default(),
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
        self.bindings.is_alive(&self.selected)
    }

    /// A predictor's liveliness token appeared, announcing stream `id` published by the
    /// source `id` of `incarnation`. Returns the stream evicted to make room for it, if any.
    pub fn announce(&mut self, id: &str, incarnation: u64) -> Option<String> {
        let evicted = self.bindings.announce(id, incarnation, &self.selected);
        if let Some(old) = &evicted {
            self.latest.remove(old);
        }
        evicted
    }

    /// A predictor's liveliness token went. If it was its stream's publisher, the stream's
    /// forecasts are forgotten (the next waiting publisher, if any, takes over). Returns whether
    /// the selected stream is left without a publisher.
    pub fn withdraw(&mut self, id: &str, incarnation: u64) -> bool {
        let Some(w) = self.bindings.withdraw(id, incarnation) else {
            return false;
        };
        if w.publisher_gone {
            self.latest.remove(id);
        }
        id == self.selected && !self.selected_alive()
    }

    /// Whether a forecast on stream `id` with this header source and incarnation comes from
    /// the publisher the stream's token announces.
    pub fn from_publisher(&self, id: &str, source: &str, incarnation: u64) -> bool {
        self.bindings.holds(id, source, incarnation)
    }

    /// Streams evicted so far to keep at most [`MAX_STREAMS`].
    pub fn evicted_streams(&self) -> u64 {
        self.bindings.evicted()
    }

    /// Whether a live token announces stream `id`.
    pub fn has_stream(&self, id: &str) -> bool {
        self.bindings.contains(id)
    }

    /// The ids of the streams tracked now.
    pub fn stream_ids(&self) -> impl Iterator<Item = &str> {
        self.bindings.ids()
    }

    /// A forecast of stream `id` (from its publisher: [`Self::from_publisher`]); kept if it is
    /// the stream's newest (or of a new incarnation). Returns whether `id` is the selected
    /// stream.
    pub fn forecast(&mut self, id: &str, f: HeldForecast) -> bool {
        self.bindings.touch(id);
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

    /// What step `k` is planned on, after it has waited `waited` for its forecast.
    pub fn choose(&self, k: u64, waited: Duration) -> Choice {
        let latest = self.latest.get(&self.selected);
        choice::choose(
            &self.cfg,
            &self.samples,
            self.selected_alive(),
            latest,
            k,
            waited,
        )
    }

    /// Writes the N rows of `choice` into `buf` (N x 6 values); returns how they were made
    /// (the source is the selected id unless [`ForecastUse::Fallback`]: [`FALLBACK_SOURCE`]).
    /// `Wait` writes the fallback.
    pub fn fill(&mut self, choice: Choice, buf: &mut [f64]) -> ForecastUse {
        let latest = self.latest.get(&self.selected);
        choice::fill(choice, latest, &self.samples, &mut self.history, buf)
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
        let usable = |s: &str| self.bindings.is_alive(s) && self.latest.contains_key(s);
        if !usable(id) {
            let alive: Vec<&str> = self.bindings.ids().filter(|s| usable(s)).collect();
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
mod tests;
