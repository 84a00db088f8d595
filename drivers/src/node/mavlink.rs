//! `auvms vehicle-mavlink`: a real vehicle's motion from ArduSub over MAVLink, as the run's
//! vehicle source.
//!
//! It reads HEARTBEAT (to find the vehicle: the first autopilot's system and component id, or
//! the one `--vehicle-system-id` names; every other sender's messages are counted and dropped),
//! ATTITUDE and LOCAL_POSITION_NED; asks for both at the control rate with
//! `MAV_CMD_SET_MESSAGE_INTERVAL` (one request at a time, checked against its COMMAND_ACK,
//! retried 3 times), measures the rates it gets and asks again when one falls below 80 % of
//! the control rate (another client lowered it). The steps follow ATTITUDE ([`StepClock`]);
//! each publishes `disturbance` (the body velocity measured now, as the sample of the step
//! before: the causal rule, one step of delay), `vehicle/state` (the measured pose and the
//! arm's newest joints from `arm/joints`) and the end-effector error estimated from them on
//! `sim/truth` (`estimated`). A step whose samples are stale ([`Staleness`]) or whose joints
//! are older than [`JOINTS_STALE_PERIODS`] is not published: the planner then falls back and
//! stops the arm, as for a dead simulator. `vehicle/link` says how the link stands, once a
//! second.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use node_kit::{control_publisher, data_publisher, put, Inbox, Source};
use protocol::{
    ArmCommand, ArmJoints, Disturbance, DropKind, Keys, SimSummary, SimTruth, Target, VehicleLink,
    VehicleState,
};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

use crate::assemble::{EeEstimate, JOINTS_STALE_PERIODS};
use crate::blueos::{self, Sender};

mod link;
mod ros;
pub use crate::mavlink_link::Staleness;
use crate::mavlink_link::{
    Attitude, BootClock, Fix, Position, RateMeter, Reading, StepClock, Tick, ATTITUDE_ID,
    LOCAL_POSITION_NED_ID,
};
pub use link::{
    check_address, check_blueos_endpoint, ADDRESS_PREFIXES, BLUEOS_DEFAULT_ENDPOINT, BLUEOS_PREFIX,
};
use link::{open_link, Arrival, Link};
pub use ros::{check_ros_router, RosVehicle, ROS2_PREFIX};

/// Options of `auvms vehicle-mavlink`.
#[derive(Debug, Clone)]
pub struct MavlinkOptions {
    /// Where the autopilot is.
    pub address: String,
    /// The control period, s.
    pub dt_secs: f64,
    /// Steps in the run (the scenario's duration).
    pub steps: u64,
    /// The estimate's metrics cover steps with t >= this, s.
    pub metrics_from_secs: f64,
    /// The arm and its mount (for the estimate).
    pub system: kinematics::Auvms,
    /// Component id.
    pub id: String,
    /// Take the vehicle's messages from this system id only (default: the first autopilot
    /// whose heartbeat is seen).
    pub vehicle_system_id: Option<u8>,
    /// Our own system id on the MAVLink network.
    pub own_system_id: u8,
    /// How long to wait for the vehicle's first ATTITUDE.
    pub startup_timeout: Duration,
    /// The run is under `--secure` (BlueOS's and ROS's routers then only on loopback).
    pub secure: bool,
    /// mavros's topics, for `--address ros2[:<endpoint>]`.
    pub ros: RosVehicle,
}

/// A state and a sample are small: anything larger on `arm/joints` or `arm/command` is dropped
/// before it is decoded.
const MAX_INBOUND_BYTES: usize = 4096;

/// Messages queued from the reader thread at most (a flood is dropped there, counted).
const QUEUE: usize = 1024;

type Inbound = Subscriber<FifoChannelHandler<Sample>>;

/// One request for a message interval, and its state.
#[derive(Debug, Clone, Copy)]
struct Request {
    message_id: u32,
    sent_at: Instant,
    attempts: u32,
}

/// The link's counters.
#[derive(Debug, Clone, Default)]
struct LinkCounts {
    requests: u64,
    accepted: u64,
    refused: u64,
    stale_steps: u64,
    held_steps: u64,
    foreign: u64,
    queue_drops: u64,
}

struct Vehicle {
    sysid: Option<(u8, u8)>,
    pinned: Option<u8>,
    boot: BootClock,
    fix: Fix,
    attitude_rate: RateMeter,
    position_rate: RateMeter,
    counts: LinkCounts,
    queue: Vec<u32>,
    pending: Option<Request>,
    last_rerequest: [Option<Instant>; 2],
    last_accepted: Option<Instant>,
}

impl Vehicle {
    /// Whether a message comes from the vehicle (binding it on its first autopilot heartbeat).
    fn is_from_vehicle(&mut self, from: Sender, reading: &Reading) -> bool {
        let sys = from.system_id;
        if let (None, Reading::Heartbeat { autopilot }) = (self.sysid, reading) {
            if *autopilot && self.pinned.is_none_or(|p| p == sys) {
                self.sysid = Some((sys, from.component_id));
                tracing::info!(
                    system_id = sys,
                    component_id = from.component_id,
                    "vehicle found"
                );
            }
        }
        match self.sysid {
            Some((s, _)) => s == sys,
            // Before the heartbeat: only the pinned id, or any (ATTITUDE alone starts nothing).
            None => self.pinned.is_none_or(|p| p == sys),
        }
    }
}

/// Runs the vehicle source for `opts.steps` steps or until `shutdown`; returns its summary.
pub async fn run(
    opts: MavlinkOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<SimSummary> {
    tokio::pin!(shutdown);
    check_address(&opts.address).map_err(anyhow::Error::msg)?;
    if let (Some(_), Some(id)) = (
        ros::ros_router(&opts.address, &opts.ros),
        opts.vehicle_system_id,
    ) {
        anyhow::ensure!(
            id == 1,
            "--vehicle-system-id {id} with {}: mavros speaks for one vehicle, system 1 here \
             (leave --vehicle-system-id out)",
            opts.address
        );
    }
    let dt = opts.dt_secs;
    let src = Source::new(&opts.id)?;
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Arrival>(QUEUE);
    let dropped = Arc::new(AtomicU64::new(0));
    let malformed = Arc::new(AtomicU64::new(0));
    let foreign = Arc::new(AtomicU64::new(0));
    let counters = ros::Counters {
        dropped: dropped.clone(),
        malformed: malformed.clone(),
        foreign: foreign.clone(),
    };
    let link = open_link(&opts, tx, counters).await?;
    let sub = |e: zenoh::Error, k: &str| anyhow::anyhow!("subscribe {k}: {e}");
    let joints_sub: Inbound = (session.declare_subscriber(keys.arm_joints()).await)
        .map_err(|e| sub(e, &keys.arm_joints()))?;
    let commands: Inbound = (session.declare_subscriber(keys.arm_command()).await)
        .map_err(|e| sub(e, &keys.arm_command()))?;
    let state_pub = control_publisher(session, keys.vehicle_state()).await?;
    let dist_pub = control_publisher(session, keys.disturbance()).await?;
    let target_pub = data_publisher(session, keys.target()).await?;
    let truth_pub = data_publisher(session, keys.sim_truth()).await?;
    let summary_pub = data_publisher(session, keys.sim_summary()).await?;
    let link_pub = data_publisher(session, keys.vehicle_link()).await?;
    let _token = (session.liveliness())
        .declare_token(src.token_key(keys, protocol::Component::VehicleMavlink.as_str()))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;

    let requested_hz = 1.0 / dt;
    let epoch = Instant::now();
    let secs = |t: Instant| t.duration_since(epoch).as_secs_f64();
    let rule = Staleness::for_period(dt);
    let mut v = Vehicle {
        sysid: None,
        pinned: opts.vehicle_system_id,
        boot: BootClock::default(),
        fix: Fix::default(),
        attitude_rate: RateMeter::new(2.0),
        position_rate: RateMeter::new(2.0),
        counts: LinkCounts::default(),
        queue: vec![ATTITUDE_ID, LOCAL_POSITION_NED_ID],
        pending: None,
        last_rerequest: [None; 2],
        last_accepted: None,
    };
    let mut clock = StepClock::new(dt);
    let mut inbox = Inbox::<2>::default();
    let mut joints: Option<(ArmJoints, Instant)> = None;
    let mut joints_from: Option<(String, u64)> = None;
    let mut estimate = EeEstimate::new(
        opts.system.clone(),
        opts.metrics_from_secs,
        dt,
        opts.steps as usize,
    );
    let mut k: u64 = 0;
    let mut last_published: Option<(u64, Instant)> = None;
    let mut answered = true;
    let (mut missed, mut stopped_ticks) = (0u64, 0u64);
    let mut latencies_us: Vec<f64> = Vec::new();
    let mut housekeeping = tokio::time::interval(Duration::from_millis(250));
    let mut last_link = Instant::now();
    let mut last_heartbeat: Option<Instant> = None;
    let started = Instant::now();
    let mut first_attitude = false;
    let mut interrupted = false;

    while k < opts.steps {
        let deadline = clock
            .deadline()
            .map(|d| epoch + Duration::from_secs_f64(d))
            .unwrap_or_else(|| Instant::now() + Duration::from_secs(3600));
        let mut fire = Tick::Wait;
        // When the step's ATTITUDE arrived (its latency is counted from there).
        let mut fired_at = Instant::now();
        tokio::select! {
            _ = &mut shutdown => { interrupted = true; break; }
            m = rx.recv() => {
                let Some((from, reading, at)) = m else { anyhow::bail!("the vehicle's link stopped") };
                if !v.is_from_vehicle(from, &reading) {
                    v.counts.foreign += 1;
                    continue;
                }
                let now = secs(at);
                let finite = |a: &[f64; 3], b: &[f64; 3]| a.iter().chain(b).all(|x| x.is_finite());
                match reading {
                    Reading::Attitude { time_boot_ms, rpy_rad, pqr_rad_s } if finite(&rpy_rad, &pqr_rad_s) => {
                        let at_secs = v.boot.map(time_boot_ms, now);
                        v.attitude_rate.tick(now);
                        v.fix.attitude = Some(Attitude { rpy_rad, pqr_rad_s, at_secs: at_secs.min(now) });
                        first_attitude = true;
                        fire = clock.on_attitude(now);
                        fired_at = at;
                    }
                    Reading::Position { time_boot_ms, ned_m, v_ned_m_s } if finite(&ned_m, &v_ned_m_s) => {
                        let at_secs = v.boot.map(time_boot_ms, now);
                        v.position_rate.tick(now);
                        v.fix.position = Some(Position { ned_m, v_ned_m_s, at_secs: at_secs.min(now) });
                    }
                    Reading::IntervalAck { accepted } => {
                        if let Some(r) = v.pending.take() {
                            if accepted {
                                v.counts.accepted += 1;
                                v.last_accepted = Some(Instant::now());
                                tracing::info!(message_id = r.message_id, hz = requested_hz, "message interval accepted");
                            } else {
                                v.counts.refused += 1;
                                tracing::warn!(message_id = r.message_id, "message interval refused");
                            }
                        }
                    }
                    _ => {}
                }
            }
            s = joints_sub.recv_async() => {
                let Ok(s) = s else { continue };
                let key = s.key_expr().as_str();
                if s.payload().len() > MAX_INBOUND_BYTES {
                    inbox.drop(DropKind::Oversize, key, &format!("{} bytes", s.payload().len()));
                    continue;
                }
                let bytes = s.payload().to_bytes();
                // The first arm heard from is the run's arm (the access control says who may
                // publish here); a restarted arm (a new incarnation) replaces it.
                let bound = joints_from.clone();
                if let Some(j) = inbox.take_from::<ArmJoints>(0, key, &bytes, |h| bound.as_ref().is_none_or(|(s, i)| *s == h.source && *i <= h.incarnation)) {
                    joints_from = Some((j.header.source.clone(), j.header.incarnation));
                    joints = Some((j, Instant::now()));
                }
            }
            s = commands.recv_async() => {
                let Ok(s) = s else { continue };
                if s.payload().len() > MAX_INBOUND_BYTES { continue; }
                let bytes = s.payload().to_bytes();
                let key = s.key_expr().as_str();
                if let Some(c) = inbox.decode::<ArmCommand>(key, &bytes) {
                    if let Some((pk, at)) = last_published {
                        if c.header.k == pk && !answered {
                            answered = true;
                            latencies_us.push(at.elapsed().as_secs_f64() * 1e6);
                        }
                    }
                }
            }
            _ = tokio::time::sleep_until(deadline.into()) => {
                // A held step's latency counts from when it fired.
                fired_at = Instant::now();
                fire = clock.on_deadline(secs(fired_at));
            }
            _ = housekeeping.tick() => {
                let now = Instant::now();
                v.counts.queue_drops = dropped.load(Ordering::Relaxed);
                housekeep(&link, &mut v, &opts, requested_hz, (now, secs(now)));
                if last_heartbeat.is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1)) {
                    last_heartbeat = Some(now);
                    link.heartbeat(opts.own_system_id);
                }
                if now.duration_since(last_link) >= Duration::from_secs(1) {
                    last_link = now;
                    let t = secs(now);
                    let link = VehicleLink {
                        header: src.header(k, node_kit::epoch_ns()),
                        requested_hz,
                        attitude_hz: v.attitude_rate.hz(t),
                        position_hz: v.position_rate.hz(t),
                        interval_requests: v.counts.requests,
                        interval_accepted: v.counts.accepted,
                        interval_refused: v.counts.refused,
                        stale_steps: v.counts.stale_steps,
                        held_steps: v.counts.held_steps,
                        reboots: v.boot.reboots(),
                        foreign_messages: v.counts.foreign + foreign.load(Ordering::Relaxed),
                        malformed_messages: malformed.load(Ordering::Relaxed),
                        system_id: v.sysid.map(|s| s.0),
                        link_up: v.fix.at(t, rule).is_ok(),
                    };
                    put(&link_pub, &link).await;
                }
                if !first_attitude && started.elapsed() > opts.startup_timeout && !link.takes_requests() {
                    anyhow::bail!(
                        "no velocity with a pose from mavros on {} and {} within {:?}: is mavros \
                         running on the ROS host's router ({})? (`ros2 topic hz {}` shows its rate)",
                        opts.ros.velocity_topic,
                        opts.ros.pose_topic,
                        opts.startup_timeout,
                        ros::ros_router(&opts.address, &opts.ros).unwrap_or_default(),
                        opts.ros.velocity_topic
                    );
                }
                if !first_attitude && started.elapsed() > opts.startup_timeout {
                    anyhow::bail!(
                        "no ATTITUDE from {} within {:?}: is the autopilot sending there? (for \
                         udpin, point a MAVLink endpoint of the vehicle at this port)",
                        opts.address,
                        opts.startup_timeout
                    );
                }
            }
        }
        if fire == Tick::Wait {
            continue;
        }
        // A step.
        let now = Instant::now();
        if last_published.is_some() && !answered {
            missed += 1;
        }
        // Joints older than the rule by their arrival or by the driver's own feedback age.
        let fresh_joints = joints.as_ref().filter(|(j, at)| {
            now.duration_since(*at).as_secs_f64() + j.feedback_age_secs <= JOINTS_STALE_PERIODS * dt
        });
        let fixed = v.fix.at(secs(now), rule);
        let (Ok((eta, nu)), Some((j, arrived))) = (fixed, fresh_joints) else {
            if k > 0 || last_published.is_some() {
                v.counts.stale_steps += 1;
                if v.counts.stale_steps.is_power_of_two() {
                    tracing::warn!(step = k, stale = v.counts.stale_steps, fix = ?fixed.err(), joints = fresh_joints.is_some(), "no fresh vehicle fix or joints: step not published");
                }
            }
            if last_published.is_some() {
                k += 1;
            }
            continue;
        };
        if fire == Tick::Held {
            v.counts.held_steps += 1;
        }
        let stamp = node_kit::epoch_ns();
        // The joints brought to now at their rates (their feedback is milliseconds old).
        let age = j.feedback_age_secs + now.duration_since(*arrived).as_secs_f64();
        let q_rad = vehicle_sim::driver::joints_after(&j.q_rad, &j.qdot_rad_s, age);
        let est = estimate.record(k as usize, &eta, &q_rad);
        if k.is_multiple_of(20) || last_published.is_none() {
            let (position_m, rotation) = est.target.to_arrays();
            put(
                &target_pub,
                &Target {
                    header: src.header(k, stamp),
                    position_m,
                    rotation,
                },
            )
            .await;
        }
        let sample = (k > 0).then(|| (k - 1, (k - 1) as f64 * dt, nu));
        let dist = Disturbance {
            header: src.header(k, stamp),
            sample_step: sample.map(|s| s.0),
            sample_t_secs: sample.map(|s| s.1),
            nu: sample.map(|s| s.2),
        };
        put(&dist_pub, &dist).await;
        let (vehicle_position_m, vehicle_rotation) = est.vehicle.to_arrays();
        let state = VehicleState {
            header: src.header(k, stamp),
            t_secs: k as f64 * dt,
            q_rad,
            vehicle_position_m,
            vehicle_rotation,
            vehicle_eta: eta,
            arm_stopped: j.arm_stopped,
        };
        put(&state_pub, &state).await;
        last_published = Some((k, fired_at));
        answered = false;
        stopped_ticks += u64::from(j.arm_stopped);
        let (ee_position_m, ee_rotation) = est.ee.to_arrays();
        let truth = SimTruth {
            header: src.header(k, stamp),
            pos_error_mm: est.pos_error_mm,
            ang_error_deg: est.ang_error_deg,
            ee_position_m,
            ee_rotation,
            missed_tick: false,
            arm_stopped: j.arm_stopped,
            estimated: true,
            sample_nu_truth: None,
        };
        put(&truth_pub, &truth).await;
        k += 1;
    }
    if interrupted {
        tracing::info!("vehicle-mavlink stopped by signal");
    }
    latencies_us.sort_by(f64::total_cmp);
    let m = estimate.finish();
    let pct = |p: f64| vehicle_sim::metrics::percentile(&mut latencies_us.clone(), p);
    let summary = SimSummary {
        header: src.header(k, node_kit::epoch_ns()),
        pos_mean_mm: m.pos_mean_mm,
        pos_std_mm: m.pos_std_mm,
        ang_mean_deg: m.ang_mean_deg,
        ang_std_deg: m.ang_std_deg,
        steps: m.steps as u64,
        ticks: k,
        missed_ticks: missed,
        stopped_ticks,
        limit_violations: 0,
        foreign_commands: 0,
        dropped: inbox.counts(),
        latency_p50_us: pct(50.0),
        latency_p99_us: pct(99.0),
        latency_max_us: latencies_us.last().copied().unwrap_or(f64::NAN),
        wall_secs: started.elapsed().as_secs_f64(),
        estimated: true,
    };
    put(&summary_pub, &summary).await;
    tracing::info!(
        stale_steps = v.counts.stale_steps,
        held_steps = v.counts.held_steps,
        interval_requests = v.counts.requests,
        foreign = v.counts.foreign,
        "vehicle-mavlink done"
    );
    tokio::time::sleep(Duration::from_millis(200)).await;
    Ok(summary)
}

/// Requests: one outstanding at a time, 1 s for its ACK, 3 attempts; a rate below 80 % of the
/// control rate (measured 3 s after the last accepted request, at most every 3 s per message)
/// is asked for again.
fn housekeep(
    link: &Link,
    v: &mut Vehicle,
    opts: &MavlinkOptions,
    requested_hz: f64,
    (now, t_secs): (Instant, f64),
) {
    let Some((sys, comp)) = v.sysid.filter(|_| link.takes_requests()) else {
        return; // No request before the vehicle is known, nor over a link without them.
    };
    if let Some(r) = v.pending {
        if now.duration_since(r.sent_at) < Duration::from_secs(1) {
            return;
        }
        v.pending = None;
        if r.attempts >= 3 {
            v.counts.refused += 1;
            tracing::warn!(
                message_id = r.message_id,
                "no COMMAND_ACK for the message interval after 3 attempts"
            );
        } else {
            send_interval(
                link,
                v,
                opts,
                sys,
                comp,
                r.message_id,
                r.attempts + 1,
                requested_hz,
                now,
            );
            return;
        }
    }
    let settled = v
        .last_accepted
        .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(3));
    if v.queue.is_empty() && settled {
        for (i, id) in [ATTITUDE_ID, LOCAL_POSITION_NED_ID].into_iter().enumerate() {
            let measured = match i {
                0 => v.attitude_rate.hz(t_secs),
                _ => v.position_rate.hz(t_secs),
            };
            let due =
                v.last_rerequest[i].is_none_or(|t| now.duration_since(t) >= Duration::from_secs(3));
            if measured < 0.8 * requested_hz && due && v.counts.requests >= 2 {
                v.last_rerequest[i] = Some(now);
                tracing::warn!(
                    message_id = id,
                    measured_hz = measured,
                    requested_hz,
                    "the rate fell below the one asked for (another client changed it?): asking again"
                );
                v.queue.push(id);
            }
        }
    }
    if let Some(id) = (!v.queue.is_empty()).then(|| v.queue.remove(0)) {
        send_interval(link, v, opts, sys, comp, id, 1, requested_hz, now);
    }
}

#[allow(clippy::too_many_arguments)]
fn send_interval(
    link: &Link,
    v: &mut Vehicle,
    opts: &MavlinkOptions,
    sys: u8,
    comp: u8,
    message_id: u32,
    attempts: u32,
    requested_hz: f64,
    now: Instant,
) {
    link.request_interval(
        opts.own_system_id,
        (sys, comp),
        message_id,
        (1e6 / requested_hz) as f32,
        (attempts - 1) as u8,
    );
    v.counts.requests += 1;
    v.pending = Some(Request {
        message_id,
        sent_at: now,
        attempts,
    });
}
