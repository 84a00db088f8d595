//! `auvms plot`: PNGs like the paper's Fig. 3 (forecasts against the true motion), Fig. 5
//! (end-effector position, none against AR) and Fig. 6 (distance and angle error over time),
//! from the CSV time series that `auvms sweep --csv-dir` writes.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{bail, Context};
use plotters::prelude::*;

/// Fonts are looked up here, in order (DejaVu Sans, Debian's fonts-dejavu-core).
const FONT_CANDIDATES: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

pub(crate) fn ensure_font() -> anyhow::Result<()> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let env = std::env::var("AUVMS_FONT").ok();
        let candidates = env.iter().map(String::as_str).chain(FONT_CANDIDATES);
        for path in candidates {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(format!(
            "no TrueType font found for plot labels (looked in {}): install DejaVu Sans \
             (Debian: apt-get install fonts-dejavu-core) or set AUVMS_FONT to a .ttf file",
            FONT_CANDIDATES.join(", ")
        ))
    })
    .clone()
    .map_err(anyhow::Error::msg)
}

/// One run's series, by column name.
#[derive(Debug, Clone)]
pub struct RunSeries {
    /// The file's header names.
    pub columns: Vec<String>,
    /// Values, one vector per column.
    pub data: Vec<Vec<f64>>,
}

impl RunSeries {
    /// Reads a series CSV written by `sweep --csv-dir`.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let mut rdr = csv::Reader::from_path(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let columns: Vec<String> = rdr
            .headers()
            .with_context(|| format!("{}: no header", path.display()))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut data = vec![Vec::new(); columns.len()];
        for rec in rdr.records() {
            let rec = rec.with_context(|| format!("{}: malformed row", path.display()))?;
            let line = rec.position().map_or(0, |p| p.line());
            for (i, cell) in rec.iter().enumerate().take(columns.len()) {
                let v: f64 = cell.parse().with_context(|| {
                    format!("{}:{line}: '{cell}' is not a number", path.display())
                })?;
                data[i].push(v);
            }
        }
        Ok(Self { columns, data })
    }

    /// A column by name.
    pub fn col(&self, name: &str) -> anyhow::Result<&[f64]> {
        self.columns
            .iter()
            .position(|c| c == name)
            .map(|i| self.data[i].as_slice())
            .with_context(|| format!("column '{name}' missing: is this a sweep --csv-dir file?"))
    }
}

pub(crate) type Line<'a> = (String, &'a [f64], &'a [f64], RGBColor);

pub(crate) const COLORS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
];

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    y_label: &str,
    lines: &[Line<'_>],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (_, xs, ys, _) in lines {
        for (&x, &y) in xs.iter().zip(ys.iter()) {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        bail!("nothing to plot for '{title}'");
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for (name, xs, ys, color) in lines {
        let c = *color;
        chart
            .draw_series(LineSeries::new(
                xs.iter().copied().zip(ys.iter().copied()),
                c.stroke_width(2),
            ))
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

fn slice_window<'a>(t: &'a [f64], v: &'a [f64], t0: f64, t1: f64) -> (&'a [f64], &'a [f64]) {
    let a = t.partition_point(|x| *x < t0);
    let b = t.partition_point(|x| *x <= t1);
    (&t[a..b], &v[a..b])
}

/// Writes fig3_forecasts.png, fig5_position.png and fig6_errors.png into `out` from the runs
/// in `csv_dir`, at the smallest horizon >= 3 found there (else the largest). Returns the
/// files written.
pub fn plot_dir(csv_dir: &Path, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    ensure_font()?;
    let mut runs: Vec<(usize, String, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(csv_dir).with_context(|| {
        format!(
            "cannot list {}: run `auvms sweep --csv-dir` first",
            csv_dir.display()
        )
    })? {
        let path = entry?.path();
        let Some(name) = path.file_stem().and_then(|s| s.to_str()) else {
            continue;
        };
        if path.extension().and_then(|e| e.to_str()) != Some("csv") {
            continue;
        }
        if let Some((n, pred)) = name.strip_prefix('N').and_then(|r| r.split_once('-')) {
            if let Ok(n) = n.parse::<usize>() {
                runs.push((n, pred.to_string(), path.clone()));
            }
        }
    }
    if runs.is_empty() {
        bail!(
            "no run files (N<horizon>-<predictor>.csv) in {}: run `auvms sweep --csv-dir {}` first",
            csv_dir.display(),
            csv_dir.display()
        );
    }
    let horizons: Vec<usize> = runs.iter().map(|r| r.0).collect();
    let n = horizons
        .iter()
        .copied()
        .filter(|n| *n >= 3)
        .min()
        .or_else(|| horizons.iter().copied().max())
        .unwrap_or(3);
    let load = |pred: &str| -> Option<anyhow::Result<RunSeries>> {
        runs.iter()
            .find(|r| r.0 == n && r.1 == pred)
            .map(|r| RunSeries::read(&r.2))
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut written = Vec::new();

    // Fig. 3: 1-step forecasts of heave (w) and pitch rate (q) by AR order against the truth.
    let ar_runs: Vec<(String, RunSeries)> = ["ar2", "ar3", "ar4"]
        .iter()
        .filter_map(|p| load(p).map(|r| r.map(|s| (p.to_string(), s))))
        .collect::<anyhow::Result<_>>()?;
    if let Some((_, first)) = ar_runs.first() {
        let path = out.join("fig3_forecasts.png");
        let root = BitMapBackend::new(&path, (1200, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        let panels = root.split_evenly((2, 1));
        let t = first.col("t_secs")?;
        let span = t.last().copied().unwrap_or(0.0) - t[0];
        let t0 = t[0] + (0.2 * span).min(10.0);
        let t1 = (t0 + 5.0).min(t[0] + span);
        for (panel, (axis, label)) in panels
            .iter()
            .zip([("w", "heave rate w (m/s)"), ("q", "pitch rate q (rad/s)")])
        {
            let truth = first.col(&format!("actual_{axis}"))?;
            let (tw, vw) = slice_window(t, truth, t0, t1);
            let mut lines: Vec<Line<'_>> = vec![("true motion".into(), tw, vw, BLACK)];
            for (i, (name, run)) in ar_runs.iter().enumerate() {
                let (tf, vf) = slice_window(
                    run.col("t_secs")?,
                    run.col(&format!("forecast_{axis}"))?,
                    t0,
                    t1,
                );
                lines.push((
                    format!("{} forecast", name.to_uppercase()),
                    tf,
                    vf,
                    COLORS[i + 1],
                ));
            }
            draw_panel(
                panel,
                &format!("One-step forecasts vs true motion: {label}"),
                label,
                &lines,
            )?;
        }
        root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
        drop(panels);
        drop(root);
        written.push(path);
    }

    // Fig. 5: end-effector position, none against AR(2).
    let none = load("none").transpose()?;
    let ar2 = load("ar2").transpose()?;
    if let (Some(none), Some(ar2)) = (&none, &ar2) {
        let path = out.join("fig5_position.png");
        let root = BitMapBackend::new(&path, (1200, 1000)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        let panels = root.split_evenly((3, 1));
        let (tn, ta) = (none.col("t_secs")?, ar2.col("t_secs")?);
        let t_end = (tn[0] + 5.0).min(*tn.last().unwrap_or(&0.0));
        for (panel, axis) in panels.iter().zip(["x", "y", "z"]) {
            let col = format!("ee_{axis}_m");
            let (t1, v1) = slice_window(tn, none.col(&col)?, tn[0], t_end);
            let (t2, v2) = slice_window(ta, ar2.col(&col)?, ta[0], t_end);
            draw_panel(
                panel,
                &format!("End-effector {axis} in the inertial frame (N = {n})"),
                &format!("{axis} (m)"),
                &[
                    ("no prediction".into(), t1, v1, COLORS[0]),
                    ("AR(2) + MPC".into(), t2, v2, COLORS[1]),
                ],
            )?;
        }
        root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
        drop(panels);
        drop(root);
        written.push(path);
    }

    // Fig. 6: distance and angle error over time, none / last / AR(2).
    let last = load("last").transpose()?;
    let trio: Vec<(&str, &RunSeries)> = [
        ("no prediction", none.as_ref()),
        ("last value", last.as_ref()),
        ("AR(2)", ar2.as_ref()),
    ]
    .into_iter()
    .filter_map(|(n, r)| r.map(|r| (n, r)))
    .collect();
    if !trio.is_empty() {
        let path = out.join("fig6_errors.png");
        let root = BitMapBackend::new(&path, (1200, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        let panels = root.split_evenly((2, 1));
        for (panel, (col, label)) in panels.iter().zip([
            ("pos_error_mm", "distance from target (mm)"),
            ("ang_error_deg", "angle error (deg)"),
        ]) {
            let mut lines = Vec::new();
            for (i, (name, run)) in trio.iter().enumerate() {
                let t = run.col("t_secs")?;
                let t_end = (t[0] + 10.0).min(*t.last().unwrap_or(&0.0));
                let (tw, vw) = slice_window(t, run.col(col)?, t[0] + 1.0, t_end);
                lines.push((name.to_string(), tw, vw, COLORS[i]));
            }
            draw_panel(panel, &format!("{label} (N = {n})"), label, &lines)?;
        }
        root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
        drop(panels);
        drop(root);
        written.push(path);
    }
    if written.is_empty() {
        bail!(
            "{} has no none/last/ar2/ar3/ar4 runs at N = {n} to plot",
            csv_dir.display()
        );
    }
    Ok(written)
}

/// One panel of a figure: title, y label, lines.
pub(crate) type Panel<'a> = (String, String, Vec<Line<'a>>);

/// Draws `panels` stacked vertically into the PNG `path`.
pub(crate) fn figure(path: &Path, size: (u32, u32), panels: &[Panel<'_>]) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, (title, y_label, lines)) in areas.iter().zip(panels) {
        draw_panel(area, title, y_label, lines)?;
    }
    root.present()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(())
}

/// Writes the plots of a recorded session into `out`: errors.png (distance and angle error
/// over the run), motion.png (the body's and the end effector's displacement from their
/// start, mm, per axis of {I}: the arm holding still while the body moves), forecasts.png
/// (one-step forecasts of heave rate w and pitch rate q by every recorded predictor against
/// the recorded motion, 5 s) and timing.png (solve and step time per step). Returns the files.
pub fn plot_session(session: &super::report::Session, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    ensure_font()?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let dt = session.scenario.timing.dt_secs;
    let t_of = |k: u64| k as f64 * dt;
    let mut written = Vec::new();

    // Errors over the run, from the metrics window on.
    let from = session.scenario.timing.metrics_from_secs;
    let counted: Vec<_> = session
        .truths
        .iter()
        .filter(|t| t_of(t.header.k) >= from)
        .collect();
    let t: Vec<f64> = counted.iter().map(|x| t_of(x.header.k)).collect();
    let pos: Vec<f64> = counted.iter().map(|x| x.pos_error_mm).collect();
    let ang: Vec<f64> = counted.iter().map(|x| x.ang_error_deg).collect();
    let run = session.statuses.first().map_or_else(
        || "end effector".to_string(),
        |s| format!("{}, N = {}", s.selected_source, s.horizon),
    );
    let path = out.join("errors.png");
    figure(
        &path,
        (1200, 800),
        &[
            (
                "Distance of the end effector from its target".into(),
                "distance (mm)".into(),
                vec![(run.clone(), &t, &pos, COLORS[1])],
            ),
            (
                "Angle error of the end effector".into(),
                "angle error (deg)".into(),
                vec![(run.clone(), &t, &ang, COLORS[1])],
            ),
        ],
    )?;
    written.push(path);

    // Body and end effector displacement from their start.
    if let (Some(s0), Some(e0)) = (session.states.first(), session.truths.first()) {
        let tb: Vec<f64> = session.states.iter().map(|s| t_of(s.header.k)).collect();
        let te: Vec<f64> = session.truths.iter().map(|s| t_of(s.header.k)).collect();
        let axes: Vec<(Vec<f64>, Vec<f64>)> = (0..3)
            .map(|i| {
                (
                    session
                        .states
                        .iter()
                        .map(|s| 1e3 * (s.vehicle_position_m[i] - s0.vehicle_position_m[i]))
                        .collect(),
                    session
                        .truths
                        .iter()
                        .map(|s| 1e3 * (s.ee_position_m[i] - e0.ee_position_m[i]))
                        .collect(),
                )
            })
            .collect();
        let panels: Vec<Panel<'_>> = ["x", "y", "z"]
            .iter()
            .zip(&axes)
            .map(|(name, (body, ee))| {
                (
                    format!("Displacement from the start along {name} of the inertial frame"),
                    format!("{name} (mm)"),
                    vec![
                        (
                            "vehicle body".into(),
                            tb.as_slice(),
                            body.as_slice(),
                            COLORS[0],
                        ),
                        (
                            "end effector".into(),
                            te.as_slice(),
                            ee.as_slice(),
                            COLORS[1],
                        ),
                    ],
                )
            })
            .collect();
        let path = out.join("motion.png");
        figure(&path, (1200, 1000), &panels)?;
        written.push(path);
    }

    // One-step forecasts against the recorded motion, 5 s.
    let actual: Vec<(f64, [f64; 6])> = session
        .samples
        .iter()
        .filter_map(|s| Some((t_of(s.sample_step?), s.nu?)))
        .collect();
    if let (Some(first), Some(last)) = (actual.first(), actual.last()) {
        let span = last.0 - first.0;
        let t0 = first.0 + (0.2 * span).min(10.0);
        let t1 = (t0 + 5.0).min(last.0);
        let mut ids: Vec<&str> = session
            .forecasts
            .iter()
            .map(|(id, _)| id.as_str())
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let mut per_id: Vec<(String, Vec<f64>, [Vec<f64>; 2])> = Vec::new();
        for id in ids {
            let mut rows: Vec<(u64, [f64; 6])> = session
                .forecasts
                .iter()
                .filter(|(i, f)| i == id && !f.steps.is_empty())
                .map(|(_, f)| (f.start_step, f.steps[0]))
                .filter(|(k, _)| (t0..=t1).contains(&t_of(*k)))
                .collect();
            rows.sort_by_key(|r| r.0);
            rows.dedup_by_key(|r| r.0);
            per_id.push((
                id.to_string(),
                rows.iter().map(|r| t_of(r.0)).collect(),
                [
                    rows.iter().map(|r| r.1[2]).collect(),
                    rows.iter().map(|r| r.1[4]).collect(),
                ],
            ));
        }
        let win: Vec<&(f64, [f64; 6])> =
            actual.iter().filter(|a| (t0..=t1).contains(&a.0)).collect();
        let ta: Vec<f64> = win.iter().map(|a| a.0).collect();
        let truth = [
            win.iter().map(|a| a.1[2]).collect::<Vec<_>>(),
            win.iter().map(|a| a.1[4]).collect::<Vec<_>>(),
        ];
        let panels: Vec<Panel<'_>> = [("heave rate w", "w (m/s)"), ("pitch rate q", "q (rad/s)")]
            .iter()
            .enumerate()
            .map(|(axis, (name, label))| {
                let mut lines: Vec<Line<'_>> = vec![(
                    "recorded motion".into(),
                    ta.as_slice(),
                    truth[axis].as_slice(),
                    BLACK,
                )];
                for (i, (id, t, v)) in per_id.iter().enumerate() {
                    lines.push((
                        format!("{id} forecast"),
                        t.as_slice(),
                        v[axis].as_slice(),
                        COLORS[(i + 1) % COLORS.len()],
                    ));
                }
                (
                    format!("One-step forecasts vs the recorded motion: {name}"),
                    label.to_string(),
                    lines,
                )
            })
            .collect();
        let path = out.join("forecasts.png");
        figure(&path, (1200, 800), &panels)?;
        written.push(path);
    }

    // Solve and step time per step.
    if !session.statuses.is_empty() {
        let t: Vec<f64> = session.statuses.iter().map(|s| t_of(s.header.k)).collect();
        let solve: Vec<f64> = session.statuses.iter().map(|s| s.solve_time_us).collect();
        let step: Vec<f64> = session.statuses.iter().map(|s| s.step_time_us).collect();
        let path = out.join("timing.png");
        figure(
            &path,
            (1200, 600),
            &[(
                "Planner time per step".into(),
                "time (us)".into(),
                vec![
                    ("QP solve".into(), &t, &solve, COLORS[0]),
                    ("whole step".into(), &t, &step, COLORS[1]),
                ],
            )],
        )?;
        written.push(path);
    }
    Ok(written)
}
