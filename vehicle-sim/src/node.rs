//! `auvms vehicle-sim`: the simulated vehicle and arm as a Zenoh process (feature `node`). It
//! publishes the measured state, the newest disturbance sample and the ground truth every
//! step, and applies the planner's commands as an arm driver would ([`crate::ArmWatchdog`]).
//!
//! The clock's [`Pacing`] says how a step waits: in lockstep for the command of step k (the
//! state is sent again every `resend`, so that a late joiner catches up; with no planner
//! alive the step holds for a restarted one up to the lockstep timeout, then the arm is
//! stopped and the run steps on); in realtime until the next tick of wall time (a command
//! that has not arrived is a missed tick and the last command is held).

pub mod arm;
mod io;

use std::time::{Duration, Instant};

use nalgebra::Vector6;
use node_kit::{put, Clock, ClockKind, Inbox, Pacing, Source};
use protocol::{Keys, SimSummary, SimTruth};

use crate::metrics::{percentile, sample_known_at, ErrorMetrics};
use crate::{ArmWatchdog, JointLimits, SimConfig, VehicleSim};
pub use io::{arm_subscriptions, Inbound, PlannerWatch, MAX_COMMAND_BYTES};
use io::{await_command, disturbance, Arrived, Io, Outgoing};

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
    /// The arm is a process of its own (a Reach arm): the joints come from `arm/joints`, the
    /// simulator moves the vehicle only, and a step whose joints are older than 3 periods is
    /// not published (realtime only).
    pub external_arm: bool,
    /// What the vehicle's sensors give of its body velocity (the published samples; the
    /// metrics stay on the truth).
    pub sensing: crate::SensingModel,
}

/// The newest joints of an arm of its own, and how many steps went unpublished without them.
struct ExternalArm {
    sub: Inbound,
    inbox: Inbox<1>,
    /// The newest joints, their rates and when they were measured (ns since the epoch: the
    /// message's stamp less the driver's feedback age; the arm's driver runs on this host).
    newest: Option<([f64; 6], [f64; 6], f64)>,
    stale_steps: u64,
}

impl ExternalArm {
    /// Takes what arrived; the newest joints if they are at most `limit` old, brought to now
    /// at their rates ([`crate::driver::joints_after`]).
    fn fresh(&mut self, limit: Duration) -> Option<[f64; 6]> {
        while let Ok(Some(s)) = self.sub.try_recv() {
            if s.payload().len() > MAX_COMMAND_BYTES {
                continue;
            }
            let key = s.key_expr().as_str();
            if let Some(j) = self
                .inbox
                .take::<protocol::ArmJoints>(0, key, &s.payload().to_bytes())
            {
                // The subscription is read at the step, so the arrival time says nothing: the
                // stamp does, less the age the driver says its feedback had.
                let measured_ns =
                    j.header.stamp_ns as f64 - j.feedback_age_secs.clamp(0.0, 3600.0) * 1e9;
                self.newest = Some((j.q_rad, j.qdot_rad_s, measured_ns));
            }
        }
        let (q, qdot, measured_ns) = self.newest?;
        let age_secs = ((node_kit::epoch_ns() as f64 - measured_ns) / 1e9).max(0.0);
        (age_secs <= limit.as_secs_f64()).then(|| crate::driver::joints_after(&q, &qdot, age_secs))
    }
}

/// What a run keeps from step to step.
struct Run {
    sim: VehicleSim,
    target: kinematics::Transform,
    limits: JointLimits,
    metrics: ErrorMetrics,
    watchdog: ArmWatchdog,
    inbox: Inbox<1>,
    /// The arm moves itself (`external_arm`): the commands are timed and checked, not applied.
    external_arm: bool,
    latencies_us: Vec<f64>,
    violations: u64,
    /// The vehicle's sensors, and what they give of the step before (the published sample).
    sensor: crate::Sensor,
    sensed: Option<[f64; 6]>,
    /// Under a sensing model that is not exact, the true velocity `sensed` is of.
    sensed_truth: Option<[f64; 6]>,
}

impl Run {
    /// Applies the command of step `k` (or its absence) and steps the world under `nu_k`.
    fn apply(
        &mut self,
        k: usize,
        q_rad: &[f64; 6],
        arrived: Arrived,
        planner_gone: bool,
        nu_k: &[f64; 6],
    ) {
        let qdot = match arrived {
            Some((c, latency)) => {
                self.latencies_us.push(latency.as_secs_f64() * 1e6);
                self.violations += u64::from(self.limits.violated_by(q_rad, &c));
                self.watchdog.command(c)
            }
            None => {
                let m = self.watchdog.missed(planner_gone);
                if m.just_stopped {
                    tracing::warn!(step = k, "no command: stopping the arm");
                }
                m.qdot_rad_s
            }
        };
        let qdot = if self.external_arm { [0.0; 6] } else { qdot };
        self.step_world(k, &qdot, nu_k);
    }

    /// Steps the world of step `k` under `qdot` and `nu_k`; its true body velocity goes
    /// through the sensors.
    fn step_world(&mut self, k: usize, qdot: &[f64; 6], nu_k: &[f64; 6]) {
        let nu: [f64; 6] = self.sim.step(qdot, &Vector6::from(*nu_k)).nu_total.into();
        self.sensed = self.sensor.sample(k as u64, &nu);
        self.sensed_truth = (self.sensed.is_some() && !self.sensor.is_exact()).then_some(nu);
    }

    /// The run's summary after `ticks` steps of `wall_secs`.
    fn summary(&mut self, src: &Source, stamp: u64, ticks: u64, wall_secs: f64) -> SimSummary {
        let m = self.metrics.finish();
        let lat = &mut self.latencies_us;
        SimSummary {
            header: src.header(ticks, stamp),
            pos_mean_mm: m.pos_mean_mm,
            pos_std_mm: m.pos_std_mm,
            ang_mean_deg: m.ang_mean_deg,
            ang_std_deg: m.ang_std_deg,
            steps: m.steps as u64,
            ticks,
            missed_ticks: self.watchdog.missed_ticks(),
            stopped_ticks: self.watchdog.stopped_ticks(),
            limit_violations: self.violations,
            foreign_commands: self.inbox.counts().foreign,
            dropped: self.inbox.counts(),
            latency_p50_us: percentile(lat, 50.0),
            latency_p99_us: percentile(lat, 99.0),
            latency_max_us: lat.last().copied().unwrap_or(f64::NAN),
            wall_secs,
            estimated: false,
        }
    }
}

/// Waits up to `timeout` for a planner's token; `false`: stopped by a signal.
async fn wait_for_planner(
    io: &mut Io,
    timeout: Duration,
    shutdown: &mut (impl std::future::Future<Output = ()> + Unpin),
) -> bool {
    let wait_until = Instant::now() + timeout;
    while io.no_planner() && Instant::now() < wait_until {
        tokio::select! {
            s = io.alive.recv_async() => if let Ok(s) = s { io.track(&s) },
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            _ = &mut *shutdown => return false,
        }
    }
    if io.no_planner() {
        tracing::warn!("no planner alive after {timeout:?}: starting with the arm stopped");
    }
    true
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
    let steps = opts.disturbance.len();
    let src = Source::new(&opts.id)?;
    let sim = VehicleSim::new(opts.sim.clone())?;
    let clock = Clock::start(opts.clock, dt);
    let pacing = Pacing::of(opts.clock, opts.resend, opts.lockstep_timeout, opts.spin);
    let mut io = Io::declare(session, keys).await?;
    let _token = (session.liveliness())
        .declare_token(src.token_key(keys, protocol::Component::VehicleSim.as_str()))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    if !wait_for_planner(&mut io, opts.startup_timeout, &mut shutdown).await {
        anyhow::bail!("stopped before the run started");
    }
    // Let the planner's subscriptions settle before the first state.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut run = Run {
        // The nominal configuration's end-effector pose, wherever the run starts.
        target: sim.target(),
        sim,
        limits: opts.sim.limits(),
        metrics: ErrorMetrics::new(opts.metrics_from_secs, dt, steps),
        watchdog: ArmWatchdog::new(opts.command_timeout_periods, io.no_planner()),
        inbox: Inbox::default(),
        external_arm: opts.external_arm,
        latencies_us: Vec::with_capacity(steps),
        violations: 0,
        sensor: crate::Sensor::new(&opts.sensing, dt),
        sensed: None,
        sensed_truth: None,
    };
    let mut external = match opts.external_arm {
        true => Some(ExternalArm {
            sub: (session.declare_subscriber(keys.arm_joints()).await)
                .map_err(|e| anyhow::anyhow!("subscribe {}: {e}", keys.arm_joints()))?,
            inbox: Inbox::default(),
            newest: None,
            stale_steps: 0,
        }),
        false => None,
    };
    let joints_limit = Duration::from_secs_f64(3.0 * dt);
    let mut published_any = false;
    let (started, mut interrupted) = (Instant::now(), false);
    // Lockstep: since when no planner has been alive (a restarting planner is waited for, up
    // to the lockstep timeout, instead of stepping on with the arm stopped).
    // A run that starts without any planner does not wait again.
    let mut no_planner_since: Option<Instant> = match io.no_planner() {
        true => Instant::now().checked_sub(opts.lockstep_timeout),
        false => None,
    };
    for (k, nu_k) in opts.disturbance.iter().enumerate() {
        let ku = k as u64;
        let tick_start = started + Duration::from_secs_f64(k as f64 * dt);
        if pacing.sleeps_to_tick {
            tokio::select! {
                _ = tokio::time::sleep_until(tick_start.into()) => {}
                _ = &mut shutdown => { interrupted = true; break; }
            }
        }
        if let Some(ext) = external.as_mut() {
            match ext.fresh(joints_limit) {
                Some(q) => run.sim.set_joints(q),
                None => {
                    // No fresh joints: the step is not published (the planner's staleness
                    // rule stops the arm); the sea moves the vehicle on.
                    ext.stale_steps += 1;
                    if ext.stale_steps.is_power_of_two() {
                        tracing::warn!(
                            step = k,
                            stale = ext.stale_steps,
                            "no fresh joints from the arm: step not published"
                        );
                    }
                    run.step_world(k, &[0.0; 6], nu_k);
                    continue;
                }
            }
        }
        let state = run.sim.measure();
        let ee = run.sim.ee();
        let (pos_error_mm, ang_error_deg) = run.metrics.record(k, &ee, &run.target);
        let sample = sample_known_at(ku, dt)
            .zip(run.sensed)
            .map(|((s, t), nu)| (s, t, nu));
        let sample_nu_truth = run.sensed_truth.filter(|_| sample.is_some());
        let out = Outgoing {
            src: &src,
            k: ku,
            stamp: clock.stamp(ku),
            state: &state,
            sample,
        };
        let arm_stopped = run.watchdog.stopped();
        // The target at the first published step (step 0, unless an arm of its own was not
        // heard from yet) and every 20 steps.
        let target_due = k % 20 == 0 || !published_any;
        published_any = true;
        // The latency counts from the moment the step's messages start to leave: composed into
        // one process (`up --compose`), the predictor and the planner handle them inside the
        // puts, on this thread.
        let published = Instant::now();
        out.send(&io, target_due.then_some(&run.target), arm_stopped)
            .await;
        let (ee_position_m, ee_rotation) = ee.to_arrays();
        let truth = SimTruth {
            header: src.header(ku, out.stamp),
            pos_error_mm,
            ang_error_deg,
            ee_position_m,
            ee_rotation,
            missed_tick: run.watchdog.missing(),
            arm_stopped,
            estimated: false,
            sample_nu_truth,
        };
        put(&io.truth, &truth).await;
        let timing = (&pacing, tick_start + Duration::from_secs_f64(dt), published);
        let hold_until = no_planner_since.unwrap_or(published) + opts.lockstep_timeout;
        let waited = await_command(
            &mut io,
            &mut run.inbox,
            &out,
            timing,
            hold_until,
            &run.target,
            arm_stopped,
            &mut shutdown,
        );
        let Some(arrived) = waited.await else {
            interrupted = true;
            break;
        };
        let planner_gone = pacing.stops_without_planner && io.no_planner();
        no_planner_since = match (planner_gone, no_planner_since) {
            (false, _) => None,
            (true, None) => Some(published),
            (true, since) => since,
        };
        run.apply(k, &state.q_rad, arrived, planner_gone, nu_k);
    }
    // The sample of the last step too, so that a recording holds the whole disturbance of the
    // run (`--motion FILE.mcap` replays it); predictors may forecast from it, nobody plans on it.
    let end = steps as u64;
    if let (Some(nu), Some((s, t)), false) = (run.sensed, sample_known_at(end, dt), interrupted) {
        put(
            &io.dist,
            &disturbance(&src, end, clock.stamp(end), Some((s, t, nu))),
        )
        .await;
    }
    let summary = run.summary(&src, clock.stamp(end), end, started.elapsed().as_secs_f64());
    put(&io.summary, &summary).await;
    if interrupted {
        tracing::info!("vehicle-sim stopped by signal");
    }
    // Give the summary time to leave before the session closes.
    tokio::time::sleep(Duration::from_millis(200)).await;
    Ok(summary)
}
