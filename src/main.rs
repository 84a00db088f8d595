//! The `auvms` command line: a thin shell over the auvms libraries.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use auvms::closed_loop::RunSpec;
use auvms::config::{ConfigError, Scenario};
use auvms::{bench, disturbance, node, plot, predict, sweep};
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
    /// Start the whole system: simulator, predictors and planner as separate processes on one
    /// Zenoh session, with a live summary and the metrics at the end.
    Up(UpArgs),
    /// Run the simulated vehicle and arm as a Zenoh process.
    VehicleSim(SimArgs),
    /// Run one predictor as a Zenoh process, publishing on forecast/<id>.
    Predictor(PredictorArgs),
    /// Run the MPC planner as a Zenoh process.
    Planner(PlannerArgs),
    /// List the live components of a robot (from their liveliness tokens).
    Ps(PsArgs),
    /// Make the planner use another predictor's forecasts from the next tick on.
    Switch(SwitchArgs),
    /// Print the JSON Schema of every message type (for clients in other languages).
    Schema,
    /// Record every sample on the robot's keys into an MCAP file (Foxglove and the Python
    /// mcap library read it).
    Record(RecordArgs),
    /// The figures of a session from its recording alone: Table 2 metrics, solve times,
    /// missed ticks, fallbacks, and every predictor's forecast RMSE per horizon step. Reads a
    /// recording cut off by a crash up to its last complete chunk.
    Report(ReportArgs),
    /// Send a recording's messages again on their keys (open loop), on their recorded timing
    /// or scaled: for a viewer, another tool, or a predictor under test that only listens.
    /// Connects to a running system (tcp/127.0.0.1:7447) unless told otherwise.
    ///
    /// Messages go out on their recorded keys (`--robot` is not used); `--remap` moves them,
    /// e.g. `--remap auvms/spir=auvms/replay`, so that a live system is not disturbed.
    Play(PlayArgs),
    /// The predictor leaderboard of a recorded sea: every predictor and the MPC run offline
    /// (in-process, deterministic) over a recording's disturbance stream, ranked by mean
    /// position error at each horizon.
    Evaluate(EvaluateArgs),
}

#[derive(Args, Debug)]
struct PlayArgs {
    /// The recording (.mcap).
    file: PathBuf,
    #[command(flatten)]
    net: node::CommonArgs,
    /// Speed factor on the recorded timing (2 = twice as fast).
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    speed: f64,
    /// Start again at the end, until stopped (Ctrl-C).
    #[arg(long = "loop")]
    looped: bool,
    /// Skip the first SECS of the recording (by publish time).
    #[arg(long, value_name = "SECS")]
    start: Option<f64>,
    /// Stop SECS after the recording's start (by publish time).
    #[arg(long, value_name = "SECS")]
    end: Option<f64>,
    /// Only the topics that intersect this key expression, e.g. 'auvms/*/disturbance'
    /// [default: every recorded key].
    #[arg(long, value_name = "SELECTOR")]
    keys: Option<String>,
    /// Send topics under FROM under TO instead, e.g. auvms/spir=auvms/replay (repeat the
    /// flag for several; the first that applies wins).
    #[arg(long, value_name = "FROM=TO")]
    remap: Vec<recorder::Remap>,
    /// Seconds to wait for a subscriber to any played key before the first message.
    #[arg(long, default_value_t = 2.0, value_name = "SECS")]
    wait: f64,
}

#[derive(Args, Debug)]
struct EvaluateArgs {
    /// The recording (.mcap) whose sea to use.
    file: PathBuf,
    /// Predictors to run, comma-separated: none, last, arP.
    #[arg(long, value_delimiter = ',', default_value = "none,last,ar2,ar3,ar4")]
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
    /// Runs in parallel [default: all cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Write the ranked rows as a JSON array (the fields of `sweep --json`, rank, vs_none).
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
}

#[derive(Args, Debug)]
struct ReportArgs {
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

#[derive(Args, Debug)]
struct RecordArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    net: node::CommonArgs,
    /// Output file [default: recordings/<robot>-<UTC time>.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    out: Option<PathBuf>,
    /// Key expression to record [default: auvms/<robot>/**].
    #[arg(long, value_name = "SELECTOR")]
    keys: Option<String>,
    /// Messages the writer may fall behind by before a message is dropped (and counted).
    #[arg(long, default_value_t = 65_536)]
    queue: usize,
    /// Component id.
    #[arg(long, default_value = "recorder")]
    id: String,
    #[arg(long, hide = true)]
    parent_pid: Option<u32>,
}

#[derive(Args, Debug)]
struct UpArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// MPC horizon N [default: mpc.horizon, 3].
    #[arg(long, value_name = "N")]
    horizon: Option<usize>,
    /// realtime: 20 Hz of wall time; lockstep: deterministic, as fast as the loop allows.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: node::ClockKind,
    /// Predictors to start, SPEC or SPEC:ID (e.g. ar2, last, ar3:topside-ar3); repeat the flag
    /// for several. The planner starts on the first [default: predictor.model, ar2].
    #[arg(long = "predictor", value_name = "SPEC[:ID]")]
    predictors: Vec<node::up::PredictorLaunch>,
    /// Write the metrics as one JSON object (the fields of `sweep --json` and the runtime's).
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
    /// Robot id (key space auvms/<robot>/...).
    #[arg(long, default_value = "spir")]
    robot: String,
    /// Endpoint to listen on, so that any Zenoh client can join.
    #[arg(long, value_name = "ENDPOINT", default_value = node::DEFAULT_ENDPOINT)]
    listen: String,
    /// Join an existing Zenoh router or system at this endpoint instead of listening.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh configuration file (JSON5) for up's own session.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Do not draw the live summary.
    #[arg(long)]
    quiet: bool,
    /// Record the session into this MCAP file [default: recordings/<robot>-<UTC time>.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Do not record the session.
    #[arg(long, conflicts_with = "record")]
    no_record: bool,
}

#[derive(Args, Debug)]
struct SimArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    net: node::CommonArgs,
    /// realtime or lockstep.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: node::ClockKind,
    /// Component id.
    #[arg(long, default_value = "sim")]
    id: String,
    /// Stop the arm after this many periods without a command.
    #[arg(long, default_value_t = 2)]
    command_timeout_periods: u32,
    /// Seconds to wait for a planner before the first step.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout: f64,
    /// Lockstep: poll for the command this many microseconds before parking the task (lower
    /// latency and more ticks per second for more CPU); 0 parks at once. Realtime never polls.
    #[arg(long, default_value_t = 1000)]
    spin_us: u64,
    /// Write the run's summary (the sim/summary message) as JSON to this file at the end.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    #[arg(long, hide = true)]
    parent_pid: Option<u32>,
}

#[derive(Args, Debug)]
struct PredictorArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    net: node::CommonArgs,
    /// none, last or arP [default: predictor.model].
    #[arg(long)]
    model: Option<PredictorSpec>,
    /// Component id; forecasts go to forecast/<id> [default: the model].
    #[arg(long)]
    id: Option<String>,
    /// Steps per forecast [default: mpc.horizon + 2].
    #[arg(long)]
    steps: Option<usize>,
    /// realtime or lockstep (for stamps).
    #[arg(long, value_enum, default_value = "realtime")]
    clock: node::ClockKind,
    #[arg(long, hide = true)]
    parent_pid: Option<u32>,
}

#[derive(Args, Debug)]
struct PlannerArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    net: node::CommonArgs,
    /// MPC horizon N [default: mpc.horizon].
    #[arg(long)]
    horizon: Option<usize>,
    /// The predictor id to start on [default: predictor.model].
    #[arg(long)]
    predictor: Option<String>,
    /// realtime or lockstep.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: node::ClockKind,
    /// Component id.
    #[arg(long, default_value = "planner")]
    id: String,
    /// Seconds to wait for the selected predictor before starting on the fallback.
    #[arg(long, default_value_t = 10.0)]
    startup_timeout: f64,
    /// Write what the planner did (steps, fallbacks, shifted forecasts, sources used) as JSON to
    /// this file when it stops.
    #[arg(long, value_name = "FILE")]
    report_json: Option<PathBuf>,
    #[arg(long, hide = true)]
    parent_pid: Option<u32>,
}

#[derive(Args, Debug)]
struct PsArgs {
    #[command(flatten)]
    net: node::CommonArgs,
    /// How long to collect answers, ms.
    #[arg(long, default_value_t = 1000)]
    wait_ms: u64,
}

#[derive(Args, Debug)]
struct SwitchArgs {
    #[command(flatten)]
    net: node::CommonArgs,
    /// The predictor id to use.
    #[arg(long)]
    predictor: String,
    /// How long to wait for the planner's answer, ms.
    #[arg(long, default_value_t = 3000)]
    wait_ms: u64,
}

/// The scenario flags shared by every command that runs the closed loop.
#[derive(Args, Debug, Clone)]
struct ScenarioArgs {
    /// Scenario file (TOML); fields it names override the built-in reference scenario
    /// (configs/reference.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The sea: a motion file (CSV with header t,u,v,w,p,q,r in s, m/s, rad/s, body frame;
    /// any rate; through the scenario's pipeline) or an auvms recording (.mcap: its recorded
    /// disturbance stream, exactly as recorded, from its first step). Default: the built-in
    /// seeded synthetic sea.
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

/// Every horizon with every predictor, each checked against the scenario.
fn grid(
    scn: &Scenario,
    horizons: &[usize],
    predictors: &[PredictorSpec],
) -> anyhow::Result<Vec<RunSpec>> {
    if horizons.is_empty() || predictors.is_empty() {
        bail!("--horizons and --predictors need at least one value each");
    }
    for &n in horizons {
        scn.mpc_config(n)
            .validate()
            .map_err(|e| anyhow::anyhow!("--horizons {n}: {e}"))?;
    }
    for p in predictors {
        p.check_window(scn.predictor.window)
            .map_err(|e| anyhow::anyhow!("--predictors {p}: {e} (raise --window)"))?;
    }
    Ok(horizons
        .iter()
        .flat_map(|&horizon| {
            predictors
                .iter()
                .map(move |&predictor| RunSpec { predictor, horizon })
        })
        .collect())
}

/// `--jobs`, or every core.
fn jobs_or_all_cores(jobs: Option<usize>) -> anyhow::Result<usize> {
    let jobs = jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        bail!("--jobs must be >= 1");
    }
    Ok(jobs)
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
    let specs = grid(&scn, &a.horizons, &a.predictors)?;
    let series = disturbance::load(&scn, a.scenario.motion.as_deref(), seed)?;
    let window = series.window(scn.timing.start_secs, scn.timing.duration_secs)?;
    let jobs = jobs_or_all_cores(a.jobs)?;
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

impl ScenarioArgs {
    /// The flags again, for a child process.
    fn to_flags(&self) -> Vec<String> {
        let mut v = Vec::new();
        let mut push = |flag: &str, val: Option<String>| {
            if let Some(val) = val {
                v.push(flag.to_string());
                v.push(val);
            }
        };
        push(
            "--config",
            self.config.as_ref().map(|p| p.display().to_string()),
        );
        push(
            "--motion",
            self.motion.as_ref().map(|p| p.display().to_string()),
        );
        push("--seed", self.seed.map(|x| x.to_string()));
        push("--start", self.start.map(|x| x.to_string()));
        push("--duration", self.duration.map(|x| x.to_string()));
        push("--window", self.window.map(|x| x.to_string()));
        push(
            "--station-keeping",
            self.station_keeping.map(|x| x.to_string()),
        );
        v
    }
}

fn block_on<F: std::future::Future<Output = anyhow::Result<()>>>(f: F) -> anyhow::Result<()> {
    node::runtime()?.block_on(f)
}

fn cmd_vehicle_sim(a: SimArgs) -> anyhow::Result<()> {
    if let Some(pid) = a.parent_pid {
        node::die_with_parent(pid);
    }
    let (scn, seed) = scenario(&a.scenario)?;
    let keys = a.net.keys()?;
    let series = disturbance::load(&scn, a.scenario.motion.as_deref(), seed)?;
    let window = series
        .window(scn.timing.start_secs, scn.timing.duration_secs)?
        .to_vec();
    let opts = node::vehicle_sim::SimOptions {
        scenario: scn,
        disturbance: window,
        clock: a.clock,
        id: a.id,
        command_timeout_periods: a.command_timeout_periods.max(1),
        resend: std::time::Duration::from_millis(200),
        lockstep_timeout: std::time::Duration::from_secs(10),
        startup_timeout: std::time::Duration::from_secs_f64(a.startup_timeout.max(0.0)),
        spin: std::time::Duration::from_micros(a.spin_us),
    };
    let cfg = a.net.zenoh_config()?;
    block_on(async move {
        let session = node::open_session(cfg, !a.net.listen.is_empty()).await?;
        let summary =
            node::vehicle_sim::run(opts, &session, &keys, node::shutdown_signal()).await?;
        tracing::info!(
            ticks = summary.ticks,
            pos_mean_mm = summary.pos_mean_mm,
            "vehicle-sim done"
        );
        if let Some(path) = &a.summary_json {
            std::fs::write(path, protocol::encode(&summary))
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        let _ = session.close().await;
        Ok(())
    })
}

fn cmd_predictor(a: PredictorArgs) -> anyhow::Result<()> {
    if let Some(pid) = a.parent_pid {
        node::die_with_parent(pid);
    }
    let (scn, _) = scenario(&a.scenario)?;
    let keys = a.net.keys()?;
    let spec = a.model.unwrap_or(scn.predictor.model);
    spec.check_window(scn.predictor.window)
        .map_err(|e| anyhow::anyhow!("--model {spec}: {e} (raise --window)"))?;
    let opts = node::predictor::PredictorOptions {
        spec,
        window: scn.predictor.window,
        steps: a.steps.unwrap_or(scn.mpc.horizon + 2).max(1),
        id: a.id.unwrap_or_else(|| spec.to_string()),
        dt_secs: scn.timing.dt_secs,
        clock: a.clock,
    };
    let cfg = a.net.zenoh_config()?;
    block_on(async move {
        let session = node::open_session(cfg, !a.net.listen.is_empty()).await?;
        let n = node::predictor::run(opts, &session, &keys, node::shutdown_signal()).await?;
        tracing::info!(forecasts = n, "predictor done");
        let _ = session.close().await;
        Ok(())
    })
}

fn cmd_planner(a: PlannerArgs) -> anyhow::Result<()> {
    if let Some(pid) = a.parent_pid {
        node::die_with_parent(pid);
    }
    let (scn, _) = scenario(&a.scenario)?;
    let keys = a.net.keys()?;
    let horizon = a.horizon.unwrap_or(scn.mpc.horizon);
    let predictor = a
        .predictor
        .unwrap_or_else(|| scn.predictor.model.to_string());
    let dt = scn.timing.dt_secs;
    let opts = node::planner::PlannerOptions {
        scenario: scn,
        horizon,
        id: a.id,
        clock: a.clock,
        predictor,
        forecast_wait: std::time::Duration::from_secs_f64(dt * 0.5),
        stale_periods: 2,
        score_window: 200,
        score_every: 20,
        startup_timeout: std::time::Duration::from_secs_f64(a.startup_timeout.max(0.0)),
    };
    let cfg = a.net.zenoh_config()?;
    block_on(async move {
        let session = node::open_session(cfg, !a.net.listen.is_empty()).await?;
        let r = node::planner::run(opts, &session, &keys, node::shutdown_signal()).await?;
        tracing::info!(
            steps = r.steps,
            fallbacks = r.fallback_ticks,
            "planner done"
        );
        if let Some(path) = &a.report_json {
            std::fs::write(path, serde_json::to_string_pretty(&r)? + "\n")
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
        let _ = session.close().await;
        Ok(())
    })
}

fn cmd_up(a: UpArgs) -> anyhow::Result<()> {
    let (scn, _) = scenario(&a.scenario)?;
    let horizon = a.horizon.unwrap_or(scn.mpc.horizon);
    scn.mpc_config(horizon)
        .validate()
        .map_err(|e| anyhow::anyhow!("--horizon {horizon}: {e}"))?;
    let predictors = if a.predictors.is_empty() {
        vec![node::up::PredictorLaunch {
            spec: scn.predictor.model,
            id: scn.predictor.model.to_string(),
        }]
    } else {
        a.predictors.clone()
    };
    for p in &predictors {
        p.spec
            .check_window(scn.predictor.window)
            .map_err(|e| anyhow::anyhow!("--predictor {}: {e} (raise --window)", p.spec))?;
    }
    // Check the disturbance source here, so that a bad file fails before anything starts.
    let series = disturbance::load(&scn, a.scenario.motion.as_deref(), scn.disturbance.seed)?;
    series.window(scn.timing.start_secs, scn.timing.duration_secs)?;
    let net = node::CommonArgs {
        robot: a.robot.clone(),
        connect: a.connect.clone(),
        listen: if a.connect.is_empty() {
            vec![a.listen.clone()]
        } else {
            Vec::new()
        },
        mode: node::Mode::Peer,
        zenoh_config: a.zenoh_config.clone(),
    };
    let keys = net.keys()?;
    let cfg = net.zenoh_config()?;
    let child_connect = if a.connect.is_empty() {
        vec![a.listen.clone()]
    } else {
        a.connect.clone()
    };
    let opts = node::up::UpOptions {
        exe: std::env::current_exe().context("cannot find the auvms executable")?,
        scenario_flags: a.scenario.to_flags(),
        robot: a.robot.clone(),
        clock: a.clock,
        horizon,
        predictors,
        child_connect,
        steps: scn.steps() as u64,
        live: !a.quiet,
        record: (!a.no_record).then(|| {
            a.record
                .clone()
                .unwrap_or_else(|| node::record::default_path(&a.robot))
        }),
    };
    let listening = a.connect.is_empty();
    block_on(async move {
        let session = node::open_session(cfg, listening).await?;
        let started = Instant::now();
        let result = node::up::run(opts, &session, &keys, node::shutdown_signal()).await;
        let _ = session.close().await;
        let Some(m) = result? else {
            println!("auvms up: stopped before the end of the run");
            return Ok(());
        };
        println!(
            "auvms up: {} clock, N={}, {} steps in {:.2} s\n",
            a.clock.as_str(),
            m.metrics.horizon,
            m.metrics.steps,
            started.elapsed().as_secs_f64()
        );
        println!("| predictor | pos mean mm | pos std mm | ang mean deg | ang std deg | solve p50/p99 us | latency p50/p99/max us | ticks/s | missed | fallbacks | safe stops | dropped | limit violations |");
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        println!(
            "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1} / {:.1} | {:.0} / {:.0} / {:.0} | {:.0} | {} | {} | {} | {} | {} |",
            m.metrics.predictor, m.metrics.pos_mean_mm, m.metrics.pos_std_mm, m.metrics.ang_mean_deg,
            m.metrics.ang_std_deg, m.metrics.solve_p50_us, m.metrics.solve_p99_us,
            m.latency_p50_us, m.latency_p99_us, m.latency_max_us, m.ticks_per_sec, m.missed_ticks, m.fallback_ticks,
            m.safe_stops, m.dropped_messages, m.metrics.limit_violations
        );
        if let Some(path) = &a.json {
            std::fs::write(path, serde_json::to_string_pretty(&m)? + "\n")
                .with_context(|| format!("cannot write {}", path.display()))?;
            println!("wrote {}", path.display());
        }
        Ok(())
    })
}

fn cmd_ps(a: PsArgs) -> anyhow::Result<()> {
    let keys = a.net.keys()?;
    let cfg = a.net.zenoh_config()?;
    block_on(async move {
        let session = node::open_session(cfg, !a.net.listen.is_empty()).await?;
        // Give the session a moment to reach its peers.
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        let live =
            node::up::ps(&session, &keys, std::time::Duration::from_millis(a.wait_ms)).await?;
        if live.is_empty() {
            println!(
                "no live components of robot '{}' (is `auvms up` running? --connect to reach it)",
                a.net.robot
            );
        } else {
            println!("| component | id |\n|---|---|");
            for (c, id) in live {
                println!("| {c} | {id} |");
            }
        }
        let _ = session.close().await;
        Ok(())
    })
}

fn cmd_switch(a: SwitchArgs) -> anyhow::Result<()> {
    let keys = a.net.keys()?;
    let cfg = a.net.zenoh_config()?;
    block_on(async move {
        let session = node::open_session(cfg, !a.net.listen.is_empty()).await?;
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        let reply = node::up::switch(
            &session,
            &keys,
            &a.predictor,
            std::time::Duration::from_millis(a.wait_ms),
        )
        .await;
        let _ = session.close().await;
        let reply = reply?;
        if !reply.ok {
            bail!("{}", reply.message);
        }
        println!("{} (selected: {})", reply.message, reply.selected);
        Ok(())
    })
}

fn cmd_record(a: RecordArgs) -> anyhow::Result<()> {
    if let Some(pid) = a.parent_pid {
        node::die_with_parent(pid);
    }
    let (scn, _) = scenario(&a.scenario)?;
    let keys = a.net.keys()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| node::record::default_path(&a.net.robot));
    let mut metadata = std::collections::BTreeMap::new();
    metadata.insert(
        "auvms_version".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    metadata.insert(
        "git_commit".to_string(),
        env!("AUVMS_GIT_COMMIT").to_string(),
    );
    metadata.insert("robot".to_string(), a.net.robot.clone());
    metadata.insert(
        "configuration".to_string(),
        toml::to_string(&scn).unwrap_or_default(),
    );
    metadata.insert(
        "scenario_flags".to_string(),
        a.scenario.to_flags().join(" "),
    );
    let opts = node::record::RecordOptions {
        out: out.clone(),
        keys: a.keys.clone().unwrap_or_else(|| keys.all()),
        queue: a.queue,
        metadata,
        id: a.id.clone(),
        frames: Some(scn.system()?),
    };
    let cfg = a.net.zenoh_config()?;
    block_on(async move {
        let session = node::open_session(cfg, !a.net.listen.is_empty()).await?;
        let r = node::record::run(opts, &session, &keys, node::shutdown_signal()).await?;
        let _ = session.close().await;
        eprintln!(
            "recorded {} messages ({} raw, {} derived frames, {} bytes, {} channels) into {}; {} dropped",
            r.stats.messages,
            r.stats.raw_messages,
            r.stats.frames,
            r.stats.bytes,
            r.stats.channels,
            out.display(),
            r.dropped
        );
        Ok(())
    })
}

fn cmd_report(a: ReportArgs) -> anyhow::Result<()> {
    let (name, rec) = auvms::report::read_recording_file(&a.file)?;
    let session = auvms::report::Session::from_recording(&name, &rec)?;
    let r = session.report(rec.complete);
    println!(
        "auvms report: {name} ({} messages{})\n",
        rec.messages.len(),
        if rec.complete {
            ""
        } else {
            "; cut off: read to its last complete chunk"
        }
    );
    println!("| N | predictor | pos mean mm | pos std mm | ang mean deg | ang std deg | steps | solve p50/p99 us | missed | fallbacks | limit violations |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    println!(
        "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {:.1} / {:.1} | {} | {} | {} |",
        r.metrics.horizon,
        r.metrics.predictor,
        r.metrics.pos_mean_mm,
        r.metrics.pos_std_mm,
        r.metrics.ang_mean_deg,
        r.metrics.ang_std_deg,
        r.metrics.steps,
        r.metrics.solve_p50_us,
        r.metrics.solve_p99_us,
        r.missed_ticks,
        r.fallback_ticks,
        r.metrics.limit_violations
    );
    println!("\nforecast RMSE per horizon step (mean over the six axes):\n");
    println!(
        "| predictor | {} |",
        (1..=r.metrics.horizon)
            .map(|h| format!("step {h}"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|{}", "---|".repeat(r.metrics.horizon));
    for (id, rows) in &r.forecast_rmse {
        let cells: Vec<String> = rows
            .iter()
            .map(|row| format!("{:.5}", row.iter().sum::<f64>() / 6.0))
            .collect();
        println!("| {id} | {} |", cells.join(" | "));
    }
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&r)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(dir) = &a.plots {
        for p in plot::plot_session(&session, dir)? {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}

fn cmd_play(a: PlayArgs) -> anyhow::Result<()> {
    let (name, rec) = auvms::report::read_recording_file(&a.file)?;
    let opts = node::play::PlayOptions {
        speed: a.speed,
        looped: a.looped,
        window: recorder::PlayWindow {
            start_secs: a.start,
            end_secs: a.end,
        },
        keys: a.keys.clone(),
        remap: a.remap.clone(),
        wait_for_subscriber: std::time::Duration::from_secs_f64(a.wait.max(0.0)),
    };
    let items = node::play::plan(&rec, &opts)?;
    if items.is_empty() {
        bail!(
            "{name}: nothing to play ({} messages; none in the --start/--end window that --keys selects)",
            rec.messages.len()
        );
    }
    let span_secs = items.last().map_or(0.0, |i| i.offset_ns as f64 * 1e-9);
    eprintln!(
        "auvms play: {name}: {} messages over {:.1} s at {}x{}",
        items.len(),
        span_secs,
        a.speed,
        if a.looped { ", looping" } else { "" }
    );
    let pb = ProgressBar::new(items.len() as u64);
    if let Ok(style) = ProgressStyle::with_template(
        "play [{bar:40.cyan/blue}] {pos}/{len} messages ({elapsed_precise}, eta {eta})",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    let cfg = a.net.zenoh_config()?;
    block_on(async move {
        let session = node::open_session(cfg, !a.net.listen.is_empty()).await?;
        let r = node::play::run(
            &rec,
            &items,
            &opts,
            &session,
            node::shutdown_signal(),
            |n| pb.set_position(n),
        )
        .await;
        pb.finish_and_clear();
        let _ = session.close().await;
        let r = r?;
        eprintln!(
            "played {} messages in {} pass{}{}",
            r.published,
            r.passes,
            if r.passes == 1 { "" } else { "es" },
            if r.interrupted { " (stopped)" } else { "" }
        );
        Ok(())
    })
}

fn cmd_evaluate(a: EvaluateArgs) -> anyhow::Result<()> {
    let (name, rec) = auvms::report::read_recording_file(&a.file)?;
    let mut scn = match &a.config {
        Some(p) => read_config(Some(p))?,
        None => auvms::report::recorded_scenario(&name, &rec)?.unwrap_or_else(Scenario::reference),
    };
    // The recorded velocity already holds the recorded run's station keeping.
    scn.disturbance.station_keeping_tau_secs = 0.0;
    let series = disturbance::recorded_motion(&name, &rec, &scn)?;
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
    scn.validate("command line")
        .map_err(|e| anyhow::anyhow!("{e} (check --start, --duration and --window)"))?;
    let specs = grid(&scn, &a.horizons, &a.predictors)?;
    let window = series.window(scn.timing.start_secs, scn.timing.duration_secs)?;
    let jobs = jobs_or_all_cores(a.jobs)?;
    let pb = progress_bar((specs.len() * scn.steps()) as u64, "evaluate");
    let results = sweep::run_grid(&scn, window, &specs, jobs, false, &|n| pb.inc(n))?;
    pb.finish_and_clear();
    let metrics: Vec<_> = results.iter().map(|r| r.metrics.clone()).collect();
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
        std::fs::write(path, serde_json::to_string_pretty(&ranked)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn cmd_schema() -> anyhow::Result<()> {
    let all: serde_json::Map<String, serde_json::Value> = protocol::schemas()
        .into_iter()
        .map(|(name, schema)| (name.to_string(), schema))
        .collect();
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "schema_version": protocol::SCHEMA_VERSION,
            "types": all,
        }))?
    );
    Ok(())
}

fn main() -> ExitCode {
    node::cap_zenoh_threads();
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
        Command::Up(a) => cmd_up(a),
        Command::VehicleSim(a) => cmd_vehicle_sim(a),
        Command::Predictor(a) => cmd_predictor(a),
        Command::Planner(a) => cmd_planner(a),
        Command::Ps(a) => cmd_ps(a),
        Command::Switch(a) => cmd_switch(a),
        Command::Schema => cmd_schema(),
        Command::Record(a) => cmd_record(a),
        Command::Report(a) => cmd_report(a),
        Command::Evaluate(a) => cmd_evaluate(a),
        Command::Play(a) => cmd_play(a),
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
