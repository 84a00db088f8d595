//! What `up` knows of the planner: the newest status of each planner incarnation
//! (`planner/status`; a restarted planner is a new one, and its counters start again), the
//! run's counters as their sums, and the newest status received.

use std::collections::BTreeMap;

use protocol::{decode, PlannerStatus};

/// Planner incarnations whose counters `up` sums (a flood of sources is not remembered).
pub const MAX_PLANNER_INCARNATIONS: usize = 64;

/// Counters summed over every incarnation of the planner.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct PlannerCounts {
    /// Steps planned on the selected stream's forecast for that step.
    pub fresh: u64,
    /// Steps planned on a late forecast's model re-anchored.
    pub reanchored: u64,
    /// Steps planned on a late forecast shifted.
    pub shifted: u64,
    /// Steps planned on the fallback forecast.
    pub fallback: u64,
    /// Steps that ended in the safe command.
    pub safe_stops: u64,
    /// Forecasts the guard refused.
    pub guard_trips: u64,
    /// Messages the planner dropped.
    pub dropped: u64,
    /// Forecasts dropped as not from their stream's announced predictor.
    pub conflicting: u64,
    /// Forecast streams forgotten to stay within the planner's bound.
    pub evicted: u64,
}

/// The newest status of each planner incarnation, and the newest received.
#[derive(Debug, Default)]
pub struct PlannerSums {
    newest: BTreeMap<u64, PlannerStatus>,
    last: Option<PlannerStatus>,
}

impl PlannerSums {
    /// Takes one status payload; returns it decoded (`None`: not a status, ignored).
    pub fn take(&mut self, bytes: &[u8]) -> Option<&PlannerStatus> {
        let st = decode::<PlannerStatus>(bytes).ok()?;
        let inc = st.header.incarnation;
        if self.newest.contains_key(&inc) || self.newest.len() < MAX_PLANNER_INCARNATIONS {
            let newer = self
                .newest
                .get(&inc)
                .is_none_or(|old| st.header.seq > old.header.seq);
            if newer {
                self.newest.insert(inc, st.clone());
            }
        }
        self.last = Some(st);
        self.last.as_ref()
    }

    /// The newest status received (of any incarnation).
    pub fn last(&self) -> Option<&PlannerStatus> {
        self.last.as_ref()
    }

    /// The run's counters: the sums over the incarnations.
    pub fn counts(&self) -> PlannerCounts {
        let mut c = PlannerCounts::default();
        for s in self.newest.values() {
            c.fresh += s.fresh_ticks;
            c.reanchored += s.reanchored_ticks;
            c.shifted += s.shifted_ticks;
            c.fallback += s.fallback_ticks;
            c.safe_stops += s.safe_stops;
            c.guard_trips += s.guard_trips;
            c.dropped += s.dropped.total();
            c.conflicting += s.conflicting_sources;
            c.evicted += s.evicted_streams;
        }
        c
    }
}

#[cfg(test)]
mod tests;
