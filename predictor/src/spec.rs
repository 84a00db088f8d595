//! The one spelling of a predictor ([`PredictorSpec`]: parsed, printed, checked and built) and
//! its construction parameters.

use std::fmt;
use std::str::FromStr;

use crate::{
    ArPredictor, LastValuePredictor, MultiRatePredictor, Predictor, PredictorError, RlsPredictor,
    ZeroPredictor, DEFAULT_FORGETTING, DEFAULT_WINDOW, MAX_MULTIRATE_ORDER, MIN_MULTIRATE_ORDER,
};

/// Which predictor: `none`, `last`, `arP`, `rlsP`, `mrP` or `oracle`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PredictorSpec {
    /// Zero forecast.
    None,
    /// Last value held.
    Last,
    /// Per-channel AR of this order, refit on a moving window.
    Ar(usize),
    /// Per-channel AR of this order, fitted by exponentially weighted least squares.
    Rls(usize),
    /// Multi-rate, noise-aware AR of this order at each channel's own measurement rate.
    MultiRate(usize),
    /// The perfect forecast: the true future disturbance. Offline only (`sweep`,
    /// `evaluate`), the floor every predictor is measured against; never built.
    Oracle,
}

impl FromStr for PredictorSpec {
    type Err = PredictorError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        match t.as_str() {
            "none" => Ok(Self::None),
            "last" => Ok(Self::Last),
            "oracle" => Ok(Self::Oracle),
            _ => {
                let order = |prefix: &str| {
                    t.strip_prefix(prefix)
                        .filter(|p| p.bytes().all(|b| b.is_ascii_digit()))
                        .and_then(|p| p.parse::<usize>().ok())
                        .filter(|p| *p >= 1)
                };
                if let Some(p) = order("ar") {
                    Ok(Self::Ar(p))
                } else if let Some(p) = order("rls") {
                    Ok(Self::Rls(p))
                } else if let Some(p) = order("mr") {
                    Ok(Self::MultiRate(p))
                } else {
                    Err(PredictorError::UnknownSpec(s.to_string()))
                }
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
            Self::Rls(p) => write!(f, "rls{p}"),
            Self::MultiRate(p) => write!(f, "mr{p}"),
            Self::Oracle => write!(f, "oracle"),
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

/// Construction parameters of a predictor; each predictor reads the ones it uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictorParams {
    /// `arP`: samples in the moving fitting window (`n`; `n - p >= p` is required).
    pub window: usize,
    /// `rlsP` and `mrP`: forgetting factor lambda in (0, 1]; a row `m` steps old weighs
    /// `lambda^m`.
    pub forgetting: f64,
}

impl Default for PredictorParams {
    fn default() -> Self {
        Self {
            window: DEFAULT_WINDOW,
            forgetting: DEFAULT_FORGETTING,
        }
    }
}

/// Checks that a forgetting factor is in (0, 1] (NaN is refused).
pub fn check_forgetting(forgetting: f64) -> Result<(), PredictorError> {
    if forgetting > 0.0 && forgetting <= 1.0 {
        Ok(())
    } else {
        Err(PredictorError::Forgetting { value: forgetting })
    }
}

impl PredictorSpec {
    /// Whether the spec is a predictor a process can run (all but `oracle`).
    pub fn is_runtime(&self) -> bool {
        !matches!(self, Self::Oracle)
    }

    /// The model order `p` of `arP`, `rlsP` and `mrP`; `None` for `none`, `last` and `oracle`.
    pub fn order(&self) -> Option<usize> {
        match *self {
            Self::Ar(p) | Self::Rls(p) | Self::MultiRate(p) => Some(p),
            Self::None | Self::Last | Self::Oracle => None,
        }
    }

    /// Checks the parameters this spec uses without building: the window rule for `arP`, the
    /// forgetting factor for `rlsP`.
    pub fn check_params(&self, params: &PredictorParams) -> Result<(), PredictorError> {
        match *self {
            Self::Ar(_) => self.check_window(params.window),
            Self::Rls(_) => check_forgetting(params.forgetting),
            Self::MultiRate(order)
                if !(MIN_MULTIRATE_ORDER..=MAX_MULTIRATE_ORDER).contains(&order) =>
            {
                Err(PredictorError::MultiRateOrder { order })
            }
            Self::MultiRate(_) => check_forgetting(params.forgetting),
            Self::None | Self::Last | Self::Oracle => Ok(()),
        }
    }

    /// Checks the window rule without building: `n - p >= p` for `arP`. Any window is
    /// accepted for the other specs (`rlsP` has no window).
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

    /// Builds the predictor for `channels` channels; `window` is used by `arP` only, `rlsP`
    /// uses the forgetting factor [`DEFAULT_FORGETTING`].
    pub fn build(
        &self,
        channels: usize,
        window: usize,
    ) -> Result<Box<dyn Predictor>, PredictorError> {
        self.build_with(
            channels,
            &PredictorParams {
                window,
                forgetting: DEFAULT_FORGETTING,
            },
        )
    }

    /// Builds the predictor for `channels` channels with `params` (see [`PredictorParams`]
    /// for which predictor reads which field); only the fields the spec uses are checked.
    pub fn build_with(
        &self,
        channels: usize,
        params: &PredictorParams,
    ) -> Result<Box<dyn Predictor>, PredictorError> {
        Ok(match *self {
            Self::None => Box::new(ZeroPredictor::new(channels)),
            Self::Last => Box::new(LastValuePredictor::new(channels)),
            Self::Ar(order) => Box::new(ArPredictor::new(order, params.window, channels)?),
            Self::Rls(order) => Box::new(RlsPredictor::new(order, channels, params.forgetting)?),
            Self::MultiRate(order) => {
                Box::new(MultiRatePredictor::new(order, channels, params.forgetting)?)
            }
            Self::Oracle => return Err(PredictorError::OracleIsOffline),
        })
    }
}
