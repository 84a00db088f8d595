//! The Table 2 grid: every (horizon, predictor) pair as an independent closed loop, run on a
//! pool of threads, and its report as a Markdown table, JSON and per-run CSV time series.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::Context;

use super::closed_loop::{self, RunMetrics, RunResult, RunSpec, SeriesRow};
use super::paper;
use crate::scenario::Scenario;
use crate::table::{opt, Table};

/// Runs every spec over `disturbance` on `jobs` threads; results come back in spec order.
/// `progress` is called with the number of steps just completed.
pub fn run_grid(
    scn: &Scenario,
    disturbance: &[[f64; 6]],
    specs: &[RunSpec],
    jobs: usize,
    keep_series: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> anyhow::Result<Vec<RunResult>> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<anyhow::Result<RunResult>>>> =
        Mutex::new((0..specs.len()).map(|_| None).collect());
    let jobs = jobs.clamp(1, specs.len().max(1));
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= specs.len() {
                    break;
                }
                let mut reported = 0usize;
                let r = closed_loop::run(scn, disturbance, specs[i], keep_series, |done| {
                    progress((done - reported) as u64);
                    reported = done;
                })
                .with_context(|| format!("run N={} {}", specs[i].horizon, specs[i].predictor));
                if let Ok(mut guard) = results.lock() {
                    guard[i] = Some(r);
                }
            });
        }
    });
    let results = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a sweep worker panicked"))?;
    results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(anyhow::anyhow!("a run did not finish"))))
        .collect()
}

/// The Markdown table of a sweep, with the paper's Table 2 values beside.
pub fn markdown_table(metrics: &[RunMetrics]) -> String {
    let mut t = Table::new([
        "N",
        "predictor",
        "pos mean mm",
        "pos std mm",
        "ang mean deg",
        "ang std deg",
        "paper pos mean mm",
        "paper pos std mm",
        "paper ang mean deg",
        "paper ang std deg",
        "share of perfect-forecast gain %",
        "guard trips",
        "solve p50/p99 us",
        "step p50/p99 us",
        "limit violations",
    ]);
    for m in metrics {
        let p = paper::lookup(m.horizon, &m.predictor);
        t.row([
            m.horizon.to_string(),
            m.predictor.clone(),
            format!("{:.3}", m.pos_mean_mm),
            format!("{:.3}", m.pos_std_mm),
            format!("{:.3}", m.ang_mean_deg),
            format!("{:.3}", m.ang_std_deg),
            opt(p.map(|r| r.2), 2),
            opt(p.map(|r| r.3), 2),
            opt(p.map(|r| r.4), 2),
            opt(p.map(|r| r.5), 2),
            opt(m.oracle_gain_share.map(|x| 100.0 * x), 1),
            m.guard_trips.to_string(),
            format!("{:.1} / {:.1}", m.solve_p50_us, m.solve_p99_us),
            format!("{:.1} / {:.1}", m.step_p50_us, m.step_p99_us),
            m.limit_violations.to_string(),
        ]);
    }
    t.to_string()
}

/// The table of a task's runs (`sweep --task pile-raster`): every task metric of
/// ARCHITECTURE.md, over the path only.
pub fn task_table(metrics: &[RunMetrics]) -> String {
    let mut t = Table::new([
        "N",
        "predictor",
        "track mean mm",
        "track p95 mm",
        "stand-off err mean mm",
        "tool angle err mean deg",
        "coverage %",
        "path s",
        "min joint margin rad",
        "min manipulability",
        "share of perfect-forecast gain %",
        "limit violations",
    ]);
    for m in metrics {
        let Some(k) = &m.task else { continue };
        t.row([
            m.horizon.to_string(),
            m.predictor.clone(),
            format!("{:.3}", k.track_pos_mean_mm),
            format!("{:.3}", k.track_pos_p95_mm),
            format!("{:.3}", k.standoff_err_mean_mm),
            format!("{:.3}", k.tool_angle_err_mean_deg),
            format!("{:.2}", k.coverage_pct),
            format!("{:.2}", k.task_time_s),
            format!("{:.3}", k.min_joint_margin_rad),
            format!("{:.4}", k.min_manipulability),
            opt(m.oracle_gain_share.map(|x| 100.0 * x), 1),
            m.limit_violations.to_string(),
        ]);
    }
    t.to_string()
}

/// The header of a run's CSV time series (documented in the README).
pub const SERIES_HEADER: &str = "t_secs,pos_error_mm,ang_error_deg,ee_x_m,ee_y_m,ee_z_m,\
forecast_u,forecast_v,forecast_w,forecast_p,forecast_q,forecast_r,\
actual_u,actual_v,actual_w,actual_p,actual_q,actual_r,\
q1_rad,q2_rad,q3_rad,q4_rad,q5_rad,q6_rad,\
qdot1_rad_s,qdot2_rad_s,qdot3_rad_s,qdot4_rad_s,qdot5_rad_s,qdot6_rad_s";

/// The file name of a run's series in a CSV directory.
pub fn series_file_name(spec: &RunSpec) -> String {
    format!("N{}-{}.csv", spec.horizon, spec.label())
}

/// Writes a task run's steps on its path (`<run>.task.csv`: t_secs, track_err_mm,
/// standoff_err_mm, tool_angle_err_deg) and its coverage map (`<run>.coverage.csv`: the
/// unrolled cell centre arc_m and height_m, cleaned 0 or 1, the stand-off error in mm of what
/// cleaned it) beside its series in `dir`.
pub fn write_task_files(
    dir: &Path,
    spec: &RunSpec,
    dt_secs: f64,
    (steps, grid): &(Vec<planner::task::TaskStep>, planner::task::CoverageGrid),
) -> anyhow::Result<()> {
    let stem = series_file_name(spec);
    let stem = stem.trim_end_matches(".csv");
    let create = |name: String| -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
        let path = dir.join(name);
        let f = std::fs::File::create(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        Ok(std::io::BufWriter::new(f))
    };
    let mut w = create(format!("{stem}.task.csv"))?;
    writeln!(w, "t_secs,track_err_mm,standoff_err_mm,tool_angle_err_deg")?;
    for s in steps {
        writeln!(
            w,
            "{},{},{},{}",
            s.k as f64 * dt_secs,
            s.track_mm,
            s.standoff_err_mm,
            s.angle_deg
        )?;
    }
    w.flush()?;
    let mut w = create(format!("{stem}.coverage.csv"))?;
    writeln!(w, "arc_m,height_m,cleaned,standoff_err_mm")?;
    for ((s, h), cleaned) in grid.cells() {
        match cleaned {
            Some(e) => writeln!(w, "{s},{h},1,{e}")?,
            None => writeln!(w, "{s},{h},0,0")?,
        }
    }
    w.flush()?;
    Ok(())
}

/// Writes one run's series as CSV.
pub fn write_series(path: &Path, rows: &[SeriesRow]) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "{SERIES_HEADER}")?;
    for r in rows {
        let mut line = format!(
            "{:.6},{:.9},{:.9}",
            r.t_secs, r.pos_error_mm, r.ang_error_deg
        );
        for v in r
            .ee_m
            .iter()
            .chain(&r.forecast)
            .chain(&r.actual)
            .chain(&r.q_rad)
            .chain(&r.qdot_rad_s)
        {
            let _ = write!(line, ",{v:.12e}");
        }
        writeln!(w, "{line}")?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// A leaderboard row: a run's metrics, its rank at its horizon (1 = the smallest mean
/// position error) and its mean position error relative to no prediction at that horizon.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Ranked {
    /// Rank among the predictors at the same horizon, from 1; none for `oracle`, the floor
    /// (listed last).
    pub rank: Option<usize>,
    /// The run's figures (the fields of `sweep --json`).
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// `pos_mean_mm / pos_mean_mm(none)` at the same horizon (a task's tracking error's),
    /// when `none` was run.
    pub vs_none: Option<f64>,
}

/// Ranks runs by mean position error within each horizon (a task's runs: by their tracking
/// error over the path, [`RunMetrics::headline_mm`]; ties: the smaller angle error, then the
/// name); horizons in increasing order; `oracle`, the perfect-forecast floor, is
/// not ranked and comes last.
pub fn rank(metrics: &[RunMetrics]) -> Vec<Ranked> {
    let mut horizons: Vec<usize> = metrics.iter().map(|m| m.horizon).collect();
    horizons.sort_unstable();
    horizons.dedup();
    let mut out = Vec::with_capacity(metrics.len());
    for n in horizons {
        let mut at: Vec<&RunMetrics> = metrics.iter().filter(|m| m.horizon == n).collect();
        at.sort_by(|a, b| {
            (a.predictor == "oracle")
                .cmp(&(b.predictor == "oracle"))
                .then(a.headline_mm().total_cmp(&b.headline_mm()))
                .then(a.ang_mean_deg.total_cmp(&b.ang_mean_deg))
                .then(a.predictor.cmp(&b.predictor))
        });
        let none = at
            .iter()
            .find(|m| m.predictor == "none")
            .map(|m| m.headline_mm());
        for (i, m) in at.into_iter().enumerate() {
            out.push(Ranked {
                rank: (m.predictor != "oracle").then_some(i + 1),
                metrics: m.clone(),
                vs_none: none.map(|z| m.headline_mm() / z),
            });
        }
    }
    out
}

/// The leaderboard as a Markdown table.
pub fn leaderboard_table(rows: &[Ranked]) -> String {
    let mut t = Table::new([
        "N",
        "rank",
        "predictor",
        "pos mean mm",
        "pos std mm",
        "ang mean deg",
        "ang std deg",
        "% of none",
        "share of perfect-forecast gain %",
        "guard trips",
        "step p99 us",
    ]);
    for r in rows {
        let m = &r.metrics;
        t.row([
            m.horizon.to_string(),
            r.rank
                .map_or_else(|| "floor".to_string(), |x| x.to_string()),
            m.predictor.clone(),
            format!("{:.3}", m.pos_mean_mm),
            format!("{:.3}", m.pos_std_mm),
            format!("{:.3}", m.ang_mean_deg),
            format!("{:.3}", m.ang_std_deg),
            opt(r.vs_none.map(|x| 100.0 * x), 1),
            opt(m.oracle_gain_share.map(|x| 100.0 * x), 1),
            m.guard_trips.to_string(),
            format!("{:.1}", m.step_p99_us),
        ]);
    }
    t.to_string()
}
