//! The command line: one file per command, each owning its arguments and its `run`. What
//! several commands share is here: the scenario flags and the scenario they resolve to, the
//! sweep grid, `--jobs`, progress bars and JSON output.

pub mod acl;
pub mod bench;
pub mod certs;
pub mod evaluate;
pub mod hardware;
pub mod onboard;
pub mod planner;
pub mod play;
pub mod plot;
pub mod predict;
pub mod predictor;
pub mod ps;
pub mod record;
pub mod recover;
pub mod report;
pub mod ros2;
pub mod schema;
pub mod sweep;
pub mod switch;
pub mod task;
pub mod up;
pub mod vehicle_sim;
pub mod view;

use std::path::{Path, PathBuf};

use ::predictor::PredictorSpec;
use anyhow::{bail, Context};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::lab::closed_loop::RunSpec;
use crate::scenario::Scenario;

/// The scenario flags shared by every command that runs the closed loop.
#[derive(Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// Scenario file (TOML); fields it names override the built-in reference scenario
    /// (configs/reference.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The sea: a motion file (CSV with header t,u,v,w,p,q,r in s, m/s, rad/s, body frame;
    /// any rate; through the scenario's pipeline) or an auvms recording (.mcap: its recorded
    /// disturbance stream, exactly as recorded, from its first step). Default: the built-in
    /// seeded synthetic sea.
    #[arg(long, value_name = "FILE")]
    pub motion: Option<PathBuf>,
    /// Seed of the built-in synthetic sea [default: disturbance.seed of the scenario, 1].
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Where the run starts in the disturbance series, s from its start [default: 0].
    #[arg(long, value_name = "SECS")]
    pub start: Option<f64>,
    /// Length of each run, s [default: 60].
    #[arg(long, value_name = "SECS")]
    pub duration: Option<f64>,
    /// AR window n in samples [default: 12]; n - p >= p is required.
    #[arg(long, value_name = "N")]
    pub window: Option<usize>,
    /// rlsP's forgetting factor lambda in (0, 1] [default: predictor.forgetting, 0.999].
    #[arg(long, value_name = "LAMBDA")]
    pub forgetting: Option<f64>,
    /// Station keeping time constant in s (pulls the vehicle back to its start pose; use 10
    /// for runs of minutes) [default: off].
    #[arg(long = "station-keeping", value_name = "TAU_SECS")]
    pub station_keeping: Option<f64>,
    /// The task: `hold` (the end effector's nominal pose) or `pile-raster` (clean a patch of
    /// a pile: the scenario's `[task]`, checked for reach and speed before the run)
    /// [default: task.kind of the scenario, hold].
    #[arg(long, value_name = "KIND", value_parser = parse_task_kind)]
    pub task: Option<::planner::task::TaskKind>,
    /// What the predictors and the planner see of the body velocity: exact (the truth at the
    /// control rate) or rov-dvl (a small ROV's DVL and gyro: slow, late and noisy; README,
    /// "Sensing"); the metrics stay on the truth [default: the scenario's [sensing], exact].
    /// `sweep` takes several, comma-separated, to compare them.
    #[arg(long, value_name = "PRESET", value_delimiter = ',')]
    pub sensing: Vec<crate::scenario::SensingPreset>,
}

fn parse_task_kind(s: &str) -> Result<::planner::task::TaskKind, String> {
    s.parse()
}

impl ScenarioArgs {
    /// The scenario: the built-in reference, then the `--config` file, then the flags,
    /// checked again.
    pub fn scenario(&self) -> anyhow::Result<Scenario> {
        let mut s = read_config(self.config.as_deref())?;
        if let Some(v) = self.start {
            s.timing.start_secs = v;
        }
        if let Some(v) = self.duration {
            s.timing.duration_secs = v;
        }
        if let Some(v) = self.window {
            s.predictor.window = v;
        }
        if let Some(v) = self.station_keeping {
            s.disturbance.station_keeping_tau_secs = v;
        }
        if let Some(v) = self.seed {
            s.disturbance.seed = v;
        }
        if let Some(v) = self.forgetting {
            s.predictor.forgetting = v;
        }
        if let Some(v) = self.task {
            s.task.kind = v;
        }
        match self.sensing.as_slice() {
            [] => {}
            [p] => s.sensing = p.section(),
            _ => anyhow::bail!(
                "--sensing {}: one preset here (`auvms sweep` compares several)",
                self.sensing_flag()
            ),
        }
        s.validate("command line")
            .map_err(|e| anyhow::anyhow!("{e} (check the flags)"))?;
        // A task out of reach or too fast is refused before anything runs.
        s.pile_task().map_err(|e| {
            anyhow::anyhow!(
                "{e} (the task of {})",
                crate::scenario::source_name(self.config.as_deref())
            )
        })?;
        Ok(s)
    }

    /// The scenario once per `--sensing` preset (`sweep`), or the one scenario without it.
    pub fn scenarios_by_sensing(
        &self,
    ) -> anyhow::Result<Vec<(Option<crate::scenario::SensingPreset>, Scenario)>> {
        if self.sensing.len() <= 1 {
            return Ok(vec![(self.sensing.first().copied(), self.scenario()?)]);
        }
        self.sensing
            .iter()
            .map(|&p| {
                let one = Self {
                    sensing: vec![p],
                    ..self.clone()
                };
                Ok((Some(p), one.scenario()?))
            })
            .collect()
    }

    fn sensing_flag(&self) -> String {
        let names: Vec<_> = self.sensing.iter().map(|p| p.as_str()).collect();
        names.join(",")
    }

    /// The scenario's whole sea, windowed to its run: one body velocity per step.
    pub fn sea(&self, scn: &Scenario) -> anyhow::Result<(String, Vec<[f64; 6]>)> {
        let series = crate::sea_source::load(scn, self.motion.as_deref(), scn.disturbance.seed)?;
        let window = series.window(scn.timing.start_secs, scn.timing.duration_secs)?;
        Ok((series.source.clone(), window.to_vec()))
    }

    /// The flags again, for the recording's metadata.
    pub fn to_flags(&self) -> Vec<String> {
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
        push("--forgetting", self.forgetting.map(|x| x.to_string()));
        push(
            "--station-keeping",
            self.station_keeping.map(|x| x.to_string()),
        );
        push("--task", self.task.map(|x| x.as_str().to_string()));
        push(
            "--sensing",
            (!self.sensing.is_empty()).then(|| self.sensing_flag()),
        );
        v
    }
}

/// The scenario of `path`, or the built-in reference.
pub fn read_config(path: Option<&Path>) -> anyhow::Result<Scenario> {
    match path {
        None => Ok(Scenario::reference()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read configuration {}", p.display()))?;
            Ok(Scenario::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

/// Every horizon with every predictor, each checked against the scenario.
pub fn grid(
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
        p.check_params(&scn.predictor_params())
            .map_err(|e| anyhow::anyhow!("--predictors {p}: {e} (raise --window)"))?;
    }
    // The perfect-forecast floor is printed after every predictor.
    let mut predictors = predictors.to_vec();
    predictors.sort_by_key(|p| !p.is_runtime());
    Ok(horizons
        .iter()
        .flat_map(|&horizon| {
            predictors
                .iter()
                .map(move |&predictor| RunSpec::new(predictor, horizon))
        })
        .collect())
}

/// The predictors `sweep` and `evaluate` run unless told otherwise: the baselines, AR(p) with
/// the paper's window, the long-memory recursive AR, and the perfect-forecast floor.
pub const DEFAULT_PREDICTORS: &str = "none,last,ar2,ar3,ar4,rls16,oracle";

/// A runtime predictor of a process (`up --predictor`, `predictor --model`): checked against
/// the scenario; `oracle` is refused.
pub fn runtime_predictor(
    flag: &str,
    spec: ::predictor::PredictorSpec,
    scn: &Scenario,
) -> anyhow::Result<()> {
    if !spec.is_runtime() {
        bail!(
            "{flag} oracle: {}",
            ::predictor::PredictorError::OracleIsOffline
        );
    }
    spec.check_params(&scn.predictor_params())
        .map_err(|e| anyhow::anyhow!("{flag} {spec}: {e} (raise --window, or check --forgetting)"))
}

/// `--jobs`, or every core.
pub fn jobs_or_all_cores(jobs: Option<usize>) -> anyhow::Result<usize> {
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

/// A progress bar over `total` items: `{msg} [bar] pos/len <unit> (rate, eta)`.
pub fn progress_bar(total: u64, what: &str, unit: &str) -> ProgressBar {
    let pb = ProgressBar::new(total);
    let template =
        format!("{{msg}} [{{bar:40.cyan/blue}}] {{pos}}/{{len}} {unit} ({{per_sec}}, eta {{eta}})");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

/// A command stopped by Ctrl-C (or SIGTERM) after a clean shutdown: `auvms` exits with 130.
#[derive(Debug, thiserror::Error)]
#[error("stopped by a signal")]
pub struct Interrupted;

/// The exit code of a command stopped by a signal after a clean shutdown (128 + SIGINT).
pub const EXIT_INTERRUPTED: u8 = 130;

/// Writes `value` as pretty JSON to `path`.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> anyhow::Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))
}

/// The flags every component process takes: the scenario, the bus and (hidden) the `up` that
/// started it.
#[derive(Args, Debug, Clone)]
pub struct ComponentArgs {
    /// The scenario flags.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// The bus: robot, mode, endpoints, the secure tether.
    #[command(flatten)]
    pub net: node_kit::CommonArgs,
    /// The `up` that started this process, if one did.
    #[command(flatten)]
    pub child: ChildArgs,
}

impl ComponentArgs {
    /// Ends this process with the `up` that started it (if one did); returns the scenario and
    /// the robot's keys.
    pub fn start(&self) -> anyhow::Result<(Scenario, protocol::Keys)> {
        self.child.bind();
        Ok((self.scenario.scenario()?, self.net.keys()?))
    }
}

/// The hidden flag `up` gives its children: end with this parent process.
#[derive(Args, Debug, Clone)]
pub struct ChildArgs {
    /// The pid of the `auvms up` that started this process.
    #[arg(long, hide = true)]
    pub parent_pid: Option<u32>,
}

impl ChildArgs {
    /// Ends this process with its parent, if it has one.
    pub fn bind(&self) {
        if let Some(pid) = self.parent_pid {
            node_kit::die_with_parent(pid);
        }
    }
}

/// The session of component `kind` with id `id`: under --secure, the certificate the access
/// control gives that component (unless --cert names another). With `logs`, the component's
/// log records are also published on the bus (under its kind and id) while `f` runs. `f` runs
/// on the session, which is closed however `f` ends.
pub fn run_component<T, F, Fut>(
    net: &node_kit::CommonArgs,
    logs: Option<protocol::Keys>,
    kind: protocol::Component,
    id: &str,
    f: F,
) -> anyhow::Result<T>
where
    F: FnOnce(zenoh::Session) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<T>>,
{
    let cert = protocol::acl::Role::of_component(kind, id).cert_name();
    let log_id = id.to_string();
    node_kit::with_session(&net.as_component(cert), move |session| async move {
        let _logs = match &logs {
            Some(keys) => {
                Some(node_kit::log::publish_logs(&session, keys, kind.as_str(), &log_id).await?)
            }
            None => None,
        };
        f(session).await
    })
}

/// The session of an operator's command (`ps`, `switch`): under --secure, the operator's
/// certificate (unless --cert names another); `f` runs once the session has had a moment
/// (300 ms) to reach its peers.
pub fn with_operator_session<T, F, Fut>(net: &node_kit::CommonArgs, f: F) -> anyhow::Result<T>
where
    F: FnOnce(zenoh::Session) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<T>>,
{
    let cert = protocol::acl::Role::Operator.cert_name();
    node_kit::with_session(&net.as_component(cert), move |session| async move {
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        f(session).await
    })
}
