//! The inbox: the one place that decodes a payload, checks its sequence number and counts
//! every drop (logged at most once a second per kind).

use protocol::{decode, DropCounter, DropCounts, DropKind, Message, SeqTracker};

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
        match decode::<M>(bytes) {
            Err(e) => {
                drop_message(&mut self.drops, e.kind(), key, &e);
                None
            }
            Ok(m) if !self.seq[sub % S].accept(m.header()) => {
                drop_message(
                    &mut self.drops,
                    DropKind::StaleSequence,
                    key,
                    &"repeated or old sequence number",
                );
                None
            }
            Ok(m) => Some(m),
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
