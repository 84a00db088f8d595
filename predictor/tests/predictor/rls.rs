//! rlsP: coefficient recovery, agreement with a direct weighted least squares written from the
//! definition, last value before 2P rows, stability on the real Morro Bay series, the forgetting
//! factor's range, the spec's spelling and the model contract.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use crate::common::assert_model_reproduces;
use predictor::{
    forecast_from_model, ArPredictor, ForecastGuard, GuardParams, MinNormLstsq, Predictor,
    PredictorError, PredictorParams, PredictorSpec, RlsPredictor,
};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// `n` samples of `channels` noisy multi-sines at 20 Hz (row-major), fixed seed.
fn noisy_multisine(n: usize, channels: usize, seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.02).expect("valid sigma");
    let tau = 2.0 * std::f64::consts::PI;
    let mut out = Vec::with_capacity(n * channels);
    for k in 0..n {
        let t = k as f64 * 0.05;
        for c in 0..channels {
            let cf = c as f64;
            let y = 0.3 * (tau * t / (2.5 + 0.3 * cf) + cf).sin()
                + 0.15 * (tau * t / (3.7 + 0.2 * cf) + 0.5).sin()
                + 0.05 * (tau * t / (7.0 - 0.5 * cf)).cos()
                + noise.sample(&mut rng);
            out.push(y);
        }
    }
    out
}

#[test]
fn recovers_the_coefficients_of_a_synthetic_ar2_process() {
    // y_k = 1.6 y_{k-1} - 0.8 y_{k-2} + e_k, e ~ N(0, 0.1^2), fixed seed; rls2 with no
    // forgetting over 5000 samples and rls4 (whose extra coefficients must come out near zero)
    // with the default forgetting. Channel 1 is the same process scaled by 10.
    let mut rls2 = RlsPredictor::new(2, 2, 1.0).expect("valid");
    let mut rls4 = RlsPredictor::new(4, 2, 0.999).expect("valid");
    crate::common::feed_ar2(5000, &mut [&mut rls2, &mut rls4]);
    for c in 0..2 {
        let a = rls2.coefficients(c).expect("fitted");
        crate::common::assert_near_ar2(a, (0.03, 0.03), &format!("rls2 channel {c}"));
        let a = rls4.coefficients(c).expect("fitted");
        crate::common::assert_near_ar2(a, (0.1, 0.15), &format!("rls4 channel {c}"));
        assert!(
            a[2].abs() < 0.15 && a[3].abs() < 0.1,
            "rls4 channel {c}: {a:?}"
        );
    }
    // The scaled channel gives the same coefficients: the fit is per channel and scale-free.
    let (a, b) = (rls2.coefficients(0).unwrap(), rls2.coefficients(1).unwrap());
    assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
}

/// The forecast of a direct weighted least squares over the whole past: rows `j = p..=k` of
/// channel `c` (target `y_j`, regressors `y_{j-1}, ..., y_{j-p}`) weighted `lambda^(k-j)`,
/// solved by the one-sided Jacobi SVD on `sqrt(weight)`-scaled rows (not QR, not normal
/// equations), then the recursion written out again here.
fn reference_forecast(
    series: &[f64],
    channels: usize,
    c: usize,
    k: usize,
    p: usize,
    lambda: f64,
    steps: usize,
) -> Vec<f64> {
    reference_forecast_of_order(series, channels, c, k, p, p, lambda, steps)
}

/// [`reference_forecast`] of an AR(`q`), `q <= p`, on the rows that have `p` lags (`j =
/// p..=k`), as the start-up fit is.
#[allow(clippy::too_many_arguments)]
fn reference_forecast_of_order(
    series: &[f64],
    channels: usize,
    c: usize,
    k: usize,
    p: usize,
    q: usize,
    lambda: f64,
    steps: usize,
) -> Vec<f64> {
    let y = |j: usize| series[j * channels + c];
    let rows = k + 1 - p;
    let mut solver = MinNormLstsq::new(rows, q);
    let mut target = vec![0.0; rows];
    {
        let design = solver.design_mut();
        for (r, j) in (p..=k).enumerate() {
            let w = lambda.powi((k - j) as i32).sqrt();
            target[r] = w * y(j);
            for i in 0..q {
                design[i * rows + r] = w * y(j - 1 - i);
            }
        }
    }
    let mut a = vec![0.0; q];
    let rank = solver.solve(&target, &mut a);
    assert_eq!(rank, q, "the reference system is full rank at k = {k}");
    let mut hist: Vec<f64> = (k + 1 - p..=k).map(y).collect();
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let n = hist.len();
        let f: f64 = (0..q).map(|i| a[i] * hist[n - 1 - i]).sum();
        hist.push(f);
        out.push(f);
    }
    out
}

#[test]
fn agrees_with_a_direct_weighted_least_squares_over_the_whole_past() {
    let (n, ch, steps) = (520, 3, 10);
    let series = noisy_multisine(n, ch, 11);
    let std: Vec<f64> = (0..ch)
        .map(|c| {
            let m = (0..n).map(|k| series[k * ch + c]).sum::<f64>() / n as f64;
            let v = (0..n)
                .map(|k| (series[k * ch + c] - m).powi(2))
                .sum::<f64>()
                / n as f64;
            v.sqrt()
        })
        .collect();
    for (p, lambda) in [(4, 0.98), (8, 0.999), (16, 0.999), (6, 1.0)] {
        let mut rls = RlsPredictor::new(p, ch, lambda).expect("valid");
        let mut out = vec![0.0; steps * ch];
        let mut worst: f64 = 0.0;
        for k in 0..n {
            rls.observe(k as f64 * 0.05, &series[k * ch..(k + 1) * ch])
                .expect("valid");
            if k < 200 {
                continue;
            }
            assert!(rls.is_fitted(), "rls{p} fitted at k = {k}");
            rls.forecast(steps, &mut out).expect("sized");
            for c in 0..ch {
                assert!(rls.is_channel_fitted(c));
                let want = reference_forecast(&series, ch, c, k, p, lambda, steps);
                for s in 0..steps {
                    let err = (out[s * ch + c] - want[s]).abs() / std[c];
                    worst = worst.max(err);
                    assert!(
                        err <= 1e-6,
                        "rls{p} lambda {lambda} k {k} channel {c} step {s}: {} vs {} \
                         ({err:e} std)",
                        out[s * ch + c],
                        want[s]
                    );
                }
            }
        }
        println!("rls{p} lambda {lambda}: worst difference {worst:.1e} std");
    }
}

#[test]
fn starts_on_last_value_then_fits_the_highest_order_its_rows_support() {
    let (p, ch, steps) = (4, 6, 3);
    let series = noisy_multisine(40, ch, 3);
    // Differences are judged against each channel's standard deviation.
    let std: Vec<f64> = (0..ch)
        .map(|c| {
            let v: Vec<f64> = (0..40).map(|k| series[k * ch + c]).collect();
            let m = v.iter().sum::<f64>() / 40.0;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 40.0).sqrt()
        })
        .collect();
    let mut rls = PredictorSpec::Rls(p).build(ch, 0).expect("any window");
    let mut out = vec![1.0; steps * ch];
    rls.forecast(steps, &mut out).expect("sized");
    assert_eq!(out, vec![0.0; steps * ch], "zero before any sample");
    // A row exists once p past samples are there: after k + 1 samples there are k + 1 - p
    // rows. With fewer than 2 rows there is no fit: last value.
    for k in 0..p + 1 {
        let sample = &series[k * ch..(k + 1) * ch];
        rls.observe(k as f64, sample).expect("valid");
        assert!(!rls.is_fitted(), "not fitted after {} samples", k + 1);
        assert!(rls.model().is_none());
        rls.forecast(steps, &mut out).expect("sized");
        for row in out.chunks_exact(ch) {
            assert_eq!(row, sample, "last value after {} samples", k + 1);
        }
    }
    // Then the exact weighted fit of AR(q), q = min(p, rows / 2), on the same rows (never a
    // zero-padded row), up to the full order at 2p rows.
    for k in p + 1..40 {
        rls.observe(k as f64, &series[k * ch..(k + 1) * ch])
            .expect("valid");
        let rows = k + 1 - p;
        let q = p.min(rows / 2);
        assert!(rls.is_fitted(), "fitted on {rows} rows");
        let model = rls.model().expect("a model");
        for c in 0..ch {
            let coef = model.channel(c).expect("every channel");
            assert!(
                coef[q..].iter().all(|a| *a == 0.0),
                "order {q} at {rows} rows: {coef:?}"
            );
        }
        rls.forecast(steps, &mut out).expect("sized");
        for c in 0..ch {
            let want = reference_forecast_of_order(&series, ch, c, k, p, q, 0.999, steps);
            for s in 0..steps {
                let err = (out[s * ch + c] - want[s]).abs() / std[c];
                assert!(err <= 1e-6, "k {k} (q {q}) channel {c} step {s}: {err:e}");
            }
        }
    }

    // The counts with the concrete type: the full order is the channel's own at 2p rows.
    let mut r = RlsPredictor::new(p, 1, 0.999).expect("valid");
    for k in 0..p + 2 {
        assert!(!r.is_channel_fitted(0));
        assert_eq!(r.rows(), k.saturating_sub(p) as u64);
        r.observe(k as f64, &[series[k * ch]]).expect("valid");
    }
    assert_eq!(r.rows(), 2);
    assert!(r.is_channel_fitted(0));
}

#[test]
fn rejected_samples_leave_the_fit_unchanged() {
    let series = noisy_multisine(100, 2, 5);
    let mut rls = RlsPredictor::new(3, 2, 0.99).expect("valid");
    for k in 0..100 {
        rls.observe(k as f64, &series[k * 2..k * 2 + 2])
            .expect("valid");
    }
    let before = rls.model().expect("fitted");
    let mut out0 = [0.0; 8];
    rls.forecast(4, &mut out0).expect("sized");
    assert!(matches!(
        rls.observe(100.0, &[f64::NAN, 0.0]),
        Err(PredictorError::NonFinite { channel: 0, .. })
    ));
    assert!(matches!(
        rls.observe(99.0, &[0.0, 0.0]),
        Err(PredictorError::NotIncreasing { .. })
    ));
    assert!(matches!(
        rls.observe(100.0, &[0.0]),
        Err(PredictorError::ChannelMismatch { .. })
    ));
    let mut out1 = [0.0; 8];
    rls.forecast(4, &mut out1).expect("sized");
    assert_eq!(out0, out1);
    assert_eq!(rls.model().expect("fitted"), before);
    assert_eq!(rls.rows(), 97);
}

#[test]
fn bad_forgetting_factors_are_refused() {
    for bad in [
        0.0,
        -0.5,
        1.0 + 1e-12,
        2.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ] {
        let want = PredictorError::Forgetting { value: bad };
        let got = RlsPredictor::new(8, 6, bad).expect_err("refused");
        // NaN != NaN: compare the message.
        assert_eq!(got.to_string(), want.to_string(), "{bad}");
        assert!(got.to_string().contains("outside (0, 1]"), "{got}");
        let params = PredictorParams {
            window: 12,
            forgetting: bad,
        };
        assert!(
            PredictorSpec::Rls(8).build_with(6, &params).is_err(),
            "{bad}"
        );
        assert!(
            PredictorSpec::Rls(8).check_params(&params).is_err(),
            "{bad}"
        );
        // A spec that does not read the forgetting factor does not check it.
        assert!(PredictorSpec::Ar(2).build_with(6, &params).is_ok(), "{bad}");
    }
    for good in [1.0, 0.999, 0.5, 1e-6] {
        let r = RlsPredictor::new(8, 6, good).expect("accepted");
        assert_eq!(r.forgetting(), good);
    }
}

#[test]
fn the_rls16_spec_round_trips() {
    let spec: PredictorSpec = "rls16".parse().expect("valid");
    assert_eq!(spec, PredictorSpec::Rls(16));
    assert_eq!(spec.to_string(), "rls16");
    assert_eq!(spec.order(), Some(16));
    assert_eq!(spec.to_string().parse::<PredictorSpec>(), Ok(spec));
    let de: PredictorSpec = serde::Deserialize::deserialize(serde::de::IntoDeserializer::<
        serde::de::value::Error,
    >::into_deserializer("rls16"))
    .expect("deserializes");
    assert_eq!(de, spec);
    let built = spec.build(6, 12).expect("valid");
    assert_eq!(built.spec(), spec);
    assert_eq!(built.channels(), 6);
    assert!(spec.check_window(0).is_ok(), "rlsP has no window rule");
    let e = "rls".parse::<PredictorSpec>().expect_err("no order");
    assert!(e.to_string().contains("rlsP"), "{e}");
}

#[test]
fn the_model_reproduces_the_forecast_bit_for_bit() {
    let ch = 6;
    let mut series = noisy_multisine(400, ch, 21);
    // A channel that is exactly zero throughout: rls gives it last value inside its model.
    for k in 0..400 {
        series[k * ch + 5] = 0.0;
    }
    let mut ar = ArPredictor::new(3, 12, ch).expect("valid");
    assert_model_reproduces(&mut ar, &series, ch, 20, 3, |_, _| {});
    let mut rls = RlsPredictor::new(16, ch, 0.999).expect("valid");
    assert_model_reproduces(&mut rls, &series, ch, 20, 3, |_, _| {});
    assert_eq!(rls.fitted_channels(), 5);
    let m = rls.model().expect("fitted");
    assert_eq!(m.channel(5).expect("channel 5")[0], 1.0);
    let mut rls2 = PredictorSpec::Rls(2)
        .build_with(ch, &PredictorParams::default())
        .expect("valid");
    assert_model_reproduces(rls2.as_mut(), &series, ch, 5, 3, |_, _| {});
    // model_into reuses the buffer and agrees with model().
    let mut into = predictor::LinearModel::default();
    assert!(rls.model_into(&mut into));
    assert_eq!(into, m);
    // As a `&[[f64; 6]]`.
    let rows: Vec<[f64; 6]> = series
        .chunks_exact(6)
        .map(|r| r.try_into().expect("6"))
        .collect();
    let mut a = [0.0; 12];
    let mut b = [0.0; 12];
    rls.forecast(2, &mut a).expect("sized");
    forecast_from_model(&m, rows.as_flattened(), 2, &mut b).expect("valid");
    assert_eq!(a, b);
}

/// The shared data directory beside the project, or `None` (with the reason printed) when the
/// file is not there; under `CI=true` a missing file fails instead.
fn shared_data(name: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(name);
    if path.is_file() {
        return Some(path);
    }
    let msg = format!(
        "{name} not found in the shared data directory ({}): the real-series test needs it",
        path.display()
    );
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true: {msg}");
    }
    eprintln!("skipping: {msg}");
    None
}

/// Reads a `t,u,v,w,p,q,r` motion file: times and row-major samples of 6 channels.
fn read_motion_csv(path: &Path) -> (Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(path).expect("readable");
    let (mut t, mut x) = (Vec::new(), Vec::new());
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(',')
            .map(|f| {
                f.trim()
                    .parse()
                    .unwrap_or_else(|e| panic!("line {}: {e}", i + 1))
            })
            .collect();
        assert_eq!(v.len(), 7, "line {}", i + 1);
        t.push(v[0]);
        x.extend_from_slice(&v[1..]);
    }
    (t, x)
}

/// One-step RMSE per channel over the whole series (every forecast made after the first
/// sample), checking that every forecast of `steps` steps is finite; also the guard's trips.
fn one_step_rmse(pred: &mut dyn Predictor, t: &[f64], x: &[f64], steps: usize) -> ([f64; 6], u64) {
    let mut out = vec![0.0; steps * 6];
    let mut sq = [0.0; 6];
    let mut guard = ForecastGuard::new(6, GuardParams::default()).expect("valid");
    for k in 0..t.len() - 1 {
        pred.observe(t[k], &x[k * 6..(k + 1) * 6]).expect("valid");
        guard.observe(t[k], &x[k * 6..(k + 1) * 6]).expect("valid");
        pred.forecast(steps, &mut out).expect("sized");
        assert!(
            out.iter().all(|v| v.is_finite()),
            "{}: non-finite forecast at t = {} s",
            pred.spec(),
            t[k]
        );
        for c in 0..6 {
            sq[c] += (out[c] - x[(k + 1) * 6 + c]).powi(2);
        }
        let mut guarded = out.clone();
        let _ = guard.check(steps, &mut guarded).expect("sized");
    }
    let n = (t.len() - 1) as f64;
    (sq.map(|s| (s / n).sqrt()), guard.trips())
}

#[test]
fn rls16_is_stable_and_beats_last_value_on_the_morro_bay_series() {
    let Some(path) = shared_data("morro-bay-small-vehicle.csv") else {
        return;
    };
    let (t, x) = read_motion_csv(&path);
    assert!(t.len() > 30_000, "{} samples", t.len());
    let steps = 5;
    let mut rls = PredictorSpec::Rls(16)
        .build_with(
            6,
            &PredictorParams {
                window: 0,
                forgetting: 0.999,
            },
        )
        .expect("valid");
    let (rls_rmse, rls_trips) = one_step_rmse(rls.as_mut(), &t, &x, steps);
    let mut last = PredictorSpec::Last.build(6, 12).expect("valid");
    let (last_rmse, _) = one_step_rmse(last.as_mut(), &t, &x, steps);
    let mut ar2 = PredictorSpec::Ar(2).build(6, 12).expect("valid");
    let (ar2_rmse, ar2_trips) = one_step_rmse(ar2.as_mut(), &t, &x, steps);
    println!(
        "one-step RMSE over {} samples (u v w m/s, p q r rad/s):",
        t.len()
    );
    for (name, r) in [
        ("rls16", rls_rmse),
        ("last", last_rmse),
        ("ar2 w12", ar2_rmse),
    ] {
        println!(
            "  {name:8} {}",
            r.iter()
                .map(|v| format!("{v:.3e}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    println!("guard trips ({steps}-step forecasts): rls16 {rls_trips}, ar2 w12 {ar2_trips}");

    // Spot checks against the direct weighted least squares over the whole past, on data whose
    // weighted normal equations have condition numbers of 1e10 to 1e12.
    let mut rls = RlsPredictor::new(16, 6, 0.999).expect("valid");
    let checks = [1_000, 12_000, t.len() - 2];
    let mut out = vec![0.0; steps * 6];
    let mut worst: f64 = 0.0;
    let std: Vec<f64> = (0..6)
        .map(|c| {
            let n = t.len() as f64;
            let m = (0..t.len()).map(|k| x[k * 6 + c]).sum::<f64>() / n;
            ((0..t.len())
                .map(|k| (x[k * 6 + c] - m).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
        })
        .collect();
    for k in 0..=checks[2] {
        rls.observe(t[k], &x[k * 6..(k + 1) * 6]).expect("valid");
        if !checks.contains(&k) {
            continue;
        }
        rls.forecast(steps, &mut out).expect("sized");
        for c in 0..6 {
            let want = reference_forecast(&x, 6, c, k, 16, 0.999, steps);
            for s in 0..steps {
                let err = (out[s * 6 + c] - want[s]).abs() / std[c];
                worst = worst.max(err);
                assert!(err <= 1e-6, "k {k} channel {c} step {s}: {err:e} std");
            }
        }
    }
    println!("against the direct weighted least squares at k = {checks:?}: worst {worst:.1e} std");
    for c in 0..6 {
        assert!(
            rls_rmse[c] < last_rmse[c],
            "channel {c}: rls16 {} vs last {}",
            rls_rmse[c],
            last_rmse[c]
        );
    }
}
