//! `auvms predict --model rls16` against an independent computation written here from the
//! definition: at every sample t, per channel, a direct weighted least-squares fit of AR(16)
//! over the whole past (weights lambda^age, no ridge, solved by an SVD), then recursive
//! N-step forecasts. On a noisy multi-sine series, from sample 200 on, every forecast within
//! 1e-6 of the channel's standard deviation.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use nalgebra::{DMatrix, DVector};

const P: usize = 16;
const LAMBDA: f64 = 0.999;
const HORIZON: usize = 3;
const SAMPLES: usize = 400;
const DT: f64 = 0.05;

/// A noisy multi-sine, two channels, from a fixed seed (xorshift, Box-Muller).
fn series() -> Vec<[f64; 2]> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut uniform = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let mut normal = || {
        let (u1, u2) = (uniform(), uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    (0..SAMPLES)
        .map(|i| {
            let t = i as f64 * DT;
            let a = 0.3 * (0.9 * t).sin() + 0.2 * (2.3 * t + 0.4).sin() + 0.1 * (5.1 * t).cos();
            let b = 0.05 * (1.7 * t + 1.0).sin() + 0.02 * (3.9 * t).sin();
            [a + 0.01 * normal(), b + 0.003 * normal()]
        })
        .collect()
}

/// The forecasts of `y[..=t]`: AR(P) by weighted least squares over every row with P real
/// lags, weight lambda^(t - i) for the row of target i, then the recursion.
fn reference_forecast(y: &[f64], t: usize) -> [f64; HORIZON] {
    let rows: Vec<usize> = (P..=t).collect();
    let a = DMatrix::from_fn(rows.len(), P, |r, j| {
        let i = rows[r];
        LAMBDA.powi((t - i) as i32).sqrt() * y[i - 1 - j]
    });
    let b = DVector::from_fn(rows.len(), |r, _| {
        let i = rows[r];
        LAMBDA.powi((t - i) as i32).sqrt() * y[i]
    });
    let coef = a.svd(true, true).solve(&b, 1e-300).expect("solvable");
    let mut hist: Vec<f64> = y[..=t].to_vec();
    let mut out = [0.0; HORIZON];
    for o in out.iter_mut() {
        let n = hist.len();
        *o = (0..P).map(|j| coef[j] * hist[n - 1 - j]).sum();
        hist.push(*o);
    }
    out
}

#[test]
fn predict_rls16_agrees_with_a_direct_weighted_least_squares_fit() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("multisine.csv");
    let output = dir.path().join("forecasts.csv");
    let data = series();
    let mut csv = String::from("t,a,b\n");
    for (i, r) in data.iter().enumerate() {
        csv += &format!("{},{:e},{:e}\n", i as f64 * DT, r[0], r[1]);
    }
    std::fs::write(&input, csv).unwrap();
    common::auvms_ok(&[
        "predict",
        "--model",
        "rls16",
        "--horizon",
        &HORIZON.to_string(),
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&output).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,step,a,b"));
    // (t index, step) -> [a, b]
    let mut got = std::collections::HashMap::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let t: f64 = f[0].parse().unwrap();
        let k = (t / DT).round() as usize;
        let s: usize = f[1].parse().unwrap();
        got.insert(
            (k, s),
            [f[2].parse::<f64>().unwrap(), f[3].parse::<f64>().unwrap()],
        );
    }
    let mut checked = 0;
    for c in 0..2 {
        let y: Vec<f64> = data.iter().map(|r| r[c]).collect();
        let mean = y.iter().sum::<f64>() / y.len() as f64;
        let std = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64).sqrt();
        let mut worst = 0.0f64;
        for t in 200..SAMPLES {
            let want = reference_forecast(&y, t);
            for (s, w) in want.iter().enumerate() {
                let g = got[&(t, s + 1)][c];
                worst = worst.max((g - w).abs() / std);
                checked += 1;
            }
        }
        println!("channel {c}: worst |auvms - reference| = {worst:.3e} of its std");
        assert!(worst <= 1e-6, "channel {c}: {worst:e} of its std");
    }
    assert_eq!(checked, 2 * 200 * HORIZON);
}
