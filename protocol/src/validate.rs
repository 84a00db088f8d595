//! Dropping bad messages: sequence tracking per source and incarnation, and drop counters
//! that say when a drop is worth logging (at most once a second per kind).

use std::collections::HashMap;
use std::time::{Duration, Instant};

use crate::{DropCounts, Header};

/// Why a message was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropKind {
    /// Not JSON of the expected type.
    Malformed,
    /// Another schema version.
    SchemaVersion,
    /// NaN or infinite numbers.
    NonFinite,
    /// Repeated or old sequence number within one incarnation.
    StaleSequence,
    /// A forecast shorter than the horizon after alignment.
    ShortForecast,
    /// Inconsistent content.
    Invalid,
}

const KINDS: usize = 6;

impl DropKind {
    fn index(self) -> usize {
        match self {
            Self::Malformed => 0,
            Self::SchemaVersion => 1,
            Self::NonFinite => 2,
            Self::StaleSequence => 3,
            Self::ShortForecast => 4,
            Self::Invalid => 5,
        }
    }
}

/// Accepts a message only if its sequence number is newer than the last one seen from the
/// same source and incarnation. A new incarnation (a restarted process) starts afresh.
#[derive(Debug, Clone, Default)]
pub struct SeqTracker {
    last: HashMap<(String, u64), u64>,
}

impl SeqTracker {
    /// Whether `h` is new; records it if so.
    pub fn accept(&mut self, h: &Header) -> bool {
        match self.last.get_mut(&(h.source.clone(), h.incarnation)) {
            Some(last) if h.seq <= *last => false,
            Some(last) => {
                *last = h.seq;
                true
            }
            None => {
                // Forget older incarnations of the same source.
                self.last.retain(|(s, _), _| s != &h.source);
                self.last.insert((h.source.clone(), h.incarnation), h.seq);
                true
            }
        }
    }
}

/// Drop counts with a log limiter.
#[derive(Debug, Clone, Default)]
pub struct DropCounter {
    counts: [u64; KINDS],
    last_logged: [Option<Instant>; KINDS],
}

impl DropCounter {
    /// Counts a drop at `now`; returns true when it should be logged (the first of its kind,
    /// or the first after a second without a log of that kind).
    pub fn record(&mut self, kind: DropKind, now: Instant) -> bool {
        let i = kind.index();
        self.counts[i] += 1;
        let due =
            self.last_logged[i].is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1));
        if due {
            self.last_logged[i] = Some(now);
        }
        due
    }

    /// The counts so far.
    pub fn counts(&self) -> DropCounts {
        DropCounts {
            malformed: self.counts[0],
            schema_version: self.counts[1],
            non_finite: self.counts[2],
            stale_sequence: self.counts[3],
            short_forecast: self.counts[4],
            invalid: self.counts[5],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(source: &str, incarnation: u64, seq: u64) -> Header {
        Header {
            schema: crate::SCHEMA_VERSION,
            k: 0,
            stamp_ns: 0,
            source: source.into(),
            incarnation,
            seq,
        }
    }

    #[test]
    fn sequences_per_source_and_incarnation() {
        let mut t = SeqTracker::default();
        assert!(t.accept(&h("a", 1, 0)));
        assert!(t.accept(&h("a", 1, 1)));
        assert!(!t.accept(&h("a", 1, 1)), "repeated");
        assert!(!t.accept(&h("a", 1, 0)), "old");
        assert!(t.accept(&h("b", 1, 0)), "another source");
        assert!(t.accept(&h("a", 2, 0)), "a restarted process");
        assert!(t.accept(&h("a", 2, 5)));
    }

    #[test]
    fn drops_are_logged_at_most_once_a_second_per_kind() {
        let mut c = DropCounter::default();
        let t0 = Instant::now();
        assert!(c.record(DropKind::Malformed, t0));
        assert!(!c.record(DropKind::Malformed, t0 + Duration::from_millis(500)));
        assert!(c.record(DropKind::NonFinite, t0 + Duration::from_millis(500)));
        assert!(c.record(DropKind::Malformed, t0 + Duration::from_millis(1000)));
        assert_eq!(c.counts().malformed, 3);
        assert_eq!(c.counts().total(), 4);
    }
}
