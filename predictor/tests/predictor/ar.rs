//! AR(p): coefficient recovery, a hand-computed forecast, the window rule and finiteness.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use predictor::{ArPredictor, Predictor, PredictorSpec};
use proptest::prelude::*;

#[test]
fn hand_computed_forecast() {
    // Window [1, 2, 3, 5], AR(2): rows 3 = 2 a1 + a2 and 5 = 3 a1 + 2 a2 give a1 = a2 = 1
    // (Fibonacci), so the forecast is 8, 13, 21.
    let mut ar = ArPredictor::new(2, 4, 1).expect("n - p >= p");
    for (t, y) in [1.0, 2.0, 3.0, 5.0].iter().enumerate() {
        ar.observe(t as f64, &[*y]).expect("valid");
    }
    let a = ar.coefficients(0).expect("full window");
    assert!(
        (a[0] - 1.0).abs() < 1e-12 && (a[1] - 1.0).abs() < 1e-12,
        "{a:?}"
    );
    let mut out = [0.0; 3];
    ar.forecast(3, &mut out).expect("sized");
    for (got, want) in out.iter().zip([8.0, 13.0, 21.0]) {
        assert!((got - want).abs() < 1e-9, "{out:?}");
    }
}

#[test]
fn recovers_the_coefficients_of_a_synthetic_ar2_process() {
    // y_k = 1.6 y_{k-1} - 0.8 y_{k-2} + e_k, e ~ N(0, 0.1^2), fixed seed.
    let window = 4000;
    let mut ar = ArPredictor::new(2, window, 2).expect("valid");
    crate::common::feed_ar2(window + 100, &mut [&mut ar]);
    for c in 0..2 {
        let a = ar.coefficients(c).expect("full");
        crate::common::assert_near_ar2(a, (0.03, 0.03), &format!("channel {c}"));
    }
}

#[test]
fn noise_free_ar2_is_forecast_exactly_on_the_reference_window() {
    let (a1, a2) = (1.9, -0.95);
    let mut ys = vec![1.0, 0.5];
    for k in 2..40 {
        let y = a1 * ys[k - 1] + a2 * ys[k - 2];
        ys.push(y);
    }
    let mut ar = ArPredictor::new(2, 12, 1).expect("valid");
    for (k, y) in ys[..30].iter().enumerate() {
        ar.observe(k as f64, &[*y]).expect("valid");
    }
    let mut out = [0.0; 5];
    ar.forecast(5, &mut out).expect("sized");
    for s in 0..5 {
        assert!(
            (out[s] - ys[30 + s]).abs() < 1e-9,
            "step {s}: {} vs {}",
            out[s],
            ys[30 + s]
        );
    }
}

#[test]
fn before_the_window_is_full_it_forecasts_the_last_value() {
    let mut ar = PredictorSpec::Ar(3).build(2, 12).expect("valid");
    let mut out = [1.0; 4];
    ar.forecast(2, &mut out).expect("sized");
    assert_eq!(out, [0.0; 4]);
    for k in 0..11 {
        ar.observe(k as f64, &[k as f64, -(k as f64)])
            .expect("valid");
    }
    ar.forecast(2, &mut out).expect("sized");
    assert_eq!(out, [10.0, -10.0, 10.0, -10.0]);
}

#[test]
fn constant_and_zero_windows_give_finite_forecasts() {
    for value in [0.0, 3.5] {
        let mut ar = ArPredictor::new(4, 12, 1).expect("valid");
        for k in 0..20 {
            ar.observe(k as f64, &[value]).expect("valid");
        }
        let mut out = [f64::NAN; 10];
        ar.forecast(10, &mut out).expect("sized");
        for v in out {
            assert!(v.is_finite());
            assert!((v - value).abs() < 1e-9, "{value}: {out:?}");
        }
    }
}

#[test]
fn rejected_samples_leave_the_window_unchanged() {
    let mut ar = ArPredictor::new(2, 4, 1).expect("valid");
    for (t, y) in [1.0, 2.0, 3.0, 5.0].iter().enumerate() {
        ar.observe(t as f64, &[*y]).expect("valid");
    }
    assert!(ar.observe(4.0, &[f64::INFINITY]).is_err());
    assert!(ar.observe(3.0, &[100.0]).is_err());
    let mut out = [0.0; 1];
    ar.forecast(1, &mut out).expect("sized");
    assert!((out[0] - 8.0).abs() < 1e-9);
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        rng_seed: proptest::test_runner::RngSeed::Fixed(3),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn forecasts_are_always_finite(
        order in 1usize..6,
        extra in 0usize..6,
        samples in proptest::collection::vec(
            prop_oneof![Just(0.0), Just(1.0), -1e6f64..1e6, -1e-9f64..1e-9], 1..40),
        steps in 1usize..25,
    ) {
        let window = 2 * order + extra;
        let mut ar = ArPredictor::new(order, window, 1).expect("valid");
        for (k, y) in samples.iter().enumerate() {
            ar.observe(k as f64, &[*y]).expect("finite");
        }
        let mut out = vec![0.0; steps];
        ar.forecast(steps, &mut out).expect("sized");
        prop_assert!(out.iter().all(|v| v.is_finite()), "{:?}", out);
    }
}
