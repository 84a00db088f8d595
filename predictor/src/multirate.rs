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

/// The scratch [`forecast_channel`] needs for order `p`.
pub(crate) const fn node_scratch_len(p: usize) -> usize {
    (MAX_NODE + 2) + (MAX_NODE + p)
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

/// The cubic through nodes at 0, 1, 2, 3 with values `v`, at `x`.
fn cubic(v: [f64; 4], x: f64) -> f64 {
    let (a, b, c, d) = (x, x - 1.0, x - 2.0, x - 3.0);
    -v[0] * b * c * d / 6.0 + v[1] * a * c * d / 2.0 - v[2] * a * b * d / 2.0
        + v[3] * a * b * c / 6.0
}

/// One channel's forecast: `coef` its four estimators (`b_-1, b_0, b_1, b_2`, each `p`),
/// `fresh` its newest `p` fresh values newest first, `run` samples since the newest fresh one,
/// `period` control steps per measurement. Writes channel `c` of `steps` rows of `out`.
/// `nodes` is scratch of [`node_scratch_len`]. Both the predictor and
/// [`crate::forecast_from_model`] run this, which makes them agree bit for bit.
#[allow(clippy::too_many_arguments)]
pub(crate) fn forecast_channel(
    coef: &[f64],
    fresh: &[f64],
    run: u64,
    period: f64,
    c: usize,
    ch: usize,
    steps: usize,
    out: &mut [f64],
    nodes: &mut [f64],
) {
    let p = fresh.len();
    let dot = |b: &[f64], x: &[f64]| b.iter().zip(x).fold(0.0, |acc, (b, x)| acc + b * x);
    // nodes[k + 1] = P_k, k = -1 ..= MAX_NODE; seq: newest first from index MAX_NODE down.
    let (node, seq) = nodes.split_at_mut(MAX_NODE + 2);
    for e in 0..ESTIMATORS {
        node[e] = dot(&coef[e * p..(e + 1) * p], fresh);
    }
    // `seq[MAX_NODE - k ..]` is the sequence newest first after the node k: P_k, ..., P_1, then
    // the fresh values; b_1 on it gives P_{k+1}.
    let base = MAX_NODE;
    seq[base..base + p].copy_from_slice(fresh);
    seq[base - 1] = node[2];
    seq[base - 2] = node[3];
    let mut known = 2usize;
    let b1 = &coef[2 * p..3 * p];
    let period = if period.is_finite() && period >= 1.0 {
        period
    } else {
        1.0
    };
    for s in 1..=steps {
        let tau = (run as f64 + s as f64) / period;
        let w = ((tau.ceil() as i64) - 3).clamp(-1, MAX_NODE as i64 - 3);
        let top = (w + 3) as usize;
        while known < top {
            let k = known + 1;
            let v = dot(b1, &seq[base - known..base - known + p]);
            let v = if v.is_finite() { v } else { node[known + 1] };
            node[k + 1] = v;
            seq[base - k] = v;
            known = k;
        }
        let i0 = (w + 1) as usize;
        let x = (tau - w as f64).min(3.0);
        let mut y = cubic([node[i0], node[i0 + 1], node[i0 + 2], node[i0 + 3]], x);
        if !y.is_finite() {
            y = fresh[0];
        }
        out[(s - 1) * ch + c] = y;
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
mod tests {
    use super::*;

    /// Measurements of a sine every `period` steps, held.
    fn held_sine(period: usize, steps: usize, noise: impl Fn(usize) -> f64) -> Vec<f64> {
        (0..steps)
            .map(|k| {
                let m = k / period * period;
                (0.05 * m as f64 * 2.0).sin() + noise(m)
            })
            .collect()
    }

    #[test]
    fn it_finds_the_period_and_forecasts_a_held_sine_between_its_measurements() {
        let ys = held_sine(4, 400, |_| 0.0);
        let mut mr = MultiRatePredictor::new(6, 1, 1.0).expect("valid");
        for (k, y) in ys.iter().enumerate().take(397) {
            mr.observe(k as f64, &[*y]).expect("valid");
        }
        assert!(mr.is_channel_fitted(0));
        assert_eq!(mr.period_steps(0), Some(4.0));
        // Newest sample 396 (a fresh one, measured at 396): the truth at 397..399.
        let mut out = [0.0; 3];
        mr.forecast(3, &mut out).expect("sized");
        for (s, v) in out.iter().enumerate() {
            let truth = (0.1 * (397 + s) as f64).sin();
            assert!((v - truth).abs() < 2e-3, "step {s}: {v} vs {truth}");
        }
        assert!(mr.noise_variance(0).expect("channel") < 1e-6);
    }

    #[test]
    fn exact_samples_are_fresh_at_every_step_and_an_ar2_is_forecast() {
        let (a1, a2) = (1.9, -0.95);
        let mut ys = vec![1.0, 0.5];
        for k in 2..200 {
            ys.push(a1 * ys[k - 1] + a2 * ys[k - 2]);
        }
        let mut mr = MultiRatePredictor::new(4, 1, 1.0).expect("valid");
        for (k, y) in ys[..150].iter().enumerate() {
            mr.observe(k as f64, &[*y]).expect("valid");
        }
        assert_eq!(mr.period_steps(0), Some(1.0));
        let mut out = [0.0; 5];
        mr.forecast(5, &mut out).expect("sized");
        for s in 0..5 {
            let e = (out[s] - ys[150 + s]).abs() / ys[150 + s].abs().max(1e-3);
            assert!(e < 1e-4, "step {s}: {} vs {}", out[s], ys[150 + s]);
        }
    }

    #[test]
    fn the_noise_estimate_finds_the_noise_of_a_smooth_series() {
        // A deterministic pseudo-noise of std 0.1 (uniform, std = 0.2 / sqrt(12) * sqrt(3)...).
        let mut state = 12345u64;
        let mut noise = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1 * 12f64.sqrt()
        };
        let mut mr = MultiRatePredictor::new(6, 1, 1.0).expect("valid");
        for k in 0..4000 {
            let v = (0.02 * k as f64).sin() + noise();
            mr.observe(k as f64, &[v]).expect("valid");
        }
        let s = mr.noise_variance(0).expect("channel").sqrt();
        assert!((s - 0.1).abs() < 0.01, "estimated noise std {s}");
    }

    #[test]
    fn a_constant_channel_forecasts_its_last_value() {
        let mut mr = MultiRatePredictor::new(4, 2, 0.999).expect("valid");
        for k in 0..100 {
            let t = k as f64 * 0.1;
            mr.observe(t, &[t.sin(), 0.25]).expect("valid");
        }
        assert!(mr.is_channel_fitted(0));
        assert!(!mr.is_channel_fitted(1));
        assert!(!mr.is_fitted(), "a model needs every channel");
        let mut out = [f64::NAN; 6];
        mr.forecast(3, &mut out).expect("sized");
        assert!(out.iter().all(|v| v.is_finite()));
        assert_eq!([out[1], out[3], out[5]], [0.25; 3]);
    }

    #[test]
    fn a_dropout_does_not_move_the_period_and_a_huge_sample_is_survived() {
        let mut mr = MultiRatePredictor::new(4, 1, 0.999).expect("valid");
        let mut k = 0u32;
        let mut feed = |mr: &mut MultiRatePredictor, n: u32, period: u32, hold_from: u32| {
            for _ in 0..n {
                let m = if k >= hold_from {
                    hold_from
                } else {
                    k / period * period
                };
                mr.observe(f64::from(k), &[(0.1 * f64::from(m)).sin()])
                    .expect("valid");
                k += 1;
            }
        };
        feed(&mut mr, 400, 4, u32::MAX);
        assert_eq!(mr.period_steps(0), Some(4.0));
        // A dropout of 200 steps, then measurements again.
        feed(&mut mr, 200, 4, 400);
        feed(&mut mr, 40, 4, u32::MAX);
        let p = mr.period_steps(0).expect("channel");
        assert!((p - 4.0).abs() < 0.5, "period {p} after a dropout");
        let mut out = [0.0; 40];
        mr.forecast(40, &mut out).expect("sized");
        assert!(out.iter().all(|v| v.is_finite()));
        // A rate that changes for good is taken after three long runs in a row.
        feed(&mut mr, 200, 10, u32::MAX);
        let p = mr.period_steps(0).expect("channel");
        assert!((p - 10.0).abs() < 1.0, "period {p} after the rate changed");
        // A sample near f64::MAX: the fit starts again and stays finite, no panic.
        mr.observe(f64::from(k), &[1e300]).expect("finite");
        k += 1;
        for _ in 0..400 {
            mr.observe(f64::from(k), &[(0.1 * f64::from(k)).sin()])
                .expect("valid");
            k += 1;
        }
        assert!(
            mr.is_channel_fitted(0),
            "fitted again after the huge sample left"
        );
        assert!(mr.noise_variance(0).expect("channel").is_finite());
        mr.forecast(40, &mut out).expect("sized");
        assert!(out.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn low_orders_are_refused_and_reset_forgets() {
        assert_eq!(
            MultiRatePredictor::new(3, 1, 1.0).err(),
            Some(PredictorError::MultiRateOrder { order: 3 })
        );
        let mut mr = MultiRatePredictor::new(4, 1, 1.0).expect("valid");
        for k in 0..50 {
            mr.observe(k as f64, &[(0.3 * k as f64).sin()])
                .expect("valid");
        }
        assert!(mr.is_fitted());
        mr.reset();
        assert!(!mr.is_fitted());
        let mut out = [1.0; 2];
        mr.forecast(2, &mut out).expect("sized");
        assert_eq!(out, [0.0; 2]);
    }
}
