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
/// A regression row exists once `P` past samples are there (never a zero-padded row). With
/// `r` rows the fit is of order `q = min(P, r / 2)`: the leading `q x q` block of the factor
/// is exactly the weighted fit of AR(q) on the same rows, lags 1..q being its first columns,
/// so the start-up is a fit of the highest order its rows support rather than seconds of last
/// value (on one-minute segments of the real series that start-up is what decides the
/// comparison with a short-window AR). A channel is *fitted* once `q >= 1` (2 rows) and that
/// block has no pivot below [`PIVOT_TOLERANCE`] relative to its largest; until then, that
/// channel forecasts its last value; the full order is reached at `2P` rows. The predictor
/// [`is_fitted`](Predictor::is_fitted) once any channel is; its [`LinearModel`] then gives the
/// unfitted channels the coefficients `[1, 0, ..., 0]` (last value).
#[derive(Debug, Clone)]
pub struct RlsPredictor {
    order: usize,
    channels: usize,
    forgetting: f64,
    sqrt_forgetting: f64,
    /// The newest `order` samples, `2 order x channels`: a ring written twice (rows `i` and
    /// `i + order`), so that rows `head..head + order` are always the newest samples, oldest
    /// first, without a modulo on the step path.
    past: Vec<f64>,
    /// Index in `past` (in samples, `< order`) of the oldest of the newest `order` samples,
    /// where the next sample goes.
    head: usize,
    /// Samples in `past`, saturating at `order`.
    count: usize,
    /// Regression rows taken into the fit (saturating).
    rows: u64,
    last_t: Option<f64>,
    /// The upper-triangular factors `U` of every channel, interleaved:
    /// `factor[(i * order + j) * channels + c]` is `U_ij` of channel `c` (the strictly lower
    /// part stays zero). All channels are rotated in lockstep, so the innermost loops run over
    /// channels, which are independent (instruction-level parallelism, SIMD), instead of along
    /// one dependent chain.
    factor: Vec<f64>,
    /// The rotated right-hand sides `z`, `rhs[i * channels + c]`.
    rhs: Vec<f64>,
    /// Coefficients, `channels x order`; `coef[c * order + i]` multiplies `y_{k-1-i}`.
    coef: Vec<f64>,
    /// Per channel: whether `coef` is the channel's fit (else it is last value).
    fitted: Vec<bool>,
    /// Scratch, `order x channels`: the regression rows being rotated in.
    row: Vec<f64>,
    /// Scratch, `channels`: the targets being rotated in; the back substitution's accumulator.
    target: Vec<f64>,
    /// Scratch, `4 x channels`: a rotation's cosines, sines, and both times `sqrt(lambda)`;
    /// in the refit, the smallest and largest pivots.
    rotation: Vec<f64>,
    /// Scratch, `order x channels`: the back substitution's solution.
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
            last_value(&mut coef[c * order..(c + 1) * order]);
        }
        let (p, ch) = (order, channels);
        Ok(Self {
            order,
            channels,
            forgetting,
            sqrt_forgetting: forgetting.sqrt(),
            past: vec![0.0; 2 * p * ch],
            head: 0,
            count: 0,
            rows: 0,
            last_t: None,
            factor: vec![0.0; p * p * ch],
            rhs: vec![0.0; p * ch],
            coef,
            fitted: vec![false; ch],
            row: vec![0.0; p * ch],
            target: vec![0.0; ch],
            rotation: vec![0.0; 4 * ch],
            solution: vec![0.0; p * ch],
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

    /// Forgets, then rotates the row of the newest `order` samples with target `sample` into
    /// every channel's factor.
    fn update(&mut self, sample: &[f64]) {
        let (p, ch) = (self.order, self.channels);
        // x_i = y_{k-1-i}: the sample i steps before the newest held.
        let newest = self.head + p - 1;
        for i in 0..p {
            self.row[i * ch..(i + 1) * ch]
                .copy_from_slice(&self.past[(newest - i) * ch..(newest - i + 1) * ch]);
        }
        self.target.copy_from_slice(sample);
        // The 6-DOF case gets loops of a constant length (unrolled); the same code otherwise.
        match ch {
            6 => self.rotate_in(p, 6),
            _ => self.rotate_in(p, ch),
        }
    }

    /// Rotates `row` (with `target`) into every channel's `sqrt(lambda)`-scaled factor. The
    /// scaling of factor row `i` is folded into rotation `i`, the first to touch that row.
    #[inline(always)]
    fn rotate_in(&mut self, p: usize, ch: usize) {
        let Self {
            factor,
            rhs,
            row,
            target,
            rotation,
            sqrt_forgetting,
            ..
        } = self;
        let s = *sqrt_forgetting;
        // rotation = [cos; sin; cos * s; sin * s], each `ch`.
        let (cos, rest) = rotation.split_at_mut(ch);
        let (sin, rest) = rest.split_at_mut(ch);
        let (cos_s, sin_s) = rest.split_at_mut(ch);
        for i in 0..p {
            // Per channel, the rotation of rows (s U_i, x) that zeroes x_i against s U_ii.
            let diag = &mut factor[(i * p + i) * ch..(i * p + i + 1) * ch];
            let x = &row[i * ch..(i + 1) * ch];
            for c in 0..ch {
                let (uii, xi) = (s * diag[c], x[c]);
                let mut r = (uii * uii + xi * xi).sqrt();
                // hypot's care only where squaring may have overflowed or underflowed.
                if !(r > 1e-150 && r < 1e150) {
                    r = uii.hypot(xi);
                }
                if r > 0.0 {
                    let inv = 1.0 / r;
                    (cos[c], sin[c]) = (uii * inv, xi * inv);
                } else {
                    (cos[c], sin[c]) = (1.0, 0.0);
                }
                (cos_s[c], sin_s[c]) = (cos[c] * s, sin[c] * s);
                diag[c] = r;
            }
            for j in i + 1..p {
                let u = &mut factor[(i * p + j) * ch..(i * p + j + 1) * ch];
                let x = &mut row[j * ch..(j + 1) * ch];
                for c in 0..ch {
                    let (a, b) = (u[c], x[c]);
                    u[c] = cos_s[c] * a + sin[c] * b;
                    x[c] = cos[c] * b - sin_s[c] * a;
                }
            }
            let z = &mut rhs[i * ch..(i + 1) * ch];
            for c in 0..ch {
                let (a, b) = (z[c], target[c]);
                z[c] = cos_s[c] * a + sin[c] * b;
                target[c] = cos[c] * b - sin_s[c] * a;
            }
        }
    }

    /// Decides per channel whether it is fitted and, if so, solves `U a = z` into its
    /// coefficients; a channel that is not gets last value, `[1, 0, ..., 0]`.
    fn refit(&mut self) {
        let (p, ch) = (self.order, self.channels);
        // The order the rows support: the leading `q x q` block of every factor is the exact
        // weighted fit of AR(q) on the same rows (lags 1..q are its first columns), so before
        // `2P` rows the fit is of the highest order `q` with `2q` rows, never zero-padded.
        let q = p.min(usize::try_from(self.rows / 2).unwrap_or(p));
        let enough_rows = q >= 1;
        let Self {
            factor,
            rhs,
            coef,
            fitted,
            target: acc,
            rotation,
            solution,
            ..
        } = self;
        let (lo, rest) = rotation.split_at_mut(ch);
        let hi = &mut rest[..ch];
        lo.fill(f64::INFINITY);
        hi.fill(0.0);
        for i in 0..q {
            let diag = &factor[(i * p + i) * ch..(i * p + i + 1) * ch];
            for c in 0..ch {
                let d = diag[c].abs();
                lo[c] = lo[c].min(d);
                hi[c] = hi[c].max(d);
            }
        }
        for c in 0..ch {
            if hi[c] < FLUSH_BELOW && hi[c] > 0.0 {
                for v in factor.iter_mut().skip(c).step_by(ch) {
                    *v = 0.0;
                }
                for v in rhs.iter_mut().skip(c).step_by(ch) {
                    *v = 0.0;
                }
                hi[c] = 0.0;
            }
            fitted[c] = enough_rows && hi[c].is_finite() && lo[c] > PIVOT_TOLERANCE * hi[c];
        }
        if !fitted.iter().any(|f| *f) {
            for c in 0..ch {
                last_value(&mut coef[c * p..(c + 1) * p]);
            }
            return;
        }
        solution.fill(0.0);
        for i in (0..q).rev() {
            acc.copy_from_slice(&rhs[i * ch..(i + 1) * ch]);
            for j in i + 1..q {
                let u = &factor[(i * p + j) * ch..(i * p + j + 1) * ch];
                let a = &solution[j * ch..(j + 1) * ch];
                for c in 0..ch {
                    acc[c] -= u[c] * a[c];
                }
            }
            let diag = &factor[(i * p + i) * ch..(i * p + i + 1) * ch];
            for c in 0..ch {
                // A channel not fitted may have zero pivots: it is solved as zero and not used.
                solution[i * ch + c] = if fitted[c] { acc[c] / diag[c] } else { 0.0 };
            }
        }
        for c in 0..ch {
            let out = &mut coef[c * p..(c + 1) * p];
            if fitted[c] {
                for i in 0..p {
                    out[i] = solution[i * ch + c];
                }
                fitted[c] = out.iter().all(|v| v.is_finite());
            }
            if !fitted[c] {
                last_value(out);
            }
        }
    }
}

/// The coefficients of last value: `[1, 0, ..., 0]`.
fn last_value(coef: &mut [f64]) {
    coef.fill(0.0);
    coef[0] = 1.0;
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
            self.update(sample);
            self.rows = self.rows.saturating_add(1);
            self.refit();
        }
        let h = self.head;
        self.past[h * ch..(h + 1) * ch].copy_from_slice(sample);
        self.past[(h + p) * ch..(h + p + 1) * ch].copy_from_slice(sample);
        self.head = (h + 1) % p;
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
        // The newest p samples, oldest first.
        let window = &self.past[self.head * ch..(self.head + p) * ch];
        if !self.is_fitted() {
            for row in out.chunks_exact_mut(ch) {
                row.copy_from_slice(&window[(p - 1) * ch..]);
            }
            return Ok(());
        }
        for c in 0..ch {
            let coef = &self.coef[c * p..(c + 1) * p];
            // The sample m steps before the newest.
            let back = |m: usize| window[(p - 1 - m) * ch + c];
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
            last_value(&mut self.coef[c * p..(c + 1) * p]);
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
