//! Per-channel AR(P) fitted by exponentially weighted least squares, updated every step in
//! square-root (QR) form.
//!
//! At step `k` channel `c` minimises `sum_j lambda^(k-j) (y_j - x_j . a)^2` over every
//! regression row `j` so far (`x_j = [y_{j-1}, ..., y_{j-P}]`, no intercept, no ridge). Rather
//! than the normal equations `R_k = sum lambda^(k-j) x_j x_j^T` (whose condition number is the
//! square of the data's) or the textbook inverse-covariance recursion (which loses symmetry and
//! positive definiteness in rounding and diverges on wave series), it keeps an upper-triangular
//! factor `U` with `U^T U = R_k` and the rotated right-hand side `z` with `U^T z = r_k`: each step
//! scales `[U | z]` by `sqrt(lambda)`, appends the row `[x_k | y_k]` and annihilates it by `P`
//! Givens rotations, then solves `U a = z` by back substitution. Rotations are orthogonal, so
//! rounding stays at the level of the data's own condition number, not its square.

use crate::model::recurse_channel;
use crate::{
    check_buffer, check_forgetting, check_sample, LinearModel, Predictor, PredictorError,
    PredictorSpec,
};

/// A channel's fit is used only when its smallest pivot `|U_ii|` is above this fraction of its
/// largest (a factor closer to singular than this says the data do not determine the
/// coefficients; the normal equations' condition number is then above about 1e26).
pub const PIVOT_TOLERANCE: f64 = 1e-13;

/// A factor whose largest pivot falls below this (a channel exactly zero for very long, its
/// information decayed by `lambda^k`) is cleared before it reaches subnormal numbers.
const FLUSH_BELOW: f64 = 1e-150;

/// Per-channel AR(P) with no intercept, fitted by exponentially weighted least squares with
/// forgetting factor lambda and updated at every observation (see the module docs for the
/// square-root numerics).
///
/// A regression row exists once `P` past samples are there. A channel is *fitted* once the fit
/// holds at least `2P` rows and its factor has no pivot below [`PIVOT_TOLERANCE`] relative to
/// its largest; until then, that channel forecasts its last value. The predictor
/// [`is_fitted`](Predictor::is_fitted) once any channel is; its [`LinearModel`] then gives the
/// unfitted channels the coefficients `[1, 0, ..., 0]` (last value).
#[derive(Debug, Clone)]
pub struct RlsPredictor {
    order: usize,
    channels: usize,
    forgetting: f64,
    sqrt_forgetting: f64,
    /// Ring of the newest `order` samples, `order x channels`.
    past: Vec<f64>,
    /// Index in `past` (in samples) where the next sample goes.
    head: usize,
    /// Samples in `past`, saturating at `order`.
    count: usize,
    /// Regression rows taken into the fit (saturating).
    rows: u64,
    last_t: Option<f64>,
    /// Per channel, the upper-triangular factor `U`, row-major `order x order` (the strictly
    /// lower part stays zero).
    factor: Vec<f64>,
    /// Per channel, the rotated right-hand side `z` (`order`).
    rhs: Vec<f64>,
    /// Coefficients, `channels x order`; `coef[c * order + i]` multiplies `y_{k-1-i}`.
    coef: Vec<f64>,
    /// Per channel: whether `coef` is the channel's fit (else it is last value).
    fitted: Vec<bool>,
    /// Scratch: the regression row being rotated in.
    row: Vec<f64>,
    /// Scratch: the back substitution's solution.
    solution: Vec<f64>,
}

impl RlsPredictor {
    /// An RLS AR(`order`) predictor for `channels` channels with forgetting factor
    /// `forgetting` in (0, 1] (1 weighs the whole past equally).
    pub fn new(order: usize, channels: usize, forgetting: f64) -> Result<Self, PredictorError> {
        if order == 0 {
            return Err(PredictorError::UnknownSpec("rls0".into()));
        }
        check_forgetting(forgetting)?;
        let mut coef = vec![0.0; channels * order];
        for c in 0..channels {
            coef[c * order] = 1.0;
        }
        Ok(Self {
            order,
            channels,
            forgetting,
            sqrt_forgetting: forgetting.sqrt(),
            past: vec![0.0; order * channels],
            head: 0,
            count: 0,
            rows: 0,
            last_t: None,
            factor: vec![0.0; channels * order * order],
            rhs: vec![0.0; channels * order],
            coef,
            fitted: vec![false; channels],
            row: vec![0.0; order],
            solution: vec![0.0; order],
        })
    }

    /// The forgetting factor lambda.
    pub fn forgetting(&self) -> f64 {
        self.forgetting
    }

    /// Regression rows taken into the fit so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Whether channel `c` forecasts from its own fit (rather than its last value).
    pub fn is_channel_fitted(&self, c: usize) -> bool {
        self.fitted.get(c).copied().unwrap_or(false)
    }

    /// Number of channels that forecast from their own fit.
    pub fn fitted_channels(&self) -> usize {
        self.fitted.iter().filter(|f| **f).count()
    }

    /// The fitted coefficients of channel `c` (`[a_1, ..., a_p]`), while it is fitted.
    pub fn coefficients(&self, c: usize) -> Option<&[f64]> {
        self.is_channel_fitted(c)
            .then(|| &self.coef[c * self.order..(c + 1) * self.order])
    }

    /// Rotates the row `self.row` with target `y` into channel `c`'s factor, after forgetting.
    fn update(&mut self, c: usize, y: f64) {
        let p = self.order;
        let u = &mut self.factor[c * p * p..(c + 1) * p * p];
        let z = &mut self.rhs[c * p..(c + 1) * p];
        let row = &mut self.row;
        let s = self.sqrt_forgetting;
        if s != 1.0 {
            for i in 0..p {
                for v in &mut u[i * p + i..(i + 1) * p] {
                    *v *= s;
                }
                z[i] *= s;
            }
        }
        let mut y = y;
        for i in 0..p {
            let xi = row[i];
            if xi == 0.0 {
                continue;
            }
            let uii = u[i * p + i];
            let r = uii.hypot(xi);
            let (cs, sn) = (uii / r, xi / r);
            u[i * p + i] = r;
            for j in i + 1..p {
                let (uij, xj) = (u[i * p + j], row[j]);
                u[i * p + j] = cs * uij + sn * xj;
                row[j] = cs * xj - sn * uij;
            }
            let zi = z[i];
            z[i] = cs * zi + sn * y;
            y = cs * y - sn * zi;
        }
    }

    /// Decides whether channel `c` is fitted and, if so, solves `U a = z` into its coefficients.
    fn refit(&mut self, c: usize) {
        let p = self.order;
        let u = &mut self.factor[c * p * p..(c + 1) * p * p];
        let z = &mut self.rhs[c * p..(c + 1) * p];
        let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
        for i in 0..p {
            let d = u[i * p + i].abs();
            lo = lo.min(d);
            hi = hi.max(d);
        }
        if hi < FLUSH_BELOW {
            u.fill(0.0);
            z.fill(0.0);
        }
        let mut ok = self.rows >= 2 * p as u64 && hi.is_finite() && lo > PIVOT_TOLERANCE * hi;
        if ok {
            let a = &mut self.solution;
            for i in (0..p).rev() {
                let mut acc = z[i];
                for j in i + 1..p {
                    acc -= u[i * p + j] * a[j];
                }
                a[i] = acc / u[i * p + i];
            }
            ok = a.iter().all(|v| v.is_finite());
        }
        let coef = &mut self.coef[c * p..(c + 1) * p];
        if ok {
            coef.copy_from_slice(&self.solution);
        } else {
            coef.fill(0.0);
            coef[0] = 1.0;
        }
        self.fitted[c] = ok;
    }
}

impl Predictor for RlsPredictor {
    fn spec(&self) -> PredictorSpec {
        PredictorSpec::Rls(self.order)
    }

    fn channels(&self) -> usize {
        self.channels
    }

    fn observe(&mut self, t_secs: f64, sample: &[f64]) -> Result<(), PredictorError> {
        check_sample(self.channels, self.last_t, t_secs, sample)?;
        let (p, ch) = (self.order, self.channels);
        if self.count >= p {
            for c in 0..ch {
                // x_i = y_{k-1-i}: the sample i steps before the newest held.
                for i in 0..p {
                    self.row[i] = self.past[((self.head + p - 1 - i) % p) * ch + c];
                }
                self.update(c, sample[c]);
            }
            self.rows = self.rows.saturating_add(1);
            for c in 0..ch {
                self.refit(c);
            }
        }
        self.past[self.head * ch..(self.head + 1) * ch].copy_from_slice(sample);
        self.head = (self.head + 1) % p;
        self.count = (self.count + 1).min(p);
        self.last_t = Some(t_secs);
        Ok(())
    }

    fn forecast(&mut self, steps: usize, out: &mut [f64]) -> Result<(), PredictorError> {
        let (p, ch) = (self.order, self.channels);
        check_buffer(ch, steps, out)?;
        if self.count == 0 {
            out.fill(0.0);
            return Ok(());
        }
        let (past, head) = (&self.past, self.head);
        if !self.is_fitted() {
            let newest = (head + p - 1) % p;
            for row in out.chunks_exact_mut(ch) {
                row.copy_from_slice(&past[newest * ch..(newest + 1) * ch]);
            }
            return Ok(());
        }
        for c in 0..ch {
            let coef = &self.coef[c * p..(c + 1) * p];
            // The sample m steps before the newest.
            let back = |m: usize| past[((head + p - 1 - m) % p) * ch + c];
            recurse_channel(coef, c, ch, steps, back, out);
        }
        Ok(())
    }

    fn reset(&mut self) {
        let p = self.order;
        self.past.fill(0.0);
        self.head = 0;
        self.count = 0;
        self.rows = 0;
        self.last_t = None;
        self.factor.fill(0.0);
        self.rhs.fill(0.0);
        for c in 0..self.channels {
            self.coef[c * p..(c + 1) * p].fill(0.0);
            self.coef[c * p] = 1.0;
        }
        self.fitted.fill(false);
    }

    fn is_fitted(&self) -> bool {
        self.fitted.iter().any(|f| *f)
    }

    fn model(&self) -> Option<LinearModel> {
        let mut m = LinearModel::default();
        self.model_into(&mut m).then_some(m)
    }

    fn model_into(&self, into: &mut LinearModel) -> bool {
        if !self.is_fitted() {
            return false;
        }
        into.set(self.order, &self.coef);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_free_ar2_is_recovered_and_forecast() {
        let (a1, a2) = (1.9, -0.95);
        let mut ys = vec![1.0, 0.5];
        for k in 2..60 {
            ys.push(a1 * ys[k - 1] + a2 * ys[k - 2]);
        }
        let mut rls = RlsPredictor::new(2, 1, 0.98).expect("valid");
        for (k, y) in ys[..50].iter().enumerate() {
            rls.observe(k as f64, &[*y]).expect("valid");
        }
        let a = rls.coefficients(0).expect("fitted");
        assert!(
            (a[0] - a1).abs() < 1e-9 && (a[1] - a2).abs() < 1e-9,
            "{a:?}"
        );
        let mut out = [0.0; 5];
        rls.forecast(5, &mut out).expect("sized");
        for s in 0..5 {
            assert!((out[s] - ys[50 + s]).abs() < 1e-8, "step {s}: {out:?}");
        }
    }

    #[test]
    fn a_zero_channel_stays_last_value_while_the_other_fits() {
        let mut rls = RlsPredictor::new(2, 2, 0.999).expect("valid");
        for k in 0..40 {
            let t = k as f64 * 0.1;
            rls.observe(t, &[t.sin(), 0.0]).expect("valid");
        }
        assert!(rls.is_channel_fitted(0));
        assert!(!rls.is_channel_fitted(1));
        assert!(rls.is_fitted());
        assert_eq!(rls.fitted_channels(), 1);
        let m = rls.model().expect("fitted");
        assert_eq!(m.channel(1), Some(&[1.0, 0.0][..]));
        let mut out = [f64::NAN; 6];
        rls.forecast(3, &mut out).expect("sized");
        assert!(out.iter().all(|v| v.is_finite()));
        assert_eq!([out[1], out[3], out[5]], [0.0; 3]);
    }

    #[test]
    fn reset_forgets_the_fit() {
        let mut rls = RlsPredictor::new(1, 1, 1.0).expect("valid");
        for k in 0..5 {
            rls.observe(k as f64, &[2.0_f64.powi(k)]).expect("valid");
        }
        assert_eq!(rls.coefficients(0), Some(&[2.0][..]));
        rls.reset();
        assert!(!rls.is_fitted());
        assert_eq!(rls.rows(), 0);
        let mut out = [1.0; 2];
        rls.forecast(2, &mut out).expect("sized");
        assert_eq!(out, [0.0; 2]);
        rls.observe(0.0, &[3.0]).expect("valid after reset");
    }
}
