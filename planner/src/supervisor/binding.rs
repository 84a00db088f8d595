//! Who may publish each forecast stream: a stream's forecasts are taken only from the source
//! and incarnation its liveliness token (`alive/predictor/<id>/<incarnation>`) announces
//! ([`protocol::Binding`]); at most [`MAX_STREAMS`] streams are tracked, the one inactive
//! longest makes room for a new one (never the one the caller keeps).

use std::collections::BTreeMap;

/// Forecast streams (predictor ids with a live token) tracked at most: a token of a new id
/// beyond them evicts the stream inactive longest (never the selected one).
pub const MAX_STREAMS: usize = 16;

/// One forecast stream: who may publish it, and when it was last active.
#[derive(Debug, Clone, Default)]
struct Stream {
    binding: protocol::Binding,
    /// The event count at its last announcement or forecast.
    active: u64,
}

/// What a withdrawn token did to its stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Withdrawn {
    /// The token was the stream's publisher's: its forecasts are to be forgotten (the next
    /// waiting publisher, if any, takes over).
    pub publisher_gone: bool,
}

/// The streams and who may publish each.
#[derive(Debug, Clone, Default)]
pub(crate) struct Bindings {
    streams: BTreeMap<String, Stream>,
    /// Events so far (announcements and forecasts): the streams' activity clock.
    events: u64,
    evicted: u64,
}

impl Bindings {
    /// Stream `id`'s token appeared, announcing the source `id` of `incarnation`. Returns the
    /// stream evicted to make room for it, if any (never `keep`).
    pub fn announce(&mut self, id: &str, incarnation: u64, keep: &str) -> Option<String> {
        self.events += 1;
        let mut evicted = None;
        if !self.streams.contains_key(id) && self.streams.len() >= MAX_STREAMS {
            let oldest = (self.streams.iter())
                .filter(|(sid, _)| *sid != keep)
                .min_by_key(|(_, s)| s.active)
                .map(|(sid, _)| sid.clone());
            if let Some(old) = oldest {
                self.streams.remove(&old);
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

    /// Stream `id`'s token of `incarnation` went; `None` if no token announces the stream.
    pub fn withdraw(&mut self, id: &str, incarnation: u64) -> Option<Withdrawn> {
        let stream = self.streams.get_mut(id)?;
        let who = protocol::Announced {
            id: id.to_string(),
            incarnation,
        };
        let publisher_gone = stream.binding.withdraw(&who);
        if stream.binding.is_empty() {
            self.streams.remove(id);
        }
        Some(Withdrawn { publisher_gone })
    }

    /// A forecast arrived on stream `id`: the stream is active now.
    pub fn touch(&mut self, id: &str) {
        self.events += 1;
        if let Some(s) = self.streams.get_mut(id) {
            s.active = self.events;
        }
    }

    /// Whether stream `id` has a publisher.
    pub fn is_alive(&self, id: &str) -> bool {
        self.streams.get(id).is_some_and(|s| !s.binding.is_empty())
    }

    /// Whether a forecast on stream `id` with this header source and incarnation comes from
    /// the publisher its token announces.
    pub fn holds(&self, id: &str, source: &str, incarnation: u64) -> bool {
        self.streams
            .get(id)
            .is_some_and(|s| s.binding.holds(source, incarnation))
    }

    /// Streams evicted so far.
    pub fn evicted(&self) -> u64 {
        self.evicted
    }

    /// Whether a live token announces stream `id`.
    pub fn contains(&self, id: &str) -> bool {
        self.streams.contains_key(id)
    }

    /// The ids of the streams tracked now, in order.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.streams.keys().map(String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_is_held_by_its_first_announced_publisher_until_its_token_goes() {
        let mut b = Bindings::default();
        assert_eq!(b.announce("ar2", 1, "ar2"), None);
        assert!(b.is_alive("ar2") && b.holds("ar2", "ar2", 1));
        assert!(!b.holds("ar2", "ar2", 2) && !b.holds("ar2", "rogue", 1));
        assert!(!b.holds("nosuch", "nosuch", 1) && !b.contains("nosuch"));
        b.announce("ar2", 2, "ar2");
        assert!(!b.holds("ar2", "ar2", 2), "waits for the first to go");
        assert_eq!(
            b.withdraw("ar2", 2),
            Some(Withdrawn {
                publisher_gone: false
            }),
            "a waiting one went"
        );
        assert!(b.holds("ar2", "ar2", 1));
        b.announce("ar2", 3, "ar2");
        assert_eq!(
            b.withdraw("ar2", 1),
            Some(Withdrawn {
                publisher_gone: true
            })
        );
        assert!(b.holds("ar2", "ar2", 3), "the next waiting one takes over");
        b.withdraw("ar2", 3);
        assert!(!b.is_alive("ar2") && !b.contains("ar2"), "forgotten");
        assert_eq!(b.withdraw("ar2", 3), None);
    }

    #[test]
    fn the_stream_inactive_longest_makes_room_and_the_kept_one_never_does() {
        let mut b = Bindings::default();
        b.announce("keep", 1, "keep");
        for i in 0..MAX_STREAMS - 1 {
            assert_eq!(b.announce(&format!("s{i}"), 1, "keep"), None);
        }
        b.touch("s0");
        // s1 is now the oldest activity besides the kept one.
        assert_eq!(b.announce("new", 1, "keep"), Some("s1".to_string()));
        assert_eq!(b.ids().count(), MAX_STREAMS);
        assert_eq!(b.evicted(), 1);
        for i in 0..40 {
            let out = b.announce(&format!("flood{i}"), 1, "keep");
            assert_ne!(out.as_deref(), Some("keep"));
        }
        assert!(b.contains("keep"));
        assert_eq!(b.evicted(), 41);
        // An id already tracked evicts nobody.
        assert_eq!(b.announce("keep", 2, "keep"), None);
    }
}
