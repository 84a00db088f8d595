//! The `auvms` command line: parses the command and hands it to its module under `cli/`.

use std::process::ExitCode;

use auvms::cli::{self, *};
use auvms::scenario::ConfigError;
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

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
    Sweep(sweep::SweepArgs),
    Predict(predict::PredictArgs),
    Plot(plot::PlotArgs),
    Bench(bench::BenchArgs),
    Up(up::UpArgs),
    VehicleSim(vehicle_sim::SimArgs),
    Onboard(onboard::OnboardArgs),
    VehicleMavlink(hardware::VehicleMavlinkArgs),
    ArmSim(hardware::ArmSimArgs),
    ArmReach(hardware::ArmReachArgs),
    ExportMotion(hardware::ExportMotionArgs),
    Ros2(ros2::Ros2Args),
    Predictor(predictor::PredictorArgs),
    Planner(planner::PlannerArgs),
    Ps(ps::PsArgs),
    Switch(switch::SwitchArgs),
    Task(task::TaskArgs),
    /// Print the JSON Schema of every message type (for clients in other languages).
    Schema,
    Record(record::RecordArgs),
    Recover(recover::RecoverArgs),
    Report(report::ReportArgs),
    Play(play::PlayArgs),
    Evaluate(evaluate::EvaluateArgs),
    View(view::ViewArgs),
    Certs(certs::CertsArgs),
    Acl(acl::AclArgs),
}

/// What standard error shows without RUST_LOG.
const DEFAULT_STDERR_LOG: &str = "warn,foxglove::websocket::connected_client=off";

/// The process's tracing subscriber. Standard error shows what RUST_LOG selects (warnings by
/// default); the log layer publishes INFO and above on the robot's log key once a node
/// attaches its publisher. The live view's WebSocket server logs every bad message a viewer
/// sends: a peer could flood the log, so those are off on standard error unless RUST_LOG asks,
/// and never published. Every layer is filtered, so nothing below what some layer takes is
/// ever built (Zenoh's `trace!` calls sit on its hot paths).
fn log_subscriber(
    stderr_filter: tracing_subscriber::EnvFilter,
) -> impl tracing::Subscriber + Send + Sync {
    use tracing_subscriber::filter::FilterExt;
    use tracing_subscriber::prelude::*;
    // A refused TLS peer is said once, by the refused-peer layer. One filter per layer
    // (combined with `and`): a filter stacked on a filtered layer would let through what the
    // inner one refuses, as far as the callsites are concerned.
    let not_refused_peers =
        tracing_subscriber::filter::filter_fn(|m| !node_kit::secure::is_refused_peer_event(m));
    tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                .with_filter(stderr_filter.and(not_refused_peers)),
        )
        .with(node_kit::secure::refused_peer_layer())
        .with(node_kit::log::layer())
}

fn main() -> ExitCode {
    node_kit::cap_zenoh_threads();
    {
        use tracing_subscriber::util::SubscriberInitExt;
        let stderr_filter = tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_STDERR_LOG));
        log_subscriber(stderr_filter).init();
    }
    let matches = Cli::command().get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    let result = match cli.command {
        Command::Sweep(a) => sweep::run(a),
        Command::Predict(a) => predict::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Up(mut a) => {
            // The planner starts on the first predictor flag given, of either kind.
            let first = |id: &str| {
                (matches.subcommand_matches("up"))
                    .and_then(|m| m.indices_of(id))
                    .and_then(|mut i| i.next())
            };
            a.remote_first = match (first("remote_predictors"), first("predictors")) {
                (Some(r), Some(p)) => r < p,
                (Some(_), None) => true,
                _ => false,
            };
            up::run(a)
        }
        Command::VehicleSim(a) => vehicle_sim::run(a),
        Command::Onboard(a) => onboard::run(a),
        Command::VehicleMavlink(a) => hardware::run_vehicle_mavlink(a),
        Command::Ros2(a) => ros2::run(a),
        Command::ArmSim(a) => hardware::run_arm_sim(a),
        Command::ArmReach(a) => hardware::run_arm_reach(a),
        Command::ExportMotion(a) => hardware::run_export_motion(a),
        Command::Predictor(a) => cli::predictor::run(a),
        Command::Planner(a) => cli::planner::run(a),
        Command::Ps(a) => ps::run(a),
        Command::Switch(a) => switch::run(a),
        Command::Task(a) => task::run(a),
        Command::Schema => schema::run(),
        Command::Certs(a) => certs::run(a),
        Command::Acl(a) => acl::run(a),
        Command::Record(a) => record::run(a),
        Command::Recover(a) => recover::run(a),
        Command::Report(a) => report::run(a),
        Command::Play(a) => play::run(a),
        Command::Evaluate(a) => evaluate::run(a),
        Command::View(a) => view::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<cli::Interrupted>().is_some() => {
            ExitCode::from(cli::EXIT_INTERRUPTED)
        }
        // Said on standard error with the faults, after the summary.
        Err(e) if e.downcast_ref::<cli::up::Faults>().is_some() => {
            ExitCode::from(cli::up::EXIT_FAULTS)
        }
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

#[cfg(test)]
mod tests {
    /// Without RUST_LOG, no layer takes a DEBUG or TRACE event, so Zenoh's are never built;
    /// the refused-peer warnings of the TLS link and INFO for the log key still are.
    #[test]
    fn the_subscriber_takes_nothing_below_what_a_layer_shows() {
        let stderr = tracing_subscriber::EnvFilter::new(super::DEFAULT_STDERR_LOG);
        tracing::subscriber::with_default(super::log_subscriber(stderr), || {
            use tracing::Level;
            assert!(!tracing::enabled!(target: "zenoh::net::routing", Level::TRACE));
            assert!(!tracing::enabled!(target: "zenoh_link_tls::unicast", Level::DEBUG));
            assert!(!tracing::enabled!(target: "zenoh_transport", Level::DEBUG));
            assert!(tracing::enabled!(target: "zenoh_link_tls::unicast", Level::WARN));
            assert!(tracing::enabled!(target: "planner", Level::INFO));
        });
    }
}
