//! Sensing (`[sensing]`, `--sensing`): a lockstep `up` under the small ROV's preset, with the
//! predictor made for it (`mr6`, its own process, its forecasts over the bus), is the
//! in-process sweep under it, bit for bit, and the samples it recorded hold the preset's
//! statistics against the truth (the same sea recorded with exact sensing): the noise's
//! deviation within 5 %, the rate exact, the delay within one control period of the latency;
//! `report` scores its forecasts against the samples and against the truth they measured.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::time::Duration;

use auvms::lab::closed_loop::{self, RunSpec};
use auvms::scenario::{Scenario, SensingPreset};

use crate::common::{self, bus::built_in_sea, recorded, up::Up};

const SECS: u32 = 60;
const DT: f64 = 0.05;

/// The recorded samples of a lockstep `up --sensing PRESET`, by step, and its `--json`.
fn lockstep(dir: &std::path::Path, preset: &str) -> (Vec<[f64; 6]>, serde_json::Value) {
    let robot = format!("sensing-{preset}");
    let rec = dir.join(format!("{preset}.mcap"));
    let m = Up::new(&robot)
        .lockstep()
        .duration(SECS)
        .record(&rec)
        .json(&dir.join(format!("{preset}.json")))
        .args(&["--sensing", preset, "--predictor", "mr6", "--horizon", "3"])
        .run_within(Duration::from_secs(120), "lockstep up --sensing");
    let bytes = std::fs::read(&rec).unwrap();
    let mut samples: Vec<protocol::Disturbance> =
        recorded(&bytes, &format!("auvms/{robot}/disturbance"));
    samples.retain(|d| d.nu.is_some());
    samples.sort_by_key(|d| d.sample_step);
    samples.dedup_by_key(|d| d.sample_step);
    let first = samples[0].sample_step.unwrap();
    let by_step: Vec<[f64; 6]> = samples.iter().map(|d| d.nu.unwrap()).collect();
    assert!(
        samples
            .iter()
            .enumerate()
            .all(|(i, d)| d.sample_step == Some(first + i as u64)),
        "{preset}: one sample per step"
    );
    // Exact sensing has a sample from step 0; a late group's first one comes later.
    let mut v = vec![[f64::NAN; 6]; first as usize];
    v.extend(by_step);
    (v, m)
}

fn std_of(x: &[f64]) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

#[test]
fn a_lockstep_up_under_rov_dvl_is_the_sweep_and_its_samples_hold_the_presets_statistics() {
    let _serial = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let (truth, _) = lockstep(dir.path(), "exact");
    let (measured, m) = lockstep(dir.path(), "rov-dvl");

    // The run is the in-process sweep under the same sensing, bit for bit.
    let mut scn = Scenario::reference();
    scn.timing.duration_secs = SECS as f64;
    scn.sensing = SensingPreset::RovDvl.section();
    let sweep = closed_loop::run(
        &scn,
        &built_in_sea(&scn, scn.disturbance.seed, SECS as f64),
        RunSpec::new("mr6".parse().unwrap(), 3),
        false,
        |_| {},
    )
    .unwrap()
    .metrics;
    common::assert_same_figures(&m, &common::figures_of(&sweep), "up vs sweep, rov-dvl");

    let preset = SensingPreset::RovDvl.section();
    let l = preset.linear;
    // Linear: one measurement every 1 / rate_hz s (4 steps at 5 Hz), held.
    let every = (1.0 / l.rate_hz / DT).round() as usize;
    let mut residuals = Vec::new();
    let steps = truth.len().min(measured.len());
    for j in 0..steps {
        // The measurement this step holds reads the step of the last measurement time.
        let read = (j / every) * every;
        let holds = |a: &[f64; 6], b: &[f64; 6]| (0..3).all(|i| a[i] == b[i]);
        if j % every != 0 {
            continue;
        }
        // The first sample step at which the measurement of step `read` is held: it must
        // differ from the sample before it (a new measurement) and stay for `every` steps.
        let Some(s) = (read..steps).find(|&s| {
            s > 0 && !measured[s][0].is_nan() && !holds(&measured[s], &measured[s - 1])
                || (s == 0 && !measured[0][0].is_nan())
        }) else {
            break;
        };
        if s + every > steps {
            break;
        }
        assert!(
            (s..s + every).all(|t| holds(&measured[t], &measured[s])),
            "step {read}: held for {every} steps from {s}"
        );
        // Published at step s + 1 (the sample of step s), measured at read * dt: the delay is
        // the latency rounded up to the grid, never a period more.
        let delay = (s + 1) as f64 * DT - read as f64 * DT;
        assert!(
            delay >= l.latency_secs - 1e-9 && delay <= l.latency_secs + DT + 1e-9,
            "step {read}: published {delay} s after it was measured"
        );
        for i in 0..3 {
            residuals.push(measured[s][i] - truth[read][i]);
        }
    }
    assert!(
        residuals.len() > 800,
        "{} linear residuals",
        residuals.len()
    );
    let want = l.noise_std_m_s[0];
    let got = std_of(&residuals);
    println!("linear noise: {got} m/s against {want}");
    assert!(
        (got - want).abs() <= 0.05 * want,
        "linear noise {got} against {want}"
    );

    // Angular: at the control rate, the latency under a period: each step's own, noisy.
    let a = preset.angular;
    // (No sample at all before the linear group's first measurement is available.)
    let residuals: Vec<f64> = (0..steps)
        .filter(|&j| !measured[j][3].is_nan())
        .flat_map(|j| (3..6).map(move |i| (j, i)))
        .map(|(j, i)| measured[j][i] - truth[j][i])
        .collect();
    let want = a.noise_std_rad_s[0];
    let got = std_of(&residuals);
    println!("angular noise: {got} rad/s against {want}");
    assert!(
        (got - want).abs() <= 0.05 * want,
        "angular noise {got} against {want}"
    );

    shadow_scores_say_both(dir.path(), &truth, &measured);
    a_recording_is_replayed_as_it_was_sensed(dir.path());
}

/// `evaluate` replays the recorded samples as they are, although the recording's configuration
/// has `rov-dvl`: its figures are `sweep --motion` of the recording under exact sensing, to the
/// last digit, and not those of the samples sensed again.
fn a_recording_is_replayed_as_it_was_sensed(dir: &std::path::Path) {
    let rec = dir.join("rov-dvl.mcap");
    let rec = rec.to_str().unwrap();
    let last = |v: serde_json::Value| -> f64 {
        v.as_array()
            .unwrap()
            .iter()
            .find(|r| r["predictor"] == "last")
            .expect("a row of last")["pos_mean_mm"]
            .as_f64()
            .unwrap()
    };
    let run = |args: &[&str], name: &str| last(common::auvms_json(args, &dir.join(name)));
    let base = ["--predictors", "last", "--horizons", "3", "--jobs", "1"];
    let evaluate = run(&[&["evaluate", rec][..], &base].concat(), "evaluate.json");
    let as_is = run(
        &[&["sweep", "--motion", rec][..], &base].concat(),
        "as-is.json",
    );
    let again = run(
        &[
            &["sweep", "--motion", rec, "--sensing", "rov-dvl"][..],
            &base,
        ]
        .concat(),
        "again.json",
    );
    println!("last: evaluate {evaluate}, sweep {as_is}, sensed again {again} mm");
    assert_eq!(
        evaluate.to_bits(),
        as_is.to_bits(),
        "evaluate is the samples as recorded"
    );
    assert!(
        (again - as_is).abs() > 0.01 * as_is,
        "sensing them again is another sea"
    );
}

/// `up` refuses a sensing model with a real vehicle, before anything starts: its samples are
/// what its own sensors measured.
#[test]
fn up_refuses_sensing_with_a_real_vehicle() {
    for vehicle in ["mavlink:udpin:127.0.0.1:14550", "blueos", "ros2"] {
        let out = common::auvms(&[
            "up",
            "--vehicle",
            vehicle,
            "--sensing",
            "rov-dvl",
            "--duration",
            "5",
        ]);
        assert!(!out.status.success(), "{vehicle}: refused");
        let err = common::stderr(&out);
        assert!(
            err.contains("sensing is the simulator's") && err.contains("leave --sensing out"),
            "{vehicle}: {err}"
        );
    }
}

/// `report` on the rov-dvl recording scores the forecasts against the recorded samples and
/// against the truth they measured, which the simulator recorded (`SimTruth.sample_nu_truth`):
/// that truth is the exact run's sample of the same step, bit for bit, and the truth score is
/// the RMSE of the recorded forecasts against it, computed here on its own.
fn shadow_scores_say_both(dir: &std::path::Path, truth: &[[f64; 6]], measured: &[[f64; 6]]) {
    let rec = dir.join("rov-dvl.mcap");
    let bytes = std::fs::read(&rec).unwrap();
    let truths: Vec<protocol::SimTruth> = recorded(&bytes, "auvms/sensing-rov-dvl/sim/truth");
    let mut truth_of = std::collections::BTreeMap::new();
    for t in &truths {
        let Some(nu) = t.sample_nu_truth else {
            continue;
        };
        let step = t.header.k as usize - 1;
        assert_eq!(
            nu.map(f64::to_bits),
            truth[step].map(f64::to_bits),
            "the recorded truth of sample {step} is the exact run's"
        );
        truth_of.insert(step, nu);
    }
    let sampled = measured.iter().filter(|m| !m[0].is_nan()).count();
    assert!(
        truth_of.len() + 1 >= sampled,
        "{} truths recorded for {sampled} samples",
        truth_of.len()
    );

    let report = common::auvms_json(
        &["report", rec.to_str().unwrap()],
        &dir.join("report-rov-dvl.json"),
    );
    let by_truth = report["forecast_rmse_truth"]["mr6"]
        .as_array()
        .expect("mr6 scored against the truth");
    let by_sample = report["forecast_rmse"]["mr6"]
        .as_array()
        .expect("mr6 scored against the samples");
    // The same sums, here: every recorded forecast's rows (one per start step) against the
    // recorded truth of their steps.
    let mut forecasts: Vec<protocol::Forecast> =
        recorded(&bytes, "auvms/sensing-rov-dvl/forecast/mr6");
    forecasts.sort_by_key(|f| f.start_step);
    forecasts.dedup_by_key(|f| f.start_step);
    let mut sq = [[0.0f64; 6]; 3];
    let mut n = [0usize; 3];
    for f in &forecasts {
        for (i, row) in f.steps.iter().take(3).enumerate() {
            let Some(t) = truth_of.get(&(f.start_step as usize + i)) else {
                continue;
            };
            n[i] += 1;
            for j in 0..6 {
                sq[i][j] += (row[j] - t[j]).powi(2);
            }
        }
    }
    for i in 0..3 {
        for j in 0..6 {
            let want = (sq[i][j] / n[i] as f64).sqrt();
            let got = by_truth[i][j].as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-9 * want,
                "step {}, axis {j}: report {got} against {want}",
                i + 1
            );
        }
        // Not the same figure (not a copy of the other table): on u, v, w the samples carry
        // the DVL's noise and hold, and the measurement a forecast was made from.
        for j in 0..3 {
            let (t, m) = (
                by_truth[i][j].as_f64().unwrap(),
                by_sample[i][j].as_f64().unwrap(),
            );
            assert!(
                (t - m).abs() > 0.01 * t,
                "step {}, axis {j}: truth {t} against samples {m}",
                i + 1
            );
        }
    }
    println!(
        "mr6, step 1, u: {} against the truth, {} against the samples",
        by_truth[0][0], by_sample[0][0]
    );
}
