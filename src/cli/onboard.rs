//! `auvms onboard`: the onboard control loop composed into one process (`up --compose`). Each
//! component (the vehicle source, the planner, the onboard predictors) is the same [`Part`]
//! its own command runs (`auvms vehicle-sim`, `planner`, `predictor`, `vehicle-mavlink`), on
//! a thread of its own, all on one Zenoh session: on the same keys, with the same messages and
//! liveliness tokens, and a message from one component to another is delivered inside the
//! session, on the publishing thread (no socket, no thread wake-up). Everything else (the
//! recorder, a topside predictor, a viewer, `ps`, `switch`) joins over the network as before.
//!
//! The process is one unit: it ends when its vehicle source ends (its summary sent) or on
//! SIGTERM/Ctrl-C; a component that fails (an error or a panic) stops the others (the
//! simulator then sends the summary of the steps it ran) and the process exits with 1.

use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::{Args, Parser};
use node_kit::{shutdown_signal, CommonArgs};
use protocol::{Component, Keys};

use super::{hardware, planner, predictor, run_component, vehicle_sim, ComponentArgs};

/// A component's shutdown signal.
pub type Shutdown = Pin<Box<dyn Future<Output = ()> + Send>>;

type Body = Box<
    dyn FnOnce(zenoh::Session, Keys, Shutdown) -> Pin<Box<dyn Future<Output = anyhow::Result<()>>>>
        + Send,
>;

/// A component ready to run on a session: what `auvms <component>` runs on a session of its
/// own, and `auvms onboard` beside the others on one.
pub struct Part {
    kind: Component,
    id: String,
    keys: Keys,
    body: Body,
}

impl Part {
    /// The component `kind` with id `id` on the robot of `keys`: `body` runs it on a session
    /// until its shutdown signal.
    pub fn new<F, Fut>(kind: Component, id: &str, keys: Keys, body: F) -> Self
    where
        F: FnOnce(zenoh::Session, Keys, Shutdown) -> Fut + Send + 'static,
        Fut: Future<Output = anyhow::Result<()>> + 'static,
    {
        Self {
            kind,
            id: id.to_string(),
            keys,
            body: Box::new(move |s, k, sd| Box::pin(body(s, k, sd))),
        }
    }

    /// Who it is, in messages: `vehicle-sim sim`, `predictor ar2`.
    pub fn name(&self) -> String {
        format!("{} {}", self.kind, self.id)
    }

    /// Runs it as a process of its own: its session (under --secure, its own certificate),
    /// its log lines on the bus, until SIGTERM/Ctrl-C or its end.
    pub fn run_alone(self, net: &CommonArgs) -> anyhow::Result<()> {
        let (kind, id, keys) = (self.kind, self.id.clone(), self.keys.clone());
        run_component(net, Some(keys.clone()), kind, &id, move |session| {
            (self.body)(session, keys, Box::pin(shutdown_signal()))
        })
    }
}

/// How long the other components have to end once the run's end (or a failure) has stopped
/// them.
const STOP_GRACE: Duration = Duration::from_secs(2);

/// Run the onboard control loop as one process: the vehicle source, the planner and the onboard
/// predictors as components of one Zenoh session (what `up --compose` starts).
#[derive(Args, Debug)]
pub struct OnboardArgs {
    /// The scenario, the bus (one session: under --secure, the `onboard` certificate) and the
    /// `up` that started it: shared by every component.
    #[command(flatten)]
    base: ComponentArgs,
    /// Real-time scheduling of every thread of the process.
    #[command(flatten)]
    rt: node_kit::rt::RtArgs,
    /// One component: its command and its own flags as one argument, e.g. `planner --predictor
    /// ar2 --clock lockstep`; repeat for each. Commands: vehicle-sim, vehicle-mavlink, planner,
    /// predictor (exactly one vehicle source). The flags above apply to every component; a
    /// component's own flags may not repeat them.
    #[arg(long = "component", value_name = "COMMAND", required = true)]
    components: Vec<String>,
}

/// The commands a component may be.
#[derive(Parser, Debug)]
#[command(no_binary_name = true)]
enum PartCommand {
    VehicleSim(vehicle_sim::SimArgs),
    VehicleMavlink(hardware::VehicleMavlinkArgs),
    Planner(planner::PlannerArgs),
    Predictor(predictor::PredictorArgs),
}

/// The component of one `--component` argument, with the shared flags `base`.
fn part_of(spec: &str, base: &ComponentArgs) -> anyhow::Result<Part> {
    let words: Vec<&str> = spec.split_whitespace().collect();
    let cmd = PartCommand::try_parse_from(&words)
        .map_err(|e| anyhow::anyhow!("--component '{spec}': {}", e.render().to_string().trim()))?;
    let shared = |b: &ComponentArgs| {
        let given = b.net.connect.len() + b.net.listen.len();
        if given > 0 || b.net.secure.is_some() || b.scenario.config.is_some() {
            bail!(
                "--component '{spec}': the bus and the scenario are the onboard process's; give \
                 --connect, --listen, --secure and --config to `auvms onboard` itself"
            );
        }
        Ok(())
    };
    match cmd {
        PartCommand::VehicleSim(mut a) => {
            shared(&a.base)?;
            a.base = base.clone();
            vehicle_sim::part(a)
        }
        PartCommand::VehicleMavlink(mut a) => {
            shared(&a.base)?;
            a.base = base.clone();
            hardware::vehicle_mavlink_part(a)
        }
        PartCommand::Planner(mut a) => {
            shared(&a.base)?;
            a.base = base.clone();
            planner::part(a)
        }
        PartCommand::Predictor(mut a) => {
            shared(&a.base)?;
            a.base = base.clone();
            predictor::part(a)
        }
    }
}

/// Runs `auvms onboard`.
pub fn run(a: OnboardArgs) -> anyhow::Result<()> {
    a.base.child.bind();
    // Before any thread starts: every thread of the process inherits it.
    a.rt.apply_or_warn("auvms onboard");
    let keys = a.base.net.keys()?;
    let parts = a
        .components
        .iter()
        .map(|c| part_of(c, &a.base))
        .collect::<anyhow::Result<Vec<_>>>()?;
    check_parts(&parts)?;
    let net = &a.base.net;
    let (kind, id) = (Component::Onboard, Component::Onboard.as_str());
    run_component(net, Some(keys.clone()), kind, id, |session| {
        compose(parts, session, keys)
    })
}

/// Exactly one vehicle source, and no component twice.
fn check_parts(parts: &[Part]) -> anyhow::Result<()> {
    let sources = parts.iter().filter(|p| p.kind.is_vehicle_source()).count();
    if sources != 1 {
        bail!(
            "--component: the onboard loop needs exactly one vehicle source (vehicle-sim or \
             vehicle-mavlink); {sources} given"
        );
    }
    let mut names: Vec<String> = parts.iter().map(Part::name).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        bail!("--component: the {} is given twice", w[0]);
    }
    Ok(())
}

/// Runs every part on a thread of its own on `session` until the vehicle source ends, a
/// signal, or a part's failure (which stops the others and is returned).
async fn compose(parts: Vec<Part>, session: zenoh::Session, keys: Keys) -> anyhow::Result<()> {
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let (done_tx, mut done) = tokio::sync::mpsc::unbounded_channel();
    let names: Vec<String> = parts.iter().map(Part::name).collect();
    let source = parts.iter().position(|p| p.kind.is_vehicle_source());
    for (i, part) in parts.into_iter().enumerate() {
        let (session, keys, done_tx) = (session.clone(), keys.clone(), done_tx.clone());
        let mut stopped = stopped.clone();
        let shutdown: Shutdown = Box::pin(async move {
            let _ = stopped.wait_for(|s| *s).await;
        });
        std::thread::Builder::new()
            .name(part.kind.to_string())
            .spawn(move || {
                let run = std::panic::AssertUnwindSafe(move || {
                    node_kit::runtime()?.block_on((part.body)(session, keys, shutdown))
                });
                let r = std::panic::catch_unwind(run)
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("it panicked")));
                let _ = done_tx.send((i, r));
            })
            .context("cannot start a component's thread")?;
    }
    drop(done_tx);
    let signal = shutdown_signal();
    tokio::pin!(signal);
    let (mut left, mut failure, mut stopping) = (names.len(), None, None);
    while left > 0 {
        let grace_over = async {
            match stopping {
                Some(at) => tokio::time::sleep_until(at).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = &mut signal, if stopping.is_none() => {
                tracing::info!("onboard: stopping on a signal");
            }
            ended = done.recv() => {
                let Some((i, result)) = ended else { break };
                left -= 1;
                match result {
                    Ok(()) => tracing::info!(component = %names[i], "onboard: ended"),
                    Err(e) => {
                        tracing::error!(component = %names[i], "onboard: failed: {e:#}");
                        failure.get_or_insert_with(|| {
                            anyhow::anyhow!("the {} failed in the onboard process: {e:#}", names[i])
                        });
                    }
                }
                if Some(i) != source && failure.is_none() {
                    continue;
                }
            }
            _ = grace_over => {
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                tracing::warn!("onboard: {left} component(s) of {names:?} did not end within {STOP_GRACE:?}");
                break;
            }
        }
        // The run's end, a failure or a signal: every component is stopped.
        if stopping.is_none() {
            let _ = stop.send(true);
            stopping = Some(tokio::time::Instant::now() + STOP_GRACE);
        }
    }
    failure.map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::FromArgMatches;

    fn base(extra: &[&str]) -> ComponentArgs {
        #[derive(Parser)]
        struct T {
            #[command(flatten)]
            base: ComponentArgs,
        }
        let mut argv = vec!["t"];
        argv.extend(extra);
        let m = <T as clap::CommandFactory>::command().get_matches_from(argv);
        T::from_arg_matches(&m).unwrap().base
    }

    #[test]
    fn components_are_the_commands_parts_and_bad_ones_say_what_to_do() {
        let b = base(&["--robot", "r1"]);
        let p = part_of("predictor --model ar3 --id fast --clock lockstep", &b).unwrap();
        assert_eq!(
            (p.kind, p.name()),
            (Component::Predictor, "predictor fast".into())
        );
        assert!(
            p.keys.vehicle_state().contains("/r1/"),
            "the shared flags are the onboard process's"
        );
        let sim = part_of("vehicle-sim --clock lockstep", &b).unwrap();
        let planner = part_of("planner --predictor fast", &b).unwrap();
        check_parts(&[sim, planner, p]).unwrap();
        let e = part_of("record --out x.mcap", &b)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("--component 'record --out x.mcap'"), "{e}");
        let e = (part_of("planner --connect tcp/127.0.0.1:9", &b)
            .err()
            .unwrap())
        .to_string();
        assert!(e.contains("give --connect, --listen"), "{e}");
        let e = check_parts(&[part_of("planner", &b).unwrap()]).unwrap_err();
        assert!(e.to_string().contains("exactly one vehicle source"), "{e}");
        let twice = [
            part_of("vehicle-sim", &b).unwrap(),
            part_of("predictor --model ar2", &b).unwrap(),
            part_of("predictor --model ar2", &b).unwrap(),
        ];
        let e = check_parts(&twice).unwrap_err();
        assert!(
            e.to_string().contains("the predictor ar2 is given twice"),
            "{e}"
        );
    }

    /// A session of its own on loopback, no scouting.
    fn session() -> zenoh::Session {
        use zenoh::Wait;
        let mut cfg = zenoh::Config::default();
        for (k, v) in [
            ("listen/endpoints", r#"["tcp/127.0.0.1:0"]"#),
            ("scouting/multicast/enabled", "false"),
        ] {
            cfg.insert_json5(k, v).unwrap();
        }
        zenoh::open(cfg).wait().unwrap()
    }

    #[test]
    fn a_failing_or_panicking_component_stops_the_others_and_is_the_process_s_error() {
        let keys = Keys::new("unit").unwrap();
        let stopped = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let source = |stopped: std::sync::Arc<std::sync::atomic::AtomicBool>| {
            Part::new(
                Component::VehicleSim,
                "sim",
                keys.clone(),
                move |_, _, shutdown| async move {
                    shutdown.await;
                    stopped.store(true, std::sync::atomic::Ordering::SeqCst);
                    Ok(())
                },
            )
        };
        let failing = Part::new(
            Component::Planner,
            "planner",
            keys.clone(),
            |_, _, _| async {
                tokio::time::sleep(Duration::from_millis(50)).await;
                anyhow::bail!("no solver")
            },
        );
        let rt = node_kit::runtime().unwrap();
        let r = rt.block_on(compose(
            vec![source(stopped.clone()), failing],
            session(),
            keys.clone(),
        ));
        let e = r.unwrap_err().to_string();
        assert!(
            e.contains("the planner planner failed in the onboard process: no solver"),
            "{e}"
        );
        assert!(
            stopped.load(std::sync::atomic::Ordering::SeqCst),
            "the source was stopped"
        );
        let panicking = Part::new(Component::Predictor, "ar2", keys.clone(), |_, _, _| async {
            tokio::time::sleep(Duration::from_millis(50)).await;
            if Duration::from_millis(1) > Duration::ZERO {
                panic!("a bug");
            }
            Ok(())
        });
        let stopped = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let r = rt.block_on(compose(
            vec![source(stopped.clone()), panicking],
            session(),
            keys.clone(),
        ));
        assert!(r
            .unwrap_err()
            .to_string()
            .contains("the predictor ar2 failed in the onboard process: it panicked"));
        assert!(stopped.load(std::sync::atomic::Ordering::SeqCst));
        // The source's end ends the others, and the process ends well.
        let ends = Part::new(
            Component::VehicleSim,
            "sim",
            keys.clone(),
            |_, _, _| async { Ok(()) },
        );
        let stopped = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let waits = Part::new(Component::Planner, "planner", keys.clone(), {
            let stopped = stopped.clone();
            move |_, _, shutdown| async move {
                shutdown.await;
                stopped.store(true, std::sync::atomic::Ordering::SeqCst);
                Ok(())
            }
        });
        rt.block_on(compose(vec![ends, waits], session(), keys))
            .unwrap();
        assert!(stopped.load(std::sync::atomic::Ordering::SeqCst));
    }
}
