//! When `up` restarts a child that exited: on failure, after a backoff that doubles with each
//! restart of the last minute, at most [`RestartPolicy::max_per_minute`] times a minute. Pure
//! logic with an explicit "now", unit-tested without processes.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// The restart rules of one child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartPolicy {
    /// The first restart's delay.
    pub first_delay: Duration,
    /// The longest delay.
    pub max_delay: Duration,
    /// Restarts allowed within any 60 s; one more ends the session.
    pub max_per_minute: usize,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self {
            first_delay: Duration::from_millis(100),
            max_delay: Duration::from_secs(5),
            max_per_minute: 5,
        }
    }
}

/// What to do about a child that exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Start it again at this instant.
    RestartAt(Instant),
    /// It exited cleanly (status 0): it is not started again.
    LeaveStopped,
    /// It failed more than `max_per_minute` times within a minute: the session ends.
    GiveUp {
        /// Restarts within the last minute.
        restarts: usize,
    },
}

/// The restart history of one child.
#[derive(Debug, Clone)]
pub struct Restarts {
    policy: RestartPolicy,
    recent: VecDeque<Instant>,
    total: u64,
}

impl Restarts {
    /// No restart yet.
    pub fn new(policy: RestartPolicy) -> Self {
        Self {
            policy,
            recent: VecDeque::new(),
            total: 0,
        }
    }

    /// Restarts so far.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// The child exited at `now`, `failed` (a non-zero status or a signal) or not.
    pub fn exited(&mut self, now: Instant, failed: bool) -> Decision {
        if !failed {
            return Decision::LeaveStopped;
        }
        let minute = Duration::from_secs(60);
        while self
            .recent
            .front()
            .is_some_and(|t| now.duration_since(*t) >= minute)
        {
            self.recent.pop_front();
        }
        if self.recent.len() >= self.policy.max_per_minute {
            return Decision::GiveUp {
                restarts: self.recent.len(),
            };
        }
        let doublings = u32::try_from(self.recent.len()).unwrap_or(u32::MAX).min(16);
        let delay = (self.policy.first_delay * 2u32.pow(doublings)).min(self.policy.max_delay);
        self.recent.push_back(now);
        self.total += 1;
        Decision::RestartAt(now + delay)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn failures_back_off_and_are_capped_per_minute() {
        let mut r = Restarts::new(RestartPolicy::default());
        let t0 = Instant::now();
        assert_eq!(r.exited(t0, true), Decision::RestartAt(t0 + 100 * MS));
        assert_eq!(r.exited(t0, true), Decision::RestartAt(t0 + 200 * MS));
        assert_eq!(r.exited(t0, true), Decision::RestartAt(t0 + 400 * MS));
        assert_eq!(r.exited(t0, true), Decision::RestartAt(t0 + 800 * MS));
        assert_eq!(r.exited(t0, true), Decision::RestartAt(t0 + 1600 * MS));
        assert_eq!(r.exited(t0, true), Decision::GiveUp { restarts: 5 });
        assert_eq!(r.total(), 5);
        // A minute later the history is forgotten: the backoff starts again.
        let later = t0 + Duration::from_secs(61);
        assert_eq!(r.exited(later, true), Decision::RestartAt(later + 100 * MS));
    }

    #[test]
    fn the_delay_stops_growing_at_its_maximum_and_a_clean_exit_is_left() {
        let policy = RestartPolicy {
            max_per_minute: 100,
            ..RestartPolicy::default()
        };
        let mut r = Restarts::new(policy);
        let t0 = Instant::now();
        let mut last = Duration::ZERO;
        for _ in 0..20 {
            if let Decision::RestartAt(at) = r.exited(t0, true) {
                last = at - t0;
            }
        }
        assert_eq!(last, Duration::from_secs(5));
        assert_eq!(r.exited(t0, false), Decision::LeaveStopped);
        assert_eq!(r.total(), 20);
    }
}
