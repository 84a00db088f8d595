//! Disturbance predictors: they observe one timestamped multi-channel sample per control step
//! (the vehicle's 6-DOF body velocity in auvms) and forecast the next N steps.
//!
//! - `none`: a zero forecast (the paper's "no prediction" baseline).
//! - `last`: the last observed sample held over the horizon.
//! - `arP` (`ar2`, `ar3`, ...): per-channel AR(p) with no intercept, refit by least squares on a
//!   moving window of the `n` newest samples (the paper's eqs. 2-3); multi-step forecasts feed
//!   predictions back into the model. Before the window is full it forecasts the last value.
//! - `rlsP` (`rls8`, `rls16`, ...): per-channel AR(P) with no intercept, fitted by exponentially
//!   weighted least squares over the whole past (forgetting factor lambda), updated every step
//!   in square-root (QR) form; see [`RlsPredictor`]. Until a channel's fit is well posed it
//!   forecasts the last value.
//! - `mrP` (`mr6`, ...): for slow, held, noisy samples (a DVL's velocity): per channel, the
//!   fresh measurements found in the samples, AR(P) at their own rate fitted directly for the
//!   next two of them, the measurement noise estimated and taken out of the estimate of the
//!   newest, and the forecast read off the control grid between them; see
//!   [`MultiRatePredictor`].
//!
//! A fitted AR or RLS predictor exposes its [`LinearModel`]; [`forecast_from_model`] reproduces
//! its forecast from the model and the newest samples alone (models sent over the tether).
//! [`ForecastGuard`] bounds a forecast by the recent samples and falls back to the last value.
//!
//! One spelling of a predictor everywhere: [`PredictorSpec`] parses and prints it.
//! No I/O; no allocation after construction on the observe/forecast path.

mod ar;
pub mod guard;
mod lstsq;
mod model;
mod multirate;
#[cfg(feature = "node")]
pub mod node;
mod rls;
pub mod score;
mod spec;

pub use ar::ArPredictor;
pub use guard::{ForecastGuard, GuardParams, GuardTrip};
pub use lstsq::MinNormLstsq;
pub use model::{forecast_from_model, DelayedModel, LinearModel, DELAYED_MODEL_HISTORY};
pub use multirate::{MultiRatePredictor, MAX_MULTIRATE_ORDER, MIN_MULTIRATE_ORDER};
pub use rls::{RlsPredictor, PIVOT_TOLERANCE};
pub use score::{Score, ShadowScorer};
pub use spec::{check_forgetting, PredictorParams, PredictorSpec};

/// The forgetting factor `rlsP` uses unless told otherwise: an effective memory of about
/// `1 / (1 - lambda)` = 1000 samples (50 s at 20 Hz).
pub const DEFAULT_FORGETTING: f64 = 0.999;

/// The AR window `arP` uses unless told otherwise, samples.
pub const DEFAULT_WINDOW: usize = 12;

/// Errors of the predictor crate.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum PredictorError {
    /// A predictor spec that is not `none`, `last`, `arP`, `rlsP`, `mrP` or `oracle`.
    #[error(
        "unknown predictor '{0}': expected none, last, arP or rlsP with P >= 1 \
         (ar2, ar3, ..., rls8, rls16, ...), mrP with P in 4..=16 (mr6, ...), or oracle \
         (sweep and evaluate only)"
    )]
    UnknownSpec(String),
    /// `oracle` asked of a runtime predictor: it needs the future.
    #[error(
        "oracle is the perfect forecast (the true future disturbance): it exists only \
         offline, in sweep and evaluate; choose none, last, arP, rlsP or mrP"
    )]
    OracleIsOffline,
    /// `mrP` below its smallest order.
    #[error("mr{order}: the order of mrP is 4 to 16 (its noise estimate reads lags 0-3): try mr6")]
    MultiRateOrder {
        /// The order asked for.
        order: usize,
    },
    /// A forgetting factor outside (0, 1].
    #[error("forgetting factor {value} is outside (0, 1]")]
    Forgetting {
        /// The value given.
        value: f64,
    },
    /// A linear model whose coefficients do not fill whole channels of its order.
    #[error(
        "a linear model of order {order} cannot hold {coefficients} coefficients: the order \
         must be >= 1 and the coefficients a whole, non-zero number of channels"
    )]
    ModelShape {
        /// The model's order.
        order: usize,
        /// The number of coefficients.
        coefficients: usize,
    },
    /// A linear model with a NaN or infinite coefficient.
    #[error("linear model coefficient {index} of channel {channel} is not finite")]
    ModelNonFinite {
        /// The channel.
        channel: usize,
        /// The coefficient's index in that channel (it multiplies the sample `index + 1` back).
        index: usize,
    },
    /// Too few newest samples (or not whole samples) for a model's forecast.
    #[error(
        "a model of order {order} on {channels} channels needs at least {order} whole samples \
         ({need} values, a multiple of {channels}), got {got} values"
    )]
    HistoryTooShort {
        /// The model's order.
        order: usize,
        /// The model's channels.
        channels: usize,
        /// Values needed at least.
        need: usize,
        /// Values given.
        got: usize,
    },
    /// A NaN or infinite value among the newest samples given to a model's forecast.
    #[error("newest sample {sample} (oldest first) has a non-finite value in channel {channel}")]
    NonFiniteHistory {
        /// Index of the sample in the slice given, oldest first.
        sample: usize,
        /// The first non-finite channel.
        channel: usize,
    },
    /// Guard parameters out of range.
    #[error("forecast guard: {0}")]
    GuardParams(&'static str),
    /// The AR window is too short for the order.
    #[error(
        "AR({order}) needs a window of at least {min} samples (n - p >= p), got window {window}"
    )]
    WindowTooShort {
        /// Model order p.
        order: usize,
        /// Window length n.
        window: usize,
        /// Smallest allowed window, 2p.
        min: usize,
    },
    /// A sample with the wrong number of channels.
    #[error("sample has {got} channels, the predictor was built for {expected}")]
    ChannelMismatch {
        /// Channels the predictor was built for.
        expected: usize,
        /// Channels given.
        got: usize,
    },
    /// A forecast buffer whose length is not `steps * channels`.
    #[error(
        "forecast buffer holds {got} values, {steps} steps of {channels} channels need {need}"
    )]
    BufferMismatch {
        /// Steps asked for.
        steps: usize,
        /// Channels per step.
        channels: usize,
        /// Values needed.
        need: usize,
        /// Values in the buffer.
        got: usize,
    },
    /// A sample with a NaN or infinite value; it is not taken into the window.
    #[error("sample at t = {t_secs} s has a non-finite value in channel {channel}")]
    NonFinite {
        /// The sample's time.
        t_secs: f64,
        /// The first non-finite channel.
        channel: usize,
    },
    /// A sample not newer than the previous one; it is not taken into the window.
    #[error("sample at t = {t_secs} s is not newer than the previous one at {prev_secs} s")]
    NotIncreasing {
        /// The sample's time.
        t_secs: f64,
        /// The previous sample's time.
        prev_secs: f64,
    },
}

/// A disturbance predictor.
pub trait Predictor: Send {
    /// The predictor's spec (`none`, `last`, `arP`, `rlsP`).
    fn spec(&self) -> PredictorSpec;

    /// Number of channels per sample.
    fn channels(&self) -> usize;

    /// Takes one sample observed at `t_secs`. A sample that is rejected (wrong length,
    /// non-finite, not newer than the last) leaves the predictor unchanged.
    fn observe(&mut self, t_secs: f64, sample: &[f64]) -> Result<(), PredictorError>;

    /// Forecasts the next `steps` samples after the newest one into `out`, row-major by step
    /// (`out[s * channels + c]` is channel `c` at step `s + 1`).
    fn forecast(&mut self, steps: usize, out: &mut [f64]) -> Result<(), PredictorError>;

    /// Forgets every sample.
    fn reset(&mut self);

    /// Whether the forecast comes from a fitted linear model (then [`model`] is `Some`) rather
    /// than the last value or zero. `none` and `last` have no model and say `false`.
    ///
    /// [`model`]: Predictor::model
    fn is_fitted(&self) -> bool {
        false
    }

    /// The fitted linear model, `None` while the predictor forecasts the last value (and for
    /// `none` and `last`). [`forecast_from_model`] with this model and the predictor's newest
    /// `order` samples reproduces [`forecast`] bit for bit. Allocates; see [`model_into`].
    ///
    /// [`forecast`]: Predictor::forecast
    /// [`model_into`]: Predictor::model_into
    fn model(&self) -> Option<LinearModel> {
        None
    }

    /// As [`model`], into `into` (reusing its buffer, so no allocation once it has held a
    /// model of this size). Returns `false`, leaving `into` unchanged, when there is no model.
    ///
    /// [`model`]: Predictor::model
    fn model_into(&self, into: &mut LinearModel) -> bool {
        match self.model() {
            Some(m) => {
                *into = m;
                true
            }
            None => false,
        }
    }
}

/// Validates a sample against the channel count and the previous time.
pub(crate) fn check_sample(
    channels: usize,
    last_t: Option<f64>,
    t_secs: f64,
    sample: &[f64],
) -> Result<(), PredictorError> {
    if sample.len() != channels {
        return Err(PredictorError::ChannelMismatch {
            expected: channels,
            got: sample.len(),
        });
    }
    if let Some(channel) = sample.iter().position(|v| !v.is_finite()) {
        return Err(PredictorError::NonFinite { t_secs, channel });
    }
    if let Some(prev) = last_t {
        if !t_secs.is_finite() || t_secs <= prev {
            return Err(PredictorError::NotIncreasing {
                t_secs,
                prev_secs: prev,
            });
        }
    }
    Ok(())
}

pub(crate) fn check_buffer(
    channels: usize,
    steps: usize,
    out: &[f64],
) -> Result<(), PredictorError> {
    let need = steps * channels;
    if out.len() != need {
        return Err(PredictorError::BufferMismatch {
            steps,
            channels,
            need,
            got: out.len(),
        });
    }
    Ok(())
}

/// The `none` predictor: forecasts zero.
#[derive(Debug, Clone)]
pub struct ZeroPredictor {
    channels: usize,
    last_t: Option<f64>,
}

impl ZeroPredictor {
    /// A zero predictor for `channels` channels.
    pub fn new(channels: usize) -> Self {
        Self {
            channels,
            last_t: None,
        }
    }
}

impl Predictor for ZeroPredictor {
    fn spec(&self) -> PredictorSpec {
        PredictorSpec::None
    }
    fn channels(&self) -> usize {
        self.channels
    }
    fn observe(&mut self, t_secs: f64, sample: &[f64]) -> Result<(), PredictorError> {
        check_sample(self.channels, self.last_t, t_secs, sample)?;
        self.last_t = Some(t_secs);
        Ok(())
    }
    fn forecast(&mut self, steps: usize, out: &mut [f64]) -> Result<(), PredictorError> {
        check_buffer(self.channels, steps, out)?;
        out.fill(0.0);
        Ok(())
    }
    fn reset(&mut self) {
        self.last_t = None;
    }
}

/// The `last` predictor: holds the newest sample (zero before any sample).
#[derive(Debug, Clone)]
pub struct LastValuePredictor {
    last: Vec<f64>,
    last_t: Option<f64>,
}

impl LastValuePredictor {
    /// A last-value predictor for `channels` channels.
    pub fn new(channels: usize) -> Self {
        Self {
            last: vec![0.0; channels],
            last_t: None,
        }
    }
}

impl Predictor for LastValuePredictor {
    fn spec(&self) -> PredictorSpec {
        PredictorSpec::Last
    }
    fn channels(&self) -> usize {
        self.last.len()
    }
    fn observe(&mut self, t_secs: f64, sample: &[f64]) -> Result<(), PredictorError> {
        check_sample(self.last.len(), self.last_t, t_secs, sample)?;
        self.last.copy_from_slice(sample);
        self.last_t = Some(t_secs);
        Ok(())
    }
    fn forecast(&mut self, steps: usize, out: &mut [f64]) -> Result<(), PredictorError> {
        check_buffer(self.last.len(), steps, out)?;
        for row in out.chunks_exact_mut(self.last.len()) {
            row.copy_from_slice(&self.last);
        }
        Ok(())
    }
    fn reset(&mut self) {
        self.last.fill(0.0);
        self.last_t = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_round_trip() {
        for s in [
            "none", "last", "ar1", "ar2", "ar4", "ar12", "rls1", "rls8", "rls16",
        ] {
            let spec: PredictorSpec = s.parse().expect("valid");
            assert_eq!(spec.to_string(), s);
        }
        assert_eq!("RLS16".parse::<PredictorSpec>(), Ok(PredictorSpec::Rls(16)));
        for bad in [
            "", "ar", "ar0", "arx", "lastt", "ar-1", "ar+2", "rls", "rls0", "rls-1", "rls+4",
            "rlsx", "rl16",
        ] {
            assert!(bad.parse::<PredictorSpec>().is_err(), "{bad}");
        }
    }

    #[test]
    fn window_rule() {
        assert!(PredictorSpec::Ar(4).check_window(8).is_ok());
        assert_eq!(
            PredictorSpec::Ar(4).check_window(7),
            Err(PredictorError::WindowTooShort {
                order: 4,
                window: 7,
                min: 8
            })
        );
        assert!(PredictorSpec::Ar(7).build(6, 12).is_err());
        assert!(PredictorSpec::Last.check_window(0).is_ok());
        for w in [0, 1, 5, 100] {
            assert!(PredictorSpec::Rls(16).check_window(w).is_ok(), "{w}");
        }
        assert!(PredictorSpec::Rls(16).build(6, 0).is_ok());
    }

    #[test]
    fn unknown_spec_lists_every_predictor() {
        let e = "foo".parse::<PredictorSpec>().expect_err("unknown");
        let msg = e.to_string();
        for word in ["none", "last", "arP", "rlsP", "mrP"] {
            assert!(msg.contains(word), "{msg}");
        }
    }

    #[test]
    fn params_are_checked_where_used() {
        let bad = PredictorParams {
            window: 1,
            forgetting: 1.5,
        };
        assert_eq!(
            PredictorSpec::Rls(4).check_params(&bad),
            Err(PredictorError::Forgetting { value: 1.5 })
        );
        assert!(PredictorSpec::Ar(2).check_params(&bad).is_err());
        assert!(PredictorSpec::Last.check_params(&bad).is_ok());
        assert!(PredictorSpec::Rls(4)
            .build_with(6, &PredictorParams::default())
            .is_ok());
        assert_eq!(
            PredictorError::Forgetting { value: 0.0 }.to_string(),
            "forgetting factor 0 is outside (0, 1]"
        );
    }

    #[test]
    fn last_and_none() {
        let mut last = LastValuePredictor::new(2);
        let mut none = ZeroPredictor::new(2);
        let mut out = [9.0; 6];
        last.forecast(3, &mut out).expect("sized");
        assert_eq!(out, [0.0; 6]);
        last.observe(0.0, &[1.0, -2.0]).expect("ok");
        none.observe(0.0, &[1.0, -2.0]).expect("ok");
        last.forecast(3, &mut out).expect("sized");
        assert_eq!(out, [1.0, -2.0, 1.0, -2.0, 1.0, -2.0]);
        none.forecast(3, &mut out).expect("sized");
        assert_eq!(out, [0.0; 6]);
        assert!(last.observe(0.0, &[1.0, 1.0]).is_err(), "not newer");
        assert!(last.observe(1.0, &[f64::NAN, 1.0]).is_err());
        assert!(last.observe(1.0, &[1.0]).is_err());
        assert!(last.forecast(2, &mut out).is_err());
    }
}
