//! Shared by the tests: the synthetic AR(2) process whose coefficients the fits must recover.

#![allow(clippy::expect_used)]

use predictor::Predictor;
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
