//! `mrP`: a multi-rate, noise-aware AR predictor for samples that are slow, held and noisy (a
//! DVL's velocity through an autopilot at a few hertz), with no configuration: it finds each
//! channel's measurement rate and noise in the samples themselves.
//!
//! Per channel:
//! - **Fresh measurements.** A sample whose value differs (bit for bit) from the one before is a
//!   fresh measurement; a sample equal to it is the measurement held (zero-order hold). Only
//!   fresh values enter the fit, and the channel's period (control steps per measurement) is the
//!   running mean of the runs between them; a run more than twice the period (a dropout) does
//!   not count, unless three in a row say the rate has changed. Exact samples are fresh at
//!   every step (period 1).
//! - **The fit, at the measurement rate.** With `z_m` the fresh values and the regressor
//!   `x_m = [z_m, ..., z_{m-P+1}]`, it keeps the exponentially weighted sums
//!   `G_k = sum x_{m-k} x_{m-k}^T` and `c_k = sum x_{m-k} z_m` (k = 0, 1, 2) over the rows `m`
//!   whose target `z_m` has come; a row `L` control steps old weighs `lambda^L`, so the memory
//!   is the same in seconds at every rate. It solves four direct estimators on the same
//!   regressor: `b_1 = G_1^-1 c_1` and `b_2 = G_2^-1 c_2` predict the
//!   next two measurements (least squares on noisy targets is unbiased for the truth, since the
//!   future noise is independent of the past), and `b_0`, `b_-1` estimate the truth of the
//!   newest two, `G_0^-1 (G_0 e_j - W s^2 e_j)`: the normal equations with the noise's variance
//!   `s^2` taken off the diagonal term it inflates. `s^2` itself is read from the data: white
//!   noise adds to the lag-0 autocovariance alone, so `s^2 = g_0 - (3 g_1 - 3 g_2 + g_3)` (the
//!   lag-0 value the smooth lags 1-3 extrapolate to, from `G_0`'s first row), clamped to
//!   `[0, g_0 / 2]`.
//! - **The forecast, on the control grid.** The estimates `P_-1, P_0, P_1, P_2` (then `P_3`,
//!   ... by iterating `b_1` on the predictions) are nodes at measurement times; a forecast
//!   `s` control steps after the newest sample lies at `tau = (run + s) / period` measurements
//!   after the newest fresh one (`run`: samples since it), read off the cubic through the four
//!   nodes that end at the first one at or after `tau` (the first four up to `tau = 2`); beyond
//!   [`MAX_NODE`] measurements (a long dropout) it holds the last node.
//!
//! A channel whose sums stop being finite (a sample near `f64::MAX`) starts its fit again.
//!
//! The forecast is a function of the coefficients, each channel's period and the newest raw
//! samples, so the model ([`LinearModel`] with `periods_steps`) reproduces it elsewhere bit for
//! bit ([`crate::forecast_from_model`]), from the raw samples a planner holds.
//!
//! What it cannot see: a latency beyond the rate (a measurement that is older than the sample
//! it is published in says nothing of its age). Under `rov-dvl` that is one control step; on the
//! series measured, knowing it changed the forecast error by under 1 %, so it is not asked for.

mod forecast;

pub(crate) use forecast::{forecast_channel, node_scratch_len};

use crate::model::LinearModel;
use crate::{
    check_buffer, check_forgetting, check_sample, Predictor, PredictorError, PredictorSpec,
};

/// The smallest order `mrP` takes: the noise estimate reads lags 0-3.
pub const MIN_MULTIRATE_ORDER: usize = 4;

/// The highest order `mrP` takes (its model's forecast runs on fixed scratch).
pub const MAX_MULTIRATE_ORDER: usize = 16;
pub(crate) const MAX_MODEL_ORDER: usize = MAX_MULTIRATE_ORDER;

/// The highest measurement node a forecast reads (`P_k`, k <= this); beyond it the forecast holds
/// the last node. 32 measurements ahead is 32 control steps at the control rate.
pub const MAX_NODE: usize = 32;

/// Estimators per channel: `b_-1, b_0, b_1, b_2`, each `P` coefficients.
pub const ESTIMATORS: usize = 4;

/// Fresh-measurement rows (of `G`) before a channel is fitted, per unit of order.
const ROWS_PER_ORDER: u64 = 2;

/// Weight of the newest run in the running mean of the period.
const PERIOD_GAIN: f64 = 0.1;

/// A run longer than this many periods is a dropout, not a measurement of the rate...
const DROPOUT_RUNS: f64 = 2.0;

/// ... unless this many come in a row: then the rate has changed, and the period restarts.
const RATE_CHANGE_RUNS: u32 = 3;

/// Ridge added to `G`'s diagonal, relative to its mean diagonal (keeps the Cholesky factor of
/// an exactly smooth, noise-free series defined; far below any noise a sensor has).
const RIDGE: f64 = 1e-10;

/// One channel's state.
#[derive(Debug, Clone)]
struct Channel {
    /// The newest `P + 2` fresh values, newest first (`fresh[0]` is the newest).
    fresh: Vec<f64>,
    /// Fresh values seen (saturating).
    count: u64,
    /// Rows in `G_2` (the last to start).
    rows: u64,
    /// The newest sample, as bits (change detection).
    last_bits: Option<u64>,
    /// Samples since the newest fresh one (0 at a fresh sample).
    run: u64,
    /// Control steps per measurement, running mean.
    period: f64,
    /// Runs in a row longer than [`DROPOUT_RUNS`] periods.
    long_runs: u32,
    /// `G_0, G_1, G_2`, each `P x P`, row-major, symmetric.
    gram: Vec<f64>,
    /// `c_1`, `c_2`, each `P`.
    cross: Vec<f64>,
    /// The weight sum `W` of `G_0`.
    weight: f64,
    /// `b_-1, b_0, b_1, b_2`, each `P`, in that order.
    coef: Vec<f64>,
    fitted: bool,
}

impl Channel {
    fn new(p: usize) -> Self {
        Self {
            fresh: vec![0.0; p + 2],
            count: 0,
            rows: 0,
            last_bits: None,
            run: 0,
            period: 1.0,
            long_runs: 0,
            gram: vec![0.0; 3 * p * p],
            cross: vec![0.0; 2 * p],
            weight: 0.0,
            coef: vec![0.0; ESTIMATORS * p],
            fitted: false,
        }
    }
}

/// The `mrP` predictor (see the module docs).
#[derive(Debug, Clone)]
pub struct MultiRatePredictor {
    order: usize,
    channels: usize,
    forgetting: f64,
    state: Vec<Channel>,
    last_t: Option<f64>,
    /// Scratch: the Cholesky factor, `P x P`.
    chol: Vec<f64>,
    /// Scratch: a right-hand side, `P`.
    rhs: Vec<f64>,
    /// Scratch: the nodes `P_-1 ..= P_MAX_NODE` and the sequence `b_1` iterates on.
    nodes: Vec<f64>,
}

impl MultiRatePredictor {
    /// An `mrP` predictor of order `order` (at the measurement rate, >= [`MIN_MULTIRATE_ORDER`])
    /// for `channels` channels; a row `L` control steps old weighs `forgetting^L`.
    pub fn new(order: usize, channels: usize, forgetting: f64) -> Result<Self, PredictorError> {
        if !(MIN_MULTIRATE_ORDER..=MAX_MULTIRATE_ORDER).contains(&order) {
            return Err(PredictorError::MultiRateOrder { order });
        }
        check_forgetting(forgetting)?;
        Ok(Self {
            order,
            channels,
            forgetting,
            state: (0..channels).map(|_| Channel::new(order)).collect(),
            last_t: None,
            chol: vec![0.0; order * order],
            rhs: vec![0.0; order],
            nodes: vec![0.0; node_scratch_len(order)],
        })
    }

    /// Channel `c`'s period, control steps per measurement.
    pub fn period_steps(&self, c: usize) -> Option<f64> {
        self.state.get(c).map(|s| s.period)
    }

    /// Whether channel `c` forecasts from its fit (rather than its last value).
    pub fn is_channel_fitted(&self, c: usize) -> bool {
        self.state.get(c).is_some_and(|s| s.fitted)
    }

    /// Channel `c`'s estimated measurement noise variance `s^2` (0 before it is fitted).
    pub fn noise_variance(&self, c: usize) -> Option<f64> {
        self.state.get(c).map(|s| noise_variance(self.order, s))
    }

    fn take_fresh(&mut self, c: usize, v: f64) {
        let p = self.order;
        let s = &mut self.state[c];
        if s.count > 0 {
            let run = (s.run + 1) as f64;
            if s.count == 1 {
                s.period = run;
            } else if run <= DROPOUT_RUNS * s.period {
                s.period += PERIOD_GAIN * (run - s.period);
                s.long_runs = 0;
            } else {
                s.long_runs += 1;
                if s.long_runs >= RATE_CHANGE_RUNS {
                    s.period = run;
                    s.long_runs = 0;
                }
            }
        }
        let decay = self
            .forgetting
            .powi(i32::try_from(s.run + 1).unwrap_or(i32::MAX));
        s.fresh.rotate_right(1);
        s.fresh[0] = v;
        s.count = s.count.saturating_add(1);
        s.run = 0;
        if s.count < p as u64 {
            return;
        }
        for g in &mut s.gram {
            *g *= decay;
        }
        for x in &mut s.cross {
            *x *= decay;
        }
        s.weight = s.weight * decay + 1.0;
        for k in 0..=2usize {
            if s.count < (p + k) as u64 {
                break;
            }
            let x = &s.fresh[k..k + p];
            let g = &mut s.gram[k * p * p..(k + 1) * p * p];
            for i in 0..p {
                for j in 0..p {
                    g[i * p + j] += x[i] * x[j];
                }
            }
            if k > 0 {
                for i in 0..p {
                    s.cross[(k - 1) * p + i] += x[i] * v;
                }
            }
            if k == 2 {
                s.rows = s.rows.saturating_add(1);
            }
        }
        // A product that overflows makes the square of one of its factors overflow too, and
        // every factor's square is on a diagonal of the three sums: checking those suffices.
        let finite = (0..3 * p).all(|i| s.gram[(i / p) * p * p + (i % p) * (p + 1)].is_finite());
        if !(finite && s.weight.is_finite()) {
            // Only a sample near f64::MAX gets here: the fit starts again after it.
            s.gram.fill(0.0);
            s.cross.fill(0.0);
            s.weight = 0.0;
            s.rows = 0;
            s.fitted = false;
            return;
        }
        if s.rows >= ROWS_PER_ORDER * p as u64 {
            self.refit(c);
        }
    }

    /// Solves the four estimators of channel `c`.
    fn refit(&mut self, c: usize) {
        let p = self.order;
        let Self {
            state, chol, rhs, ..
        } = self;
        let s = &mut state[c];
        let s2w = noise_variance(p, s) * s.weight;
        for e in 0..ESTIMATORS {
            // G_0 serves b_-1 and b_0 (factored once), G_1 b_1, G_2 b_2.
            let k = e.saturating_sub(1);
            if e != 1 {
                let g = &s.gram[k * p * p..(k + 1) * p * p];
                let mean_diag = (0..p).map(|i| g[i * p + i]).sum::<f64>() / p as f64;
                chol.copy_from_slice(g);
                for i in 0..p {
                    chol[i * p + i] += RIDGE * mean_diag;
                }
                if !cholesky(chol, p) {
                    s.fitted = false;
                    return;
                }
            }
            match e {
                // b_-1 and b_0: the truth of fresh[1] and fresh[0].
                0 | 1 => {
                    let j = 1 - e;
                    for i in 0..p {
                        rhs[i] = s.gram[i * p + j];
                    }
                    rhs[j] -= s2w;
                }
                _ => rhs.copy_from_slice(&s.cross[(e - 2) * p..(e - 1) * p]),
            }
            cholesky_solve(chol, p, rhs);
            s.coef[e * p..(e + 1) * p].copy_from_slice(rhs);
        }
        s.fitted = s.coef.iter().all(|v| v.is_finite());
    }
}

/// `s^2` of a channel: the lag-0 autocovariance above what lags 1-3 extrapolate to.
fn noise_variance(p: usize, s: &Channel) -> f64 {
    if s.weight <= 0.0 || p < MIN_MULTIRATE_ORDER {
        return 0.0;
    }
    let g = |j: usize| s.gram[j] / s.weight;
    let smooth = 3.0 * g(1) - 3.0 * g(2) + g(3);
    let (excess, most) = (g(0) - smooth, 0.5 * g(0));
    if excess.is_finite() && most.is_finite() {
        excess.max(0.0).min(most)
    } else {
        0.0
    }
}

/// In-place Cholesky `A = L L^T` of a `p x p` row-major matrix (L in the lower triangle);
/// `false` if `A` is not positive definite.
fn cholesky(a: &mut [f64], p: usize) -> bool {
    for j in 0..p {
        let mut d = a[j * p + j];
        for k in 0..j {
            d -= a[j * p + k] * a[j * p + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * p + j] = d;
        for i in j + 1..p {
            let mut v = a[i * p + j];
            for k in 0..j {
                v -= a[i * p + k] * a[j * p + k];
            }
            a[i * p + j] = v / d;
        }
    }
    true
}

/// Solves `L L^T x = b` in place.
fn cholesky_solve(l: &[f64], p: usize, b: &mut [f64]) {
    for i in 0..p {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * p + k] * b[k];
        }
        b[i] = v / l[i * p + i];
    }
    for i in (0..p).rev() {
        let mut v = b[i];
        for k in i + 1..p {
            v -= l[k * p + i] * b[k];
        }
        b[i] = v / l[i * p + i];
    }
}

impl Predictor for MultiRatePredictor {
    fn spec(&self) -> PredictorSpec {
        PredictorSpec::MultiRate(self.order)
    }

    fn channels(&self) -> usize {
        self.channels
    }

    fn observe(&mut self, t_secs: f64, sample: &[f64]) -> Result<(), PredictorError> {
        check_sample(self.channels, self.last_t, t_secs, sample)?;
        for (c, &v) in sample.iter().enumerate() {
            let bits = v.to_bits();
            if self.state[c].last_bits == Some(bits) {
                self.state[c].run = self.state[c].run.saturating_add(1);
            } else {
                self.take_fresh(c, v);
                self.state[c].last_bits = Some(bits);
            }
        }
        self.last_t = Some(t_secs);
        Ok(())
    }

    fn forecast(&mut self, steps: usize, out: &mut [f64]) -> Result<(), PredictorError> {
        let (p, ch) = (self.order, self.channels);
        check_buffer(ch, steps, out)?;
        for c in 0..ch {
            let s = &self.state[c];
            if s.fitted {
                forecast_channel(
                    &s.coef,
                    &s.fresh[..p],
                    s.run,
                    s.period,
                    c,
                    ch,
                    steps,
                    out,
                    &mut self.nodes,
                );
            } else {
                let last = s.last_bits.map_or(0.0, f64::from_bits);
                for row in out.chunks_exact_mut(ch) {
                    row[c] = last;
                }
            }
        }
        Ok(())
    }

    fn reset(&mut self) {
        let p = self.order;
        for s in &mut self.state {
            *s = Channel::new(p);
        }
        self.last_t = None;
    }

    fn is_fitted(&self) -> bool {
        self.state.iter().all(|s| s.fitted)
    }

    fn model(&self) -> Option<LinearModel> {
        let mut m = LinearModel::default();
        self.model_into(&mut m).then_some(m)
    }

    fn model_into(&self, into: &mut LinearModel) -> bool {
        if !self.is_fitted() {
            return false;
        }
        into.order = self.order;
        into.coefficients.clear();
        into.periods_steps.clear();
        for s in &self.state {
            into.coefficients.extend_from_slice(&s.coef);
            into.periods_steps.push(s.period);
        }
        true
    }
}

#[cfg(test)]
mod tests;
