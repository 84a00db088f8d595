//! The run's clock as a value: which clock, the stamps it gives, and how a loop is paced by
//! it, so that loops read the clock's answers instead of branching on its kind.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use clap::ValueEnum;

/// Which clock a run follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClockKind {
    /// 20 Hz of wall time; a missing command is held and counted.
    Realtime,
    /// Step k+1 only once the command for step k has arrived: deterministic, as fast as the
    /// loop allows.
    Lockstep,
}

impl ClockKind {
    /// As spelt on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Realtime => "realtime",
            Self::Lockstep => "lockstep",
        }
    }
}

/// Nanoseconds since the Unix epoch.
pub fn epoch_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// The run's clock: wall-clock epoch stamps in realtime, start epoch + k dT in lockstep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    /// Which clock.
    pub kind: ClockKind,
    /// Epoch ns at step 0.
    pub start_ns: u64,
    /// Period, ns.
    pub dt_ns: u64,
}

impl Clock {
    /// A clock of `kind` with period `dt_secs` starting now.
    pub fn start(kind: ClockKind, dt_secs: f64) -> Self {
        Self {
            kind,
            start_ns: epoch_ns(),
            dt_ns: (dt_secs * 1e9).round() as u64,
        }
    }

    /// The stamp of step `k` (now, in realtime).
    pub fn stamp(&self, k: u64) -> u64 {
        match self.kind {
            ClockKind::Realtime => epoch_ns(),
            ClockKind::Lockstep => self.start_ns + k * self.dt_ns,
        }
    }

    /// The stamp of an answer to a message stamped `stamp_ns`: the same stamp in lockstep
    /// (the answer belongs to the same step), now in realtime.
    pub fn answer_stamp(&self, stamp_ns: u64) -> u64 {
        match self.kind {
            ClockKind::Realtime => epoch_ns(),
            ClockKind::Lockstep => stamp_ns,
        }
    }

    /// Whether a step waits for its inputs however long they take (lockstep), rather than
    /// for at most a deadline of wall time (realtime).
    pub fn waits_for_inputs(&self) -> bool {
        self.kind == ClockKind::Lockstep
    }
}

/// How a simulator's loop is paced by its clock: every answer that used to be a branch on
/// the clock's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pacing {
    /// Sleep until each step's wall-clock start (realtime).
    pub sleeps_to_tick: bool,
    /// A step waits for its command until this long after its state left (lockstep), rather
    /// than until the next tick (realtime).
    pub command_timeout: Option<Duration>,
    /// Send the state again this often while waiting (lockstep).
    pub resend: Option<Duration>,
    /// Poll for the command this long before parking (lockstep).
    pub spin: Duration,
    /// The step ends as soon as its command has arrived (lockstep), rather than at the tick.
    pub ends_on_command: bool,
    /// A step without a live planner stops the arm at once rather than waiting (lockstep).
    pub stops_without_planner: bool,
}

impl Pacing {
    /// The pacing of `kind`, with the lockstep loop's resend period, command timeout and
    /// spin.
    pub fn of(
        kind: ClockKind,
        resend: Duration,
        command_timeout: Duration,
        spin: Duration,
    ) -> Self {
        match kind {
            ClockKind::Realtime => Self {
                sleeps_to_tick: true,
                command_timeout: None,
                resend: None,
                spin: Duration::ZERO,
                ends_on_command: false,
                stops_without_planner: false,
            },
            ClockKind::Lockstep => Self {
                sleeps_to_tick: false,
                command_timeout: Some(command_timeout),
                resend: Some(resend),
                spin,
                ends_on_command: true,
                stops_without_planner: true,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_stamps_are_the_step_times() {
        let c = Clock {
            kind: ClockKind::Lockstep,
            start_ns: 1_000,
            dt_ns: 50_000_000,
        };
        assert_eq!(c.stamp(3), 150_001_000);
        assert_eq!(c.answer_stamp(7), 7);
        assert!(c.waits_for_inputs());
        let r = Clock {
            kind: ClockKind::Realtime,
            ..c
        };
        assert!(r.stamp(3) > 1_000_000_000_000_000_000);
        assert!(!r.waits_for_inputs());
    }
}
