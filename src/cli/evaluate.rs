//! `auvms evaluate`: the predictor leaderboard of a recorded sea.

use std::path::PathBuf;

use clap::Args;
use predictor::PredictorSpec;

use super::{grid, jobs_or_all_cores, progress_bar, read_config, write_json};
use crate::lab::sweep;
use crate::recording::{read_recording_file, recorded_motion, recorded_scenario};
use crate::scenario::Scenario;

/// The predictor leaderboard of a recorded sea: every predictor and the MPC run offline
/// (in-process, deterministic) over a recording's disturbance stream, ranked by mean
/// position error at each horizon.
#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// The recording (.mcap) whose sea to use.
    file: PathBuf,
    /// Predictors to run, comma-separated: none, last, arP, rlsP, mrP, oracle (the perfect
    /// forecast).
    #[arg(long, value_delimiter = ',', default_value = super::DEFAULT_PREDICTORS)]
    predictors: Vec<PredictorSpec>,
    /// MPC horizons N, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,3,5")]
    horizons: Vec<usize>,
    /// Scenario file (TOML) [default: the configuration recorded in the file].
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where the runs start, s from the recording's first step [default: 0].
    #[arg(long, value_name = "SECS")]
    start: Option<f64>,
    /// Length of the runs, s [default: the whole recording from --start].
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// AR window n in samples [default: the configuration's].
    #[arg(long, value_name = "N")]
    window: Option<usize>,
    /// rlsP's forgetting factor lambda in (0, 1] [default: the configuration's].
    #[arg(long, value_name = "LAMBDA")]
    forgetting: Option<f64>,
    /// Runs in parallel [default: all cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Write the ranked rows as a JSON array (the fields of `sweep --json`, rank, vs_none).
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
}

/// Runs `auvms evaluate`.
pub fn run(a: EvaluateArgs) -> anyhow::Result<()> {
    let (name, rec) = read_recording_file(&a.file)?;
    let mut scn = match &a.config {
        Some(p) => read_config(Some(p))?,
        None => recorded_scenario(&name, &rec)?.unwrap_or_else(Scenario::reference),
    };
    // The recorded velocity already holds the recorded run's station keeping, and is what its
    // sensors gave (under [sensing], the measured samples): replayed as it is.
    scn.disturbance.station_keeping_tau_secs = 0.0;
    scn.sensing = crate::scenario::SensingSection::default();
    let series = recorded_motion(&name, &rec, &scn)?;
    scn.timing.start_secs = a.start.unwrap_or(0.0);
    scn.timing.duration_secs = match a.duration {
        Some(d) => d,
        None => {
            // Whole steps from the start to the end of the recording.
            let dt = scn.timing.dt_secs;
            let k0 = (scn.timing.start_secs / dt).round() as usize;
            series.samples.len().saturating_sub(k0) as f64 * dt
        }
    };
    if let Some(w) = a.window {
        scn.predictor.window = w;
    }
    if let Some(f) = a.forgetting {
        scn.predictor.forgetting = f;
    }
    scn.validate("command line").map_err(|e| {
        anyhow::anyhow!("{e} (check --start, --duration, --window and --forgetting)")
    })?;
    let specs = grid(&scn, &a.horizons, &a.predictors)?;
    let window = series.window(scn.timing.start_secs, scn.timing.duration_secs)?;
    let jobs = jobs_or_all_cores(a.jobs)?;
    let pb = progress_bar((specs.len() * scn.steps()) as u64, "evaluate", "steps");
    let results = sweep::run_grid(&scn, window, &specs, jobs, false, &|n| pb.inc(n))?;
    pb.finish_and_clear();
    let mut metrics: Vec<_> = results.iter().map(|r| r.metrics.clone()).collect();
    crate::lab::closed_loop::add_oracle_gain_shares(&mut metrics);
    let ranked = sweep::rank(&metrics);
    println!(
        "auvms evaluate: {} ({:.1} s from {:.1} s, metrics from {:.1} s), {} runs\n",
        series.source,
        scn.timing.duration_secs,
        scn.timing.start_secs,
        scn.timing.metrics_from_secs,
        specs.len()
    );
    print!("{}", sweep::leaderboard_table(&ranked));
    if let Some(path) = &a.json {
        write_json(path, &ranked)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
