//! The logic of a MAVLink vehicle source, without I/O: the autopilot's boot clock mapped to the
//! local clock ([`BootClock`]), message rates ([`RateMeter`]), the step clock that paces the
//! run on ATTITUDE ([`StepClock`]), the newest fix and its body velocity ([`Fix`]), and the
//! staleness rule.
//!
//! Times here are seconds of a local monotonic clock, passed in by the caller.

use std::collections::VecDeque;

use nalgebra::{Vector3, Vector6};

/// The message id of ATTITUDE in MAVLink's common set.
pub const ATTITUDE_ID: u32 = 30;
/// The message id of LOCAL_POSITION_NED.
pub const LOCAL_POSITION_NED_ID: u32 = 32;

/// One message from the vehicle as a source reads it, whatever carried it: MAVLink itself,
/// BlueOS's JSON, or mavros's ROS messages (which it made from the same MAVLink messages).
#[derive(Debug, Clone, PartialEq)]
pub enum Reading {
    /// HEARTBEAT: whether the sender is an autopilot.
    Heartbeat {
        /// Its autopilot is not `MAV_AUTOPILOT_INVALID`.
        autopilot: bool,
    },
    /// ATTITUDE.
    Attitude {
        /// The autopilot's boot time, ms.
        time_boot_ms: u32,
        /// Roll, pitch, yaw (ZYX Euler angles, NED), rad.
        rpy_rad: [f64; 3],
        /// Body rates p, q, r (FRD), rad/s.
        pqr_rad_s: [f64; 3],
    },
    /// LOCAL_POSITION_NED.
    Position {
        /// The autopilot's boot time, ms.
        time_boot_ms: u32,
        /// North, east, down, m.
        ned_m: [f64; 3],
        /// Velocity north, east, down, m/s.
        v_ned_m_s: [f64; 3],
    },
    /// COMMAND_ACK of `MAV_CMD_SET_MESSAGE_INTERVAL`.
    IntervalAck {
        /// `MAV_RESULT_ACCEPTED`.
        accepted: bool,
    },
    /// Any other message: not read, but its sender is checked (another system's is counted).
    Other,
}

/// `time_boot_ms` wraps at 2^32 ms (49.7 days).
const BOOT_WRAP_MS: u64 = 1 << 32;

/// A boot time that goes back by more than this (and is not a wrap) is a reboot.
const REBOOT_BACKSTEP_MS: u64 = 1_000;

/// The autopilot's `time_boot_ms` mapped to the local clock: the offset is the smallest
/// `local - boot` seen since the last reboot (the transport only ever delays a message), and
/// a wrap of the 32-bit counter is unwrapped.
#[derive(Debug, Clone, Default)]
pub struct BootClock {
    /// The unwrapped boot time of the newest message, ms.
    last_ms: Option<u64>,
    /// Wraps seen since the last reboot.
    epoch: u64,
    /// `local_secs - boot_secs`, smallest seen.
    offset_secs: Option<f64>,
    reboots: u64,
}

impl BootClock {
    /// A message stamped `boot_ms` arrived at `local_secs`: its time on the local clock.
    pub fn map(&mut self, boot_ms: u32, local_secs: f64) -> f64 {
        let raw = u64::from(boot_ms);
        let mut t = self.epoch * BOOT_WRAP_MS + raw;
        if let Some(last) = self.last_ms {
            if t + REBOOT_BACKSTEP_MS < last {
                let last_raw = last % BOOT_WRAP_MS;
                if last_raw > BOOT_WRAP_MS - 60_000 && raw < 60_000 {
                    self.epoch += 1;
                    t += BOOT_WRAP_MS;
                } else {
                    self.reboots += 1;
                    self.epoch = 0;
                    self.offset_secs = None;
                    t = raw;
                }
            }
        }
        // A message a little older than the newest (reordered) keeps the newest.
        self.last_ms = Some(self.last_ms.map_or(t, |l| {
            if t + REBOOT_BACKSTEP_MS < l {
                t
            } else {
                l.max(t)
            }
        }));
        let boot_secs = t as f64 / 1000.0;
        let off = local_secs - boot_secs;
        let off = self.offset_secs.map_or(off, |o| o.min(off));
        self.offset_secs = Some(off);
        boot_secs + off
    }

    /// Reboots seen (the boot time went back by more than a second, not a wrap).
    pub fn reboots(&self) -> u64 {
        self.reboots
    }
}

/// Arrival times of one message kind over a window; its rate.
#[derive(Debug, Clone)]
pub struct RateMeter {
    window_secs: f64,
    times: VecDeque<f64>,
}

impl RateMeter {
    /// A meter over the last `window_secs`.
    pub fn new(window_secs: f64) -> Self {
        Self {
            window_secs,
            times: VecDeque::new(),
        }
    }

    /// One arrival at `now`.
    pub fn tick(&mut self, now: f64) {
        self.times.push_back(now);
        self.trim(now);
    }

    fn trim(&mut self, now: f64) {
        while self
            .times
            .front()
            .is_some_and(|t| now - t > self.window_secs)
        {
            self.times.pop_front();
        }
        // Bounded whatever a flood does: 1,000 Hz over the window at most.
        let cap = (self.window_secs * 1000.0).ceil() as usize + 1;
        while self.times.len() > cap {
            self.times.pop_front();
        }
    }

    /// The rate over the window at `now`, Hz: arrivals in the window over its length (0 before
    /// two arrivals).
    pub fn hz(&mut self, now: f64) -> f64 {
        self.trim(now);
        if self.times.len() < 2 {
            return 0.0;
        }
        self.times.len() as f64 / self.window_secs
    }
}

/// What the step clock decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tick {
    /// No step now.
    Wait,
    /// A step on a fresh ATTITUDE.
    Fresh,
    /// A step on held samples: no ATTITUDE came within a quarter period of the step's due
    /// time.
    Held,
}

/// The vehicle source's pace: a step fires on the first ATTITUDE that arrives at least half a
/// period before the step's due time or later (so a stream at the control rate fires one step
/// per message, with the least delay), or a quarter period past its due time without one (on
/// held samples, so that the steps stay on the control grid when ATTITUDE is slower). An
/// ATTITUDE that arrives earlier than that just after a held step moves the grid onto the
/// stream (the next step is due a period after it), so that a stream at the control rate
/// whose phase falls in the quarter period before a held step cannot stay locked out of it.
#[derive(Debug, Clone)]
pub struct StepClock {
    dt_secs: f64,
    next_due: Option<f64>,
    /// The last step was held (no ATTITUDE since).
    last_held: bool,
}

impl StepClock {
    /// A clock of period `dt_secs`.
    pub fn new(dt_secs: f64) -> Self {
        Self {
            dt_secs,
            next_due: None,
            last_held: false,
        }
    }

    /// An ATTITUDE arrived at `now`.
    pub fn on_attitude(&mut self, now: f64) -> Tick {
        match self.next_due {
            Some(due) if now < due - 0.5 * self.dt_secs => {
                if self.last_held {
                    // Early after a held step: follow the stream from here.
                    self.last_held = false;
                    self.next_due = Some(now + self.dt_secs);
                }
                Tick::Wait
            }
            _ => {
                self.last_held = false;
                self.next_due = Some(now + self.dt_secs);
                Tick::Fresh
            }
        }
    }

    /// When a step fires without an ATTITUDE (none before the first one).
    pub fn deadline(&self) -> Option<f64> {
        self.next_due.map(|d| d + 0.25 * self.dt_secs)
    }

    /// The deadline passed at `now`: a held step, on the grid.
    pub fn on_deadline(&mut self, now: f64) -> Tick {
        match self.deadline() {
            Some(d) if now >= d => {
                let due = self.next_due.unwrap_or(now);
                // Back on the grid, however late the call is.
                let behind = ((now - due) / self.dt_secs).floor().max(0.0);
                self.next_due = Some(due + (behind + 1.0) * self.dt_secs);
                self.last_held = true;
                Tick::Held
            }
            _ => Tick::Wait,
        }
    }
}

/// The newest ATTITUDE: Euler angles (rad) and body rates p, q, r (rad/s), and when it was
/// measured on the local clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    /// Roll, pitch, yaw, rad.
    pub rpy_rad: [f64; 3],
    /// Body rates p, q, r, rad/s.
    pub pqr_rad_s: [f64; 3],
    /// When it was measured (the autopilot's clock mapped to ours), s.
    pub at_secs: f64,
}

/// The newest LOCAL_POSITION_NED: position and velocity in the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// x, y, z (north, east, down), m.
    pub ned_m: [f64; 3],
    /// vx, vy, vz in NED, m/s.
    pub v_ned_m_s: [f64; 3],
    /// When it was measured, s.
    pub at_secs: f64,
}

/// How old a sample may be before a step is not published: ATTITUDE 3 periods, the position 1 s
/// (ArduSub streams it at 3 Hz until asked for more).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Staleness {
    /// The oldest ATTITUDE a step is published on, s.
    pub attitude_secs: f64,
    /// The oldest LOCAL_POSITION_NED a step is published on, s.
    pub position_secs: f64,
}

impl Staleness {
    /// The rule at a control period of `dt_secs`.
    pub fn for_period(dt_secs: f64) -> Self {
        Self {
            attitude_secs: 3.0 * dt_secs,
            position_secs: 1.0_f64.max(3.0 * dt_secs),
        }
    }
}

/// The newest attitude and position: the vehicle's measured pose and body velocity.
#[derive(Debug, Clone, Default)]
pub struct Fix {
    /// The newest ATTITUDE.
    pub attitude: Option<Attitude>,
    /// The newest LOCAL_POSITION_NED.
    pub position: Option<Position>,
}

/// Why a step is not published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoFix {
    /// No ATTITUDE or no LOCAL_POSITION_NED yet.
    Missing,
    /// The newest is older than the staleness rule allows.
    Stale,
}

impl Fix {
    /// The pose `[x y z roll pitch yaw]` in NED (the project's {I}: x forward/north, z down,
    /// ZYX Euler angles) and the body velocity `[u v w p q r]` (the NED velocity rotated into
    /// the body frame) at `now`, if both samples are fresh enough.
    pub fn at(&self, now: f64, rule: Staleness) -> Result<([f64; 6], [f64; 6]), NoFix> {
        let (Some(a), Some(p)) = (self.attitude, self.position) else {
            return Err(NoFix::Missing);
        };
        if now - a.at_secs > rule.attitude_secs || now - p.at_secs > rule.position_secs {
            return Err(NoFix::Stale);
        }
        let [roll, pitch, yaw] = a.rpy_rad;
        let eta = [p.ned_m[0], p.ned_m[1], p.ned_m[2], roll, pitch, yaw];
        let r_ib = kinematics::transform_from_eta(&Vector6::from(eta)).rotation;
        let uvw = r_ib.transpose() * Vector3::from(p.v_ned_m_s);
        let nu = Vector6::new(
            uvw.x,
            uvw.y,
            uvw.z,
            a.pqr_rad_s[0],
            a.pqr_rad_s[1],
            a.pqr_rad_s[2],
        );
        Ok((eta, nu.into()))
    }
}

#[cfg(test)]
mod tests;
