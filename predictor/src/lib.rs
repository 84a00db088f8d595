//! Disturbance predictors: they observe one timestamped multi-channel sample per control step
//! (the vehicle's 6-DOF body velocity in auvms) and forecast the next N steps.
//!
//! - `none`: a zero forecast (the paper's "no prediction" baseline).
//! - `last`: the last observed sample held over the horizon.
//! - `arP` (`ar2`, `ar3`, ...): per-channel AR(p) with no intercept, refit by least squares on a
//!   moving window of the `n` newest samples (the paper's eqs. 2-3); multi-step forecasts feed
//!   predictions back into the model. Before the window is full it forecasts the last value.
//!
//! One spelling of a predictor everywhere: [`PredictorSpec`] parses and prints it.
//! No I/O; no allocation after construction on the observe/forecast path.

mod ar;
mod lstsq;
#[cfg(feature = "node")]
pub mod node;
pub mod score;

pub use ar::ArPredictor;
pub use lstsq::MinNormLstsq;
pub use score::{Score, ShadowScorer};

use std::fmt;
use std::str::FromStr;

/// Errors of the predictor crate.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum PredictorError {
    /// A predictor spec that is not `none`, `last` or `arP`.
    #[error("unknown predictor '{0}': expected none, last or arP with P >= 1 (ar2, ar3, ...)")]
    UnknownSpec(String),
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

/// Which predictor: `none`, `last` or `arP`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PredictorSpec {
    /// Zero forecast.
    None,
    /// Last value held.
    Last,
    /// Per-channel AR of this order.
    Ar(usize),
}

impl FromStr for PredictorSpec {
    type Err = PredictorError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        match t.as_str() {
            "none" => Ok(Self::None),
            "last" => Ok(Self::Last),
            _ => {
                let order = t
                    .strip_prefix("ar")
                    .and_then(|p| p.parse::<usize>().ok())
                    .filter(|p| *p >= 1)
                    .ok_or_else(|| PredictorError::UnknownSpec(s.to_string()))?;
                Ok(Self::Ar(order))
            }
        }
    }
}

impl fmt::Display for PredictorSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::None => write!(f, "none"),
            Self::Last => write!(f, "last"),
            Self::Ar(p) => write!(f, "ar{p}"),
        }
    }
}

impl serde::Serialize for PredictorSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for PredictorSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

impl PredictorSpec {
    /// Checks the window rule without building: `n - p >= p` for `arP`.
    pub fn check_window(&self, window: usize) -> Result<(), PredictorError> {
        if let Self::Ar(order) = *self {
            if window < 2 * order {
                return Err(PredictorError::WindowTooShort {
                    order,
                    window,
                    min: 2 * order,
                });
            }
        }
        Ok(())
    }

    /// Builds the predictor for `channels` channels; `window` is used by `arP` only.
    pub fn build(
        &self,
        channels: usize,
        window: usize,
    ) -> Result<Box<dyn Predictor>, PredictorError> {
        Ok(match *self {
            Self::None => Box::new(ZeroPredictor::new(channels)),
            Self::Last => Box::new(LastValuePredictor::new(channels)),
            Self::Ar(order) => Box::new(ArPredictor::new(order, window, channels)?),
        })
    }
}

/// A disturbance predictor.
pub trait Predictor: Send {
    /// The predictor's spec (`none`, `last`, `arP`).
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
        for s in ["none", "last", "ar1", "ar2", "ar4", "ar12"] {
            let spec: PredictorSpec = s.parse().expect("valid");
            assert_eq!(spec.to_string(), s);
        }
        for bad in ["", "ar", "ar0", "arx", "lastt", "ar-1"] {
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
