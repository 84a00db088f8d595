//! `auvms up`: the whole system as separate processes, with a live summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use node_kit::{
    shutdown_signal, with_session, ClockKind, CommonArgs, DEFAULT_ENDPOINT, DEFAULT_SECURE_ENDPOINT,
};

use super::{write_json, ScenarioArgs};
use crate::launch::plan::{self, PredictorLaunch, SessionPredictor, UpOptions};
use crate::launch::up::{self, UpMetrics, UpOutcome};
use crate::table::Table;

/// Start the whole system: simulator, predictors and planner as separate processes on one
/// Zenoh session, with a live summary and the metrics at the end.
#[derive(Args, Debug)]
pub struct UpArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    net: CommonArgs,
    /// MPC horizon N [default: mpc.horizon, 3].
    #[arg(long, value_name = "N")]
    horizon: Option<usize>,
    /// realtime: 20 Hz of wall time; lockstep: deterministic, as fast as the loop allows.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockKind,
    /// Predictors to start, SPEC or SPEC:ID (e.g. ar2, last, ar3:topside-ar3); repeat the flag
    /// for several. The planner starts on the first predictor flag given, of either kind
    /// [default: predictor.model, ar2].
    #[arg(long = "predictor", value_name = "SPEC[:ID]")]
    predictors: Vec<PredictorLaunch>,
    /// A predictor that runs on another host (e.g. topside, on the tether): no local process
    /// is started for ID; a predictor with that id joins over the network (there: `auvms
    /// predictor --model ar2 --id ID --mode client --connect tcp/<this host>:7447`; here:
    /// `--listen tcp/0.0.0.0:7447`). Repeatable, alone or with --predictor. Realtime: the
    /// planner starts on its fallback and takes the stream when it arrives; lockstep: step 0
    /// waits for it (up to --wait).
    #[arg(long = "remote-predictor", value_name = "ID")]
    remote_predictors: Vec<String>,
    /// Lockstep with a remote predictor selected: seconds to wait for it to join.
    #[arg(long = "wait", value_name = "SECS", default_value_t = 30.0)]
    wait_secs: f64,
    /// The CPU priority (nice value, -20 highest to 19 lowest) of up and every process it
    /// starts, so that other work on the computer does not delay the loop. Raising it needs
    /// root or CAP_SYS_NICE; without them up warns and runs at the priority it was given.
    #[arg(long, value_name = "NICE", default_value_t = node_kit::priority::CONTROL_NICE,
          allow_negative_numbers = true,
          value_parser = clap::value_parser!(i32).range(-20..=19))]
    nice: i32,
    /// Whether the first predictor flag given was --remote-predictor (set from the command
    /// line's order by the parser's caller).
    #[arg(skip)]
    pub remote_first: bool,
    /// Write the metrics as one JSON object (the fields of `sweep --json` and the runtime's).
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
    /// Do not draw the live summary.
    #[arg(long)]
    quiet: bool,
    /// Exit with code 2 (after the summary and --json are written) when the run had faults:
    /// missed ticks (a command that came too late), safe stops (the planner's safe command),
    /// ticks with the arm stopped (no command for 2 periods), or stalls (a component alive but
    /// publishing nothing it should for more than 2 periods; `stalls` in --json). Without this
    /// flag faults do not change the exit code (0 at the end of the run); Ctrl-C still exits 130.
    #[arg(long)]
    fail_on_faults: bool,
    /// Record the session into this MCAP file [default: recordings/<robot>-<UTC time>.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Do not record the session.
    #[arg(long, conflicts_with = "record")]
    no_record: bool,
    /// Serve the run live over the Foxglove WebSocket protocol on ADDR [default ADDR:
    /// 127.0.0.1:8765] for Foxglove or Lichtblick (Open connection -> Foxglove WebSocket): the
    /// channels a recording holds, subscribe-only, with NO authentication (keep it on
    /// loopback unless the network is trusted). See `auvms view --help`.
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = recorder::node::view::DEFAULT_ADDR)]
    foxglove: Option<std::net::SocketAddr>,
    /// The vehicle source: sim (the simulator moves the vehicle under the sea), or
    /// mavlink:ADDRESS (a real vehicle's motion from ArduSub: `auvms vehicle-mavlink
    /// --help`; realtime only, the arm simulated unless --arm says otherwise), or
    /// blueos[:tcp/HOST:PORT] (the same from BlueOS's mavlink-server on its Zenoh router,
    /// tcp/127.0.0.1:7447 by default; without --listen/--connect up then joins that router,
    /// and under --secure, which allows BlueOS on loopback only, listens on tls/127.0.0.1:7448).
    /// Or ros2: the vehicle's pose and body velocity from mavros over rmw_zenoh
    /// (/mavros/local_position/pose and velocity_body, on [ros2] router; realtime only).
    #[arg(long, value_name = "SOURCE", default_value = "sim")]
    vehicle: plan::VehicleChoice,
    /// The arm: sim, or reach:udp:HOST:PORT / reach:serial:DEVICE (a Reach arm: `auvms
    /// arm-reach --help`; realtime only), or ros2 (a ros2_control arm behind its forward
    /// command controller, through the ROS 2 bridge: `auvms ros2 --help`; realtime only).
    #[arg(long, value_name = "ARM", default_value = "sim")]
    arm: plan::ArmChoice,
    /// Start the ROS 2 bridge (`auvms ros2 --help`): the run's frames on /tf, its odometry
    /// and joint states as a ROS node over rmw_zenoh, on the ROS host's router ([ros2] in
    /// the scenario: router, domain, names and topics).
    #[arg(long)]
    ros2: bool,
    /// Compose the onboard loop into one process: the vehicle source, the local predictors and
    /// the planner as components of one Zenoh session (`auvms onboard --help`), delivering to
    /// each other inside it: lower latency, one process to supervise (its failure ends the
    /// run), one certificate (`onboard`) under --secure. The recorder, the live view, remote
    /// predictors, `ps` and `switch` join over the network as before. README, "A fast loop".
    #[arg(long)]
    compose: bool,
    /// Real-time scheduling of the control processes (the simulator, the planner, the local
    /// predictors, or the composed onboard process): SCHED_FIFO, above every normal thread, so
    /// that --nice no longer matters for them. Without the privilege up warns once and runs
    /// them with the normal scheduling.
    #[command(flatten)]
    rt: node_kit::rt::RtArgs,
}

/// Runs `auvms up`.
pub fn run(a: UpArgs) -> anyhow::Result<()> {
    let scn = scenario(&a)?;
    let predictors = predictors(&a, &scn)?;
    plan::check_wait(a.wait_secs)?;
    plan::check_hardware(&a.vehicle, &a.arm, a.clock, a.net.secure.is_some())
        .map_err(anyhow::Error::msg)?;
    if !scn.sensing.model().is_exact() && a.vehicle != plan::VehicleChoice::Sim {
        anyhow::bail!(
            "--vehicle {} with sensing ([sensing] or --sensing): sensing is the simulator's; a \
             real vehicle's samples are what its own sensors measured (leave --sensing out)",
            a.vehicle
        );
    }
    // Check the sea here, so that a bad file fails before anything starts.
    a.scenario.sea(&scn)?;
    let net = session_args(&a)?;
    let keys = net.keys()?;
    let secure = secure_dir(&a, &net, &predictors)?;
    // Every child gets the one resolved scenario.
    let dir = tempfile::Builder::new()
        .prefix("auvms-up-")
        .tempdir()
        .context("cannot make a temporary directory")?;
    let config_file = dir.path().join("scenario.toml");
    std::fs::write(&config_file, toml::to_string(&scn)?)
        .with_context(|| format!("cannot write {}", config_file.display()))?;
    if let Some(warning) = plan::check_foxglove(a.foxglove)? {
        eprintln!("{warning}");
    }
    let opts = UpOptions {
        exe: std::env::current_exe().context("cannot find the auvms executable")?,
        config_file,
        motion: a.scenario.motion.clone(),
        scenario_flags: typed_flags(std::env::args()),
        robot: net.robot.clone(),
        clock: a.clock,
        horizon: scn.mpc.horizon,
        predictors,
        remote_wait: std::time::Duration::from_secs_f64(a.wait_secs),
        listen: net.listen.clone(),
        connect: net.connect.clone(),
        child_connect: plan::child_endpoints(&net.listen, &net.connect),
        secure,
        steps: scn.steps() as u64,
        period: std::time::Duration::from_secs_f64(scn.timing.dt_secs),
        resend: std::time::Duration::from_secs_f64(scn.runtime.resend_period_secs),
        live: !a.quiet,
        record: (!a.no_record).then(|| {
            (a.record.clone()).unwrap_or_else(|| recorder::node::record::default_path(&net.robot))
        }),
        foxglove: a.foxglove,
        task: scn.task_join_any(),
        vehicle: a.vehicle.clone(),
        arm: a.arm.clone(),
        ros2: a.ros2,
        compose: a.compose,
        rt: rt_for_children(&a.rt, a.clock),
    };
    plan::check_compose(&opts).map_err(anyhow::Error::msg)?;
    // Before the session's threads and the children start: they inherit it.
    if let Err(e) = node_kit::priority::set_process_nice(a.nice) {
        tracing::warn!(
            "--nice {}: {e}; the loop runs at the priority up was given",
            a.nice
        );
    }
    let is_secure = net.secure.is_some();
    with_session(&net, |session| async move {
        let _logs = node_kit::log::publish_logs(&session, &keys, "up", "up").await?;
        let started = Instant::now();
        let outcome = up::run(opts, &session, &keys, shutdown_signal()).await?;
        print_outcome(&a, &outcome, started, is_secure)?;
        drop(dir);
        if let Some(f) = &outcome.failure {
            anyhow::bail!("{f}");
        }
        exit_status(&a, &outcome)
    })
}

/// The `--rt` flags the control processes get: as given when this machine lets a thread run
/// at SCHED_FIFO at that priority; else none, after one warning.
fn rt_for_children(rt: &node_kit::rt::RtArgs, clock: ClockKind) -> node_kit::rt::RtArgs {
    if !rt.rt {
        return rt.clone();
    }
    if clock == ClockKind::Lockstep {
        eprintln!(
            "note: --rt with --clock lockstep: the loop never idles, so the kernel's real-time \
             throttling (kernel.sched_rt_runtime_us) can hold it for tens of milliseconds a \
             second; --rt is for realtime runs"
        );
    }
    match node_kit::rt::fifo_allowed(rt.rt_priority) {
        Ok(()) => rt.clone(),
        Err(e) => {
            eprintln!("warning: --rt: {e}; the loop runs with the normal scheduling");
            node_kit::rt::RtArgs::default()
        }
    }
}

/// The command line typed after `auvms up` (from the process's arguments), each word quoted
/// for a shell where it needs it.
fn typed_flags(args: impl IntoIterator<Item = String>) -> String {
    let args: Vec<String> = args.into_iter().skip(1).collect();
    let after = args.iter().position(|a| a == "up").map_or(0, |i| i + 1);
    let plain = |c: char| c.is_ascii_alphanumeric() || "-_./:=@%+,".contains(c);
    (args[after..].iter())
        .map(|a| {
            if !a.is_empty() && a.chars().all(plain) {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The scenario of the flags, at the horizon of `--horizon` (checked).
fn scenario(a: &UpArgs) -> anyhow::Result<crate::scenario::Scenario> {
    let mut scn = a.scenario.scenario()?;
    let horizon = a.horizon.unwrap_or(scn.mpc.horizon);
    scn.mpc_config(horizon)
        .validate()
        .map_err(|e| anyhow::anyhow!("--horizon {horizon}: {e}"))?;
    scn.mpc.horizon = horizon;
    Ok(scn)
}

/// The session's predictors, each checked against the scenario.
fn predictors(
    a: &UpArgs,
    scn: &crate::scenario::Scenario,
) -> anyhow::Result<Vec<SessionPredictor>> {
    for p in &a.predictors {
        super::runtime_predictor("--predictor", p.spec, scn)?;
    }
    if a.predictors.is_empty() && a.remote_predictors.is_empty() {
        super::runtime_predictor("predictor.model", scn.predictor.model, scn)?;
    }
    plan::session_predictors(
        &a.predictors,
        &a.remote_predictors,
        a.remote_first,
        scn.predictor.model,
    )
}

/// The network flags of up's own session: it listens (so that any Zenoh client can join)
/// unless it joins a system, with the `router` certificate.
fn session_args(a: &UpArgs) -> anyhow::Result<CommonArgs> {
    let mut net = a.net.clone();
    if net.mode == node_kit::Mode::Client && net.connect.is_empty() {
        anyhow::bail!(
            "--mode client needs --connect ENDPOINT (a router or a running system): in client \
             mode up listens on nothing its components could join"
        );
    }
    if net.listen.is_empty() && net.connect.is_empty() {
        let default = match net.secure {
            Some(_) => DEFAULT_SECURE_ENDPOINT,
            None => DEFAULT_ENDPOINT,
        };
        (net.listen, net.connect) =
            plan::default_endpoints(&a.vehicle, net.secure.is_some(), default);
        if let Some(e) = net.connect.first() {
            eprintln!(
                "up joins BlueOS's Zenoh router at {e} (it holds the port up would listen on)"
            );
        } else if net.listen.first().map(String::as_str) != Some(default) {
            eprintln!(
                "up listens on {} (BlueOS's router holds {default}'s port)",
                net.listen.join(", ")
            );
        }
    }
    plan::check_up_cert(net.cert.as_deref())?;
    Ok(net.as_component("router"))
}

/// A secure tether's certificate directory, checked here so that a bad directory or a
/// missing certificate fails before anything starts: up's own, every child's, and every
/// remote predictor's (which the access control must name). Insecure: the warning of a
/// session that listens beyond loopback.
fn secure_dir(
    a: &UpArgs,
    net: &CommonArgs,
    predictors: &[SessionPredictor],
) -> anyhow::Result<Option<PathBuf>> {
    let Some(dir) = &net.secure else {
        if let Some(warning) = insecure_warning(net)? {
            eprintln!("{warning}");
        }
        return Ok(None);
    };
    plan::check_secure_robot(&net.robot)?;
    net.zenoh_config()?;
    let certs = node_kit::secure::CertDir::open(dir)?;
    use protocol::acl::Role;
    // Composed, the onboard process holds one certificate for the loop's components.
    let mut own = match a.compose {
        true => vec![Role::Onboard],
        false => vec![Role::VehicleSim, Role::Planner],
    };
    if !a.no_record {
        own.push(Role::Recorder);
    }
    for p in predictors {
        let name = Role::Predictor(p.id().to_string()).cert_name();
        let found = match p {
            SessionPredictor::Local(_) if a.compose => Ok(()),
            SessionPredictor::Local(_) => certs.identity(&name).map(|_| ()),
            SessionPredictor::Remote(_) => certs.certificate(&name).map(|_| ()),
        };
        found?;
    }
    for role in own {
        certs.identity(&role.cert_name())?;
    }
    Ok(Some(certs.path().to_path_buf()))
}

/// The summary of the run, its table and `--json`.
fn print_outcome(
    a: &UpArgs,
    outcome: &UpOutcome,
    started: Instant,
    is_secure: bool,
) -> anyhow::Result<()> {
    let Some(m) = &outcome.metrics else {
        println!("auvms up: stopped before the run started");
        return Ok(());
    };
    println!(
        "auvms up: {} clock, N={}, {} steps in {:.2} s{}\n",
        a.clock.as_str(),
        m.metrics.horizon,
        m.metrics.steps,
        started.elapsed().as_secs_f64(),
        if outcome.interrupted {
            " (stopped before the end of the run)"
        } else {
            ""
        }
    );
    if m.estimated {
        println!(
            "ee_error_est: the errors below are estimated from the measured vehicle pose and \
             the arm's joints (a real vehicle has no truth)"
        );
    }
    print!("{}", table(m));
    if m.metrics.task.is_some() {
        println!(
            "\ntask {} (over the path only; the errors above are against the held target):\n",
            ::planner::task::TaskKind::PileRaster.as_str()
        );
        print!(
            "{}",
            crate::lab::sweep::task_table(std::slice::from_ref(&m.metrics))
        );
    }
    if is_secure {
        println!(
            "secure tether: TLS with mutual authentication; {} connections refused",
            node_kit::secure::refused_peers()
        );
    }
    if let Some(path) = &a.json {
        write_json(path, &m.to_json())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The end of `up`: 130 after Ctrl-C; with `--fail-on-faults`, [`EXIT_FAULTS`] after a run
/// with faults.
fn exit_status(a: &UpArgs, outcome: &UpOutcome) -> anyhow::Result<()> {
    if outcome.interrupted {
        return Err(super::Interrupted.into());
    }
    if a.fail_on_faults {
        let faults = outcome.metrics.as_ref().map(UpMetrics::faults);
        if let Some(faults) = faults.filter(|f| !f.is_empty()) {
            let list: Vec<String> = faults.iter().map(|(f, n)| format!("{f} {n}")).collect();
            eprintln!(
                "auvms up: the run had faults ({}): exit code {EXIT_FAULTS} (--fail-on-faults)",
                list.join(", ")
            );
            return Err(Faults.into());
        }
    }
    Ok(())
}

/// The warning an insecure `up` gives once on start when its session listens beyond
/// loopback: on an endpoint of the flags or, without --listen, of the --zenoh-config file.
fn insecure_warning(net: &CommonArgs) -> anyhow::Result<Option<String>> {
    let listen = node_kit::secure::session_endpoints(&net.zenoh_config()?, "listen/endpoints");
    Ok(listen
        .iter()
        .find(|e| !plan::is_loopback_endpoint(e))
        .map(|e| {
            format!(
                "warning: insecure: listening on {e} without --secure: anyone who reaches it can \
             command the arm. Make certificates with `auvms certs --out DIR` and start with \
             --secure DIR"
            )
        }))
}

/// `up --fail-on-faults` on a run that had faults: `auvms` exits with [`EXIT_FAULTS`].
#[derive(Debug, thiserror::Error)]
#[error("the run had faults")]
pub struct Faults;

/// The exit code of `up --fail-on-faults` after a run with faults.
pub const EXIT_FAULTS: u8 = 2;

fn table(m: &UpMetrics) -> Table {
    let mut t = Table::new([
        "predictor",
        "pos mean mm",
        "pos std mm",
        "ang mean deg",
        "ang std deg",
        "solve p50/p99 us",
        "latency p50/p99/max us",
        "ticks/s",
        "missed",
        "re-anchored",
        "shifted",
        "fallbacks",
        "arm stopped",
        "restarts",
        "stalls",
        "safe stops",
        "dropped",
        "limit violations",
    ]);
    let r = &m.metrics;
    t.row([
        r.predictor.clone(),
        format!("{:.3}", r.pos_mean_mm),
        format!("{:.3}", r.pos_std_mm),
        format!("{:.3}", r.ang_mean_deg),
        format!("{:.3}", r.ang_std_deg),
        format!("{:.1} / {:.1}", r.solve_p50_us, r.solve_p99_us),
        format!(
            "{:.0} / {:.0} / {:.0}",
            m.latency_p50_us, m.latency_p99_us, m.latency_max_us
        ),
        format!("{:.0}", m.ticks_per_sec),
        m.missed_ticks.to_string(),
        m.reanchored_ticks.to_string(),
        m.shifted_ticks.to_string(),
        m.fallback_ticks.to_string(),
        m.arm_stopped_ticks.to_string(),
        m.restarts.values().sum::<u64>().to_string(),
        m.stalls.values().sum::<u64>().to_string(),
        m.safe_stops.to_string(),
        m.dropped_messages.to_string(),
        r.limit_violations.to_string(),
    ]);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(listen: &[&str], connect: &[&str], file: Option<PathBuf>) -> CommonArgs {
        CommonArgs {
            robot: "spir".into(),
            connect: connect.iter().map(|e| e.to_string()).collect(),
            listen: listen.iter().map(|e| e.to_string()).collect(),
            mode: node_kit::Mode::Peer,
            zenoh_config: file,
            secure: None,
            cert: None,
            default_cert: None,
        }
    }

    #[test]
    fn the_flags_typed_after_up_are_kept_as_typed() {
        let typed = |line: &[&str]| typed_flags(line.iter().map(|s| s.to_string()));
        assert_eq!(
            typed(&[
                "auvms",
                "up",
                "--clock",
                "lockstep",
                "--config",
                "my run.toml"
            ]),
            "--clock lockstep --config 'my run.toml'"
        );
        assert_eq!(typed(&["/bin/auvms", "up"]), "");
        assert_eq!(
            typed(&["auvms", "up", "--seed", "3", "--x", "it's"]),
            "--seed 3 --x 'it'\\''s'"
        );
    }

    #[test]
    fn an_insecure_up_warns_when_the_flags_or_the_file_listen_beyond_loopback() {
        let warns = |n: &CommonArgs| insecure_warning(n).unwrap();
        assert!(warns(&net(&["tcp/127.0.0.1:7447"], &[], None)).is_none());
        let w = warns(&net(&["tcp/0.0.0.0:7447"], &[], None)).unwrap();
        assert!(
            w.contains("listening on tcp/0.0.0.0:7447 without --secure"),
            "{w}"
        );
        // Without --listen, a session joining a system listens where its file says.
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("onboard.json5");
        std::fs::write(
            &file,
            "{ mode: \"peer\", listen: { endpoints: [\"tcp/0.0.0.0:7448\"] } }",
        )
        .unwrap();
        let w = warns(&net(&[], &["tcp/10.0.0.2:7447"], Some(file.clone()))).unwrap();
        assert!(w.contains("tcp/0.0.0.0:7448"), "{w}");
        // The flag overrides the file.
        assert!(warns(&net(&["tcp/127.0.0.1:7447"], &[], Some(file))).is_none());
    }
}
