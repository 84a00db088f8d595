use super::*;

const DT: f64 = 0.05;

/// A truth whose every step is told apart: step j's velocity is j on every axis (linear) and
/// -j (angular).
fn truth(j: u64) -> [f64; 6] {
    let x = j as f64;
    [x, x, x, -x, -x, -x]
}

fn run(model: &SensingModel, steps: u64) -> Vec<Option<[f64; 6]>> {
    let mut s = Sensor::new(model, DT);
    (0..steps).map(|j| s.sample(j, &truth(j))).collect()
}

fn with(linear: SensorGroup, angular: SensorGroup) -> SensingModel {
    SensingModel {
        linear,
        angular,
        seed: 7,
    }
}

#[test]
fn exact_sensing_is_the_truth_bit_for_bit() {
    let mut s = Sensor::new(&SensingModel::EXACT, DT);
    for (j, v) in [
        [-0.0, 0.0, 1e-300, f64::MIN_POSITIVE, -3.5, 7.0],
        [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
    ]
    .iter()
    .enumerate()
    {
        let got = s.sample(j as u64, v).unwrap();
        assert_eq!(got.map(f64::to_bits), v.map(f64::to_bits));
    }
}

#[test]
fn a_slow_group_holds_its_newest_measurement_on_the_control_grid() {
    // 4 Hz: measurements at 0, 0.25, 0.5 s read steps 0, 5, 10, each available when its step
    // ends; the angular group stays exact.
    let slow = SensorGroup {
        rate_hz: 4.0,
        ..SensorGroup::EXACT
    };
    let got = run(&with(slow, SensorGroup::EXACT), 15);
    for (j, s) in got.iter().enumerate() {
        let s = s.expect("a sample every step");
        let held = (j as u64 / 5) * 5;
        assert_eq!(s[0], held as f64, "step {j}");
        assert_eq!(s[3], -(j as f64), "the exact group, step {j}");
    }
}

#[test]
fn a_latency_delays_each_measurement_to_the_first_step_it_is_available_at() {
    // At the control rate with 80 ms: the measurement of step m (at m dt) is available at
    // m dt + 0.08, so at step m + 2: the sample of step j is the truth of step j - 1, and
    // there is none for step 0.
    let late = SensorGroup {
        latency_secs: 0.08,
        ..SensorGroup::EXACT
    };
    let got = run(&with(late, late), 10);
    assert_eq!(got[0], None);
    for (j, s) in got.iter().enumerate().skip(1) {
        assert_eq!(s.unwrap(), truth(j as u64 - 1), "step {j}");
    }
    // A latency shorter than a period adds nothing: the step's own end is later.
    let short = SensorGroup {
        latency_secs: 0.03,
        ..SensorGroup::EXACT
    };
    let got = run(&with(short, short), 10);
    for (j, s) in got.iter().enumerate() {
        assert_eq!(s.unwrap(), truth(j as u64), "step {j}");
    }
}

#[test]
fn the_noise_has_the_configured_deviation_and_no_mean() {
    let noisy = SensorGroup {
        noise_std: [0.01, 0.02, 0.0],
        ..SensorGroup::EXACT
    };
    let mut s = Sensor::new(&with(noisy, SensorGroup::EXACT), DT);
    let n = 20_000;
    let mut sums = [0.0; 3];
    let mut squares = [0.0; 3];
    for j in 0..n {
        let v = s.sample(j, &[0.0; 6]).unwrap();
        for i in 0..3 {
            sums[i] += v[i];
            squares[i] += v[i] * v[i];
        }
    }
    for (i, want) in [0.01, 0.02, 0.0].into_iter().enumerate() {
        let mean = sums[i] / n as f64;
        let std = (squares[i] / n as f64 - mean * mean).sqrt();
        assert!((std - want).abs() <= 0.03 * want + 1e-15, "axis {i}: {std}");
        assert!(
            mean.abs() <= 4.0 * want / (n as f64).sqrt() + 1e-15,
            "axis {i}: {mean}"
        );
    }
}

#[test]
fn the_bias_walks_as_configured() {
    // After T s a walk of s per sqrt(s) has a deviation of s sqrt(T): over 400 seeds.
    let walk = SensorGroup {
        bias_walk_per_sqrt_s: [0.002, 0.0, 0.0],
        rate_hz: 5.0,
        ..SensorGroup::EXACT
    };
    let steps = 2_000; // 100 s
    let ends: Vec<f64> = (0..400)
        .map(|seed| {
            let model = SensingModel {
                seed,
                ..with(walk, SensorGroup::EXACT)
            };
            let mut s = Sensor::new(&model, DT);
            let mut last = 0.0;
            for j in 0..steps {
                last = s.sample(j, &[0.0; 6]).unwrap()[0];
            }
            last
        })
        .collect();
    let var = ends.iter().map(|x| x * x).sum::<f64>() / ends.len() as f64;
    let want = 0.002_f64.powi(2) * 100.0;
    assert!((var / want - 1.0).abs() < 0.2, "{var} against {want}");
}

#[test]
fn the_same_seed_gives_the_same_samples() {
    let g = SensorGroup {
        noise_std: [0.01; 3],
        bias_walk_per_sqrt_s: [0.001; 3],
        rate_hz: 5.0,
        latency_secs: 0.1,
    };
    let m = with(g, g);
    assert_eq!(run(&m, 200), run(&m, 200));
    let other = SensingModel { seed: 8, ..m };
    assert_ne!(run(&m, 200), run(&other, 200));
}

#[test]
fn bad_values_are_refused_by_name() {
    let fast = SensorGroup {
        rate_hz: 25.0,
        ..SensorGroup::EXACT
    };
    let e = with(fast, SensorGroup::EXACT).check(DT).unwrap_err();
    assert!(e.to_string().contains("linear.rate_hz = 25"), "{e}");
    let negative = SensorGroup {
        latency_secs: -0.1,
        ..SensorGroup::EXACT
    };
    let e = with(SensorGroup::EXACT, negative).check(DT).unwrap_err();
    assert!(
        e.to_string().starts_with("angular.latency_secs = -0.1"),
        "{e}"
    );
    assert!(with(SensorGroup::EXACT, SensorGroup::EXACT)
        .check(DT)
        .is_ok());
}

#[test]
fn the_bias_walk_starts_at_zero() {
    // The first measurement (t = 0) carries no bias; the second does.
    let walk = SensorGroup {
        bias_walk_per_sqrt_s: [0.01; 3],
        ..SensorGroup::EXACT
    };
    let mut s = Sensor::new(&with(walk, SensorGroup::EXACT), DT);
    assert_eq!(s.sample(0, &[0.5; 6]).unwrap()[0], 0.5);
    assert_ne!(s.sample(1, &[0.5; 6]).unwrap()[0], 0.5);
}
