//! `auvms sweep`: the paper's Table 2 grid in-process.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use predictor::PredictorSpec;

use super::{grid, jobs_or_all_cores, progress_bar, write_json, ScenarioArgs};
use crate::lab::sweep;

/// Run the paper's Table 2 grid (horizons x predictors) in-process on the reference scenario
/// and print it beside the paper's values.
#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// MPC horizons N to run, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,3,5")]
    horizons: Vec<usize>,
    /// Predictors to run, comma-separated: none, last, arP (ar2, ar3, ...), rlsP (rls16, ...),
    /// mrP (mr6: for slow, held, noisy samples, as under `--sensing rov-dvl`), oracle (the
    /// perfect forecast; always printed last).
    #[arg(long, value_delimiter = ',', default_value = super::DEFAULT_PREDICTORS)]
    predictors: Vec<PredictorSpec>,
    /// Also run each predictor with a fitted model (arP, rlsP, mrP) planned on its model of STEPS
    /// steps before, re-anchored on the newest samples: what the planner does with the
    /// forecasts of that predictor placed topside when they arrive STEPS steps late (20 ms one
    /// way is 1 step, 50 ms 2, 100 ms 4 at 20 Hz). Its rows are labelled `ar2+STEPS`.
    /// Comma-separated.
    #[arg(long = "model-delay", value_name = "STEPS", value_delimiter = ',')]
    model_delay: Vec<usize>,
    /// Runs in parallel [default: all cores]. Use 1 for timing figures.
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Write the metrics as a JSON array to this file.
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
    /// Write one CSV time series per run into this directory (columns in the README).
    #[arg(long = "csv-dir", value_name = "DIR")]
    csv_dir: Option<PathBuf>,
}

/// Runs `auvms sweep`: the grid once per `--sensing` preset.
pub fn run(a: SweepArgs) -> anyhow::Result<()> {
    let runs = a.scenario.scenarios_by_sensing()?;
    let several = runs.len() > 1;
    let mut rows = Vec::new();
    for (preset, scn) in &runs {
        if let Some(p) = preset {
            println!("sensing {p}:");
        }
        // Several presets: each one's time series in a directory of its own.
        let csv_dir = match (&a.csv_dir, preset) {
            (Some(d), Some(p)) if several => Some(d.join(p.as_str())),
            (d, _) => d.clone(),
        };
        for m in sweep_one(&a, scn, csv_dir.as_deref())? {
            let mut v = serde_json::to_value(&m)?;
            if let (Some(p), Some(o)) = (preset, v.as_object_mut()) {
                o.insert("sensing".into(), p.as_str().into());
            }
            rows.push(v);
        }
        if several {
            println!();
        }
    }
    if let Some(path) = &a.json {
        write_json(path, &rows)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The grid on one scenario; its metrics.
fn sweep_one(
    a: &SweepArgs,
    scn: &crate::scenario::Scenario,
    csv_dir: Option<&std::path::Path>,
) -> anyhow::Result<Vec<crate::lab::closed_loop::RunMetrics>> {
    let mut specs = grid(scn, &a.horizons, &a.predictors)?;
    if let Some(d) = a.model_delay.iter().find(|d| **d == 0 || **d > 60) {
        anyhow::bail!("--model-delay {d}: give steps from 1 to 60 (a forecast that late)");
    }
    let delayed: Vec<_> = specs
        .iter()
        .filter(|s| s.predictor.order().is_some())
        .flat_map(|s| {
            a.model_delay
                .iter()
                .map(|&d| crate::lab::closed_loop::RunSpec {
                    model_delay_steps: d,
                    ..*s
                })
        })
        .collect();
    specs.extend(delayed);
    let (source, window) = a.scenario.sea(scn)?;
    let jobs = jobs_or_all_cores(a.jobs)?;
    tracing::info!(%source, runs = specs.len(), steps_per_run = scn.steps(), jobs, "sweep");
    let pb = progress_bar((specs.len() * scn.steps()) as u64, "sweep", "steps");
    let started = Instant::now();
    let keep = csv_dir.is_some();
    let results = sweep::run_grid(scn, &window, &specs, jobs, keep, &|n| pb.inc(n))?;
    pb.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    let mut metrics: Vec<_> = results.iter().map(|r| r.metrics.clone()).collect();
    crate::lab::closed_loop::add_oracle_gain_shares(&mut metrics);
    println!(
        "auvms sweep: {} ({:.1} s from {:.1} s), {} runs x {} steps in {:.2} s on {} jobs\n",
        source,
        scn.timing.duration_secs,
        scn.timing.start_secs,
        specs.len(),
        scn.steps(),
        elapsed,
        jobs
    );
    if metrics.iter().any(|m| m.task.is_some()) {
        println!(
            "task {}: every figure over the path only (after the approach, before the end is held)\n",
            scn.task.kind.as_str()
        );
        print!("{}", sweep::task_table(&metrics));
    } else {
        print!("{}", sweep::markdown_table(&metrics));
    }
    let fallbacks: u64 = results.iter().map(|r| r.counters.fallbacks).sum();
    let safe_stops: u64 = results.iter().map(|r| r.counters.safe_stops).sum();
    println!(
        "\nsolver: {} fallbacks to Clarabel, {} safe stops over {} steps",
        fallbacks,
        safe_stops,
        specs.len() * scn.steps()
    );
    if let Some(dir) = csv_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for r in &results {
            if let Some(rows) = &r.series {
                sweep::write_series(&dir.join(sweep::series_file_name(&r.spec)), rows)?;
            }
            if let Some(detail) = &r.task_detail {
                sweep::write_task_files(dir, &r.spec, scn.timing.dt_secs, detail)?;
            }
        }
        println!("wrote {} time series into {}", results.len(), dir.display());
    }
    Ok(metrics)
}
