//! The `auvms` command line: a thin shell over the auvms libraries.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use auvms::closed_loop::RunSpec;
use auvms::config::{ConfigError, Scenario};
use auvms::{bench, disturbance, plot, predict, sweep};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use predictor::PredictorSpec;

/// Keep an underwater vehicle-manipulator's end effector still while waves move the vehicle:
/// AR forecasts of the vehicle's body velocity and an MPC of the arm's joint velocities
/// (Woolfrey, Liu, Carmichael, ICRA 2016).
#[derive(Parser, Debug)]
#[command(name = "auvms", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the paper's Table 2 grid (horizons x predictors) in-process on the reference
    /// scenario and print it beside the paper's values.
    Sweep(SweepArgs),
    /// Forecast any uniformly sampled CSV series with a predictor (no motion pipeline).
    Predict(PredictArgs),
    /// Draw the paper's Fig. 3, 5 and 6 as PNGs from `sweep --csv-dir` output.
    ///
    /// fig3_forecasts.png: one-step forecasts of heave rate w and pitch rate q by AR(2),
    /// AR(3) and AR(4) against the true motion over 5 s. fig5_position.png: the end effector's
    /// x, y, z in the inertial frame, no prediction against AR(2) + MPC. fig6_errors.png:
    /// distance from the target and angle error over time for none, last value and AR(2).
    /// All at the smallest horizon >= 3 in the directory. Labels need a TrueType font (DejaVu
    /// Sans, or AUVMS_FONT=/path/to/font.ttf).
    Plot(PlotArgs),
    /// Measure latency percentiles of the AR update, the MPC solve and the whole control step.
    Bench(BenchArgs),
}

/// The scenario flags shared by every command that runs the closed loop.
#[derive(Args, Debug, Clone)]
struct ScenarioArgs {
    /// Scenario file (TOML); fields it names override the built-in reference scenario
    /// (configs/reference.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Motion file (CSV with header t,u,v,w,p,q,r in s, m/s, rad/s, body frame; any rate) to
    /// use as the sea. Default: the built-in seeded synthetic sea.
    #[arg(long, value_name = "FILE")]
    motion: Option<PathBuf>,
    /// Seed of the built-in synthetic sea [default: disturbance.seed of the scenario, 1].
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Where the run starts in the disturbance series, s from its start [default: 0].
    #[arg(long, value_name = "SECS")]
    start: Option<f64>,
    /// Length of each run, s [default: 60].
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// AR window n in samples [default: 12]; n - p >= p is required.
    #[arg(long, value_name = "N")]
    window: Option<usize>,
    /// Station keeping time constant in s (pulls the vehicle back to its start pose; use 10
    /// for runs of minutes) [default: off].
    #[arg(long = "station-keeping", value_name = "TAU_SECS")]
    station_keeping: Option<f64>,
}

#[derive(Args, Debug)]
struct SweepArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// MPC horizons N to run, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,3,5")]
    horizons: Vec<usize>,
    /// Predictors to run, comma-separated: none, last, arP (ar2, ar3, ...).
    #[arg(long, value_delimiter = ',', default_value = "none,last,ar2,ar3,ar4")]
    predictors: Vec<PredictorSpec>,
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

#[derive(Args, Debug)]
struct PredictArgs {
    /// Predictor: none, last or arP (ar2, ar3, ...).
    #[arg(long, default_value = "ar2")]
    model: PredictorSpec,
    /// AR window n in samples; n - p >= p is required.
    #[arg(long, default_value_t = 12)]
    window: usize,
    /// Steps to forecast from every sample.
    #[arg(long, default_value_t = 5)]
    horizon: usize,
    /// Input CSV: a header, first column a uniformly spaced time t in s, then any channels.
    #[arg(long, value_name = "FILE")]
    input: PathBuf,
    /// Output CSV with columns t,step,<channels> ("-" for standard output).
    #[arg(long, value_name = "FILE")]
    output: PathBuf,
}

#[derive(Args, Debug)]
struct PlotArgs {
    /// Directory written by `auvms sweep --csv-dir`.
    #[arg(long = "csv-dir", value_name = "DIR")]
    csv_dir: PathBuf,
    /// Directory for the PNGs.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct BenchArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Horizons to benchmark the MPC at (Clarabel only up to 5), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,3,5,10,20")]
    horizons: Vec<usize>,
    /// Write the rows as JSON to this file.
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
}

fn read_config(path: Option<&Path>) -> anyhow::Result<Scenario> {
    match path {
        None => Ok(Scenario::reference()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read configuration {}", p.display()))?;
            Ok(Scenario::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

/// The scenario with the command-line flags applied, checked again.
fn scenario(args: &ScenarioArgs) -> anyhow::Result<(Scenario, u64)> {
    let mut s = read_config(args.config.as_deref())?;
    if let Some(v) = args.start {
        s.timing.start_secs = v;
    }
    if let Some(v) = args.duration {
        s.timing.duration_secs = v;
    }
    if let Some(v) = args.window {
        s.predictor.window = v;
    }
    if let Some(v) = args.station_keeping {
        s.disturbance.station_keeping_tau_secs = v;
    }
    if let Some(v) = args.seed {
        s.disturbance.seed = v;
    }
    s.validate("command line")
        .map_err(|e| anyhow::anyhow!("{e} (check the flags)"))?;
    let seed = s.disturbance.seed;
    Ok((s, seed))
}

fn progress_bar(total: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(total);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg} [{bar:40.cyan/blue}] {pos}/{len} steps ({per_sec}, eta {eta})",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

fn cmd_sweep(a: SweepArgs) -> anyhow::Result<()> {
    let (scn, seed) = scenario(&a.scenario)?;
    if a.horizons.is_empty() || a.predictors.is_empty() {
        bail!("--horizons and --predictors need at least one value each");
    }
    for &n in &a.horizons {
        scn.mpc_config(n)
            .validate()
            .map_err(|e| anyhow::anyhow!("--horizons {n}: {e}"))?;
    }
    for p in &a.predictors {
        p.check_window(scn.predictor.window)
            .map_err(|e| anyhow::anyhow!("--predictors {p}: {e} (raise --window)"))?;
    }
    let series = disturbance::load(&scn, a.scenario.motion.as_deref(), seed)?;
    let window = series.window(scn.timing.start_secs, scn.timing.duration_secs)?;
    let specs: Vec<RunSpec> = a
        .horizons
        .iter()
        .flat_map(|&horizon| {
            a.predictors
                .iter()
                .map(move |&predictor| RunSpec { predictor, horizon })
        })
        .collect();
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        bail!("--jobs must be >= 1");
    }
    tracing::info!(
        source = %series.source,
        runs = specs.len(),
        steps_per_run = scn.steps(),
        jobs,
        "sweep"
    );
    let pb = progress_bar((specs.len() * scn.steps()) as u64, "sweep");
    let started = Instant::now();
    let results = sweep::run_grid(&scn, window, &specs, jobs, a.csv_dir.is_some(), &|n| {
        pb.inc(n)
    })?;
    pb.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    let metrics: Vec<_> = results.iter().map(|r| r.metrics.clone()).collect();
    println!(
        "auvms sweep: {} ({:.1} s from {:.1} s), {} runs x {} steps in {:.2} s on {} jobs\n",
        series.source,
        scn.timing.duration_secs,
        scn.timing.start_secs,
        specs.len(),
        scn.steps(),
        elapsed,
        jobs
    );
    print!("{}", sweep::markdown_table(&metrics));
    let fallbacks: u64 = results.iter().map(|r| r.counters.fallbacks).sum();
    let safe_stops: u64 = results.iter().map(|r| r.counters.safe_stops).sum();
    println!(
        "\nsolver: {} fallbacks to Clarabel, {} safe stops over {} steps",
        fallbacks,
        safe_stops,
        specs.len() * scn.steps()
    );
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&metrics)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if let Some(dir) = &a.csv_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for r in &results {
            if let Some(rows) = &r.series {
                sweep::write_series(&dir.join(sweep::series_file_name(&r.spec)), rows)?;
            }
        }
        println!("wrote {} time series into {}", results.len(), dir.display());
    }
    Ok(())
}

fn cmd_predict(a: PredictArgs) -> anyhow::Result<()> {
    let name = a.input.display().to_string();
    let file = std::fs::File::open(&a.input).with_context(|| format!("cannot open {name}"))?;
    let series = predict::read_series(std::io::BufReader::new(file), &name)?;
    let rows = if a.output.as_os_str() == "-" {
        predict::write_forecasts(
            &series,
            a.model,
            a.window,
            a.horizon,
            std::io::stdout().lock(),
        )?
    } else {
        let out = std::fs::File::create(&a.output)
            .with_context(|| format!("cannot create {}", a.output.display()))?;
        predict::write_forecasts(&series, a.model, a.window, a.horizon, out)?
    };
    eprintln!(
        "{} forecast rows ({} x {} channels at dt {} s) -> {}",
        rows,
        a.model,
        series.channels.len(),
        series.dt_secs,
        a.output.display()
    );
    Ok(())
}

fn cmd_plot(a: PlotArgs) -> anyhow::Result<()> {
    for p in plot::plot_dir(&a.csv_dir, &a.out)? {
        println!("wrote {}", p.display());
    }
    Ok(())
}

fn cmd_bench(a: BenchArgs) -> anyhow::Result<()> {
    let (mut scn, seed) = scenario(&a.scenario)?;
    if a.scenario.duration.is_none() {
        scn.timing.duration_secs = 300.0;
    }
    let series = disturbance::load(&scn, a.scenario.motion.as_deref(), seed)?;
    let window = series.window(scn.timing.start_secs, scn.timing.duration_secs)?;
    let pb = ProgressBar::new_spinner();
    let rows = bench::run(&scn, window, &a.horizons, &|what| {
        pb.set_message(what.to_string())
    })?;
    pb.finish_and_clear();
    println!(
        "auvms bench: {} control steps per row of {} (single thread)\n",
        scn.steps(),
        series.source
    );
    println!("| measured | samples | p50 us | p99 us |\n|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {:.2} | {:.2} |",
            r.name, r.samples, r.p50_us, r.p99_us
        );
    }
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sweep(a) => cmd_sweep(a),
        Command::Predict(a) => cmd_predict(a),
        Command::Plot(a) => cmd_plot(a),
        Command::Bench(a) => cmd_bench(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let config_hint = e.downcast_ref::<ConfigError>().is_some();
            eprintln!("error: {e:#}");
            if config_hint {
                eprintln!("(see configs/reference.toml for every field, its unit and range)");
            }
            ExitCode::FAILURE
        }
    }
}
