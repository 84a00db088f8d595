//! Recovery from anywhere: when the end effector is far beyond anything the MPC's linear
//! model can bring back (a configuration at the joint limits, near a singularity, or an
//! attitude error where the linearisation means nothing), the arm is returned in joint space
//! to its nominal configuration, then the MPC takes over again.
//!
//! The decision, step by step, on the measured error:
//!
//! - **Engage** when the MPC has had its trial ([`STALL_WINDOW_SECS`] since the last hand-back;
//!   none at the start of a run) and either the error is far ([`FAR_POSITION_MM`],
//!   [`FAR_ATTITUDE_DEG`]) or it is beyond the engage threshold ([`ENGAGE_POSITION_MM`],
//!   [`ENGAGE_ATTITUDE_DEG`]) and has not fallen by [`MIN_PROGRESS_FRACTION`] over the last
//!   [`STALL_WINDOW_SECS`] (the MPC is not making progress).
//! - **Return**: a straight line in joint space towards the nominal configuration (kept
//!   [`LIMIT_MARGIN_RAD`] inside the joint limits), every joint at the same fraction of the
//!   way, at most [`RETURN_SPEED_FRACTION`] of its speed limit, slowing at
//!   [`RETURN_GAIN_PER_S`] near the end. Each joint moves monotonically towards a point inside
//!   its limits, so the command never leaves them, and joint space has no singularity.
//! - **Hand back** to the MPC once every joint is within [`RETURN_DONE_RAD`] of the nominal
//!   configuration, whatever the error (with the vehicle displaced the nominal configuration
//!   does not reach the target exactly: the MPC closes the rest). A new trial starts there, so
//!   the two never alternate step by step.
//!
//! A normal run never engages: its errors (a few mm on average; below 60 mm and 1.5 deg at
//! their largest over the sweep grid in a one-off measurement) are far below the engage
//! thresholds, which alone already rule out both conditions; the MPC's
//! commands are then exactly what they were without recovery.

use std::collections::VecDeque;

use crate::{MpcConfig, JOINTS};

/// Position error beyond which a step that is not making progress engages recovery, mm:
/// well beyond the largest error of a normal run (below 60 mm over the sweep grid), and
/// below the error of the nominal configuration with the vehicle displaced by 0.1 m / 5 deg
/// only when the MPC also stalls there.
pub const ENGAGE_POSITION_MM: f64 = 150.0;
/// Attitude error beyond which a step that is not making progress engages recovery, deg:
/// well beyond the largest of a normal run (below 1.5 deg over the sweep grid).
pub const ENGAGE_ATTITUDE_DEG: f64 = 10.0;
/// Position error beyond which recovery engages at once (after the MPC's trial), mm: about
/// half the arm's reach, far outside the range of the linear model.
pub const FAR_POSITION_MM: f64 = 500.0;
/// Attitude error beyond which recovery engages at once (after the MPC's trial), deg.
pub const FAR_ATTITUDE_DEG: f64 = 45.0;
/// The window over which the MPC must make progress, and its trial after a hand-back, s.
pub const STALL_WINDOW_SECS: f64 = 1.0;
/// The share of the error the MPC must remove over [`STALL_WINDOW_SECS`] while beyond the
/// engage thresholds.
pub const MIN_PROGRESS_FRACTION: f64 = 0.2;
/// The return's joint speed as a fraction of each joint's speed limit.
pub const RETURN_SPEED_FRACTION: f64 = 0.8;
/// The return's proportional gain near its end, 1/s (at most 1/dT, so it never overshoots).
pub const RETURN_GAIN_PER_S: f64 = 2.0;
/// The return is done when every joint is this close to its goal, rad.
pub const RETURN_DONE_RAD: f64 = 0.02;
/// The return's goal is kept this far inside the joint limits, rad.
pub const LIMIT_MARGIN_RAD: f64 = 0.05;

/// Whether the MPC or the return plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// The MPC plans; no engagement for `trial_left` more steps.
    Mpc { trial_left: usize },
    /// The return plans.
    Returning,
}

/// The recovery decision and its law (pure; one per controller).
#[derive(Debug, Clone)]
pub struct Recovery {
    goal_rad: [f64; JOINTS],
    qdot_max_rad_s: [f64; JOINTS],
    dt_secs: f64,
    window_steps: usize,
    mode: Mode,
    /// The newest `window_steps + 1` errors (mm, deg) since the last change of mode.
    history: VecDeque<(f64, f64)>,
}

impl Recovery {
    /// The recovery of an MPC configured by `cfg` (validated: the nominal configuration lies
    /// inside the limits).
    pub fn new(cfg: &MpcConfig) -> Self {
        let goal_rad = std::array::from_fn(|i| {
            let (lo, hi) = (cfg.q_min_rad[i], cfg.q_max_rad[i]);
            let (lo_m, hi_m) = (lo + LIMIT_MARGIN_RAD, hi - LIMIT_MARGIN_RAD);
            if lo_m <= hi_m {
                cfg.q_nominal_rad[i].clamp(lo_m, hi_m)
            } else {
                cfg.q_nominal_rad[i].clamp(lo, hi)
            }
        });
        let window_steps = ((STALL_WINDOW_SECS / cfg.dt_secs).round() as usize).max(1);
        Self {
            goal_rad,
            qdot_max_rad_s: cfg.qdot_max_rad_s,
            dt_secs: cfg.dt_secs,
            window_steps,
            mode: Mode::Mpc { trial_left: 0 },
            history: VecDeque::with_capacity(window_steps + 1),
        }
    }

    /// Whether the return is planning.
    pub fn is_recovering(&self) -> bool {
        self.mode == Mode::Returning
    }

    /// The configuration the return goes to, rad.
    pub fn goal_rad(&self) -> &[f64; JOINTS] {
        &self.goal_rad
    }

    /// Decides step k from the measured joints and the measured error: `Some(qdot)` when the
    /// return plans it (the command, rad/s), `None` when the MPC does.
    pub fn step(
        &mut self,
        q_rad: &[f64; JOINTS],
        position_error_mm: f64,
        attitude_error_deg: f64,
    ) -> Option<[f64; JOINTS]> {
        let error = (position_error_mm, attitude_error_deg);
        match self.mode {
            Mode::Returning => {
                if self.returned(q_rad) {
                    self.mode = Mode::Mpc {
                        trial_left: self.window_steps,
                    };
                    self.history.clear();
                    self.history.push_back(error);
                    None
                } else {
                    Some(self.command(q_rad))
                }
            }
            Mode::Mpc { trial_left } => {
                if self.history.len() > self.window_steps {
                    self.history.pop_front();
                }
                self.history.push_back(error);
                if trial_left > 0 {
                    self.mode = Mode::Mpc {
                        trial_left: trial_left - 1,
                    };
                    return None;
                }
                let far = !(position_error_mm <= FAR_POSITION_MM
                    && attitude_error_deg <= FAR_ATTITUDE_DEG);
                if (far || self.stalled()) && !self.returned(q_rad) {
                    self.mode = Mode::Returning;
                    self.history.clear();
                    Some(self.command(q_rad))
                } else {
                    None
                }
            }
        }
    }

    /// Beyond an engage threshold without having removed [`MIN_PROGRESS_FRACTION`] of it over
    /// the window.
    fn stalled(&self) -> bool {
        let (Some(&(p0, a0)), Some(&(p, a))) = (self.history.front(), self.history.back()) else {
            return false;
        };
        if self.history.len() <= self.window_steps {
            return false;
        }
        let keep = 1.0 - MIN_PROGRESS_FRACTION;
        (p > ENGAGE_POSITION_MM && p > keep * p0) || (a > ENGAGE_ATTITUDE_DEG && a > keep * a0)
    }

    /// Every joint that can move is within [`RETURN_DONE_RAD`] of its goal.
    fn returned(&self, q_rad: &[f64; JOINTS]) -> bool {
        (0..JOINTS).all(|i| {
            self.qdot_max_rad_s[i] <= 0.0 || (self.goal_rad[i] - q_rad[i]).abs() <= RETURN_DONE_RAD
        })
    }

    /// The return's command at `q_rad`: along the straight line to the goal, every joint at
    /// the same fraction of its way.
    fn command(&self, q_rad: &[f64; JOINTS]) -> [f64; JOINTS] {
        let mut rate_per_s = RETURN_GAIN_PER_S.min(1.0 / self.dt_secs);
        for i in 0..JOINTS {
            let d = (self.goal_rad[i] - q_rad[i]).abs();
            if self.qdot_max_rad_s[i] > 0.0 && d > 0.0 {
                rate_per_s = rate_per_s.min(RETURN_SPEED_FRACTION * self.qdot_max_rad_s[i] / d);
            }
        }
        std::array::from_fn(|i| match self.qdot_max_rad_s[i] > 0.0 {
            true => rate_per_s * (self.goal_rad[i] - q_rad[i]),
            false => 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    fn cfg() -> MpcConfig {
        crate::fixtures::small_mpc()
    }

    #[test]
    fn errors_of_a_normal_run_never_engage() {
        // Anything below the engage thresholds, growing or not, leaves the MPC alone.
        let mut r = Recovery::new(&cfg());
        let q = [3.0; JOINTS];
        for k in 0..2000 {
            let e = (k % 300) as f64 * 0.49;
            assert_eq!(r.step(&q, e, e / 20.0), None, "step {k}");
        }
    }

    #[test]
    fn a_far_error_engages_at_once_and_returns_within_the_limits() {
        let c = cfg();
        let mut r = Recovery::new(&c);
        let mut q = [std::f64::consts::PI; JOINTS];
        q[2] = -std::f64::consts::PI;
        let mut steps = 0;
        while let Some(qdot) = r.step(&q, 600.0, 20.0) {
            assert!(r.is_recovering());
            for i in 0..JOINTS {
                assert!(qdot[i].abs() <= RETURN_SPEED_FRACTION * c.qdot_max_rad_s[i] + 1e-12);
                q[i] += c.dt_secs * qdot[i];
                assert!(c.q_min_rad[i] <= q[i] && q[i] <= c.q_max_rad[i]);
            }
            steps += 1;
            assert!(steps < 400, "the return ends");
        }
        assert!(!r.is_recovering());
        for i in 0..JOINTS {
            assert!((q[i] - c.q_nominal_rad[i]).abs() <= RETURN_DONE_RAD);
        }
        // The hand-back starts a trial: the MPC plans the next window whatever the error.
        for _ in 0..r.window_steps {
            assert_eq!(r.step(&q, 600.0, 20.0), None);
        }
    }

    #[test]
    fn a_stalled_error_engages_and_one_making_progress_does_not() {
        let q = [0.5; JOINTS];
        let mut progressing = Recovery::new(&cfg());
        let mut e = 400.0;
        for _ in 0..100 {
            assert_eq!(progressing.step(&q, e, 0.0), None);
            e *= 0.98; // 33 % less per second
        }
        let mut stalled = Recovery::new(&cfg());
        let engaged = (0..100).position(|_| stalled.step(&q, 300.0, 0.0).is_some());
        assert_eq!(engaged, Some(20), "after one window of no progress");
        let mut turning = Recovery::new(&cfg());
        let engaged =
            (0..100).position(|k| turning.step(&q, 10.0, 12.0 + 0.01 * k as f64).is_some());
        assert_eq!(engaged, Some(20), "an attitude error that does not fall");
    }
}
