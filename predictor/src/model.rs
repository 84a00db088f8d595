//! The linear model a fitted AR or RLS predictor forecasts with, and the one recursion both the
//! predictors and [`forecast_from_model`] run, so that a model sent elsewhere (over the tether)
//! forecasts exactly as the predictor that fitted it.

use crate::{check_buffer, PredictorError};

/// A per-channel AR model without intercept: channel `c` predicts
/// `y_k = sum_i coefficients[c * order + i] * y_{k-1-i}`, for `i` in `0..order`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct LinearModel {
    /// Model order `p`: samples back each prediction reads.
    pub order: usize,
    /// `channels * order` coefficients, channel-major: `coefficients[c * order + i]` multiplies
    /// channel `c`'s sample `i + 1` steps back.
    pub coefficients: Vec<f64>,
}

impl LinearModel {
    /// Number of channels (`coefficients.len() / order`; 0 for an empty or order-0 model).
    pub fn channels(&self) -> usize {
        self.coefficients.len().checked_div(self.order).unwrap_or(0)
    }

    /// The coefficients of channel `c`, `[a_1, ..., a_p]`.
    pub fn channel(&self, c: usize) -> Option<&[f64]> {
        let p = self.order;
        self.coefficients.get(c * p..(c + 1) * p).filter(|_| p > 0)
    }

    /// Checks the model's shape (order >= 1, whole channels, at least one) and that every
    /// coefficient is finite; returns the number of channels.
    pub fn validate(&self) -> Result<usize, PredictorError> {
        let (p, n) = (self.order, self.coefficients.len());
        if p == 0 || n == 0 || n % p != 0 {
            return Err(PredictorError::ModelShape {
                order: p,
                coefficients: n,
            });
        }
        if let Some(k) = self.coefficients.iter().position(|a| !a.is_finite()) {
            return Err(PredictorError::ModelNonFinite {
                channel: k / p,
                index: k % p,
            });
        }
        Ok(n / p)
    }

    /// Fills `self` from `coefficients` (channel-major), reusing its buffer.
    pub(crate) fn set(&mut self, order: usize, coefficients: &[f64]) {
        self.order = order;
        self.coefficients.clear();
        self.coefficients.extend_from_slice(coefficients);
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
    /// into `out`; `false` (and `out` unchanged) when there was no such model yet, or it reads
    /// more samples than are kept: the caller then uses the predictor's own forecast.
    pub fn forecast(&mut self, steps: usize, out: &mut [f64]) -> bool {
        let Some(Some(model)) = self
            .models
            .front()
            .filter(|_| self.models.len() == self.delay + 1)
        else {
            return false;
        };
        if model.order * self.channels > self.samples.len() {
            return false;
        }
        self.scratch.clear();
        self.scratch.extend(self.samples.iter().copied());
        forecast_from_model(model, &self.scratch, steps, out).is_ok()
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
        };
        let mut out = [0.0; 3];
        forecast_from_model(&m, &[1e200], 3, &mut out).expect("valid");
        assert_eq!(out, [1e200, 1e200, 1e200]);
    }

    #[test]
    fn a_delayed_model_runs_the_old_coefficients_on_the_newest_samples() {
        let m = |a: f64| LinearModel {
            order: 1,
            coefficients: vec![a],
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
