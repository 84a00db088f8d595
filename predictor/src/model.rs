//! The linear model a fitted AR or RLS predictor forecasts with, and the one recursion both the
//! predictors and [`forecast_from_model`] run, so that a model sent elsewhere (over the tether)
//! forecasts exactly as the predictor that fitted it.

use crate::multirate::{forecast_channel, node_scratch_len, ESTIMATORS, MAX_NODE};
use crate::{check_buffer, PredictorError};

/// A per-channel AR model without intercept: channel `c` predicts
/// `y_k = sum_i coefficients[c * order + i] * y_{k-1-i}`, for `i` in `0..order`.
///
/// With `periods_steps` (one per channel), the model of `mrP` instead: channel `c` has the
/// four estimators `coefficients[c * 4 * order..(c + 1) * 4 * order]` over its newest `order`
/// fresh measurements, which [`forecast_from_model`] finds in the raw samples (see
/// [`crate::MultiRatePredictor`]).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct LinearModel {
    /// Model order `p`: samples back each prediction reads.
    pub order: usize,
    /// `channels * order` coefficients, channel-major: `coefficients[c * order + i]` multiplies
    /// channel `c`'s sample `i + 1` steps back.
    pub coefficients: Vec<f64>,
    /// Empty for an AR model; for `mrP`'s, each channel's control steps per measurement.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub periods_steps: Vec<f64>,
}

impl LinearModel {
    /// Whether it is `mrP`'s multi-rate model.
    pub fn is_multi_rate(&self) -> bool {
        !self.periods_steps.is_empty()
    }

    /// Coefficients per channel: `order`, or `4 * order` for a multi-rate model.
    fn per_channel(&self) -> usize {
        if self.is_multi_rate() {
            ESTIMATORS.saturating_mul(self.order)
        } else {
            self.order
        }
    }

    /// Number of channels (`coefficients.len() / order`; 0 for an empty or order-0 model).
    pub fn channels(&self) -> usize {
        self.coefficients
            .len()
            .checked_div(self.per_channel())
            .unwrap_or(0)
    }

    /// The coefficients of channel `c`: `[a_1, ..., a_p]`, or a multi-rate model's four
    /// estimators.
    pub fn channel(&self, c: usize) -> Option<&[f64]> {
        let n = self.per_channel();
        self.coefficients.get(c * n..(c + 1) * n).filter(|_| n > 0)
    }

    /// The newest raw samples a forecast of this model reads at most: `order` for an AR
    /// model; for a multi-rate one, its `order + 1` newest runs of its slowest channel.
    pub fn history_len(&self) -> usize {
        if !self.is_multi_rate() {
            return self.order;
        }
        let slowest = self.periods_steps.iter().fold(1.0f64, |a, p| a.max(*p));
        let run = if slowest.is_finite() && slowest < 1e6 {
            slowest.ceil() as usize
        } else {
            1_000_000
        };
        self.order
            .saturating_add(1)
            .saturating_mul(run)
            .saturating_add(1)
    }

    /// Checks the model's shape (order >= 1, whole channels, at least one) and that every
    /// coefficient is finite; returns the number of channels.
    pub fn validate(&self) -> Result<usize, PredictorError> {
        let (p, n, per) = (self.order, self.coefficients.len(), self.per_channel());
        let multi_rate_shape = !self.is_multi_rate()
            || ((crate::MIN_MULTIRATE_ORDER..=crate::MAX_MULTIRATE_ORDER).contains(&p)
                && n == per * self.periods_steps.len()
                && self
                    .periods_steps
                    .iter()
                    .all(|s| s.is_finite() && *s >= 1.0));
        if p == 0 || n == 0 || n % per != 0 || !multi_rate_shape {
            return Err(PredictorError::ModelShape {
                order: p,
                coefficients: n,
            });
        }
        if let Some(k) = self.coefficients.iter().position(|a| !a.is_finite()) {
            return Err(PredictorError::ModelNonFinite {
                channel: k / per,
                index: k % per,
            });
        }
        Ok(n / per)
    }

    /// Fills `self` from `coefficients` (channel-major), reusing its buffer.
    pub(crate) fn set(&mut self, order: usize, coefficients: &[f64]) {
        self.order = order;
        self.coefficients.clear();
        self.coefficients.extend_from_slice(coefficients);
        self.periods_steps.clear();
    }
}

/// Forecasts `steps` samples after the newest of `newest_oldest_first` with `model`, into `out`
/// (row-major by step, as [`Predictor::forecast`]). `newest_oldest_first` is whole samples of
/// the model's channels, oldest first (a `&[[f64; 6]]` passes as `rows.as_flattened()`); only the
/// newest `order` of them are read. The result is bit-identical to the forecast of the predictor
/// that gave the model, when given that predictor's newest samples.
///
/// [`Predictor::forecast`]: crate::Predictor::forecast
pub fn forecast_from_model(
    model: &LinearModel,
    newest_oldest_first: &[f64],
    steps: usize,
    out: &mut [f64],
) -> Result<(), PredictorError> {
    let ch = model.validate()?;
    if model.is_multi_rate() {
        return forecast_multi_rate(model, ch, newest_oldest_first, steps, out);
    }
    let p = model.order;
    let got = newest_oldest_first.len();
    if got < p * ch || !got.is_multiple_of(ch) {
        return Err(PredictorError::HistoryTooShort {
            order: p,
            channels: ch,
            need: p * ch,
            got,
        });
    }
    check_buffer(ch, steps, out)?;
    let rows = got / ch;
    let hist = &newest_oldest_first[(rows - p) * ch..];
    if let Some(k) = hist.iter().position(|v| !v.is_finite()) {
        return Err(PredictorError::NonFiniteHistory {
            sample: rows - p + k / ch,
            channel: k % ch,
        });
    }
    for c in 0..ch {
        let coef = &model.coefficients[c * p..(c + 1) * p];
        recurse_channel(coef, c, ch, steps, |m| hist[(p - 1 - m) * ch + c], out);
    }
    Ok(())
}

/// [`forecast_from_model`] for a multi-rate model: per channel, the newest `order` fresh values
/// (the values of the newest runs of bit-identical samples) and the samples since the newest
/// one began, found in the raw samples.
fn forecast_multi_rate(
    model: &LinearModel,
    ch: usize,
    samples: &[f64],
    steps: usize,
    out: &mut [f64],
) -> Result<(), PredictorError> {
    let p = model.order;
    check_buffer(ch, steps, out)?;
    let too_short = || PredictorError::HistoryTooShort {
        order: p,
        channels: ch,
        need: model.history_len().saturating_mul(ch),
        got: samples.len(),
    };
    if samples.is_empty() || !samples.len().is_multiple_of(ch) {
        return Err(too_short());
    }
    let rows = samples.len() / ch;
    if let Some(k) = samples.iter().position(|v| !v.is_finite()) {
        return Err(PredictorError::NonFiniteHistory {
            sample: k / ch,
            channel: k % ch,
        });
    }
    let mut fresh = [0.0; crate::multirate::MAX_MODEL_ORDER];
    if p > fresh.len() {
        return Err(too_short());
    }
    let mut nodes = [0.0; node_scratch_len(crate::multirate::MAX_MODEL_ORDER)];
    debug_assert!(MAX_NODE + 2 <= nodes.len());
    for c in 0..ch {
        let at = |r: usize| samples[r * ch + c].to_bits();
        let mut r = rows - 1;
        let newest = at(r);
        while r > 0 && at(r - 1) == newest {
            r -= 1;
        }
        if r == 0 {
            // Where the newest run began is not in the samples.
            return Err(too_short());
        }
        let run = (rows - 1 - r) as u64;
        fresh[0] = f64::from_bits(newest);
        for slot in fresh.iter_mut().take(p).skip(1) {
            if r == 0 {
                return Err(too_short());
            }
            r -= 1;
            let v = at(r);
            *slot = f64::from_bits(v);
            while r > 0 && at(r - 1) == v {
                r -= 1;
            }
        }
        let coef = model.channel(c).ok_or_else(too_short)?;
        let period = model.periods_steps[c];
        forecast_channel(
            coef,
            &fresh[..p],
            run,
            period,
            c,
            ch,
            steps,
            out,
            &mut nodes,
        );
    }
    Ok(())
}

/// The AR recursion of one channel: for each step `s` (predicting the sample `s + 1` after the
/// newest), `y = sum_i coef[i] * (value i + 1 steps before it)`, summed in `i` order from 0.0;
/// values after the newest sample are the predictions already in `out`, the others come from
/// `back(m)`, the channel's sample `m` steps before the newest (`m < coef.len()`). A non-finite
/// prediction (a diverging fit far out on a long horizon) is replaced by the value before it.
///
/// Every forecast of a linear model goes through here, which is what makes
/// [`forecast_from_model`] bit-identical to the predictors' own forecasts.
#[inline]
pub(crate) fn recurse_channel(
    coef: &[f64],
    c: usize,
    ch: usize,
    steps: usize,
    back: impl Fn(usize) -> f64,
    out: &mut [f64],
) {
    for s in 0..steps {
        let mut y = 0.0;
        for (i, a) in coef.iter().enumerate() {
            let v = if i < s {
                out[(s - 1 - i) * ch + c]
            } else {
                back(i - s)
            };
            y += a * v;
        }
        if !y.is_finite() {
            y = if s > 0 {
                out[(s - 1) * ch + c]
            } else {
                back(0)
            };
        }
        out[s * ch + c] = y;
    }
}

/// The samples a [`DelayedModel`] keeps: the highest order a model it replays may have.
pub const DELAYED_MODEL_HISTORY: usize = 64;

/// Forecasts with the model a predictor had `delay` samples before, run on the newest samples:
/// what a planner that re-anchors a forecast `delay` steps late plans on (a predictor topside
/// whose forecasts arrive `delay` steps late, each with its model). For offline runs
/// (`sweep --model-delay`); the planner process does the same from its own sample ring.
#[derive(Debug, Clone)]
pub struct DelayedModel {
    delay: usize,
    channels: usize,
    /// The models after each of the newest `delay + 1` samples, oldest first.
    models: std::collections::VecDeque<Option<LinearModel>>,
    /// The newest [`DELAYED_MODEL_HISTORY`] samples, oldest first, flat.
    samples: std::collections::VecDeque<f64>,
    scratch: Vec<f64>,
}

impl DelayedModel {
    /// Replays models `delay` samples old, for `channels` channels.
    pub fn new(delay: usize, channels: usize) -> Self {
        Self {
            delay,
            channels,
            models: std::collections::VecDeque::with_capacity(delay + 1),
            samples: std::collections::VecDeque::with_capacity(DELAYED_MODEL_HISTORY * channels),
            scratch: Vec::with_capacity(DELAYED_MODEL_HISTORY * channels),
        }
    }

    /// Takes the sample the predictor just observed and the model it has after it (`None` while
    /// it is not fitted).
    pub fn observe(&mut self, sample: &[f64], model: Option<LinearModel>) {
        if sample.len() != self.channels {
            return;
        }
        if self.samples.len() == DELAYED_MODEL_HISTORY * self.channels {
            self.samples.drain(..self.channels);
        }
        self.samples.extend(sample.iter().copied());
        if self.models.len() == self.delay + 1 {
            self.models.pop_front();
        }
        self.models.push_back(model);
    }

    /// Forecasts `steps` samples after the newest with the model of `delay` samples before,
    /// into `out`; `false` (and `out` unchanged) when there was no such model yet: the caller
    /// then uses the predictor's own forecast. A model that cannot be run on the samples kept
    /// (a multi-rate one whose runs are not all among them) gives what the planner then plans
    /// on, the newest sample held (its fallback), and `true`.
    pub fn forecast(&mut self, steps: usize, out: &mut [f64]) -> bool {
        let Some(Some(model)) = self
            .models
            .front()
            .filter(|_| self.models.len() == self.delay + 1)
        else {
            return false;
        };
        self.scratch.clear();
        self.scratch.extend(self.samples.iter().copied());
        let runs = model.history_len().saturating_mul(self.channels) <= self.scratch.len()
            && forecast_from_model(model, &self.scratch, steps, out).is_ok();
        if !runs {
            let ch = self.channels;
            let newest = &self.scratch[self.scratch.len().saturating_sub(ch)..];
            if newest.len() != ch || out.len() != steps * ch {
                return false;
            }
            for row in out.chunks_exact_mut(ch) {
                row.copy_from_slice(newest);
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fibonacci_by_hand() {
        let m = LinearModel {
            order: 2,
            coefficients: vec![1.0, 1.0, 2.0, 0.0],
            periods_steps: Vec::new(),
        };
        assert_eq!(m.validate(), Ok(2));
        assert_eq!(m.channel(1), Some(&[2.0, 0.0][..]));
        assert_eq!(m.channel(2), None);
        // Samples (oldest first): (1, 5), (2, 7), (3, 9); only the newest two are read.
        let hist = [1.0, 5.0, 2.0, 7.0, 3.0, 9.0];
        let mut out = [0.0; 6];
        forecast_from_model(&m, &hist, 3, &mut out).expect("valid");
        assert_eq!(out, [5.0, 18.0, 8.0, 36.0, 13.0, 72.0]);
    }

    #[test]
    fn bad_models_and_histories_are_refused() {
        let mut out = [0.0; 2];
        let shape = LinearModel {
            order: 2,
            coefficients: vec![1.0, 2.0, 3.0],
            periods_steps: Vec::new(),
        };
        assert!(matches!(
            forecast_from_model(&shape, &[0.0; 6], 1, &mut out),
            Err(PredictorError::ModelShape { .. })
        ));
        let empty = LinearModel::default();
        assert_eq!(empty.channels(), 0);
        assert!(empty.validate().is_err());
        let nan = LinearModel {
            order: 2,
            coefficients: vec![1.0, 0.0, 0.5, f64::NAN],
            periods_steps: Vec::new(),
        };
        assert_eq!(
            nan.validate(),
            Err(PredictorError::ModelNonFinite {
                channel: 1,
                index: 1
            })
        );
        let m = LinearModel {
            order: 2,
            coefficients: vec![1.0, 0.0, 1.0, 0.0],
            periods_steps: Vec::new(),
        };
        assert!(matches!(
            forecast_from_model(&m, &[0.0; 2], 1, &mut out),
            Err(PredictorError::HistoryTooShort {
                need: 4,
                got: 2,
                ..
            })
        ));
        assert!(matches!(
            forecast_from_model(&m, &[0.0; 5], 1, &mut out),
            Err(PredictorError::HistoryTooShort { got: 5, .. })
        ));
        assert_eq!(
            forecast_from_model(&m, &[0.0, 0.0, 1.0, f64::INFINITY], 1, &mut out),
            Err(PredictorError::NonFiniteHistory {
                sample: 1,
                channel: 1
            })
        );
        assert!(matches!(
            forecast_from_model(&m, &[0.0; 4], 2, &mut out),
            Err(PredictorError::BufferMismatch { .. })
        ));
    }

    #[test]
    fn an_overflowing_recursion_stays_finite() {
        let m = LinearModel {
            order: 1,
            coefficients: vec![1e200],
            periods_steps: Vec::new(),
        };
        let mut out = [0.0; 3];
        forecast_from_model(&m, &[1e200], 3, &mut out).expect("valid");
        assert_eq!(out, [1e200, 1e200, 1e200]);
    }

    #[test]
    fn a_delayed_multi_rate_model_that_cannot_run_plans_on_the_newest_sample() {
        // Its one channel held since before the samples kept: the runs are not there.
        let m = LinearModel {
            order: 4,
            coefficients: vec![0.25; 16],
            periods_steps: vec![4.0],
        };
        let mut d = DelayedModel::new(1, 1);
        for _ in 0..DELAYED_MODEL_HISTORY + 4 {
            d.observe(&[0.5], Some(m.clone()));
        }
        let mut out = [9.0; 3];
        assert!(
            d.forecast(3, &mut out),
            "handled, not the predictor's own forecast"
        );
        assert_eq!(
            out, [0.5; 3],
            "the planner's fallback: the newest sample held"
        );
    }

    #[test]
    fn a_delayed_model_runs_the_old_coefficients_on_the_newest_samples() {
        let m = |a: f64| LinearModel {
            order: 1,
            coefficients: vec![a],
            periods_steps: Vec::new(),
        };
        let mut d = DelayedModel::new(2, 1);
        let mut out = [0.0; 2];
        d.observe(&[1.0], Some(m(0.5)));
        d.observe(&[2.0], Some(m(0.6)));
        assert!(!d.forecast(2, &mut out), "no model 2 samples old yet");
        d.observe(&[4.0], Some(m(0.7)));
        assert!(d.forecast(2, &mut out));
        assert_eq!(out, [2.0, 1.0], "0.5 (two samples old) on 4.0, the newest");
        d.observe(&[8.0], None);
        assert!(d.forecast(1, &mut out[..1]));
        assert_eq!(out[0], 0.6 * 8.0);
        let mut none = DelayedModel::new(0, 1);
        none.observe(&[1.0], None);
        assert!(!none.forecast(1, &mut out[..1]), "not fitted");
    }
}
