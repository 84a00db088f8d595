//! A forecast guard: a sanity bound on a forecast from the samples just seen, so that a fit gone
//! bad (an unstable recursion growing geometrically over the horizon, a NaN) reaches the planner
//! as the last value rather than as a wild disturbance.
//!
//! The bound, per channel `c`: every forecast value must be finite and satisfy
//! `|f| <= gain * peak_c + floor`, where `peak_c = max |x_c|` over the newest `window_samples`
//! samples the guard observed. Waves are bounded: a forecast several times larger than anything in
//! the last few wave periods is not a forecast. The absolute `floor` (in the samples' units) keeps
//! a calm channel, whose peak is near zero, from tripping on noise-level forecasts. On a
//! violation the whole forecast is replaced by the newest sample held (zero before any sample,
//! as the `last` predictor) and the trip is reported and counted.

use crate::{check_buffer, check_sample, PredictorError};

/// The guard's bound: `|f| <= gain * peak + floor` per channel, the peak over the newest
/// `window_samples` samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardParams {
    /// Samples over which the peak `max |x|` is taken (at 20 Hz, 200 samples are 10 s, a few
    /// wave periods).
    pub window_samples: usize,
    /// Multiple of the peak a forecast may reach.
    pub gain: f64,
    /// Absolute allowance added to the bound, in the samples' units (m/s, rad/s for a body
    /// velocity).
    pub floor: f64,
}

impl Default for GuardParams {
    fn default() -> Self {
        Self {
            window_samples: 200,
            gain: 3.0,
            floor: 1e-3,
        }
    }
}

/// Where a forecast first broke the bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardTrip {
    /// Forecast step, 0-based (`out[step * channels + channel]`).
    pub step: usize,
    /// Channel.
    pub channel: usize,
    /// The offending value (possibly NaN or infinite).
    pub value: f64,
    /// The channel's bound, `gain * peak + floor`.
    pub bound: f64,
}

/// Checks forecasts against a bound from the recent samples (see the module docs). Keeps its own
/// ring of the newest samples; allocates only at construction.
#[derive(Debug, Clone)]
pub struct ForecastGuard {
    channels: usize,
    params: GuardParams,
    /// Ring of the newest `window_samples` samples, `window_samples x channels`.
    ring: Vec<f64>,
    /// Index in `ring` (in samples) where the next sample goes.
    head: usize,
    /// Samples in `ring`, saturating at `window_samples`.
    count: usize,
    last_t: Option<f64>,
    /// Per channel, `max |x|` over the samples in `ring`, kept up to date by `observe` (a channel
    /// is rescanned only when its peak leaves the window).
    peak: Vec<f64>,
    /// Scratch: the bound per channel.
    bound: Vec<f64>,
    trips: u64,
}

impl ForecastGuard {
    /// A guard for `channels` channels; `params` must have `window_samples >= 1`, a finite
    /// `gain >= 1` and a finite `floor >= 0`.
    pub fn new(channels: usize, params: GuardParams) -> Result<Self, PredictorError> {
        if params.window_samples == 0 {
            return Err(PredictorError::GuardParams("window_samples must be >= 1"));
        }
        if !(params.gain.is_finite() && params.gain >= 1.0) {
            return Err(PredictorError::GuardParams("gain must be finite and >= 1"));
        }
        if !(params.floor.is_finite() && params.floor >= 0.0) {
            return Err(PredictorError::GuardParams("floor must be finite and >= 0"));
        }
        Ok(Self {
            channels,
            params,
            ring: vec![0.0; params.window_samples * channels],
            head: 0,
            count: 0,
            last_t: None,
            peak: vec![0.0; channels],
            bound: vec![0.0; channels],
            trips: 0,
        })
    }

    /// The guard's parameters.
    pub fn params(&self) -> GuardParams {
        self.params
    }

    /// Takes one sample observed at `t_secs`, with the predictors' validation (a rejected
    /// sample leaves the guard unchanged).
    pub fn observe(&mut self, t_secs: f64, sample: &[f64]) -> Result<(), PredictorError> {
        check_sample(self.channels, self.last_t, t_secs, sample)?;
        let (ch, w) = (self.channels, self.params.window_samples);
        let full = self.count == w;
        let base = self.head * ch;
        for c in 0..ch {
            let (old, new) = (self.ring[base + c].abs(), sample[c].abs());
            self.ring[base + c] = sample[c];
            if new >= self.peak[c] {
                self.peak[c] = new;
            } else if full && old >= self.peak[c] {
                // The peak leaves the window: rescan this channel (the new sample is in).
                self.peak[c] = self
                    .ring
                    .iter()
                    .skip(c)
                    .step_by(ch)
                    .fold(0.0, |m: f64, v| m.max(v.abs()));
            }
        }
        self.head = (self.head + 1) % w;
        self.count = (self.count + 1).min(w);
        self.last_t = Some(t_secs);
        Ok(())
    }

    /// Channel `c`'s bound now, `gain * peak + floor` (`floor` before any sample).
    pub fn bound(&self, c: usize) -> f64 {
        self.params.gain * self.peak.get(c).copied().unwrap_or(0.0) + self.params.floor
    }

    /// Checks the forecast `out` (`steps` rows of `channels`, as [`Predictor::forecast`] writes
    /// it). If any value is non-finite or above its channel's bound, replaces the whole forecast
    /// by the newest sample (zeros before any), counts the trip and returns where it first broke
    /// the bound; otherwise leaves `out` unchanged and returns `None`.
    ///
    /// [`Predictor::forecast`]: crate::Predictor::forecast
    pub fn check(
        &mut self,
        steps: usize,
        out: &mut [f64],
    ) -> Result<Option<GuardTrip>, PredictorError> {
        let ch = self.channels;
        check_buffer(ch, steps, out)?;
        for (b, peak) in self.bound.iter_mut().zip(&self.peak) {
            *b = self.params.gain * peak + self.params.floor;
        }
        let trip = out.iter().enumerate().find_map(|(k, v)| {
            let bound = self.bound[k % ch];
            let within = v.is_finite() && v.abs() <= bound;
            (!within).then_some(GuardTrip {
                step: k / ch,
                channel: k % ch,
                value: *v,
                bound,
            })
        });
        if trip.is_some() {
            self.trips += 1;
            if self.count == 0 {
                out.fill(0.0);
            } else {
                let w = self.params.window_samples;
                let newest = (self.head + w - 1) % w;
                for row in out.chunks_exact_mut(ch) {
                    row.copy_from_slice(&self.ring[newest * ch..(newest + 1) * ch]);
                }
            }
        }
        Ok(trip)
    }

    /// Trips counted since construction or the last [`reset`](Self::reset).
    pub fn trips(&self) -> u64 {
        self.trips
    }

    /// Forgets every sample and the trip count.
    pub fn reset(&mut self) {
        self.ring.fill(0.0);
        self.head = 0;
        self.count = 0;
        self.last_t = None;
        self.peak.fill(0.0);
        self.trips = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{forecast_from_model, ArPredictor, LinearModel, Predictor};

    fn sine_guard(n: usize) -> (ForecastGuard, ArPredictor) {
        let mut g = ForecastGuard::new(1, GuardParams::default()).expect("valid");
        let mut ar = ArPredictor::new(2, 12, 1).expect("valid");
        for k in 0..n {
            let t = k as f64 * 0.05;
            let y = 0.3 * (2.0 * std::f64::consts::PI * t / 2.5).sin();
            g.observe(t, &[y]).expect("valid");
            ar.observe(t, &[y]).expect("valid");
        }
        (g, ar)
    }

    #[test]
    fn an_unstable_recursion_trips_and_is_replaced_by_the_last_value() {
        let (mut g, _) = sine_guard(300);
        let newest = 0.3 * (2.0 * std::f64::consts::PI * 299.0 * 0.05 / 2.5).sin();
        // AR(1) with a = 1.5: the forecast grows geometrically, 1.5^s.
        let model = LinearModel {
            order: 1,
            coefficients: vec![1.5],
            periods_steps: Vec::new(),
        };
        let mut out = [0.0; 20];
        forecast_from_model(&model, &[0.25], 20, &mut out).expect("valid");
        let trip = g.check(20, &mut out).expect("sized").expect("tripped");
        assert_eq!(trip.channel, 0);
        assert!(trip.value.abs() > trip.bound);
        assert!((trip.bound - (3.0 * 0.3 + 1e-3)).abs() < 5e-3, "{trip:?}");
        assert!(out.iter().all(|v| *v == newest), "{out:?}");
        assert_eq!(g.trips(), 1);
    }

    #[test]
    fn a_normal_ar_forecast_on_a_sine_passes() {
        let (mut g, mut ar) = sine_guard(300);
        let mut out = [0.0; 20];
        ar.forecast(20, &mut out).expect("sized");
        let before = out;
        assert_eq!(g.check(20, &mut out).expect("sized"), None);
        assert_eq!(out, before);
        assert_eq!(g.trips(), 0);
    }

    #[test]
    fn nan_and_infinity_trip() {
        let mut g = ForecastGuard::new(2, GuardParams::default()).expect("valid");
        g.observe(0.0, &[0.1, -0.2]).expect("valid");
        let mut out = [0.1, 0.1, 0.1, f64::NAN];
        let trip = g.check(2, &mut out).expect("sized").expect("tripped");
        assert_eq!((trip.step, trip.channel), (1, 1));
        assert_eq!(out, [0.1, -0.2, 0.1, -0.2]);
        let mut out = [f64::INFINITY, 0.0];
        assert!(g.check(1, &mut out).expect("sized").is_some());
        assert_eq!(g.trips(), 2);
    }

    #[test]
    fn a_calm_channel_does_not_trip_on_noise() {
        let mut g = ForecastGuard::new(1, GuardParams::default()).expect("valid");
        for k in 0..50 {
            g.observe(k as f64, &[if k % 2 == 0 { 1e-6 } else { -1e-6 }])
                .expect("valid");
        }
        let mut out = [5e-4, -5e-4];
        assert_eq!(g.check(2, &mut out).expect("sized"), None);
    }

    #[test]
    fn the_peak_is_over_the_newest_window_only() {
        let params = GuardParams {
            window_samples: 3,
            gain: 1.0,
            floor: 0.0,
        };
        let mut g = ForecastGuard::new(1, params).expect("valid");
        for (k, y) in [5.0, 1.0, -2.0, 1.0].iter().enumerate() {
            g.observe(k as f64, &[*y]).expect("valid");
        }
        assert_eq!(g.bound(0), 2.0);
        let mut out = [3.0];
        assert!(g.check(1, &mut out).expect("sized").is_some());
        assert_eq!(out, [1.0]);
    }

    #[test]
    fn the_running_peak_equals_a_scan_of_the_window() {
        let params = GuardParams {
            window_samples: 7,
            gain: 1.0,
            floor: 0.0,
        };
        let mut g = ForecastGuard::new(2, params).expect("valid");
        let mut seen = Vec::new();
        let mut x: u64 = 12345;
        for k in 0..300 {
            // A small deterministic generator with repeated values and runs, so that peaks tie
            // and leave the window in every way.
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let a = ((x >> 33) % 9) as f64 - 4.0;
            let b = if k % 11 < 5 {
                2.0
            } else {
                -(((x >> 40) % 5) as f64)
            };
            g.observe(k as f64, &[a, b]).expect("valid");
            seen.push([a, b]);
            let from = seen.len().saturating_sub(7);
            for c in 0..2 {
                let want = seen[from..].iter().map(|s| s[c].abs()).fold(0.0, f64::max);
                assert_eq!(g.bound(c), want, "k {k} channel {c}");
            }
        }
    }

    #[test]
    fn bad_params_and_samples_are_refused() {
        for p in [
            GuardParams {
                window_samples: 0,
                ..GuardParams::default()
            },
            GuardParams {
                gain: 0.5,
                ..GuardParams::default()
            },
            GuardParams {
                floor: f64::NAN,
                ..GuardParams::default()
            },
        ] {
            assert!(ForecastGuard::new(1, p).is_err(), "{p:?}");
        }
        let mut g = ForecastGuard::new(1, GuardParams::default()).expect("valid");
        g.observe(1.0, &[0.0]).expect("valid");
        assert!(g.observe(1.0, &[0.0]).is_err());
        assert!(g.observe(2.0, &[f64::NAN]).is_err());
        let mut out = [0.0; 3];
        assert!(g.check(2, &mut out).is_err());
        // Before any sample the replacement is zero.
        g.reset();
        let mut out = [1.0];
        assert!(g.check(1, &mut out).expect("sized").is_some());
        assert_eq!(out, [0.0]);
    }
}
