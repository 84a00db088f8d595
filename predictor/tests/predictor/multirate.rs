//! mrP: the model reproduces the forecast from raw samples bit for bit, and on slow, held, noisy
//! samples of a wave-like series it forecasts the truth better than last value and rlsP.

use predictor::{forecast_from_model, Predictor, PredictorError, PredictorSpec};

use crate::common::assert_model_reproduces;

/// A deterministic standard normal (Box-Muller over a 64-bit LCG).
struct Gauss(u64);

impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// A wave-like truth: per channel three sines of 0.1-0.4 Hz at 20 Hz, std about 0.08.
fn truth(n: usize, ch: usize) -> Vec<f64> {
    let mut v = vec![0.0; n * ch];
    for k in 0..n {
        let t = k as f64 * 0.05;
        for c in 0..ch {
            let f = |hz: f64, ph: f64| (std::f64::consts::TAU * hz * t + ph + c as f64).sin();
            v[k * ch + c] = 0.07 * f(0.13 + 0.01 * c as f64, 0.0)
                + 0.05 * f(0.27, 1.0)
                + 0.03 * f(0.41 - 0.02 * c as f64, 2.0);
        }
    }
    v
}

/// What a slow sensor gives: channels below `slow` are measured every `period` steps (held,
/// with white noise of `noise` std), the others at every step with `noise / 100`.
fn sensed(truth: &[f64], ch: usize, slow: usize, period: usize, noise: f64) -> Vec<f64> {
    let mut g = Gauss(7);
    let mut out = truth.to_vec();
    let n = truth.len() / ch;
    for k in 0..n {
        for c in 0..ch {
            out[k * ch + c] = if c < slow {
                if k % period == 0 {
                    truth[k * ch + c] + noise * g.next()
                } else {
                    out[(k - 1) * ch + c]
                }
            } else {
                truth[k * ch + c] + noise / 100.0 * g.next()
            };
        }
    }
    out
}

#[test]
fn the_model_reproduces_the_forecast_from_raw_samples_bit_for_bit() {
    let ch = 6;
    let series = sensed(&truth(600, ch), ch, 3, 4, 0.04);
    let mut mr = PredictorSpec::MultiRate(6)
        .build(ch, 0)
        .expect("any window");
    let steps = 12;
    let mut out = vec![0.0; steps * ch];
    // On exactly the samples the model needs (no extra).
    let checked = assert_model_reproduces(mr.as_mut(), &series, ch, steps, 0, |k, model| {
        assert!(model.is_multi_rate());
        assert_eq!(
            model.periods_steps[0], 4.0,
            "the slow channel's period, found"
        );
        assert_eq!(model.periods_steps[5], 1.0);
        assert_eq!(
            model.history_len(),
            7 * 4 + 1,
            "order + 1 runs of the slowest channel"
        );
        // Too few samples to find the runs: refused, not guessed.
        let short = &series[(k + 1 - 5) * ch..(k + 1) * ch];
        assert!(matches!(
            forecast_from_model(model, short, steps, &mut out),
            Err(PredictorError::HistoryTooShort { .. })
        ));
    });
    assert!(checked > 500, "{checked} forecasts compared");
}

#[test]
fn on_held_noisy_samples_it_forecasts_the_truth_better_than_last_value_and_rls16() {
    let (ch, n, steps) = (3, 2400, 3);
    let truth = truth(n, ch);
    let seen = sensed(&truth, ch, 3, 4, 0.04);
    let mut preds: Vec<Box<dyn Predictor>> = ["last", "rls16", "mr6"]
        .iter()
        .map(|s| {
            s.parse::<PredictorSpec>()
                .expect("spec")
                .build(ch, 0)
                .expect("valid")
        })
        .collect();
    let mut sq = [0.0f64; 3];
    let mut out = vec![0.0; steps * ch];
    for k in 0..n - steps {
        for (i, p) in preds.iter_mut().enumerate() {
            p.observe(k as f64 * 0.05, &seen[k * ch..(k + 1) * ch])
                .expect("valid");
            p.forecast(steps, &mut out).expect("sized");
            if k >= 400 {
                for s in 0..steps {
                    for c in 0..ch {
                        let e = out[s * ch + c] - truth[(k + 1 + s) * ch + c];
                        sq[i] += e * e;
                    }
                }
            }
        }
    }
    let rms = sq.map(|s| (s / ((n - steps - 400) * steps * ch) as f64).sqrt());
    let [last, rls, mr] = rms;
    eprintln!("forecast RMS against the truth: last {last:.4}, rls16 {rls:.4}, mr6 {mr:.4}");
    assert!(
        mr < 0.8 * last && mr < 0.9 * rls,
        "forecast RMS against the truth: last {last:.4}, rls16 {rls:.4}, mr6 {mr:.4}"
    );
}

#[test]
fn bad_multi_rate_models_are_refused() {
    let mut m = predictor::LinearModel {
        order: 4,
        coefficients: vec![0.1; 16],
        periods_steps: vec![4.0],
    };
    assert_eq!(m.validate(), Ok(1));
    m.periods_steps[0] = 0.5;
    assert!(m.validate().is_err(), "a period below one step");
    m.periods_steps[0] = 4.0;
    m.coefficients.pop();
    assert!(m.validate().is_err(), "not four estimators of the order");
    m.coefficients.push(f64::NAN);
    assert!(matches!(
        m.validate(),
        Err(PredictorError::ModelNonFinite {
            channel: 0,
            index: 15
        })
    ));
    let beyond = predictor::LinearModel {
        order: 17,
        coefficients: vec![0.1; 4 * 17],
        periods_steps: vec![4.0],
    };
    assert!(beyond.validate().is_err(), "order 17: above mrP's highest");
    for order in [3, 17] {
        let e = PredictorSpec::MultiRate(order)
            .build(6, 0)
            .err()
            .expect("refused");
        assert!(e.to_string().contains("mr6"), "{e}");
    }
    assert_eq!("mr6".parse(), Ok(PredictorSpec::MultiRate(6)));
    assert_eq!(PredictorSpec::MultiRate(6).to_string(), "mr6");
}
