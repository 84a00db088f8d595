//! The planner's forecast supervisor: which forecast a step is planned on. Pure logic with an
//! explicit "now" (how long the step has waited), so that every rule has a unit test without a
//! Zenoh session.
//!
//! For each step the planner takes the selected predictor's forecast for that step. When the
//! clock waits for inputs (lockstep) it waits for it (deterministic); otherwise (realtime) it
//! waits at most `forecast_wait`, then shifts the newest forecast to the current step,
//! discarding what is past. When the selected predictor's liveliness token is gone, or its
//! newest forecast is older than `stale_periods`, or too short after alignment, the step is
//! planned on the supervisor's own last-value forecast, and on the selected stream again once
//! it returns. A switch takes effect from the next step on, and only to a live predictor.

use std::collections::{BTreeSet, HashMap};
use std::time::Duration;

/// The `used_source` of a step planned on the supervisor's own last-value forecast.
pub const FALLBACK_SOURCE: &str = "fallback-last";

/// The supervisor's rules.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorConfig {
    /// MPC horizon N (rows a plan needs).
    pub horizon: usize,
    /// Wait for the forecast of the step however long it takes (lockstep).
    pub waits_for_forecast: bool,
    /// Otherwise: how long a step waits for its forecast before shifting an older one.
    pub forecast_wait: Duration,
    /// A forecast more than this many steps old is stale.
    pub stale_periods: u64,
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
}

/// Why a step is planned on the fallback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallbackReason {
    /// The selected predictor's liveliness token is gone (or never came).
    NotAlive,
    /// Its newest forecast is missing or older than `stale_periods`.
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
    /// The supervisor's own last-value forecast.
    Fallback(FallbackReason),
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
#[error("no live predictor '{id}' (alive: {alive})")]
pub struct SwitchRefused {
    /// The id asked for.
    pub id: String,
    /// The live ids, comma-separated, or `none`.
    pub alive: String,
}

/// The forecast supervisor.
#[derive(Debug, Clone)]
pub struct ForecastSupervisor {
    cfg: SupervisorConfig,
    selected: String,
    alive: BTreeSet<String>,
    latest: HashMap<String, HeldForecast>,
    fallback: Option<(u64, [f64; 6])>,
    source_changed: bool,
}

impl ForecastSupervisor {
    /// A supervisor that starts on `selected`.
    pub fn new(cfg: SupervisorConfig, selected: &str) -> Self {
        Self {
            cfg,
            selected: selected.to_string(),
            alive: BTreeSet::new(),
            latest: HashMap::new(),
            fallback: None,
            source_changed: true,
        }
    }

    /// The selected predictor id.
    pub fn selected(&self) -> &str {
        &self.selected
    }

    /// Whether the selected predictor is alive.
    pub fn selected_alive(&self) -> bool {
        self.alive.contains(&self.selected)
    }

    /// A predictor's liveliness token appeared.
    pub fn alive(&mut self, id: &str) {
        self.alive.insert(id.to_string());
    }

    /// A predictor's liveliness token went; its forecasts are forgotten. Returns whether it
    /// was the selected one.
    pub fn gone(&mut self, id: &str) -> bool {
        self.alive.remove(id);
        self.latest.remove(id);
        id == self.selected
    }

    /// A forecast of stream `id`; kept if it is the stream's newest (or of a new
    /// incarnation). Returns whether `id` is the selected stream.
    pub fn forecast(&mut self, id: &str, f: HeldForecast) -> bool {
        let newer = self
            .latest
            .get(id)
            .is_none_or(|old| f.start_step >= old.start_step || f.incarnation != old.incarnation);
        if newer {
            self.latest.insert(id.to_string(), f);
        }
        id == self.selected
    }

    /// A disturbance sample of step `step`: the fallback holds the newest.
    pub fn sample(&mut self, step: u64, nu: [f64; 6]) -> bool {
        let newer = self.fallback.is_none_or(|(last, _)| step > last);
        if newer {
            self.fallback = Some((step, nu));
        }
        newer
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
            Some(f) if f.start_step < k && k - f.start_step <= self.cfg.stale_periods => {
                let shift = k - f.start_step;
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

    /// Writes the N rows of `choice` into `buf` (N x 6 values); returns the source used (the
    /// selected id, or [`FALLBACK_SOURCE`]). `Wait` writes nothing.
    pub fn fill(&self, choice: Choice, buf: &mut [f64]) -> &str {
        let held = match choice {
            Choice::Use { shift } => self.latest.get(&self.selected).map(|f| (f, shift)),
            _ => None,
        };
        match held {
            Some((f, shift)) => {
                for (row, src) in buf.chunks_exact_mut(6).zip(&f.rows[shift as usize..]) {
                    row.copy_from_slice(src);
                }
                &self.selected
            }
            None => {
                let last = self.fallback.map_or([0.0; 6], |(_, nu)| nu);
                for row in buf.chunks_exact_mut(6) {
                    row.copy_from_slice(&last);
                }
                FALLBACK_SOURCE
            }
        }
    }

    /// Selects `id` from the next step on, if it is alive. Returns whether the selection
    /// changed.
    pub fn switch(&mut self, id: &str) -> Result<bool, SwitchRefused> {
        if !self.alive.contains(id) {
            let alive: Vec<&str> = self.alive.iter().map(String::as_str).collect();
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
        };
        let mut s = ForecastSupervisor::new(cfg, "ar2");
        s.alive("ar2");
        s
    }

    fn f(start_step: u64, rows: usize) -> HeldForecast {
        HeldForecast {
            start_step,
            incarnation: 1,
            rows: (0..rows)
                .map(|i| [start_step as f64 + i as f64; 6])
                .collect(),
        }
    }

    #[test]
    fn an_on_time_forecast_is_used_as_it_is() {
        let mut s = sup(false);
        assert!(s.forecast("ar2", f(7, 5)));
        assert_eq!(s.choose(7, Duration::ZERO), Choice::Use { shift: 0 });
        let mut buf = [0.0; 18];
        assert_eq!(s.fill(Choice::Use { shift: 0 }, &mut buf), "ar2");
        assert_eq!((buf[0], buf[6], buf[12]), (7.0, 8.0, 9.0));
    }

    #[test]
    fn a_late_forecast_is_waited_for_then_shifted() {
        let mut s = sup(false);
        s.forecast("ar2", f(5, 5));
        assert_eq!(s.choose(6, 10 * MS), Choice::Wait, "within the wait");
        assert_eq!(s.choose(6, 30 * MS), Choice::Use { shift: 1 });
        let mut buf = [0.0; 18];
        s.fill(Choice::Use { shift: 1 }, &mut buf);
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
    fn a_gone_stream_falls_back_at_once_and_is_taken_back_when_it_returns() {
        let mut s = sup(true);
        s.sample(4, [0.5; 6]);
        s.forecast("ar2", f(5, 5));
        assert!(s.gone("ar2"));
        let c = s.choose(5, Duration::ZERO);
        assert_eq!(
            c,
            Choice::Fallback(FallbackReason::NotAlive),
            "no wait, even in lockstep"
        );
        let mut buf = [0.0; 18];
        assert_eq!(s.fill(c, &mut buf), FALLBACK_SOURCE);
        assert_eq!(buf, [0.5; 18], "last value held over the horizon");
        // Its forecasts were forgotten with it: the returning stream starts afresh.
        s.alive("ar2");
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
        assert_eq!(e.to_string(), "no live predictor 'topside' (alive: ar2)");
        assert_eq!(s.selected(), "ar2");
        assert!(!s.take_source_changed());
        s.alive("topside");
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
}
