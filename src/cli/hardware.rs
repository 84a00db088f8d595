//! The vehicle and arm processes besides the simulator: `auvms vehicle-mavlink` (a real
//! vehicle's motion from ArduSub), `auvms arm-sim` (the simulated arm beside it) and
//! `auvms arm-reach` (a Reach arm), and `auvms export-motion` (the scenario's sea as a motion
//! file, for a fake vehicle to play).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use node_kit::shutdown_signal;
use protocol::Component;

use super::{run_component, ComponentArgs, ScenarioArgs};

/// Read a real vehicle's motion from its autopilot over MAVLink (ArduSub) and publish it as
/// the run's vehicle source (realtime only).
#[derive(Args, Debug)]
pub struct VehicleMavlinkArgs {
    #[command(flatten)]
    pub(super) base: ComponentArgs,
    #[command(flatten)]
    rt: node_kit::rt::RtArgs,
    /// Where the autopilot is, as the `mavlink` crate spells it: udpin:HOST:PORT (listen for
    /// the vehicle's stream, e.g. a BlueOS endpoint pointed here), udpout:HOST:PORT,
    /// tcpout:HOST:PORT, tcpin:HOST:PORT or serial:PORT:BAUD; or blueos:tcp/HOST:PORT
    /// (BlueOS's mavlink-server on its Zenoh router, JSON, no MAVLink parsing; under --secure
    /// on loopback only, e.g. blueos:tcp/127.0.0.1:7447); or ros2 (mavros's pose and body
    /// velocity over rmw_zenoh, on [ros2] router and topics) or ros2:tcp/HOST:PORT.
    #[arg(long, default_value = "udpin:0.0.0.0:14770")]
    address: String,
    /// Component id.
    #[arg(long, default_value = "vehicle")]
    id: String,
    /// Take the vehicle's messages from this MAVLink system id only [default: the first
    /// autopilot whose HEARTBEAT is seen].
    #[arg(long)]
    vehicle_system_id: Option<u8>,
    /// This process's own MAVLink system id (its component id is 191, an onboard computer).
    #[arg(long, default_value_t = 254)]
    own_system_id: u8,
    /// Seconds to wait for the vehicle's first ATTITUDE.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout: f64,
    /// Write the run's summary (the sim/summary message, estimated) as JSON to this file.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
}

/// Runs `auvms vehicle-mavlink`.
pub fn run_vehicle_mavlink(a: VehicleMavlinkArgs) -> anyhow::Result<()> {
    let net = a.base.net.clone();
    a.rt.apply_or_warn("auvms vehicle-mavlink");
    vehicle_mavlink_part(a)?.run_alone(&net)
}

/// The real vehicle's source as a component, ready to run on a session.
pub fn vehicle_mavlink_part(a: VehicleMavlinkArgs) -> anyhow::Result<super::onboard::Part> {
    let (scn, keys) = a.base.start()?;
    drivers::node::mavlink::check_address(&a.address).map_err(anyhow::Error::msg)?;
    let opts = drivers::node::mavlink::MavlinkOptions {
        address: a.address,
        dt_secs: scn.timing.dt_secs,
        steps: scn.steps() as u64,
        metrics_from_secs: scn.timing.metrics_from_secs,
        system: scn.system()?,
        id: a.id,
        vehicle_system_id: a.vehicle_system_id,
        own_system_id: a.own_system_id,
        startup_timeout: Duration::from_secs_f64(a.startup_timeout.max(0.0)),
        secure: a.base.net.secure.is_some(),
        ros: drivers::node::mavlink::RosVehicle {
            router: scn.ros2.router.clone(),
            domain: scn.ros2.domain,
            namespace: scn.ros2.namespace.clone(),
            node: scn.ros2.node.clone(),
            pose_topic: scn.ros2.pose_topic.clone(),
            velocity_topic: scn.ros2.velocity_topic.clone(),
        },
    };
    let id = opts.id.clone();
    Ok(super::onboard::Part::new(
        Component::VehicleMavlink,
        &id,
        keys,
        move |session, keys, shutdown| async move {
            let summary = drivers::node::mavlink::run(opts, &session, &keys, shutdown).await?;
            if let Some(path) = &a.summary_json {
                std::fs::write(path, protocol::encode(&summary))
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            Ok(())
        },
    ))
}

/// Run the simulated arm alone: it takes the planner's commands and publishes its joints on
/// `arm/joints` for a real vehicle source.
#[derive(Args, Debug)]
pub struct ArmSimArgs {
    #[command(flatten)]
    base: ComponentArgs,
    /// Component id.
    #[arg(long, default_value = "arm")]
    id: String,
    /// Stop the arm after this many periods without a command [default:
    /// runtime.command_timeout_periods, 2].
    #[arg(long)]
    command_timeout_periods: Option<u32>,
}

/// Runs `auvms arm-sim`.
pub fn run_arm_sim(a: ArmSimArgs) -> anyhow::Result<()> {
    let (scn, keys) = a.base.start()?;
    let opts = vehicle_sim::node::arm::ArmSimOptions {
        sim: scn.sim_config()?,
        id: a.id,
        command_timeout_periods: a
            .command_timeout_periods
            .unwrap_or(scn.runtime.command_timeout_periods)
            .max(1),
    };
    let id = opts.id.clone();
    run_component(
        &a.base.net,
        Some(keys.clone()),
        Component::ArmSim,
        &id,
        |session| async move {
            vehicle_sim::node::arm::run(opts, &session, &keys, shutdown_signal()).await
        },
    )
}

/// Drive a Reach arm (Bravo 7, Alpha 5) over its serial protocol: the planner's commands as
/// joint velocities, its joints on `arm/joints` (realtime only; the joint map is the
/// scenario's `[reach]`).
#[derive(Args, Debug)]
pub struct ArmReachArgs {
    #[command(flatten)]
    base: ComponentArgs,
    /// Where the arm is: udp:HOST:PORT (its Ethernet bridge, e.g. udp:192.168.2.4:6789) or
    /// serial:DEVICE[:BAUD] (e.g. serial:/dev/ttyUSB0, 115200 baud by default).
    #[arg(long)]
    address: drivers::node::reach::ReachAddress,
    /// Component id.
    #[arg(long, default_value = "arm")]
    id: String,
    /// Stop the arm after this many periods without a command [default:
    /// runtime.command_timeout_periods, 2].
    #[arg(long)]
    command_timeout_periods: Option<u32>,
}

/// Runs `auvms arm-reach`.
pub fn run_arm_reach(a: ArmReachArgs) -> anyhow::Result<()> {
    let (scn, keys) = a.base.start()?;
    let r = &scn.reach;
    let map = drivers::reach::JointMap::new(r.device_ids, r.signs, r.offsets_rad)
        .map_err(|e| anyhow::anyhow!("reach: {e} (the scenario's [reach] section)"))?;
    let sim = scn.sim_config()?;
    let opts = drivers::node::reach::ReachOptions {
        address: a.address,
        dt_secs: scn.timing.dt_secs,
        map,
        q_min_rad: sim.q_min_rad,
        q_max_rad: sim.q_max_rad,
        qdot_max_rad_s: sim.qdot_max_rad_s,
        command_timeout_periods: a
            .command_timeout_periods
            .unwrap_or(scn.runtime.command_timeout_periods)
            .max(1),
        id: a.id,
    };
    let id = opts.id.clone();
    run_component(
        &a.base.net,
        Some(keys.clone()),
        Component::ArmReach,
        &id,
        |session| async move {
            let counts =
                drivers::node::reach::run(opts, &session, &keys, shutdown_signal()).await?;
            tracing::info!(?counts, "arm-reach done");
            Ok(())
        },
    )
}

/// Write the scenario's sea as a motion file (`t,u,v,w,p,q,r`, one row per control step):
/// the body velocity the simulator would apply, after the motion-file pipeline (window, mean
/// removed, scales). A fake vehicle plays it so that a run on it compares with `sweep`.
#[derive(Args, Debug)]
pub struct ExportMotionArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The CSV file to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// Runs `auvms export-motion`.
pub fn run_export_motion(a: ExportMotionArgs) -> anyhow::Result<()> {
    let scn = a.scenario.scenario()?;
    let (source, nu) = a.scenario.sea(&scn)?;
    let dt = scn.timing.dt_secs;
    // The body velocity the simulator applies: the sea's plus station keeping (when on),
    // which depends on the pose only, not on the arm.
    let mut sim = vehicle_sim::VehicleSim::new(scn.sim_config()?)?;
    let mut w = csv::Writer::from_path(&a.out)
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    w.write_record(vehicle_sim::MOTION_COLUMNS)?;
    for (k, row) in nu.iter().enumerate() {
        let applied = sim.step(&[0.0; 6], &nalgebra::Vector6::from(*row)).nu_total;
        let mut rec = vec![format!("{}", k as f64 * dt)];
        rec.extend(applied.iter().map(|v| format!("{v:e}")));
        w.write_record(&rec)?;
    }
    w.flush()?;
    eprintln!(
        "auvms export-motion: {} steps of {source} at {} Hz written to {}",
        nu.len(),
        1.0 / dt,
        a.out.display()
    );
    Ok(())
}
