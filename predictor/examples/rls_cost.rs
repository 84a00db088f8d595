//! Prints the cost of one control step (observe one 6-channel sample, forecast 5 steps, then the
//! same with the forecast guard) for rls16, rls8 and ar2 on a noisy multi-sine. Prints, does not
//! assert: run in release, `cargo run -p predictor --release --example rls_cost`. Each figure is
//! the fastest and the median of 25 runs of 2000 steps, per step (the fastest is the cost on an
//! idle core, the median shows the machine's load).

use std::hint::black_box;
use std::time::Instant;

use predictor::{ForecastGuard, GuardParams, PredictorError, PredictorParams, PredictorSpec};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

const CHANNELS: usize = 6;
const STEPS: usize = 5;
const WARMUP: usize = 2_000;
const RUNS: usize = 25;
const RUN_STEPS: usize = 2_000;

fn main() -> Result<(), PredictorError> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let noise = Normal::new(0.0, 0.02).unwrap_or_else(|_| unreachable!("valid sigma"));
    let tau = 2.0 * std::f64::consts::PI;
    let total = WARMUP + 2 * RUNS * RUN_STEPS;
    let series: Vec<f64> = (0..total)
        .flat_map(|k| (0..CHANNELS).map(move |c| (k, c)))
        .map(|(k, c)| {
            let t = k as f64 * 0.05;
            0.3 * (tau * t / (2.5 + 0.3 * c as f64)).sin()
                + 0.1 * (tau * t / 3.9 + c as f64).sin()
                + noise.sample(&mut rng)
        })
        .collect();
    let params = PredictorParams::default();
    println!(
        "one step = observe + forecast({STEPS}) on {CHANNELS} channels; us per step, \
         fastest / median of {RUNS} runs of {RUN_STEPS} steps"
    );
    for spec in ["rls16", "rls8", "ar2"] {
        let spec: PredictorSpec = spec.parse()?;
        let mut pred = spec.build_with(CHANNELS, &params)?;
        let mut guard = ForecastGuard::new(CHANNELS, GuardParams::default())?;
        let mut out = [0.0; STEPS * CHANNELS];
        let mut run = |from: usize, guarded: bool| -> Result<f64, PredictorError> {
            let start = Instant::now();
            for k in from..from + RUN_STEPS {
                let t_secs = k as f64 * 0.05;
                let sample = &series[k * CHANNELS..(k + 1) * CHANNELS];
                pred.observe(t_secs, sample)?;
                pred.forecast(STEPS, &mut out)?;
                if guarded {
                    guard.observe(t_secs, sample)?;
                    black_box(guard.check(STEPS, &mut out)?);
                }
                black_box(&out);
            }
            Ok(start.elapsed().as_secs_f64() / RUN_STEPS as f64 * 1e6)
        };
        for k in (0..WARMUP).step_by(RUN_STEPS) {
            run(k, true)?;
        }
        let (mut plain_us, mut guarded_us) = (Vec::new(), Vec::new());
        for r in 0..RUNS {
            let from = WARMUP + 2 * r * RUN_STEPS;
            plain_us.push(run(from, false)?);
            guarded_us.push(run(from + RUN_STEPS, true)?);
        }
        let (p_min, p_med) = fastest_and_median(&mut plain_us);
        let (g_min, g_med) = fastest_and_median(&mut guarded_us);
        println!(
            "  {:6} {p_min:5.2} / {p_med:5.2} us; with the guard {g_min:5.2} / {g_med:5.2} us",
            spec.to_string()
        );
    }
    Ok(())
}

fn fastest_and_median(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2])
}
