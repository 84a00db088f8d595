//! The run's figures: the end-effector error metrics the paper's Table 2 reports, the limit
//! check every command is held to, the k-1 rule of the disturbance samples, and the small
//! statistics behind them. The in-process loop, the simulator process and `report` all use
//! these, so that their figures agree bit for bit.

use kinematics::{angle_error_rad, Transform, JOINTS};

/// Mean and population standard deviation; `(NaN, NaN)` for an empty slice.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The `pct`-th percentile by nearest rank (sorts `v` in place); NaN for an empty slice.
pub fn percentile(v: &mut [f64], pct: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((pct / 100.0) * v.len() as f64).ceil().max(1.0) as usize;
    v[rank.min(v.len()) - 1]
}

/// The first step the metrics count: the first with t >= `metrics_from_secs`.
pub fn first_metrics_step(metrics_from_secs: f64, dt_secs: f64) -> usize {
    (metrics_from_secs / dt_secs - 1e-9).ceil().max(0.0) as usize
}

/// The disturbance sample known at step `k` (REFERENCE_SCENARIO.md: the body velocity of step
/// k-1, observed after the fact; none at k = 0): `(its step, its time in s)`.
pub fn sample_known_at(k: u64, dt_secs: f64) -> Option<(u64, f64)> {
    k.checked_sub(1).map(|s| (s, s as f64 * dt_secs))
}

/// The accuracy metrics of a run: position and angle error of the true end-effector pose
/// against the target at every step with t >= `metrics_from_secs`.
#[derive(Debug, Clone)]
pub struct ErrorMetrics {
    first_step: usize,
    pos_mm: Vec<f64>,
    ang_deg: Vec<f64>,
}

/// What [`ErrorMetrics::finish`] gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorSummary {
    /// Mean position error, mm.
    pub pos_mean_mm: f64,
    /// Population standard deviation of the position error, mm.
    pub pos_std_mm: f64,
    /// Mean angle error, deg.
    pub ang_mean_deg: f64,
    /// Population standard deviation of the angle error, deg.
    pub ang_std_deg: f64,
    /// Steps counted.
    pub steps: usize,
}

impl ErrorMetrics {
    /// Metrics for a run of `steps` steps of `dt_secs`, counted from `metrics_from_secs`.
    pub fn new(metrics_from_secs: f64, dt_secs: f64, steps: usize) -> Self {
        let first_step = first_metrics_step(metrics_from_secs, dt_secs);
        let counted = steps.saturating_sub(first_step);
        Self {
            first_step,
            pos_mm: Vec::with_capacity(counted),
            ang_deg: Vec::with_capacity(counted),
        }
    }

    /// The errors of `ee` against `target` at step `k`: `(position mm, angle deg)`, recorded
    /// when `k` is inside the metrics window.
    pub fn record(&mut self, k: usize, ee: &Transform, target: &Transform) -> (f64, f64) {
        let pos = (ee.translation - target.translation).norm() * 1000.0;
        let ang = angle_error_rad(&ee.rotation, &target.rotation).to_degrees();
        if k >= self.first_step {
            self.pos_mm.push(pos);
            self.ang_deg.push(ang);
        }
        (pos, ang)
    }

    /// The summary so far.
    pub fn finish(&self) -> ErrorSummary {
        let (pos_mean_mm, pos_std_mm) = mean_std(&self.pos_mm);
        let (ang_mean_deg, ang_std_deg) = mean_std(&self.ang_deg);
        ErrorSummary {
            pos_mean_mm,
            pos_std_mm,
            ang_mean_deg,
            ang_std_deg,
            steps: self.pos_mm.len(),
        }
    }
}

/// The speed and joint limits a command is held to over one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Period, s.
    pub dt_secs: f64,
    /// Joint speed limits, rad/s.
    pub qdot_max_rad_s: [f64; JOINTS],
    /// Lower joint limits, rad.
    pub q_min_rad: [f64; JOINTS],
    /// Upper joint limits, rad.
    pub q_max_rad: [f64; JOINTS],
}

impl JointLimits {
    /// The tolerance of [`Self::violated_by`], rad/s and rad.
    pub const TOLERANCE: f64 = 1e-9;

    /// Whether `qdot` from `q_rad` leaves a speed or joint limit by more than
    /// [`Self::TOLERANCE`] (or is not finite).
    pub fn violated_by(&self, q_rad: &[f64; JOINTS], qdot: &[f64; JOINTS]) -> bool {
        let tol = Self::TOLERANCE;
        (0..JOINTS).any(|i| {
            let q_next = q_rad[i] + self.dt_secs * qdot[i];
            qdot[i].abs() > self.qdot_max_rad_s[i] + tol
                || q_next < self.q_min_rad[i] - tol
                || q_next > self.q_max_rad[i] + tol
                || !qdot[i].is_finite()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_and_percentiles() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, 2.5);
        assert!((s - 1.118033988749895).abs() < 1e-15);
        let mut v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&mut v, 50.0), 50.0);
        assert_eq!(percentile(&mut v, 99.0), 99.0);
        assert_eq!(percentile(&mut v, 100.0), 100.0);
        assert!(percentile(&mut [], 50.0).is_nan());
    }

    #[test]
    fn the_sample_of_step_k_is_that_of_k_minus_1() {
        assert_eq!(sample_known_at(0, 0.05), None);
        assert_eq!(sample_known_at(1, 0.05), Some((0, 0.0)));
        assert_eq!(sample_known_at(21, 0.05), Some((20, 20.0 * 0.05)));
        assert_eq!(first_metrics_step(1.0, 0.05), 20);
        assert_eq!(first_metrics_step(0.0, 0.05), 0);
    }

    #[test]
    fn limits_catch_speed_position_and_non_finite() {
        let l = JointLimits {
            dt_secs: 0.1,
            qdot_max_rad_s: [1.0; JOINTS],
            q_min_rad: [-1.0; JOINTS],
            q_max_rad: [1.0; JOINTS],
        };
        let q = [0.0; JOINTS];
        assert!(!l.violated_by(&q, &[1.0; JOINTS]));
        assert!(l.violated_by(&q, &[1.0 + 1e-6, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert!(l.violated_by(
            &[0.95, 0.0, 0.0, 0.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        ));
        assert!(l.violated_by(&q, &[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }
}
