//! The multi-process test kit: a test's own bus, children killed when dropped, a run's
//! messages collected, the in-process figures to compare with.

use std::process::{Command, Stdio};
use std::time::Duration;

use auvms::lab::closed_loop::{self, RunSpec};
use auvms::scenario::Scenario;
use protocol::{decode, Keys, PlannerStatus, SimSummary, SimTruth};

pub use super::Proc;

pub fn spawn(args: &[&str]) -> Proc {
    Proc(
        Command::new(env!("CARGO_BIN_EXE_auvms"))
            .args(args)
            .current_dir(super::workspace_root())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn auvms"),
    )
}

/// A test's own Zenoh session, listening on a free loopback port that the components join.
pub struct Bus {
    pub rt: tokio::runtime::Runtime,
    pub session: zenoh::Session,
    pub endpoint: String,
    pub robot: String,
    /// Declared before any component starts, so that no early message is missed.
    subs:
        [zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>; 4],
}

impl Bus {
    pub fn new(robot: &str) -> Self {
        let super::TestSession {
            rt,
            session,
            endpoint,
        } = super::TestSession::listen();
        let keys = Keys::new(robot).unwrap();
        let subs = rt.block_on(async {
            let sub = |k: String| {
                session
                    .declare_subscriber(k)
                    .with(zenoh::handlers::FifoChannel::new(100_000))
            };
            [
                sub(keys.planner_status()).await.unwrap(),
                sub(keys.sim_truth()).await.unwrap(),
                sub(keys.sim_summary()).await.unwrap(),
                sub(keys.forecast_score_all()).await.unwrap(),
            ]
        });
        Self {
            rt,
            session,
            endpoint,
            robot: robot.to_string(),
            subs,
        }
    }

    pub fn keys(&self) -> Keys {
        Keys::new(&self.robot).unwrap()
    }

    /// Starts a component joined to this bus.
    pub fn component(&self, args: &[&str]) -> Proc {
        let mut all: Vec<&str> = args.to_vec();
        all.extend(["--robot", &self.robot, "--connect", &self.endpoint]);
        spawn(&all)
    }

    /// Starts a loop on this bus: an `ar2` predictor, a planner on it and a simulator of
    /// `duration` s, all on `clock`.
    pub fn ar2_loop(&self, clock: &str, duration: &str) -> Loop {
        Loop {
            predictor: self.component(&["predictor", "--model", "ar2", "--clock", clock]),
            planner: self.component(&["planner", "--predictor", "ar2", "--clock", clock]),
            sim: self.component(&["vehicle-sim", "--clock", clock, "--duration", duration]),
        }
    }

    /// Waits until `auvms ps` on this bus lists a live `component` (of id `id`, when given);
    /// fails with what it does list after `timeout`.
    #[track_caller]
    pub fn wait_live(&self, component: &str, id: Option<&str>, timeout: Duration) {
        let keys = self.keys();
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let live = self
                .rt
                .block_on(auvms::launch::ps(
                    &self.session,
                    &keys,
                    Duration::from_millis(300),
                ))
                .unwrap();
            if live
                .iter()
                .any(|(c, i)| c == component && id.is_none_or(|id| id == i))
            {
                return;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "the {component} {} never came up: {live:?}",
                id.unwrap_or("(any id)")
            );
        }
    }
}

/// The components of a loop on a [`Bus`], each killed when dropped.
pub struct Loop {
    /// The `ar2` predictor.
    pub predictor: Proc,
    /// The planner, on the predictor's forecasts.
    pub planner: Proc,
    /// The vehicle simulator.
    pub sim: Proc,
}

/// Collects planner statuses and sim truths until the sim's summary (or the timeout).
pub struct Run {
    pub scores: Vec<protocol::ForecastScore>,
    pub statuses: Vec<PlannerStatus>,
    pub truths: Vec<SimTruth>,
    pub summary: Option<SimSummary>,
}

pub fn collect(bus: &Bus, timeout: Duration, mut on_status: impl FnMut(&PlannerStatus)) -> Run {
    bus.rt.block_on(async {
        let [st, tr, sm, sc] = &bus.subs;
        let mut run = Run { scores: Vec::new(), statuses: Vec::new(), truths: Vec::new(), summary: None };
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            tokio::select! {
                s = st.recv_async() => if let Ok(s) = s {
                    let s: PlannerStatus = decode(&s.payload().to_bytes()).unwrap();
                    on_status(&s);
                    run.statuses.push(s);
                },
                s = tr.recv_async() => if let Ok(s) = s { run.truths.push(decode(&s.payload().to_bytes()).unwrap()); },
                s = sc.recv_async() => if let Ok(s) = s { run.scores.push(decode(&s.payload().to_bytes()).unwrap()); },
                s = sm.recv_async() => if let Ok(s) = s {
                    let summary: SimSummary = decode(&s.payload().to_bytes()).unwrap();
                    // The planner's last statuses may still be on their way from another process.
                    let last = summary.ticks.saturating_sub(1);
                    let grace = tokio::time::Instant::now() + Duration::from_secs(2);
                    while run.statuses.last().is_none_or(|x| x.header.k < last) {
                        tokio::select! {
                            s = st.recv_async() => if let Ok(s) = s {
                                let s: PlannerStatus = decode(&s.payload().to_bytes()).unwrap();
                                on_status(&s);
                                run.statuses.push(s);
                            },
                            _ = tokio::time::sleep_until(grace) => break,
                        }
                    }
                    run.summary = Some(summary);
                    break;
                },
                _ = tokio::time::sleep_until(deadline) => break,
            }
        }
        run
    })
}

/// [`collect`], killing `victim` with -9 (and reaping it) when the planner's status of step
/// `k` arrives.
pub fn collect_killing(bus: &Bus, timeout: Duration, victim: Proc, k: u64) -> Run {
    let mut victim = Some(victim);
    collect(bus, timeout, |s| {
        if s.header.k == k {
            if let Some(p) = victim.take() {
                p.kill9();
            }
        }
    })
}

/// The built-in sea of `seed` for `scn`: its first `secs` seconds.
pub fn built_in_sea(scn: &Scenario, seed: u64, secs: f64) -> Vec<[f64; 6]> {
    let series = auvms::sea_source::load(scn, None, seed).expect("the built-in sea");
    series
        .window(0.0, secs)
        .unwrap_or_else(|e| panic!("{secs} s of the built-in sea: {e}"))
        .to_vec()
}

pub fn sweep_metrics(
    spec: &str,
    horizon: usize,
    duration: f64,
) -> auvms::lab::closed_loop::RunMetrics {
    let mut scn = Scenario::reference();
    scn.timing.duration_secs = duration;
    closed_loop::run(
        &scn,
        &built_in_sea(&scn, scn.disturbance.seed, duration),
        RunSpec::new(spec.parse().unwrap(), horizon),
        false,
        |_| {},
    )
    .unwrap()
    .metrics
}

/// `up`'s `--json` is the in-process sweep of `spec` at horizon `horizon` over `secs` s: the
/// same control figures bit for bit and the same steps, with none of `zero` counted.
#[track_caller]
pub fn assert_up_is_the_sweep(
    up: &serde_json::Value,
    spec: &str,
    horizon: usize,
    secs: f64,
    zero: &[&str],
    what: &str,
) {
    let sweep = sweep_metrics(spec, horizon, secs);
    super::assert_same_figures(up, &super::figures_of(&sweep), what);
    assert_eq!(up["steps"], sweep.steps, "{what}: steps");
    super::assert_zero(up, zero, what);
}
