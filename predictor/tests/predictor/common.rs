//! Shared by the tests: the synthetic AR(2) process whose coefficients the fits must recover,
//! and the model contract's check.

#![allow(clippy::expect_used)]

use predictor::{forecast_from_model, LinearModel, Predictor};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// The coefficients of the process: y_k = 1.6 y_{k-1} - 0.8 y_{k-2} + e_k.
pub const AR2: (f64, f64) = (1.6, -0.8);

/// Feeds `n` samples of the process (e ~ N(0, 0.1^2), fixed seed) at 20 Hz to each of
/// `predictors`, as two channels: the process, and the same scaled by 10 (the fit is per
/// channel and scale-free).
pub fn feed_ar2(n: usize, predictors: &mut [&mut dyn Predictor]) {
    let (a1, a2) = AR2;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let noise = Normal::new(0.0, 0.1).expect("valid sigma");
    let (mut y1, mut y2) = (0.0, 0.0);
    for k in 0..n {
        let y = a1 * y1 + a2 * y2 + noise.sample(&mut rng);
        let t = k as f64 * 0.05;
        for p in predictors.iter_mut() {
            p.observe(t, &[y, 10.0 * y]).expect("valid");
        }
        (y2, y1) = (y1, y);
    }
}

/// The first two coefficients `a` of a fit are within `tol` of the process's.
#[track_caller]
pub fn assert_near_ar2(a: &[f64], tol: (f64, f64), what: &str) {
    let (a1, a2) = AR2;
    assert!(
        (a[0] - a1).abs() < tol.0 && (a[1] - a2).abs() < tol.1,
        "{what}: {a:?}"
    );
}

/// Feeds `series` (`ch` channels, row-major, 20 Hz) to `pred` and, after every sample it has
/// a model for, checks that `forecast_from_model` on its newest `history_len() + extra` raw
/// samples (more than needed with `extra > 0`) gives its own forecast of `steps` bit for bit;
/// `each(k, model)` checks more of each model. Returns the forecasts compared, over half.
pub fn assert_model_reproduces(
    pred: &mut dyn Predictor,
    series: &[f64],
    ch: usize,
    steps: usize,
    extra: usize,
    mut each: impl FnMut(usize, &LinearModel),
) -> usize {
    let n = series.len() / ch;
    let mut own = vec![0.0; steps * ch];
    let mut from_model = vec![0.0; steps * ch];
    let mut checked = 0;
    for k in 0..n {
        pred.observe(k as f64 * 0.05, &series[k * ch..(k + 1) * ch])
            .expect("valid");
        pred.forecast(steps, &mut own).expect("sized");
        let Some(model) = pred.model() else {
            assert!(!pred.is_fitted());
            continue;
        };
        assert!(pred.is_fitted());
        assert_eq!(model.channels(), ch);
        let from = (k + 1).saturating_sub(model.history_len() + extra);
        forecast_from_model(
            &model,
            &series[from * ch..(k + 1) * ch],
            steps,
            &mut from_model,
        )
        .expect("valid");
        for (a, b) in own.iter().zip(&from_model) {
            assert_eq!(a.to_bits(), b.to_bits(), "{} at k = {k}", pred.spec());
        }
        each(k, &model);
        checked += 1;
    }
    assert!(
        checked > n / 2,
        "{}: {checked} forecasts compared",
        pred.spec()
    );
    checked
}
