//! The inbox: the one place that decodes a payload, checks its sequence number and counts
//! every drop (logged at most once a second per kind).

use protocol::{
    decode, DropCounter, DropCounts, DropKind, Header, Message, SeqTracker, SeqVerdict,
};

/// Records a dropped message and logs it at most once a second per kind.
pub fn drop_message(
    counter: &mut DropCounter,
    kind: DropKind,
    key: &str,
    why: &dyn std::fmt::Display,
) {
    if counter.record(kind, std::time::Instant::now()) {
        tracing::warn!(%key, "dropped a message ({kind:?}): {why}");
    }
}

/// The drop counter of a component and one sequence tracker per subscription (`S` of them).
#[derive(Debug, Clone)]
pub struct Inbox<const S: usize> {
    drops: DropCounter,
    seq: [SeqTracker; S],
}

impl<const S: usize> Default for Inbox<S> {
    fn default() -> Self {
        Self {
            drops: DropCounter::default(),
            seq: std::array::from_fn(|_| SeqTracker::default()),
        }
    }
}

impl<const S: usize> Inbox<S> {
    /// The message in `bytes` on subscription `sub` (received on `key`), if it decodes, checks
    /// and is newer than the last one of its source; otherwise the drop is counted.
    pub fn take<M: Message>(&mut self, sub: usize, key: &str, bytes: &[u8]) -> Option<M> {
        self.take_from(sub, key, bytes, |_| true)
    }

    /// Like [`Inbox::take`], for a key whose messages must come from one announced source:
    /// a message whose header `from` refuses is dropped as foreign (before its sequence
    /// number is looked at, so that a foreign message never moves the source's newest).
    pub fn take_from<M: Message>(
        &mut self,
        sub: usize,
        key: &str,
        bytes: &[u8],
        from: impl FnOnce(&Header) -> bool,
    ) -> Option<M> {
        let m = match decode::<M>(bytes) {
            Err(e) => {
                drop_message(&mut self.drops, e.kind(), key, &e);
                return None;
            }
            Ok(m) => m,
        };
        let h = m.header();
        if !from(h) {
            let why = format!(
                "from {} incarnation {}, not the source its liveliness token announces",
                h.source, h.incarnation
            );
            drop_message(&mut self.drops, DropKind::Foreign, key, &why);
            return None;
        }
        match self.seq[sub % S].check(h, std::time::Instant::now()) {
            SeqVerdict::New => Some(m),
            SeqVerdict::Stale => {
                let why = format!(
                    "repeated or old sequence number {} from {}",
                    h.seq, h.source
                );
                drop_message(&mut self.drops, DropKind::StaleSequence, key, &why);
                None
            }
            SeqVerdict::Jump => {
                let why = format!(
                    "sequence number {} from {} beyond the window of {} ahead of its newest",
                    h.seq,
                    h.source,
                    protocol::SEQ_WINDOW
                );
                drop_message(&mut self.drops, DropKind::SequenceJump, key, &why);
                None
            }
        }
    }

    /// The message in `bytes` (received on `key`) if it decodes and checks, whatever its
    /// sequence number (for messages that may come again, such as a target); otherwise the
    /// drop is counted.
    pub fn decode<M: Message>(&mut self, key: &str, bytes: &[u8]) -> Option<M> {
        decode::<M>(bytes)
            .map_err(|e| drop_message(&mut self.drops, e.kind(), key, &e))
            .ok()
    }

    /// Counts a drop the component decided on itself (a short forecast, a future step).
    pub fn drop(&mut self, kind: DropKind, key: &str, why: &dyn std::fmt::Display) {
        drop_message(&mut self.drops, kind, key, why);
    }

    /// Every drop so far, by reason.
    pub fn counts(&self) -> DropCounts {
        self.drops.counts()
    }
}

/// A token bucket: at most `burst` events at once, refilled at `per_sec` a second.
#[derive(Debug, Clone)]
pub struct RateLimit {
    burst: f64,
    per_sec: f64,
    tokens: f64,
    last: Option<std::time::Instant>,
}

impl RateLimit {
    /// A bucket of `burst` events refilled at `per_sec` a second (starts full).
    pub fn new(burst: u32, per_sec: f64) -> Self {
        Self {
            burst: f64::from(burst),
            per_sec,
            tokens: f64::from(burst),
            last: None,
        }
    }

    /// Whether an event at `now` is within the limit (and takes its token if so).
    pub fn allow(&mut self, now: std::time::Instant) -> bool {
        if let Some(last) = self.last {
            let refill = now.saturating_duration_since(last).as_secs_f64() * self.per_sec;
            self.tokens = (self.tokens + refill).min(self.burst);
        }
        self.last = Some(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_burst_then_the_rate() {
        let mut r = RateLimit::new(3, 10.0);
        let t0 = Instant::now();
        let first: Vec<bool> = (0..5).map(|_| r.allow(t0)).collect();
        assert_eq!(first, [true, true, true, false, false]);
        assert!(!r.allow(t0 + Duration::from_millis(50)), "half a token");
        assert!(r.allow(t0 + Duration::from_millis(100)));
        assert!(!r.allow(t0 + Duration::from_millis(100)));
        // A long quiet refills to the burst, not beyond.
        let later = t0 + Duration::from_secs(60);
        assert_eq!((0..5).filter(|_| r.allow(later)).count(), 3);
    }
}
