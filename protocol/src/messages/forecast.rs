//! A predictor's forecast (`forecast/<predictor-id>`) and the model it may carry.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{finite, Header};
use crate::{DecodeError, Validate};

/// A forecast of body velocity (`forecast/<predictor-id>`). On the wire the rows are one flat
/// array with their `row_len` ([`ForecastWire`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "ForecastWire", try_from = "ForecastWire")]
pub struct Forecast {
    /// Header; `k` is the step of the disturbance sample the forecast was made after.
    pub header: Header,
    /// The predictor's spec (`none`, `last`, `arP`, or any name for another predictor).
    pub model: String,
    /// The step of the first forecast row.
    pub start_step: u64,
    /// Spacing of the rows, s.
    pub dt_secs: f64,
    /// Body velocity `[u v w p q r]` for steps `start_step, start_step + 1, ...`.
    pub steps: Vec<[f64; 6]>,
    /// The model that made the forecast, when it is a per-axis linear recursion (the AR
    /// family): a planner that receives the forecast late recomputes it from this model and
    /// its own newest samples (ARCHITECTURE.md, "Models over the tether").
    pub recursion: Option<LinearRecursion>,
}

/// The most samples back a [`LinearRecursion`] may read (its `order`).
pub const MAX_RECURSION_ORDER: u32 = 64;

/// A per-axis linear recursion (the model of an AR-family forecast): axis `j` predicts the
/// sample after `s` as `sum_i coefficients[j * order + i] * sample(s - i)` for `i` in
/// `0..order`, predictions feeding the following ones. Applied to the samples up to
/// `fit_step` it gives the forecast it came with; applied to the samples up to
/// `fit_step + d` it gives the forecast `d` steps later, as if made with the same model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinearRecursion {
    /// Samples back each prediction reads, 1 to [`MAX_RECURSION_ORDER`].
    #[schemars(range(min = 1, max = 64))]
    pub order: u32,
    /// `6 * order` coefficients, axis after axis (`[u v w p q r]`): axis `j`'s coefficient of
    /// the sample `i + 1` steps back is `coefficients[j * order + i]`.
    pub coefficients: Vec<f64>,
    /// The step of the newest disturbance sample the forecast (and the fit) used.
    pub fit_step: u64,
    /// Present for a multi-rate model (`mrP`): per axis, control steps per measurement. Then
    /// `coefficients` holds `6 * 4 * order` values, axis after axis, each axis its four
    /// estimators of `order` coefficients over its newest `order` fresh measurements (the
    /// newest truth one and two measurements back, the next two measurements; the predictor
    /// crate's `mrP` says how a forecast is read off them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub periods_steps: Option<Vec<f64>>,
}

/// Estimators per axis of a multi-rate recursion.
pub const MULTI_RATE_ESTIMATORS: usize = 4;

impl LinearRecursion {
    /// Checks the order, the number of coefficients and that each is finite.
    pub fn validate(&self) -> Result<(), DecodeError> {
        if self.order == 0 || self.order > MAX_RECURSION_ORDER {
            return Err(DecodeError::Invalid(format!(
                "recursion order {} (1 to {MAX_RECURSION_ORDER})",
                self.order
            )));
        }
        let per_order = match &self.periods_steps {
            None => 1,
            Some(periods) => {
                if periods.len() != 6 || !periods.iter().all(|p| p.is_finite() && *p >= 1.0) {
                    return Err(DecodeError::Invalid(format!(
                        "recursion.periods_steps {periods:?}: 6 periods of at least 1 step"
                    )));
                }
                MULTI_RATE_ESTIMATORS
            }
        };
        let want = 6 * per_order * self.order as usize;
        if self.coefficients.len() != want {
            return Err(DecodeError::Invalid(format!(
                "recursion of order {} with {} coefficients (6 axes x {per_order} x {} = {want})",
                self.order,
                self.coefficients.len(),
                self.order
            )));
        }
        finite("recursion.coefficients", self.coefficients.iter().copied())
    }
}

/// [`Forecast`] as it is on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "Forecast")]
pub struct ForecastWire {
    /// Header; `k` is the step of the disturbance sample the forecast was made after.
    pub header: Header,
    /// The predictor's spec (`none`, `last`, `arP`, or any name for another predictor).
    pub model: String,
    /// The step of the first forecast row.
    pub start_step: u64,
    /// Spacing of the rows, s.
    pub dt_secs: f64,
    /// Numbers per row of `steps`: 6 (`[u v w p q r]`).
    pub row_len: u32,
    /// Body velocity `[u v w p q r]` for steps `start_step, start_step + 1, ...`, row after
    /// row: step `start_step + i`, axis `j` is `steps[i * row_len + j]` (m/s, rad/s).
    pub steps: Vec<f64>,
    /// The model that made the forecast, for the AR family (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recursion: Option<LinearRecursion>,
}

impl From<Forecast> for ForecastWire {
    fn from(f: Forecast) -> Self {
        Self {
            header: f.header,
            model: f.model,
            start_step: f.start_step,
            dt_secs: f.dt_secs,
            row_len: 6,
            steps: crate::wire::flatten_rows(&f.steps),
            recursion: f.recursion,
        }
    }
}

impl TryFrom<ForecastWire> for Forecast {
    type Error = String;
    fn try_from(w: ForecastWire) -> Result<Self, String> {
        Ok(Self {
            steps: crate::wire::rows_of("steps", w.row_len, w.steps)?,
            header: w.header,
            model: w.model,
            start_step: w.start_step,
            dt_secs: w.dt_secs,
            recursion: w.recursion,
        })
    }
}

impl JsonSchema for Forecast {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Forecast".into()
    }
    fn json_schema(g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        ForecastWire::json_schema(g)
    }
}

impl Validate for Forecast {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("dt_secs", [self.dt_secs])?;
        finite("steps", self.steps.iter().flatten().copied())?;
        if self.steps.is_empty() {
            return Err(DecodeError::Invalid(
                "a forecast needs at least one step".into(),
            ));
        }
        match &self.recursion {
            Some(r) => r.validate(),
            None => Ok(()),
        }
    }
}
