//! `auvms vehicle-sim`: the simulated vehicle and arm as a Zenoh process (feature `node`). It
//! publishes the measured state, the newest disturbance sample and the ground truth every
//! step, and applies the planner's commands as an arm driver would ([`crate::ArmWatchdog`]).
//!
//! The clock's [`Pacing`] says how a step waits: in lockstep for the command of step k (the
//! state is sent again every `resend`, so that a late joiner catches up; with no planner
//! alive the arm is stopped at once); in realtime until the next tick of wall time (a command
//! that has not arrived is a missed tick and the last command is held).

use std::collections::HashSet;
use std::time::{Duration, Instant};

use kinematics::{eta_from_transform, Transform};
use nalgebra::Vector6;
use node_kit::{control_publisher, data_publisher, put, Clock, ClockKind, Inbox, Pacing, Source};
use protocol::{ArmCommand, DropKind, Keys, SimSummary, SimTruth, Target, VehicleState};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::{Sample, SampleKind};

use crate::metrics::{percentile, sample_known_at, ErrorMetrics};
use crate::{ArmWatchdog, SimConfig, VehicleSim};

type Inbound = Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>;

/// Options of the simulator process: the simulator's own configuration, not the scenario.
#[derive(Debug, Clone)]
pub struct SimNodeOptions {
    /// The simulated world.
    pub sim: SimConfig,
    /// One body velocity per step (windowed, through the pipeline); the run has this many.
    pub disturbance: Vec<[f64; 6]>,
    /// Metrics cover steps with t >= this, s.
    pub metrics_from_secs: f64,
    /// Which clock.
    pub clock: ClockKind,
    /// Component id.
    pub id: String,
    /// Missed ticks (realtime) after which the arm is stopped.
    pub command_timeout_periods: u32,
    /// Lockstep: send the state again after this long without a command.
    pub resend: Duration,
    /// Lockstep: give up on a command after this long (a stuck planner) and count a miss.
    pub lockstep_timeout: Duration,
    /// How long to wait for a planner before the first step.
    pub startup_timeout: Duration,
    /// Lockstep: poll for the command this long before parking (0 = never poll).
    pub spin: Duration,
}

struct Io {
    commands: Inbound,
    alive: Subscriber<zenoh::handlers::FifoChannelHandler<Sample>>,
    state: Publisher<'static>,
    dist: Publisher<'static>,
    target: Publisher<'static>,
    truth: Publisher<'static>,
    summary: Publisher<'static>,
    planners: HashSet<String>,
    keys: Keys,
}

impl Io {
    async fn declare(session: &zenoh::Session, keys: &Keys) -> anyhow::Result<Self> {
        let sub = |e: zenoh::Error, k: &str| anyhow::anyhow!("subscribe {k}: {e}");
        Ok(Self {
            commands: (session.declare_subscriber(keys.arm_command()).await)
                .map_err(|e| sub(e, &keys.arm_command()))?,
            alive: (session.liveliness())
                .declare_subscriber(keys.alive("planner", "*"))
                .history(true)
                .await
                .map_err(|e| sub(e, &keys.alive("planner", "*")))?,
            state: control_publisher(session, keys.vehicle_state()).await?,
            dist: control_publisher(session, keys.disturbance()).await?,
            target: data_publisher(session, keys.target()).await?,
            truth: data_publisher(session, keys.sim_truth()).await?,
            summary: data_publisher(session, keys.sim_summary()).await?,
            planners: HashSet::new(),
            keys: keys.clone(),
        })
    }

    fn track(&mut self, sample: &Sample) {
        if let Some((_, id)) = self.keys.parse_alive(sample.key_expr().as_str()) {
            match sample.kind() {
                SampleKind::Put => self.planners.insert(id.to_string()),
                SampleKind::Delete => self.planners.remove(id),
            };
        }
    }
}

/// The messages of one step: sent once, and again on a lockstep resend.
struct Outgoing<'a> {
    src: &'a Source,
    k: u64,
    stamp: u64,
    state: &'a crate::SimState,
    sample: Option<(u64, f64, [f64; 6])>,
}

impl Outgoing<'_> {
    async fn send(&self, io: &Io, target: Option<&Transform>, arm_stopped: bool) {
        let (src, k, stamp) = (self.src, self.k, self.stamp);
        if let Some(t) = target {
            let (position_m, rotation) = t.to_arrays();
            let msg = Target {
                header: src.header(k, stamp),
                position_m,
                rotation,
            };
            put(&io.target, &msg).await;
        }
        put(&io.dist, &disturbance(src, k, stamp, self.sample)).await;
        let (vehicle_position_m, vehicle_rotation) = self.state.vehicle.to_arrays();
        let msg = VehicleState {
            header: src.header(k, stamp),
            t_secs: self.state.t_secs,
            q_rad: self.state.q_rad,
            vehicle_position_m,
            vehicle_rotation,
            vehicle_eta: eta_from_transform(&self.state.vehicle).into(),
            arm_stopped,
        };
        put(&io.state, &msg).await;
    }
}

fn disturbance(
    src: &Source,
    k: u64,
    stamp: u64,
    s: Option<(u64, f64, [f64; 6])>,
) -> protocol::Disturbance {
    protocol::Disturbance {
        header: src.header(k, stamp),
        sample_step: s.map(|x| x.0),
        sample_t_secs: s.map(|x| x.1),
        nu: s.map(|x| x.2),
    }
}

/// A command and its latency from the state's publication.
type Arrived = Option<([f64; 6], Duration)>;

/// Waits for the command of step `out.k` as the pacing says; `None`: stopped by a signal.
async fn await_command(
    io: &mut Io,
    inbox: &mut Inbox<1>,
    out: &Outgoing<'_>,
    (pacing, tick_end, published): (&Pacing, Instant, Instant),
    target: &Transform,
    arm_stopped: bool,
    shutdown: &mut (impl std::future::Future<Output = ()> + Unpin),
) -> Option<Arrived> {
    let deadline = pacing.command_timeout.map_or(tick_end, |t| published + t);
    let mut next_resend = pacing.resend.map(|r| published + r);
    // The command usually comes back within a few hundred microseconds: poll briefly before
    // parking the task, which costs a thread wake-up on this path.
    let mut early = None;
    let spin_until = published + pacing.spin;
    while early.is_none() && Instant::now() < spin_until {
        early = io.commands.try_recv().ok().flatten();
        std::hint::spin_loop();
    }
    let mut command = None;
    loop {
        if pacing.stops_without_planner && io.planners.is_empty() {
            return Some(command);
        }
        let wake = next_resend.map_or(deadline, |r| r.min(deadline));
        tokio::select! {
            biased;
            _ = &mut *shutdown => return None,
            sample = async { match early.take() { Some(s) => Ok(s), None => io.commands.recv_async().await } } => {
                let Ok(sample) = sample else { return Some(command) };
                let key = sample.key_expr().as_str();
                let Some(cmd) = inbox.take::<ArmCommand>(0, key, &sample.payload().to_bytes()) else { continue };
                if cmd.header.k > out.k {
                    inbox.drop(DropKind::Invalid, key, &format!("command for future step {} at step {}", cmd.header.k, out.k));
                } else if cmd.header.k == out.k && command.is_none() {
                    command = Some((cmd.qdot_rad_s, published.elapsed()));
                    if pacing.ends_on_command {
                        return Some(command);
                    }
                } // An older step's command (a resend answered late) is ignored.
            }
            s = io.alive.recv_async() => if let Ok(s) = s { io.track(&s) },
            _ = tokio::time::sleep_until(wake.into()) => {
                if Instant::now() >= deadline {
                    return Some(command);
                }
                // Lockstep resend: the same state and sample again, with new sequence numbers.
                out.send(io, Some(target), arm_stopped).await;
                next_resend = pacing.resend.map(|r| Instant::now() + r);
            }
        }
    }
}

/// Runs the simulator until the end of its disturbance or `shutdown`; returns the summary it
/// also publishes on `sim/summary`.
pub async fn run(
    opts: SimNodeOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<SimSummary> {
    tokio::pin!(shutdown);
    let dt = opts.sim.dt_secs;
    let limits = opts.sim.limits();
    let steps = opts.disturbance.len();
    let src = Source::new(&opts.id)?;
    let mut sim = VehicleSim::new(opts.sim.clone())?;
    let target = sim.ee();
    let clock = Clock::start(opts.clock, dt);
    let pacing = Pacing::of(opts.clock, opts.resend, opts.lockstep_timeout, opts.spin);
    let mut io = Io::declare(session, keys).await?;
    let _token = (session.liveliness())
        .declare_token(keys.alive("vehicle-sim", &opts.id))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    // Wait for a planner before the first step.
    let wait_until = Instant::now() + opts.startup_timeout;
    while io.planners.is_empty() && Instant::now() < wait_until {
        tokio::select! {
            s = io.alive.recv_async() => if let Ok(s) = s { io.track(&s) },
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            _ = &mut shutdown => anyhow::bail!("stopped before the run started"),
        }
    }
    if io.planners.is_empty() {
        tracing::warn!(
            "no planner alive after {:?}: starting with the arm stopped",
            opts.startup_timeout
        );
    }
    // Let the planner's subscriptions settle before the first state.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut metrics = ErrorMetrics::new(opts.metrics_from_secs, dt, steps);
    let mut inbox = Inbox::<1>::default();
    let mut latencies_us: Vec<f64> = Vec::with_capacity(steps);
    let mut watchdog = ArmWatchdog::new(opts.command_timeout_periods, io.planners.is_empty());
    let mut violations = 0u64;
    let mut prev_nu: Option<[f64; 6]> = None;
    let (started, mut interrupted) = (Instant::now(), false);
    for (k, nu_k) in opts.disturbance.iter().enumerate() {
        let ku = k as u64;
        let tick_start = started + Duration::from_secs_f64(k as f64 * dt);
        if pacing.sleeps_to_tick {
            tokio::select! {
                _ = tokio::time::sleep_until(tick_start.into()) => {}
                _ = &mut shutdown => { interrupted = true; break; }
            }
        }
        let state = sim.measure();
        let ee = sim.ee();
        let (pos_error_mm, ang_error_deg) = metrics.record(k, &ee, &target);
        let sample = sample_known_at(ku, dt)
            .zip(prev_nu)
            .map(|((s, t), nu)| (s, t, nu));
        let out = Outgoing {
            src: &src,
            k: ku,
            stamp: clock.stamp(ku),
            state: &state,
            sample,
        };
        out.send(&io, (k % 20 == 0).then_some(&target), watchdog.stopped())
            .await;
        let published = Instant::now();
        let (ee_position_m, ee_rotation) = ee.to_arrays();
        let truth = SimTruth {
            header: src.header(ku, out.stamp),
            pos_error_mm,
            ang_error_deg,
            ee_position_m,
            ee_rotation,
            missed_tick: watchdog.missing(),
            arm_stopped: watchdog.stopped(),
        };
        put(&io.truth, &truth).await;
        let timing = (&pacing, tick_start + Duration::from_secs_f64(dt), published);
        let arm_stopped = watchdog.stopped();
        let Some(arrived) = await_command(
            &mut io,
            &mut inbox,
            &out,
            timing,
            &target,
            arm_stopped,
            &mut shutdown,
        )
        .await
        else {
            interrupted = true;
            break;
        };
        let qdot = match arrived {
            Some((c, latency)) => {
                latencies_us.push(latency.as_secs_f64() * 1e6);
                violations += u64::from(limits.violated_by(&state.q_rad, &c));
                watchdog.command(c)
            }
            None => {
                let m = watchdog.missed(pacing.stops_without_planner && io.planners.is_empty());
                if m.just_stopped {
                    tracing::warn!(step = k, "no command: stopping the arm");
                }
                m.qdot_rad_s
            }
        };
        prev_nu = Some(sim.step(&qdot, &Vector6::from(*nu_k)).nu_total.into());
    }
    // The sample of the last step too, so that a recording holds the whole disturbance of the
    // run (`--motion FILE.mcap` replays it); predictors may forecast from it, nobody plans on it.
    let end = steps as u64;
    if let (Some(nu), Some((s, t)), false) = (prev_nu, sample_known_at(end, dt), interrupted) {
        put(
            &io.dist,
            &disturbance(&src, end, clock.stamp(end), Some((s, t, nu))),
        )
        .await;
    }
    let m = metrics.finish();
    let mut lat = latencies_us;
    let summary = SimSummary {
        header: src.header(end, clock.stamp(end)),
        pos_mean_mm: m.pos_mean_mm,
        pos_std_mm: m.pos_std_mm,
        ang_mean_deg: m.ang_mean_deg,
        ang_std_deg: m.ang_std_deg,
        steps: m.steps as u64,
        ticks: end,
        missed_ticks: watchdog.missed_ticks(),
        stopped_ticks: watchdog.stopped_ticks(),
        limit_violations: violations,
        dropped: inbox.counts(),
        latency_p50_us: percentile(&mut lat, 50.0),
        latency_p99_us: percentile(&mut lat, 99.0),
        latency_max_us: lat.last().copied().unwrap_or(f64::NAN),
        wall_secs: started.elapsed().as_secs_f64(),
    };
    put(&io.summary, &summary).await;
    if interrupted {
        tracing::info!("vehicle-sim stopped by signal");
    }
    // Give the summary time to leave before the session closes.
    tokio::time::sleep(Duration::from_millis(200)).await;
    Ok(summary)
}
