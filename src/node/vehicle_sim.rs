//! `auvms vehicle-sim`: the simulated vehicle and arm as a Zenoh process. It publishes the
//! measured state, the newest disturbance sample and the ground truth every step, and applies
//! the planner's commands as an arm driver would.
//!
//! Lockstep: step k+1 only once the command for step k has arrived (the state is sent again
//! every `resend` while waiting, so that a late joiner catches up); if no planner is alive the
//! arm is stopped at once. Realtime: 20 Hz of wall time; a command that has not arrived by the
//! next tick is a missed tick and the last command is held; after `command_timeout_periods`
//! missed ticks the arm is stopped and flagged.

use std::collections::HashSet;
use std::time::{Duration, Instant};

use kinematics::{eta_from_transform, Transform};
use nalgebra::Vector6;
use protocol::{
    decode, ArmCommand, DropCounter, DropKind, Keys, SeqTracker, SimSummary, SimTruth, Target,
    VehicleState,
};
use vehicle_sim::VehicleSim;
use zenoh::sample::SampleKind;

use crate::closed_loop::{violates_limits, ErrorMetrics};
use crate::config::Scenario;
use crate::node::{
    control_publisher, data_publisher, drop_message, put, ClockKind, Source, Stamps,
};
use crate::stats::percentile;

/// Options of the simulator process.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// The scenario.
    pub scenario: Scenario,
    /// One body velocity per step (windowed, through the pipeline).
    pub disturbance: Vec<[f64; 6]>,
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

fn rows(r: &nalgebra::Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
        [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
        [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
    ]
}

fn target_msg(src: &Source, k: u64, stamp: u64, t: &Transform) -> Target {
    Target {
        header: src.header(k, stamp),
        position_m: t.translation.into(),
        rotation: rows(&t.rotation),
    }
}

/// Runs the simulator until the end of its disturbance or `shutdown`; returns the summary it
/// also publishes on `sim/summary`.
pub async fn run(
    opts: SimOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<SimSummary> {
    tokio::pin!(shutdown);
    let scn = &opts.scenario;
    let dt = scn.timing.dt_secs;
    let steps = scn.steps().min(opts.disturbance.len());
    let src = Source::new(&opts.id)?;
    let mut sim = VehicleSim::new(scn.sim_config()?)?;
    let target = sim.ee();
    let stamps = Stamps {
        kind: opts.clock,
        start_ns: crate::node::epoch_ns(),
        dt_ns: (dt * 1e9).round() as u64,
    };

    let commands = session
        .declare_subscriber(keys.arm_command())
        .await
        .map_err(|e| anyhow::anyhow!("subscribe {}: {e}", keys.arm_command()))?;
    let alive = session
        .liveliness()
        .declare_subscriber(keys.alive("planner", "*"))
        .history(true)
        .await
        .map_err(|e| anyhow::anyhow!("liveliness subscriber: {e}"))?;
    let pub_state = control_publisher(session, keys.vehicle_state()).await?;
    let pub_dist = control_publisher(session, keys.disturbance()).await?;
    let pub_target = data_publisher(session, keys.target()).await?;
    let pub_truth = data_publisher(session, keys.sim_truth()).await?;
    let pub_summary = data_publisher(session, keys.sim_summary()).await?;
    let _token = session
        .liveliness()
        .declare_token(keys.alive("vehicle-sim", &opts.id))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;

    let mut planners: HashSet<String> = HashSet::new();
    let track = |planners: &mut HashSet<String>, sample: &zenoh::sample::Sample| {
        let key = sample.key_expr().as_str().to_string();
        if let Some((_, id)) = keys.parse_alive(&key) {
            match sample.kind() {
                SampleKind::Put => {
                    planners.insert(id.to_string());
                }
                SampleKind::Delete => {
                    planners.remove(id);
                }
            }
        }
    };

    // Wait for a planner before the first step.
    let wait_until = Instant::now() + opts.startup_timeout;
    while planners.is_empty() && Instant::now() < wait_until {
        tokio::select! {
            s = alive.recv_async() => if let Ok(s) = s { track(&mut planners, &s) },
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
            _ = &mut shutdown => anyhow::bail!("stopped before the run started"),
        }
    }
    if planners.is_empty() {
        tracing::warn!(
            "no planner alive after {:?}: starting with the arm stopped",
            opts.startup_timeout
        );
    }
    // Let the planner's subscriptions settle before the first state.
    tokio::time::sleep(Duration::from_millis(100)).await;

    let mut metrics = ErrorMetrics::new(scn, steps);
    let mut seq = SeqTracker::default();
    let mut drops = DropCounter::default();
    let mut latencies_us: Vec<f64> = Vec::with_capacity(steps);
    let mut prev_nu: Option<[f64; 6]> = None;
    let mut held = [0.0; 6];
    let mut misses_in_a_row = 0u32;
    let (mut missed, mut stopped_ticks, mut violations) = (0u64, 0u64, 0u64);
    let mut arm_stopped = planners.is_empty();
    let started = Instant::now();
    let mut interrupted = false;

    for k in 0..steps {
        let ku = k as u64;
        let tick_start = started + Duration::from_secs_f64(k as f64 * dt);
        if opts.clock == ClockKind::Realtime {
            tokio::select! {
                _ = tokio::time::sleep_until(tick_start.into()) => {}
                _ = &mut shutdown => { interrupted = true; break; }
            }
        }
        let state = sim.measure();
        let ee = sim.ee();
        let (pos, ang) = metrics.record(k, &ee, &target);
        let stamp = stamps.at(ku);
        let state_msg = |src: &Source, arm_stopped: bool| VehicleState {
            header: src.header(ku, stamp),
            t_secs: state.t_secs,
            q_rad: state.q_rad,
            vehicle_position_m: state.vehicle.translation.into(),
            vehicle_rotation: rows(&state.vehicle.rotation),
            vehicle_eta: eta_from_transform(&state.vehicle).into(),
            arm_stopped,
        };
        let dist_msg = |src: &Source| protocol::Disturbance {
            header: src.header(ku, stamp),
            sample_step: prev_nu.map(|_| ku - 1),
            sample_t_secs: prev_nu.map(|_| (k as f64 - 1.0) * dt),
            nu: prev_nu,
        };
        let send = |arm_stopped: bool| {
            let s = state_msg(&src, arm_stopped);
            let d = dist_msg(&src);
            let t = (k % 20 == 0).then(|| target_msg(&src, ku, stamp, &target));
            (s, d, t)
        };
        let (s, d, t) = send(arm_stopped);
        if let Some(t) = &t {
            put(&pub_target, t).await;
        }
        put(&pub_dist, &d).await;
        put(&pub_state, &s).await;
        let published = Instant::now();
        put(
            &pub_truth,
            &SimTruth {
                header: src.header(ku, stamp),
                pos_error_mm: pos,
                ang_error_deg: ang,
                ee_position_m: ee.translation.into(),
                ee_rotation: rows(&ee.rotation),
                missed_tick: misses_in_a_row > 0,
                arm_stopped,
            },
        )
        .await;

        // Wait for the command of step k.
        let mut command: Option<[f64; 6]> = None;
        let deadline = match opts.clock {
            ClockKind::Realtime => tick_start + Duration::from_secs_f64(dt),
            ClockKind::Lockstep => published + opts.lockstep_timeout,
        };
        let mut next_resend = published + opts.resend;
        // Lockstep: the command usually comes back within a few hundred microseconds; poll for
        // it briefly before parking the task, which costs a thread wake-up on this path.
        let mut early: Option<zenoh::sample::Sample> = None;
        if opts.clock == ClockKind::Lockstep {
            let spin_until = published + opts.spin;
            while Instant::now() < spin_until {
                if let Ok(Some(s)) = commands.try_recv() {
                    early = Some(s);
                    break;
                }
                std::hint::spin_loop();
            }
        }
        loop {
            if opts.clock == ClockKind::Lockstep && planners.is_empty() {
                break;
            }
            let wake = if opts.clock == ClockKind::Lockstep {
                next_resend.min(deadline)
            } else {
                deadline
            };
            tokio::select! {
                biased;
                _ = &mut shutdown => { interrupted = true; break; }
                sample = async { match early.take() { Some(s) => Ok(s), None => commands.recv_async().await } } => {
                    let Ok(sample) = sample else { break };
                    let bytes = sample.payload().to_bytes();
                    match decode::<ArmCommand>(&bytes) {
                        Err(e) => drop_message(&mut drops, e.kind(), sample.key_expr().as_str(), &e),
                        Ok(cmd) => {
                            if !seq.accept(&cmd.header) {
                                drop_message(&mut drops, DropKind::StaleSequence, sample.key_expr().as_str(), &"repeated or old sequence number");
                            } else if cmd.header.k > ku {
                                drop_message(&mut drops, DropKind::Invalid, sample.key_expr().as_str(), &format!("command for future step {} at step {ku}", cmd.header.k));
                            } else if cmd.header.k == ku && command.is_none() {
                                latencies_us.push(published.elapsed().as_secs_f64() * 1e6);
                                command = Some(cmd.qdot_rad_s);
                                if opts.clock == ClockKind::Lockstep {
                                    break;
                                }
                            }
                            // An older step's command (a resend answered late) is ignored.
                        }
                    }
                }
                s = alive.recv_async() => if let Ok(s) = s { track(&mut planners, &s) },
                _ = tokio::time::sleep_until(wake.into()) => {
                    if Instant::now() >= deadline {
                        break;
                    }
                    // Lockstep resend: the same state and sample again, with new sequence numbers.
                    let (s, d, _) = send(arm_stopped);
                    put(&pub_target, &target_msg(&src, ku, stamp, &target)).await;
                    put(&pub_dist, &d).await;
                    put(&pub_state, &s).await;
                    next_resend = Instant::now() + opts.resend;
                }
            }
        }
        if interrupted {
            break;
        }
        let qdot = match command {
            Some(c) => {
                if violates_limits(scn, &state.q_rad, &c) {
                    violations += 1;
                }
                misses_in_a_row = 0;
                arm_stopped = false;
                held = c;
                c
            }
            None => {
                missed += 1;
                misses_in_a_row += 1;
                let planner_gone = opts.clock == ClockKind::Lockstep && planners.is_empty();
                if planner_gone || misses_in_a_row >= opts.command_timeout_periods {
                    if !arm_stopped {
                        tracing::warn!(step = k, "no command: stopping the arm");
                    }
                    arm_stopped = true;
                    held = [0.0; 6];
                }
                if arm_stopped {
                    stopped_ticks += 1;
                }
                held
            }
        };
        let report = sim.step(&qdot, &Vector6::from(opts.disturbance[k]));
        prev_nu = Some(report.nu_total.into());
    }
    // The sample of the last step too, so that a recording holds the whole disturbance of the
    // run (`--motion FILE.mcap` replays it); predictors may forecast from it, nobody plans on it.
    if let (Some(nu), false) = (prev_nu, interrupted) {
        let ku = steps as u64;
        let d = protocol::Disturbance {
            header: src.header(ku, stamps.at(ku)),
            sample_step: Some(ku - 1),
            sample_t_secs: Some((steps as f64 - 1.0) * dt),
            nu: Some(nu),
        };
        put(&pub_dist, &d).await;
    }
    let (pos_mean_mm, pos_std_mm, ang_mean_deg, ang_std_deg, counted) = metrics.finish();
    let mut lat = latencies_us.clone();
    let summary = SimSummary {
        header: src.header(steps as u64, stamps.at(steps as u64)),
        pos_mean_mm,
        pos_std_mm,
        ang_mean_deg,
        ang_std_deg,
        steps: counted as u64,
        ticks: steps as u64,
        missed_ticks: missed,
        stopped_ticks,
        limit_violations: violations,
        dropped: drops.counts(),
        latency_p50_us: percentile(&mut lat, 50.0),
        latency_p99_us: percentile(&mut lat, 99.0),
        latency_max_us: lat.last().copied().unwrap_or(f64::NAN),
        wall_secs: started.elapsed().as_secs_f64(),
    };
    put(&pub_summary, &summary).await;
    if interrupted {
        tracing::info!("vehicle-sim stopped by signal");
    }
    // Give the summary time to leave before the session closes.
    tokio::time::sleep(Duration::from_millis(200)).await;
    Ok(summary)
}
