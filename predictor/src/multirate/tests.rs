//! mrP's unit tests: the period, a held sine, an AR(2) at the control rate, the noise
//! estimate, a constant channel, dropouts and huge samples, orders and reset.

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
