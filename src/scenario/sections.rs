//! The scenario's sections, one struct per TOML table, each field with its unit.

use kinematics::JOINTS;
use planner::Backend;
use predictor::PredictorSpec;
use serde::{Deserialize, Serialize};
use vehicle_sim::SeaState;

/// `[timing]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Control period, s.
    pub dt_secs: f64,
    /// Run length, s.
    pub duration_secs: f64,
    /// Offset into the disturbance series, s.
    pub start_secs: f64,
    /// Metrics cover steps with t >= this, s.
    pub metrics_from_secs: f64,
}

/// `[arm]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// DH rows `[a_m, alpha_rad, d_m, theta_offset_rad]`.
    pub dh: [[f64; 4]; JOINTS],
    /// Initial joints, rad.
    pub q0_rad: [f64; JOINTS],
    /// Lower joint limits, rad.
    pub q_min_rad: [f64; JOINTS],
    /// Upper joint limits, rad.
    pub q_max_rad: [f64; JOINTS],
    /// Joint speed limits, rad/s.
    pub qdot_max_rad_s: [f64; JOINTS],
}

/// `[mount]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountConfig {
    /// Base origin in {B}, m.
    pub r_bo_m: [f64; 3],
    /// `R_B^O` as Z-Y-X Euler angles, rad.
    pub rpy_rad: [f64; 3],
}

/// `[vehicle]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// Initial pose `[x, y, z, roll, pitch, yaw]`, m and rad.
    pub eta0: [f64; 6],
}

/// `[initial]`: where a run starts, when not at the nominal configuration. The target stays
/// the end effector's pose at the nominal `arm.q0_rad` and `vehicle.eta0`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSection {
    /// Joint angles at t = 0, rad [default: `arm.q0_rad`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_rad: Option<[f64; JOINTS]>,
    /// Vehicle pose at t = 0, `[x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad]` in {I}
    /// [default: `vehicle.eta0`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta: Option<[f64; 6]>,
}

/// `[mpc]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSection {
    /// Horizon N.
    pub horizon: usize,
    /// w1, per mm^2.
    pub w_position_per_mm2: f64,
    /// w2, per deg^2.
    pub w_attitude_per_deg2: f64,
    /// w3, per (rad/s^2)^2.
    pub w_acceleration_per_rad2_s4: f64,
    /// First backend.
    pub backend: Backend,
    /// Active-set iteration cap.
    pub active_set_max_iterations: u32,
    /// Clarabel iteration cap.
    pub clarabel_max_iterations: u32,
    /// Clarabel time limit, s.
    pub clarabel_time_limit_secs: f64,
}

/// `[predictor]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictorSection {
    /// Default predictor.
    pub model: PredictorSpec,
    /// AR window n, samples.
    pub window: usize,
    /// `rlsP`: forgetting factor lambda in (0, 1] (a sample m steps old weighs lambda^m).
    #[serde(default = "default_forgetting")]
    pub forgetting: f64,
}

fn default_forgetting() -> f64 {
    predictor::DEFAULT_FORGETTING
}

/// `[disturbance]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSection {
    /// Factor on r.
    pub yaw_scale: f64,
    /// Factor on every axis.
    pub amplitude_scale: f64,
    /// Station keeping time constant, s; 0 = off.
    pub station_keeping_tau_secs: f64,
    /// Seed of the synthetic sea.
    pub seed: u64,
    /// The synthetic sea.
    pub sea: SeaState,
}

/// `[noise]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSection {
    /// Joint rate noise, rad/s.
    pub joint_rate_rad_s: f64,
    /// Vehicle position measurement noise, m.
    pub position_m: f64,
    /// Vehicle attitude measurement noise, rad.
    pub attitude_rad: f64,
    /// Seed.
    pub seed: u64,
}

/// `[reach]`: which Reach device is which joint of the scenario's arm (`auvms arm-reach`):
/// `q_scenario = sign * q_device + offset`. The default is a Bravo 7 from the base out, signs
/// +1, no offsets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReachSection {
    /// The device id of each joint, in the scenario's joint order.
    pub device_ids: [u8; 6],
    /// +1 or -1 per joint.
    pub signs: [f64; 6],
    /// Offset per joint, rad.
    pub offsets_rad: [f64; 6],
}

impl Default for ReachSection {
    fn default() -> Self {
        Self {
            device_ids: [0x07, 0x06, 0x05, 0x04, 0x03, 0x02],
            signs: [1.0; 6],
            offsets_rad: [0.0; 6],
        }
    }
}

/// `[ros2]`: the ROS 2 bridge (`auvms ros2`, `up --ros2`): where the ROS host's router is,
/// the domain, the node's names, the topics and the frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Section {
    /// The ROS host's Zenoh router (`rmw_zenohd`; `tcp/[::]:7447` on a ROS host).
    pub router: String,
    /// `ROS_DOMAIN_ID`, 0 to 232.
    pub domain: u32,
    /// The node's namespace (`/` for none).
    pub namespace: String,
    /// The node's name.
    pub node: String,
    /// The arm's joint names, in the scenario's joint order.
    pub joint_names: [String; 6],
    /// The transforms' topic.
    pub tf_topic: String,
    /// The vehicle's odometry (nav_msgs/Odometry).
    pub odometry_topic: String,
    /// The arm's joints (sensor_msgs/JointState): published from auvms's arm, or, with
    /// `--arm ros2`, read from the ROS arm's driver.
    pub joint_states_topic: String,
    /// With `--arm ros2`: the input of ros2_control's forward command controller
    /// (std_msgs/Float64MultiArray, one joint velocity per joint in joint order, rad/s).
    pub command_topic: String,
    /// With `--vehicle ros2`: the vehicle's pose from mavros (geometry_msgs/PoseStamped,
    /// `base_link` in `map`).
    pub pose_topic: String,
    /// With `--vehicle ros2`: the vehicle's body velocity from mavros
    /// (geometry_msgs/TwistStamped, in `base_link`), the predictors' samples.
    pub velocity_topic: String,
    /// The world frame (east-north-up).
    pub map_frame: String,
    /// The vehicle's frame (forward-left-up).
    pub base_frame: String,
    /// The arm's base frame.
    pub arm_base_frame: String,
    /// The links' frames are this and 1..6.
    pub link_frame_prefix: String,
    /// The end effector's frame.
    pub end_effector_frame: String,
}

impl Default for Ros2Section {
    fn default() -> Self {
        Self {
            router: "tcp/127.0.0.1:7447".into(),
            domain: 0,
            namespace: "/".into(),
            node: "auvms".into(),
            joint_names: std::array::from_fn(|i| format!("joint{}", i + 1)),
            tf_topic: "/tf".into(),
            odometry_topic: "/auvms/odometry".into(),
            joint_states_topic: "/joint_states".into(),
            command_topic: "/forward_velocity_controller/commands".into(),
            pose_topic: "/mavros/local_position/pose".into(),
            velocity_topic: "/mavros/local_position/velocity_body".into(),
            map_frame: "map".into(),
            base_frame: "base_link".into(),
            arm_base_frame: "arm_base".into(),
            link_frame_prefix: "link".into(),
            end_effector_frame: "end_effector".into(),
        }
    }
}

/// `[runtime]`: the constants of the distributed runtime. Every field has a default, so that
/// configurations stored in older recordings (without this section) still load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeSection {
    /// Lockstep: the simulator sends a state again after this long without its command, s.
    pub resend_period_secs: f64,
    /// Realtime: the arm driver stops the arm after this many periods without a command.
    pub command_timeout_periods: u32,
    /// Lockstep: a step gives up on its command after this long (a stuck planner), s.
    pub lockstep_timeout_secs: f64,
    /// Realtime: how long the planner waits for the forecast of a step, periods.
    pub forecast_wait_periods: f64,
    /// A forecast without its model more than this many periods old is not used.
    pub stale_forecast_periods: u64,
    /// A forecast with its model (a linear recursion) is re-anchored on the planner's own
    /// newest samples up to this many periods late (100 ms one way is 4 periods at 20 Hz).
    pub model_stale_periods: u64,
    /// Forecasts per horizon step in a shadow score's window.
    pub score_window: usize,
    /// Shadow scores are computed and published every this many steps.
    pub score_every_steps: u64,
}

impl Default for RuntimeSection {
    fn default() -> Self {
        Self {
            resend_period_secs: 0.2,
            command_timeout_periods: 2,
            lockstep_timeout_secs: 10.0,
            forecast_wait_periods: 0.5,
            stale_forecast_periods: 2,
            model_stale_periods: 10,
            score_window: 200,
            score_every_steps: 20,
        }
    }
}
