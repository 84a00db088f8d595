//! `auvms bench`: latency percentiles of the hot paths.

use std::path::PathBuf;

use clap::Args;
use indicatif::ProgressBar;

use super::{write_json, ScenarioArgs};
use crate::lab::bench;
use crate::table::Table;

/// Measure latency percentiles of the AR update, the MPC solve and the whole control step.
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Horizons to benchmark the MPC at (Clarabel only up to 5), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,3,5,10,20")]
    horizons: Vec<usize>,
    /// Write the rows as JSON to this file.
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
}

/// Runs `auvms bench`.
pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    let mut scn = a.scenario.scenario()?;
    if a.scenario.duration.is_none() {
        scn.timing.duration_secs = 300.0;
    }
    let (source, window) = a.scenario.sea(&scn)?;
    let pb = ProgressBar::new_spinner();
    let rows = bench::run(&scn, &window, &a.horizons, &|what| {
        pb.set_message(what.to_string())
    })?;
    pb.finish_and_clear();
    println!(
        "auvms bench: {} control steps per row of {} (single thread)\n",
        scn.steps(),
        source
    );
    let mut t = Table::new(["measured", "samples", "p50 us", "p99 us"]);
    for r in &rows {
        t.row([
            r.name.clone(),
            r.samples.to_string(),
            format!("{:.2}", r.p50_us),
            format!("{:.2}", r.p99_us),
        ]);
    }
    print!("{t}");
    if let Some(path) = &a.json {
        write_json(path, &rows)?;
    }
    Ok(())
}
