//! The task's plots from `sweep --task pile-raster --csv-dir`: `task_coverage.png`, the patch
//! unrolled (arc length along the surface x height) for each predictor, each cell cleaned
//! (coloured by the stand-off error of what cleaned it, blue too close to red too far, within
//! the tolerance) or missed (black); and `task_tracking.png`, the tool point's distance from
//! its reference over the path for each predictor.

use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;

use super::plot::{ensure_font, figure, RunSeries, COLORS};

/// The stand-off error at which a cell's colour saturates, mm (the default tolerance).
const COLOUR_RANGE_MM: f64 = 10.0;

/// The task runs of a directory: (predictor label, `.task.csv`, `.coverage.csv`), in name
/// order.
fn task_runs(csv_dir: &Path) -> anyhow::Result<Vec<(String, PathBuf, PathBuf)>> {
    let mut runs = Vec::new();
    for entry in
        std::fs::read_dir(csv_dir).with_context(|| format!("cannot list {}", csv_dir.display()))?
    {
        let path = entry?.path();
        let Some(name) = path.file_name().and_then(|s| s.to_str()) else {
            continue;
        };
        if let Some(stem) = name.strip_suffix(".task.csv") {
            let coverage = csv_dir.join(format!("{stem}.coverage.csv"));
            if coverage.exists() {
                runs.push((stem.to_string(), path.clone(), coverage));
            }
        }
    }
    runs.sort();
    Ok(runs)
}

fn colour_of(err_mm: f64) -> RGBColor {
    let x = (err_mm / COLOUR_RANGE_MM).clamp(-1.0, 1.0);
    let mix = |a: u8, b: u8, f: f64| (f64::from(a) + (f64::from(b) - f64::from(a)) * f) as u8;
    if x < 0.0 {
        let f = -x;
        RGBColor(mix(230, 40, f), mix(230, 90, f), mix(230, 220, f))
    } else {
        RGBColor(mix(230, 220, x), mix(230, 50, x), mix(230, 40, x))
    }
}

/// Writes the task's plots into `out` if `csv_dir` holds task runs; returns the files (none
/// without task runs).
pub fn plot_task_dir(csv_dir: &Path, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let runs = task_runs(csv_dir)?;
    if runs.is_empty() {
        return Ok(Vec::new());
    }
    ensure_font()?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let coverage_png = out.join("task_coverage.png");
    {
        let root =
            BitMapBackend::new(&coverage_png, (1200, 260 * runs.len() as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        for (area, (label, _, coverage)) in root.split_evenly((runs.len(), 1)).iter().zip(&runs) {
            let c = RunSeries::read(coverage)?;
            let (s, h, cleaned, err) = (
                c.col("arc_m")?,
                c.col("height_m")?,
                c.col("cleaned")?,
                c.col("standoff_err_mm")?,
            );
            let half = planner::task::CELL_M / 2.0;
            let (s0, s1) = s
                .iter()
                .fold((f64::MAX, f64::MIN), |a, &v| (a.0.min(v), a.1.max(v)));
            let (h0, h1) = h
                .iter()
                .fold((f64::MAX, f64::MIN), |a, &v| (a.0.min(v), a.1.max(v)));
            let done = cleaned.iter().filter(|&&v| v > 0.5).count();
            let title = format!(
                "{label}: {:.2} % of {} cells cleaned (black: missed; blue too close, red too far)",
                100.0 * done as f64 / cleaned.len().max(1) as f64,
                cleaned.len()
            );
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d((s0 - half)..(s1 + half), (h0 - half)..(h1 + half))
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .x_desc("arc along the surface (m)")
                .y_desc("height (m)")
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            chart
                .draw_series((0..s.len()).map(|i| {
                    let colour = if cleaned[i] > 0.5 {
                        colour_of(err[i])
                    } else {
                        BLACK
                    };
                    Rectangle::new(
                        [(s[i] - half, h[i] - half), (s[i] + half, h[i] + half)],
                        colour.filled(),
                    )
                }))
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        root.present()
            .map_err(|e| anyhow::anyhow!("{}: {e}", coverage_png.display()))?;
    }
    let series: Vec<(String, RunSeries)> = runs
        .iter()
        .map(|(label, task, _)| Ok((label.clone(), RunSeries::read(task)?)))
        .collect::<anyhow::Result<_>>()?;
    let mut lines = Vec::new();
    for (i, (label, s)) in series.iter().enumerate() {
        lines.push((
            label.clone(),
            s.col("t_secs")?,
            s.col("track_err_mm")?,
            COLORS[i % COLORS.len()],
        ));
    }
    let tracking_png = out.join("task_tracking.png");
    figure(
        &tracking_png,
        (1200, 500),
        &[(
            "Tool point from its reference over the path".into(),
            "distance (mm)".into(),
            lines,
        )],
    )?;
    Ok(vec![coverage_png, tracking_png])
}
