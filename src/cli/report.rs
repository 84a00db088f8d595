//! `auvms report`: the figures of a session from its recording alone.

use std::path::PathBuf;

use clap::Args;

use super::write_json;
use crate::lab::plot;
use crate::recording::{read_recording_file, Session};
use crate::table::Table;

/// The figures of a session from its recording alone: Table 2 metrics, solve times, missed
/// ticks, fallbacks, and every predictor's forecast RMSE per horizon step. Reads a recording
/// cut off by a crash up to its last complete chunk.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The recording (.mcap).
    file: PathBuf,
    /// Write the report as JSON (the field names of `sweep --json`, and the runtime's).
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
    /// Write PNG plots into this directory: errors, body and end-effector motion, forecasts
    /// against the recorded motion, planner timing.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
}

/// Runs `auvms report`.
pub fn run(a: ReportArgs) -> anyhow::Result<()> {
    let (name, rec) = read_recording_file(&a.file)?;
    let session = Session::from_recording(&name, &rec)?;
    let r = session.report(rec.complete);
    let cut = if rec.complete {
        ""
    } else {
        "; cut off: read to its last complete chunk"
    };
    println!(
        "auvms report: {name} ({} messages{cut})\n",
        rec.messages.len()
    );
    let m = &r.metrics;
    if r.estimated {
        println!(
            "ee_error_est: the errors below are estimated from the measured vehicle pose and the \
             arm's joints (a real vehicle has no truth)\n"
        );
    }
    let mut t = Table::new([
        "N",
        "predictor",
        "pos mean mm",
        "pos std mm",
        "ang mean deg",
        "ang std deg",
        "steps",
        "solve p50/p99 us",
        "missed",
        "fallbacks",
        "limit violations",
    ]);
    t.row([
        m.horizon.to_string(),
        m.predictor.clone(),
        format!("{:.3}", m.pos_mean_mm),
        format!("{:.3}", m.pos_std_mm),
        format!("{:.3}", m.ang_mean_deg),
        format!("{:.3}", m.ang_std_deg),
        m.steps.to_string(),
        format!("{:.1} / {:.1}", m.solve_p50_us, m.solve_p99_us),
        r.missed_ticks.to_string(),
        r.fallback_ticks.to_string(),
        m.limit_violations.to_string(),
    ]);
    print!("{t}");
    if m.task.is_some() {
        println!("\ntask (over the path only; the errors above are against the held target):\n");
        print!("{}", crate::lab::sweep::task_table(std::slice::from_ref(m)));
    }
    // Under a sensing model the recording also holds the truth the samples measured.
    let mut tables = vec![(&r.forecast_rmse, "")];
    if !r.forecast_rmse_truth.is_empty() {
        tables[0].1 = ", against the recorded samples (what the predictors saw)";
        tables.push((
            &r.forecast_rmse_truth,
            ", against the truth the samples measured",
        ));
    }
    for (scores, against) in tables {
        println!("\nforecast RMSE per horizon step (mean over the six axes){against}:\n");
        let steps = (1..=m.horizon).map(|h| format!("step {h}"));
        let mut t = Table::new(std::iter::once("predictor".to_string()).chain(steps));
        for (id, rows) in scores {
            let cells = rows
                .iter()
                .map(|row| format!("{:.5}", row.iter().sum::<f64>() / 6.0));
            t.row(std::iter::once(id.clone()).chain(cells));
        }
        print!("{t}");
    }
    if let Some(path) = &a.json {
        write_json(path, &r.to_json())?;
    }
    if let Some(dir) = &a.plots {
        for p in plot::plot_session(&session, dir)? {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}
