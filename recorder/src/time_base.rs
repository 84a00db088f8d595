//! The log time of a recorded message: when it happened on the run's clock, so that a viewer
//! plays a recording at the speed of the sea it holds.
//!
//! - Realtime: the receive time (the run's clock is the wall clock).
//! - Lockstep: the run's clock is the step, not the wall clock (a 60 s sea may take 2 s to
//!   simulate). The recorder derives the log time itself, as its own start time plus
//!   `k * dT` from the header's step `k`; it never takes a peer's stamp as the log time. A
//!   message without a readable header (a raw channel) and a message derived from another
//!   (frames, scene) takes the step of the newest message with one.

/// How log times are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TimeBase {
    /// Log time = receive time (realtime).
    #[default]
    Receive,
    /// Log time = `start_ns + k * dt_ns` (lockstep).
    Steps {
        /// The recording's start on the wall clock, ns since the epoch.
        start_ns: u64,
        /// The control period, ns.
        dt_ns: u64,
    },
}

/// The log times of one recording (the step of the newest message with a header).
#[derive(Debug, Clone, Default)]
pub struct LogClock {
    base: TimeBase,
    newest_step: u64,
}

impl LogClock {
    /// A clock on `base`.
    pub fn new(base: TimeBase) -> Self {
        Self {
            base,
            newest_step: 0,
        }
    }

    /// The log time of a message received at `receive_ns`, of step `step` (`None`: no header,
    /// or derived from the message before it).
    pub fn log_time(&mut self, receive_ns: u64, step: Option<u64>) -> u64 {
        match self.base {
            TimeBase::Receive => receive_ns,
            TimeBase::Steps { start_ns, dt_ns } => {
                let k = match step {
                    Some(k) => {
                        self.newest_step = k;
                        k
                    }
                    None => self.newest_step,
                };
                start_ns.saturating_add(k.saturating_mul(dt_ns))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn receive_time_in_realtime_steps_in_lockstep() {
        let mut c = LogClock::new(TimeBase::Receive);
        assert_eq!(c.log_time(123, Some(9)), 123);
        let mut c = LogClock::new(TimeBase::Steps {
            start_ns: 1_000,
            dt_ns: 50,
        });
        assert_eq!(c.log_time(999_999, Some(4)), 1_200);
        assert_eq!(
            c.log_time(5, None),
            1_200,
            "a raw message takes the newest step"
        );
        assert_eq!(c.log_time(5, Some(u64::MAX)), u64::MAX, "saturates");
    }
}
