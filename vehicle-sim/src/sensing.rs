//! What a vehicle measures of its own body velocity: per group of axes (linear `u v w`,
//! angular `p q r`) a sample rate below the control rate, a latency, white noise and a bias
//! random walk. The predictors and the planner see these samples; the metrics stay on the
//! truth.
//!
//! The causal rule that puts the samples on the control grid:
//! - a group measures at `t_m = m / rate_hz` (m = 0, 1, ...), reading the true velocity in
//!   force then, the one of step `j = floor(t_m / dt)`, plus its bias and noise;
//! - the measurement is available at `t_m + latency_secs`, and never before the step it reads
//!   has ended (the exact rule of the reference scenario: the velocity of step k-1 is known at
//!   step k);
//! - the sample published at step k (labelled as the sample of step k-1, as without sensing)
//!   holds the newest measurement available by `k dt` (zero-order hold).
//!
//! With a rate of 0 (the control rate), no latency, no noise and no bias, the sample of step
//! k-1 is the true velocity of step k-1, bit for bit.
//!
//! Deterministic: the noise comes from a seeded ChaCha8 stream, drawn per measurement, axis by
//! axis, linear group first.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// One group of axes (three of the six), in the group's units (m/s linear, rad/s angular).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorGroup {
    /// White noise, standard deviation per axis.
    pub noise_std: [f64; 3],
    /// Bias random walk: the bias's standard deviation grows by this per square root of a
    /// second, per axis.
    pub bias_walk_per_sqrt_s: [f64; 3],
    /// Samples per second; 0 for one per control step.
    pub rate_hz: f64,
    /// From measurement to availability, s.
    pub latency_secs: f64,
}

impl SensorGroup {
    /// Exact samples at the control rate.
    pub const EXACT: SensorGroup = SensorGroup {
        noise_std: [0.0; 3],
        bias_walk_per_sqrt_s: [0.0; 3],
        rate_hz: 0.0,
        latency_secs: 0.0,
    };

    fn is_exact(&self) -> bool {
        *self == Self::EXACT
    }
}

/// The sensing of both groups and the noise's seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensingModel {
    /// `u v w`.
    pub linear: SensorGroup,
    /// `p q r`.
    pub angular: SensorGroup,
    /// Seed of the noise and the bias walks.
    pub seed: u64,
}

impl SensingModel {
    /// Exact samples at the control rate (what every run had before sensing existed).
    pub const EXACT: SensingModel = SensingModel {
        linear: SensorGroup::EXACT,
        angular: SensorGroup::EXACT,
        seed: 0,
    };

    /// Whether it changes nothing.
    pub fn is_exact(&self) -> bool {
        self.linear.is_exact() && self.angular.is_exact()
    }
}

/// Why a sensing model cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensingError {
    /// A negative or non-finite value.
    #[error("{group}.{field} = {value} (give a finite value >= 0)")]
    Negative {
        /// Which group.
        group: &'static str,
        /// Which field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A rate above the control rate.
    #[error("{group}.rate_hz = {rate_hz}: above the control rate {control_hz} Hz (give at most {control_hz}, or 0 for the control rate)")]
    TooFast {
        /// Which group.
        group: &'static str,
        /// Its rate.
        rate_hz: f64,
        /// The control rate.
        control_hz: f64,
    },
}

impl SensingModel {
    /// Checks the model against a control period `dt_secs`.
    pub fn check(&self, dt_secs: f64) -> Result<(), SensingError> {
        for (group, g) in [("linear", &self.linear), ("angular", &self.angular)] {
            let values = (g.noise_std.iter().map(|v| ("noise_std", v)))
                .chain(g.bias_walk_per_sqrt_s.iter().map(|v| ("bias_walk", v)))
                .chain([("rate_hz", &g.rate_hz), ("latency_secs", &g.latency_secs)]);
            for (field, &value) in values {
                if !(value.is_finite() && value >= 0.0) {
                    return Err(SensingError::Negative {
                        group,
                        field,
                        value,
                    });
                }
            }
            let control_hz = 1.0 / dt_secs;
            if g.rate_hz > control_hz * (1.0 + 1e-9) {
                return Err(SensingError::TooFast {
                    group,
                    rate_hz: g.rate_hz,
                    control_hz,
                });
            }
        }
        Ok(())
    }
}

/// One group's measurements in flight and the newest one taken.
#[derive(Debug, Clone)]
struct Channel {
    group: SensorGroup,
    /// The next measurement's index.
    next: u64,
    bias: [f64; 3],
    /// (available at step, values), oldest first.
    in_flight: VecDeque<(u64, [f64; 3])>,
    held: Option<[f64; 3]>,
}

impl Channel {
    fn new(group: SensorGroup) -> Self {
        Self {
            group,
            next: 0,
            bias: [0.0; 3],
            in_flight: VecDeque::new(),
            held: None,
        }
    }

    /// Seconds between measurements.
    fn period(&self, dt: f64) -> f64 {
        if self.group.rate_hz > 0.0 {
            1.0 / self.group.rate_hz
        } else {
            dt
        }
    }

    /// Takes every measurement that reads step `j` (whose true velocity is `truth`), then
    /// makes available what is due at step `j + 1`.
    fn step(&mut self, j: u64, truth: [f64; 3], dt: f64, rng: &mut ChaCha8Rng) -> Option<[f64; 3]> {
        let period = self.period(dt);
        loop {
            let t_m = self.next as f64 * period;
            // The step the measurement reads (1e-9 absorbs the rounding of m / rate / dt).
            let reads = (t_m / dt + 1e-9).floor() as u64;
            if reads > j {
                break;
            }
            self.next += 1;
            let mut v = truth;
            let g = self.group;
            for (i, x) in v.iter_mut().enumerate() {
                if g.noise_std[i] > 0.0 {
                    let w: f64 = StandardNormal.sample(rng);
                    *x += g.noise_std[i] * w;
                }
                if self.bias[i] != 0.0 {
                    *x += self.bias[i];
                }
                // The bias at the next measurement: zero at t = 0, variance s^2 t_m at t_m.
                if g.bias_walk_per_sqrt_s[i] > 0.0 {
                    let w: f64 = StandardNormal.sample(rng);
                    self.bias[i] += g.bias_walk_per_sqrt_s[i] * period.sqrt() * w;
                }
            }
            let due = ((t_m + g.latency_secs) / dt - 1e-9).ceil().max(0.0) as u64;
            self.in_flight.push_back((due.max(reads + 1), v));
        }
        while let Some(&(due, v)) = self.in_flight.front() {
            if due > j + 1 {
                break;
            }
            self.held = Some(v);
            self.in_flight.pop_front();
        }
        self.held
    }
}

/// A vehicle's sensors over a run: fed the true body velocity step after step, it gives the
/// sample each step publishes.
#[derive(Debug, Clone)]
pub struct Sensor {
    exact: bool,
    dt: f64,
    rng: ChaCha8Rng,
    linear: Channel,
    angular: Channel,
    /// The step the next true velocity is of.
    next_step: u64,
}

impl Sensor {
    /// Whether its samples are the truth (exact sensing).
    pub fn is_exact(&self) -> bool {
        self.exact
    }

    /// A run's sensors at a control period of `dt_secs` (checked by [`SensingModel::check`]).
    pub fn new(model: &SensingModel, dt_secs: f64) -> Self {
        Self {
            exact: model.is_exact(),
            dt: dt_secs,
            rng: ChaCha8Rng::seed_from_u64(model.seed),
            linear: Channel::new(model.linear),
            angular: Channel::new(model.angular),
            next_step: 0,
        }
    }

    /// The sample of step `j` (published at step `j + 1`), given the true body velocity of
    /// step `j`; `None` while a group has no measurement available yet (its first one is
    /// still in flight). Steps come in order, each once.
    pub fn sample(&mut self, j: u64, truth: &[f64; 6]) -> Option<[f64; 6]> {
        debug_assert_eq!(j, self.next_step, "steps in order, each once");
        self.next_step = j + 1;
        if self.exact {
            return Some(*truth);
        }
        let l = self
            .linear
            .step(j, [truth[0], truth[1], truth[2]], self.dt, &mut self.rng);
        let a = self
            .angular
            .step(j, [truth[3], truth[4], truth[5]], self.dt, &mut self.rng);
        let (l, a) = (l?, a?);
        Some([l[0], l[1], l[2], a[0], a[1], a[2]])
    }
}

#[cfg(test)]
mod tests;
