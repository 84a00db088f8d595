//! Dropping bad messages: sequence tracking per source and incarnation, and drop counters
//! that say when a drop is worth logging (at most once a second per kind).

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
    /// Not from the source and incarnation the key's liveliness token announces.
    Foreign,
    /// A sequence number more than [`SEQ_WINDOW`] ahead of the source's newest.
    SequenceJump,
    /// Larger than the key's size bound (dropped before decoding).
    Oversize,
    /// Over a rate limit.
    RateLimited,
}

const KINDS: usize = 10;

impl DropKind {
    fn index(self) -> usize {
        match self {
            Self::Malformed => 0,
            Self::SchemaVersion => 1,
            Self::NonFinite => 2,
            Self::StaleSequence => 3,
            Self::ShortForecast => 4,
            Self::Invalid => 5,
            Self::Foreign => 6,
            Self::SequenceJump => 7,
            Self::Oversize => 8,
            Self::RateLimited => 9,
        }
    }
}

/// How far ahead of a source's newest sequence number (on one subscription) a message may
/// be and still be taken. Every source of the project sends fewer than 20 messages a step on
/// one subscription's keys, so a live source never jumps this far; a message that does is
/// dropped ([`DropKind::SequenceJump`]) and does not become the newest, so one forged header
/// cannot lock a live source out.
pub const SEQ_WINDOW: u64 = 64;

/// A source from which nothing has been taken for this long may start over at any sequence
/// number (it reconnected after a partition, its messages of the meantime lost); a live
/// source sends many times a second, so a single forged jump is never taken while it is.
pub const SEQ_RESYNC_AFTER: Duration = Duration::from_secs(1);

/// Sources tracked per subscription; the one heard from longest ago makes room for a new one.
pub const MAX_TRACKED_SOURCES: usize = 16;

/// What [`SeqTracker::check`] says of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqVerdict {
    /// Newer than the newest, within the window: taken and recorded.
    New,
    /// Repeated or older than the newest: dropped.
    Stale,
    /// Beyond the window: dropped, the newest unchanged.
    Jump,
}

#[derive(Debug, Clone)]
struct Tracked {
    source: String,
    incarnation: u64,
    newest: u64,
    taken_at: Instant,
}

/// Accepts a message only if its sequence number is newer than the newest taken from the
/// same source and incarnation, and at most [`SEQ_WINDOW`] ahead of it. A new incarnation
/// (a restarted process) starts afresh; a source silent for [`SEQ_RESYNC_AFTER`] may start
/// over anywhere. At most [`MAX_TRACKED_SOURCES`] sources are tracked.
#[derive(Debug, Clone, Default)]
pub struct SeqTracker {
    tracked: Vec<Tracked>,
}

impl SeqTracker {
    /// Whether `h` is new; records it if so.
    pub fn accept(&mut self, h: &Header) -> bool {
        self.check(h, Instant::now()) == SeqVerdict::New
    }

    /// The verdict on `h` received at `now`; records it if it is new.
    pub fn check(&mut self, h: &Header, now: Instant) -> SeqVerdict {
        if let Some(t) = self.tracked.iter_mut().find(|t| t.source == h.source) {
            let silent = now.saturating_duration_since(t.taken_at) >= SEQ_RESYNC_AFTER;
            let verdict = if t.incarnation != h.incarnation || silent {
                SeqVerdict::New
            } else if h.seq <= t.newest {
                SeqVerdict::Stale
            } else if h.seq - t.newest > SEQ_WINDOW {
                SeqVerdict::Jump
            } else {
                SeqVerdict::New
            };
            if verdict == SeqVerdict::New {
                // A new incarnation of the source replaces the old one.
                t.incarnation = h.incarnation;
                t.newest = h.seq;
                t.taken_at = now;
            }
            return verdict;
        }
        if self.tracked.len() >= MAX_TRACKED_SOURCES {
            if let Some(oldest) = (0..self.tracked.len()).min_by_key(|&i| self.tracked[i].taken_at)
            {
                self.tracked.swap_remove(oldest);
            }
        }
        self.tracked.push(Tracked {
            source: h.source.clone(),
            incarnation: h.incarnation,
            newest: h.seq,
            taken_at: now,
        });
        SeqVerdict::New
    }

    /// Sources tracked now.
    pub fn len(&self) -> usize {
        self.tracked.len()
    }

    /// Whether no source is tracked.
    pub fn is_empty(&self) -> bool {
        self.tracked.is_empty()
    }
}

/// One announcement of a liveliness token: the component id and incarnation it names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Announced {
    /// The component id (the `source` of its headers).
    pub id: String,
    /// Its incarnation (the `incarnation` of its headers).
    pub incarnation: u64,
}

/// Announcements waiting for a [`Binding`]'s holder to go; the oldest waiting makes room.
pub const MAX_WAITING_ANNOUNCEMENTS: usize = 8;

/// Which announced source holds a role (the planner a simulator takes commands from, the
/// predictor of one forecast stream): the first announced, until its token is gone; then the
/// oldest waiting announcement takes over. Messages from anyone else are foreign.
#[derive(Debug, Clone, Default)]
pub struct Binding {
    holder: Option<Announced>,
    waiting: std::collections::VecDeque<Announced>,
}

impl Binding {
    /// A token announcing `a` appeared; returns whether `a` holds the role now.
    pub fn announce(&mut self, a: Announced) -> bool {
        match &self.holder {
            None => {
                self.holder = Some(a);
                true
            }
            Some(h) if *h == a => true,
            Some(_) => {
                if !self.waiting.contains(&a) {
                    if self.waiting.len() >= MAX_WAITING_ANNOUNCEMENTS {
                        self.waiting.pop_front();
                    }
                    self.waiting.push_back(a);
                }
                false
            }
        }
    }

    /// The token announcing `a` went; returns whether the holder changed (the next waiting
    /// one, if any, holds the role now).
    pub fn withdraw(&mut self, a: &Announced) -> bool {
        if self.holder.as_ref() == Some(a) {
            self.holder = self.waiting.pop_front();
            true
        } else {
            self.waiting.retain(|w| w != a);
            false
        }
    }

    /// Whether messages with this header source and incarnation come from the holder.
    pub fn holds(&self, source: &str, incarnation: u64) -> bool {
        self.holder
            .as_ref()
            .is_some_and(|h| h.id == source && h.incarnation == incarnation)
    }

    /// The holder, if any.
    pub fn holder(&self) -> Option<&Announced> {
        self.holder.as_ref()
    }

    /// Whether nobody holds the role (and nobody waits for it).
    pub fn is_empty(&self) -> bool {
        self.holder.is_none()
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
            foreign: self.counts[6],
            sequence_jump: self.counts[7],
            oversize: self.counts[8],
            rate_limited: self.counts[9],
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
    fn one_jump_beyond_the_window_never_locks_a_live_source_out() {
        let mut t = SeqTracker::default();
        let t0 = Instant::now();
        assert_eq!(t.check(&h("p", 1, 10), t0), SeqVerdict::New);
        assert_eq!(t.check(&h("p", 1, 1 << 52), t0), SeqVerdict::Jump);
        assert_eq!(
            t.check(&h("p", 1, 11 + SEQ_WINDOW), t0),
            SeqVerdict::Jump,
            "one past the window"
        );
        // The source goes on where it was: the jump did not become its newest.
        assert_eq!(t.check(&h("p", 1, 11), t0), SeqVerdict::New);
        assert_eq!(t.check(&h("p", 1, 11 + SEQ_WINDOW), t0), SeqVerdict::New);
        assert_eq!(t.check(&h("p", 1, 11 + SEQ_WINDOW), t0), SeqVerdict::Stale);
        // After a silence (a partition) it may start over anywhere.
        let later = t0 + SEQ_RESYNC_AFTER;
        assert_eq!(t.check(&h("p", 1, 5_000), later), SeqVerdict::New);
        assert_eq!(t.check(&h("p", 1, 5_001), later), SeqVerdict::New);
    }

    #[test]
    fn tracked_sources_are_bounded() {
        let mut t = SeqTracker::default();
        let t0 = Instant::now();
        for i in 0..10 * MAX_TRACKED_SOURCES {
            let at = t0 + Duration::from_millis(i as u64);
            assert_eq!(t.check(&h(&format!("s{i}"), 1, 0), at), SeqVerdict::New);
            assert!(t.len() <= MAX_TRACKED_SOURCES);
        }
        // The newest sources are the ones kept.
        let last = format!("s{}", 10 * MAX_TRACKED_SOURCES - 1);
        assert_eq!(t.check(&h(&last, 1, 0), t0), SeqVerdict::Stale);
    }

    fn a(id: &str, incarnation: u64) -> Announced {
        Announced {
            id: id.into(),
            incarnation,
        }
    }

    #[test]
    fn a_binding_changes_hands_only_when_the_holder_is_gone() {
        let mut b = Binding::default();
        assert!(!b.holds("planner", 1));
        assert!(b.announce(a("planner", 1)));
        assert!(!b.announce(a("planner", 2)), "a second incarnation waits");
        assert!(!b.announce(a("rogue", 7)));
        assert!(b.holds("planner", 1));
        assert!(!b.holds("planner", 2));
        assert!(!b.holds("rogue", 7));
        assert!(!b.withdraw(&a("rogue", 7)), "a waiting one leaves");
        assert!(b.withdraw(&a("planner", 1)));
        assert!(b.holds("planner", 2), "the oldest waiting takes over");
        assert!(b.withdraw(&a("planner", 2)));
        assert!(b.is_empty());
        for i in 0..100 {
            b.announce(a("flood", i));
        }
        assert!(b.holds("flood", 0));
        assert!(b.waiting.len() <= MAX_WAITING_ANNOUNCEMENTS);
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
