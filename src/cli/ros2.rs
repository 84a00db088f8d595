//! `auvms ros2`: the ROS 2 bridge (rmw_zenoh), as a process of the run.

use clap::Args;
use node_kit::shutdown_signal;
use protocol::Component;

use super::{run_component, ComponentArgs};
use crate::scenario::Ros2Section;

/// Be a ROS 2 node over rmw_zenoh: publish the run's frames on /tf, the vehicle's odometry and
/// the arm's joint states, on the ROS host's Zenoh router (`rmw_zenohd`), as [ros2] in the
/// scenario names them. Nothing it does reaches the control loop.
#[derive(Args, Debug)]
pub struct Ros2Args {
    #[command(flatten)]
    base: ComponentArgs,
    /// Component id.
    #[arg(long, default_value = "ros2")]
    id: String,
    /// The ROS host's Zenoh router [default: ros2.router, tcp/127.0.0.1:7447]. Repeatable.
    #[arg(long = "ros-router", value_name = "ENDPOINT")]
    ros_router: Vec<String>,
    /// The ROS side's own Zenoh configuration file (e.g. with the ROS host's TLS) instead of
    /// a plain client of --ros-router.
    #[arg(long = "ros-zenoh-config", value_name = "FILE")]
    ros_zenoh_config: Option<std::path::PathBuf>,
    /// Be the run's arm: a ROS arm behind ros2_control's forward command controller takes
    /// the planner's joint velocities on ros2.command_topic each period (zeros within 2
    /// periods when they stop, and at the end), and its driver's joint states on
    /// ros2.joint_states_topic become the run's joints (the bridge then publishes none).
    #[arg(long)]
    arm: bool,
}

/// The ROS side of the scenario's `[ros2]`.
pub fn ros_side(r: &Ros2Section) -> ros2::node::RosSide {
    ros2::node::RosSide {
        domain: r.domain,
        router: vec![r.router.clone()],
        zenoh_config: None,
        namespace: r.namespace.clone(),
        node: r.node.clone(),
        joint_names: r.joint_names.clone(),
        tf_topic: r.tf_topic.clone(),
        odometry_topic: r.odometry_topic.clone(),
        joint_states_topic: r.joint_states_topic.clone(),
        frames: ros2::node::FrameNames {
            map: r.map_frame.clone(),
            base_link: r.base_frame.clone(),
            arm_base: r.arm_base_frame.clone(),
            link_prefix: r.link_frame_prefix.clone(),
            end_effector: r.end_effector_frame.clone(),
        },
    }
}

/// Runs `auvms ros2`.
pub fn run(a: Ros2Args) -> anyhow::Result<()> {
    let (scn, keys) = a.base.start()?;
    let mut ros = ros_side(&scn.ros2);
    if !a.ros_router.is_empty() {
        ros.router = a.ros_router.clone();
    }
    ros.zenoh_config = a.ros_zenoh_config.clone();
    let arm = a.arm.then(|| ros2::node::RosArm {
        command_topic: scn.ros2.command_topic.clone(),
        joint_states_topic: scn.ros2.joint_states_topic.clone(),
        dt_secs: scn.timing.dt_secs,
        command_timeout_periods: scn.runtime.command_timeout_periods.max(1),
    });
    let opts = ros2::node::BridgeOptions {
        id: a.id.clone(),
        ros,
        system: scn.system()?,
        joint_states: !a.arm,
        arm,
    };
    run_component(
        &a.base.net,
        Some(keys.clone()),
        Component::Ros2,
        &a.id,
        |session| async move {
            ros2::node::run(opts, &session, &keys, shutdown_signal()).await?;
            Ok(())
        },
    )
}
