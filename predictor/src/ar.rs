//! Per-channel AR(p) with no intercept, refit on a moving window (the paper's eqs. 2-3).

use crate::lstsq::MinNormLstsq;
use crate::model::recurse_channel;
use crate::{check_buffer, check_sample, LinearModel, Predictor, PredictorError, PredictorSpec};

/// Per-channel AR(p): `y_k = sum_i a_i y_{k-i}`, with `a` the minimum-norm least-squares fit
/// over the `n - p` regression rows of the newest `n` samples, refit at every observation.
#[derive(Debug, Clone)]
pub struct ArPredictor {
    order: usize,
    window: usize,
    channels: usize,
    /// Ring of the newest `window` samples, `window x channels`.
    ring: Vec<f64>,
    /// Index in `ring` (in samples) where the next sample goes.
    head: usize,
    /// Samples seen, saturating at `window`.
    count: usize,
    last_t: Option<f64>,
    /// Coefficients, `channels x order`; `coef[c * order + i]` multiplies `y_{k-1-i}`.
    coef: Vec<f64>,
    solver: MinNormLstsq,
    /// One channel of the window, oldest first.
    series: Vec<f64>,
}

impl ArPredictor {
    /// An AR(`order`) predictor over a window of `window` samples for `channels` channels.
    /// The window must give at least as many regression rows as coefficients:
    /// `window - order >= order`.
    pub fn new(order: usize, window: usize, channels: usize) -> Result<Self, PredictorError> {
        if order == 0 {
            return Err(PredictorError::UnknownSpec("ar0".into()));
        }
        PredictorSpec::Ar(order).check_window(window)?;
        Ok(Self {
            order,
            window,
            channels,
            ring: vec![0.0; window * channels],
            head: 0,
            count: 0,
            last_t: None,
            coef: vec![0.0; channels * order],
            solver: MinNormLstsq::new(window - order, order),
            series: vec![0.0; window],
        })
    }

    /// The fitted coefficients of channel `c` (`[a_1, ..., a_p]`), once the window is full.
    pub fn coefficients(&self, c: usize) -> Option<&[f64]> {
        (self.count >= self.window && c < self.channels)
            .then(|| &self.coef[c * self.order..(c + 1) * self.order])
    }

    /// Whether the window is full (before that the forecast is the last value).
    pub fn is_ready(&self) -> bool {
        self.count >= self.window
    }

    fn refit(&mut self) {
        let (n, p, ch) = (self.window, self.order, self.channels);
        let rows = n - p;
        for c in 0..ch {
            // Oldest sample sits at `head` once the ring is full.
            for (i, s) in self.series.iter_mut().enumerate() {
                *s = self.ring[((self.head + i) % n) * ch + c];
            }
            let design = self.solver.design_mut();
            for j in 0..p {
                for r in 0..rows {
                    design[j * rows + r] = self.series[p + r - 1 - j];
                }
            }
            let coef = &mut self.coef[c * p..(c + 1) * p];
            self.solver.solve(&self.series[p..], coef);
        }
    }
}

impl Predictor for ArPredictor {
    fn spec(&self) -> PredictorSpec {
        PredictorSpec::Ar(self.order)
    }

    fn channels(&self) -> usize {
        self.channels
    }

    fn observe(&mut self, t_secs: f64, sample: &[f64]) -> Result<(), PredictorError> {
        check_sample(self.channels, self.last_t, t_secs, sample)?;
        let ch = self.channels;
        self.ring[self.head * ch..(self.head + 1) * ch].copy_from_slice(sample);
        self.head = (self.head + 1) % self.window;
        self.count = (self.count + 1).min(self.window);
        self.last_t = Some(t_secs);
        if self.count >= self.window {
            self.refit();
        }
        Ok(())
    }

    fn forecast(&mut self, steps: usize, out: &mut [f64]) -> Result<(), PredictorError> {
        let ch = self.channels;
        check_buffer(ch, steps, out)?;
        let (n, p) = (self.window, self.order);
        if self.count == 0 {
            out.fill(0.0);
            return Ok(());
        }
        let newest = (self.head + n - 1) % n;
        if self.count < n {
            for row in out.chunks_exact_mut(ch) {
                row.copy_from_slice(&self.ring[newest * ch..(newest + 1) * ch]);
            }
            return Ok(());
        }
        let (ring, head) = (&self.ring, self.head);
        for c in 0..ch {
            let coef = &self.coef[c * p..(c + 1) * p];
            // The sample m steps before the newest.
            let back = |m: usize| ring[((head + n - 1 - m) % n) * ch + c];
            recurse_channel(coef, c, ch, steps, back, out);
        }
        Ok(())
    }

    fn reset(&mut self) {
        self.ring.fill(0.0);
        self.coef.fill(0.0);
        self.head = 0;
        self.count = 0;
        self.last_t = None;
    }

    fn is_fitted(&self) -> bool {
        self.is_ready()
    }

    fn model(&self) -> Option<LinearModel> {
        let mut m = LinearModel::default();
        self.model_into(&mut m).then_some(m)
    }

    fn model_into(&self, into: &mut LinearModel) -> bool {
        if !self.is_ready() {
            return false;
        }
        into.set(self.order, &self.coef);
        true
    }
}
