//! `auvms ros2`: auvms seen by a ROS 2 system over rmw_zenoh.
//!
//! It holds two Zenoh sessions: the run's own (auvms's keys, TLS and the access control under
//! `--secure`) and a client of the ROS host's router (`rmw_zenohd`, plain unless its own
//! configuration says otherwise), on which it is a ROS node: a liveliness token for the node
//! and for each publisher, and every put carrying rmw_zenoh's attachment. Per vehicle state of
//! the run's vehicle source it publishes:
//! - `/tf`: `map` -> `base_link` (the vehicle, ENU and FLU), `base_link` -> `arm_base` (the
//!   mount), the six DH links and `link6` -> `end_effector`, every transform on `/tf` (the
//!   fixed ones too: no publication cache, so none on `/tf_static`);
//! - the odometry topic: the vehicle's pose in `map` and its body twist in `base_link` (the
//!   newest `disturbance` sample, FRD turned FLU);
//! - the joint-states topic (unless the arm is a ROS arm): the arm's joints in the scenario's
//!   order, named by the configuration.
//!
//! Nothing it does reaches the control loop: it only subscribes to auvms's keys.

use std::time::Duration;

use node_kit::{Inbox, Source};
use protocol::{Disturbance, DropKind, Keys, VehicleState};
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

use crate::frames;
use crate::graph::{Attachment, Entity, Kind, Node, Qos};
use crate::msgs::{
    Header, JointState, Odometry, RosMessage, TfMessage, Time, Transform, TransformStamped, Twist,
};

mod arm;
use crate::types;
use arm::{arm_event, ArmSide};

/// How much lower than the loop's the bridge's priority is when it is not the arm (nice
/// values).
const BACKGROUND_NICE_STEP: i32 = 10;

/// A vehicle state or a sample is small: anything larger is dropped before it is decoded.
const MAX_INBOUND_BYTES: usize = 4096;

/// Where and as whom the bridge is on the ROS side.
#[derive(Debug, Clone, PartialEq)]
pub struct RosSide {
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The ROS host's Zenoh router (`rmw_zenohd`), e.g. `tcp/127.0.0.1:7447`.
    pub router: Vec<String>,
    /// A Zenoh configuration file for the ROS session instead (the ROS host's own, e.g. with
    /// its TLS); `router` is then ignored.
    pub zenoh_config: Option<std::path::PathBuf>,
    /// The node's namespace (`/` for none).
    pub namespace: String,
    /// The node's name.
    pub node: String,
    /// The arm's joint names, in the scenario's order.
    pub joint_names: [String; 6],
    /// `/tf`.
    pub tf_topic: String,
    /// The odometry topic.
    pub odometry_topic: String,
    /// The joint-states topic.
    pub joint_states_topic: String,
    /// Frame names: the world (ENU), the vehicle (FLU), the arm's base, the links, the end
    /// effector.
    pub frames: FrameNames,
}

/// The frames the bridge names.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameNames {
    /// The world, east-north-up.
    pub map: String,
    /// The vehicle, forward-left-up.
    pub base_link: String,
    /// The arm's base (the mount).
    pub arm_base: String,
    /// Prefix of the six links (`link` gives `link1` .. `link6`).
    pub link_prefix: String,
    /// The end effector.
    pub end_effector: String,
}

impl Default for FrameNames {
    fn default() -> Self {
        Self {
            map: "map".into(),
            base_link: "base_link".into(),
            arm_base: "arm_base".into(),
            link_prefix: "link".into(),
            end_effector: "end_effector".into(),
        }
    }
}

/// A ROS arm (`--arm ros2`): ros2_control's forward command controller takes the planner's
/// joint velocities, and the arm driver's joint states come back as `arm/joints`.
#[derive(Debug, Clone, PartialEq)]
pub struct RosArm {
    /// The controller's input (std_msgs/Float64MultiArray, one value per joint in joint
    /// order), e.g. `/forward_velocity_controller/commands`.
    pub command_topic: String,
    /// The arm driver's joint states (sensor_msgs/JointState), e.g. `/joint_states`.
    pub joint_states_topic: String,
    /// The control period, s.
    pub dt_secs: f64,
    /// Periods without a planner's command after which zeros are sent.
    pub command_timeout_periods: u32,
}

/// Options of `auvms ros2`.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// Component id.
    pub id: String,
    /// The ROS side.
    pub ros: RosSide,
    /// The arm and its mount (for the frames).
    pub system: kinematics::Auvms,
    /// Publish the joint states (false when the arm is a ROS arm, whose driver publishes
    /// them).
    pub joint_states: bool,
    /// Drive a ROS arm.
    pub arm: Option<RosArm>,
}

/// What the bridge did, for its log line and its tests.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BridgeCounts {
    /// Vehicle states taken.
    pub states: u64,
    /// Puts on the ROS side, per publisher (tf, odometry, joint states).
    pub puts: [u64; 3],
    /// Puts that failed.
    pub put_errors: u64,
    /// Commands sent to a ROS arm (zeros included).
    pub commands: u64,
    /// Joint states taken from the ROS arm's driver.
    pub joint_states_taken: u64,
    /// ROS samples dropped: no attachment, another publisher's, not decoding, joints missing.
    pub ros_dropped: u64,
}

/// One rmw_zenoh publisher: its token, its key, its GID and its sequence.
struct RosPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    _token: LivelinessToken,
    gid: [u8; 16],
    sequence: i64,
}

impl RosPublisher {
    async fn declare(session: &zenoh::Session, entity: &Entity) -> anyhow::Result<Self> {
        let token_key = entity.token()?;
        let key = entity.key()?;
        let publisher = session
            .declare_publisher(key.clone())
            .await
            .map_err(|e| anyhow::anyhow!("ROS publisher {key}: {e}"))?;
        let token = session
            .liveliness()
            .declare_token(token_key.clone())
            .await
            .map_err(|e| anyhow::anyhow!("ROS liveliness token {token_key}: {e}"))?;
        tracing::info!(topic = %entity.topic, key, "ROS publisher");
        Ok(Self {
            publisher,
            _token: token,
            gid: entity.gid()?,
            sequence: 0,
        })
    }

    async fn put<M: RosMessage>(&mut self, m: &M) -> bool {
        self.sequence += 1;
        let attachment = Attachment {
            sequence: self.sequence,
            source_timestamp_ns: i64::try_from(node_kit::epoch_ns()).unwrap_or(i64::MAX),
            gid: self.gid,
        };
        match self
            .publisher
            .put(m.encode())
            .attachment(attachment.encode().to_vec())
            .await
        {
            Ok(()) => true,
            Err(e) => {
                tracing::debug!("ROS put: {e}");
                false
            }
        }
    }
}

/// Opens the ROS side's session: a client of the ROS host's router (so that it listens on
/// nothing), or the given configuration.
pub async fn open_ros_session(ros: &RosSide) -> anyhow::Result<zenoh::Session> {
    open_ros_client(&ros.router, ros.zenoh_config.as_deref()).await
}

/// A session on a ROS host's Zenoh: a plain client of `router` (it listens on nothing), or
/// the configuration file `zenoh_config` (the ROS host's own, e.g. with its TLS).
pub async fn open_ros_client(
    router: &[String],
    zenoh_config: Option<&std::path::Path>,
) -> anyhow::Result<zenoh::Session> {
    let config = match zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| {
            anyhow::anyhow!("the ROS side's Zenoh configuration {}: {e}", path.display())
        })?,
        None => {
            let mut c = zenoh::Config::default();
            let set = |c: &mut zenoh::Config, k: &str, v: String| {
                c.insert_json5(k, &v)
                    .map_err(|e| anyhow::anyhow!("ROS session config {k}: {e}"))
            };
            set(&mut c, "mode", "\"client\"".into())?;
            set(&mut c, "connect/endpoints", serde_json_array(router))?;
            set(&mut c, "scouting/multicast/enabled", "false".into())?;
            c
        }
    };
    zenoh::open(config).await.map_err(|e| {
        anyhow::anyhow!(
            "cannot reach the ROS host's Zenoh router at {}: {e} (start it with `ros2 run \
             rmw_zenoh_cpp rmw_zenohd`, or set [ros2] router)",
            router.join(", ")
        )
    })
}

fn serde_json_array(v: &[String]) -> String {
    let quoted: Vec<String> = v.iter().map(|s| format!("\"{s}\"")).collect();
    format!("[{}]", quoted.join(","))
}

type Inbound = Subscriber<FifoChannelHandler<Sample>>;

/// The transforms of one state: map -> base_link, base_link -> arm_base, the six links,
/// link6 -> end_effector.
pub fn transforms_of(
    system: &kinematics::Auvms,
    names: &FrameNames,
    s: &VehicleState,
) -> TfMessage {
    let stamp = Time::from_ns(s.header.stamp_ns);
    let body = kinematics::Transform::from_arrays(&s.vehicle_position_m, &s.vehicle_rotation);
    let tf = |parent: &str, child: String, t: &kinematics::Transform| TransformStamped {
        header: Header {
            stamp,
            frame_id: parent.to_string(),
        },
        child_frame_id: child,
        transform: transform(t),
    };
    let mut v = Vec::with_capacity(9);
    v.push(tf(
        &names.map,
        names.base_link.clone(),
        &frames::vehicle_in_map(&body),
    ));
    v.push(tf(
        &names.base_link,
        names.arm_base.clone(),
        &frames::in_base_link(&system.mount.body_to_base),
    ));
    let mut parent = names.arm_base.clone();
    for (i, l) in system.arm.link_transforms(&s.q_rad).iter().enumerate() {
        let child = format!("{}{}", names.link_prefix, i + 1);
        v.push(tf(&parent, child.clone(), l));
        parent = child;
    }
    v.push(tf(
        &parent,
        names.end_effector.clone(),
        &kinematics::Transform::identity(),
    ));
    TfMessage { transforms: v }
}

fn transform(t: &kinematics::Transform) -> Transform {
    Transform {
        translation: [t.translation.x, t.translation.y, t.translation.z],
        rotation: frames::quaternion(&t.rotation),
    }
}

/// The odometry of one state: the pose in `map`, the body twist `nu` (FRD) in `base_link`.
pub fn odometry_of(names: &FrameNames, s: &VehicleState, nu: Option<[f64; 6]>) -> Odometry {
    let body = kinematics::Transform::from_arrays(&s.vehicle_position_m, &s.vehicle_rotation);
    let nu = nu.unwrap_or([0.0; 6]);
    Odometry {
        header: Header {
            stamp: Time::from_ns(s.header.stamp_ns),
            frame_id: names.map.clone(),
        },
        child_frame_id: names.base_link.clone(),
        pose: transform(&frames::vehicle_in_map(&body)),
        pose_covariance: [0.0; 36],
        twist: Twist {
            linear: frames::body_velocity_flu([nu[0], nu[1], nu[2]]),
            angular: frames::body_velocity_flu([nu[3], nu[4], nu[5]]),
        },
        twist_covariance: [0.0; 36],
    }
}

/// Runs the bridge until `shutdown`.
pub async fn run(
    opts: BridgeOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<BridgeCounts> {
    tokio::pin!(shutdown);
    let src = Source::new(&opts.id)?;
    if opts.arm.is_none() {
        // Not on the control path: yield the cores to the loop, whose processes wake on the
        // same state as this one does (lowering a priority needs no privilege).
        let nice = (node_kit::priority::thread_nice() + BACKGROUND_NICE_STEP).min(19);
        if let Err(e) = node_kit::priority::set_process_nice(nice) {
            tracing::warn!("cannot lower the bridge's priority to nice {nice}: {e}");
        }
    }
    let ros = open_ros_session(&opts.ros).await?;
    let node = Node {
        domain: opts.ros.domain,
        zid: ros.zid().to_string(),
        nid: 0,
        enclave: "/".into(),
        namespace: opts.ros.namespace.clone(),
        name: opts.ros.node.clone(),
    };
    let _node_token = ros
        .liveliness()
        .declare_token(node.token())
        .await
        .map_err(|e| anyhow::anyhow!("ROS node token: {e}"))?;
    let entity = |id: u32, topic: &str, ros_type: &'static str, qos: Qos| Entity {
        node: node.clone(),
        id,
        kind: Kind::Publisher,
        topic: topic.to_string(),
        ros_type,
        qos,
    };
    let mut tf = RosPublisher::declare(
        &ros,
        &entity(10, &opts.ros.tf_topic, types::TF_MESSAGE, Qos::TF),
    )
    .await?;
    let mut odom = RosPublisher::declare(
        &ros,
        &entity(11, &opts.ros.odometry_topic, types::ODOMETRY, Qos::DEFAULT),
    )
    .await?;
    let mut joints = match opts.joint_states {
        true => Some(
            RosPublisher::declare(
                &ros,
                &entity(
                    12,
                    &opts.ros.joint_states_topic,
                    types::JOINT_STATE,
                    Qos::DEFAULT,
                ),
            )
            .await?,
        ),
        false => None,
    };
    let sub = |e: zenoh::Error, k: &str| anyhow::anyhow!("subscribe {k}: {e}");
    let states: Inbound = (session.declare_subscriber(keys.vehicle_state()).await)
        .map_err(|e| sub(e, &keys.vehicle_state()))?;
    let samples: Inbound = (session.declare_subscriber(keys.disturbance()).await)
        .map_err(|e| sub(e, &keys.disturbance()))?;
    let _token = (session.liveliness())
        .declare_token(src.token_key(keys, protocol::Component::Ros2.as_str()))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    let mut arm = match &opts.arm {
        Some(a) => Some(ArmSide::open(a, &opts, &ros, &node, session, keys, &src).await?),
        None => None,
    };
    let mut inbox = Inbox::<2>::default();
    let mut counts = BridgeCounts::default();
    // The vehicle source heard first (a newer incarnation of it replaces it).
    let mut bound: Option<(String, u64)> = None;
    let mut nu: Option<[f64; 6]> = None;
    let mut report = tokio::time::interval(Duration::from_secs(10));
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            s = states.recv_async() => {
                let Ok(s) = s else { break };
                let key = s.key_expr().as_str().to_string();
                if s.payload().len() > MAX_INBOUND_BYTES {
                    inbox.drop(DropKind::Oversize, &key, &format!("{} bytes", s.payload().len()));
                    continue;
                }
                let bytes = s.payload().to_bytes();
                let b = bound.clone();
                let Some(state) = inbox.take_from::<VehicleState>(0, &key, &bytes, |h| {
                    b.as_ref().is_none_or(|(src, inc)| *src == h.source && *inc <= h.incarnation)
                }) else { continue };
                bound = Some((state.header.source.clone(), state.header.incarnation));
                counts.states += 1;
                let msg = transforms_of(&opts.system, &opts.ros.frames, &state);
                count(tf.put(&msg).await, &mut counts, 0);
                let msg = odometry_of(&opts.ros.frames, &state, nu);
                count(odom.put(&msg).await, &mut counts, 1);
                if let Some(j) = joints.as_mut() {
                    let msg = JointState {
                        header: Header {
                            stamp: Time::from_ns(state.header.stamp_ns),
                            frame_id: String::new(),
                        },
                        name: opts.ros.joint_names.to_vec(),
                        position: state.q_rad.to_vec(),
                        velocity: Vec::new(),
                        effort: Vec::new(),
                    };
                    count(j.put(&msg).await, &mut counts, 2);
                }
            }
            s = samples.recv_async() => {
                let Ok(s) = s else { break };
                if s.payload().len() > MAX_INBOUND_BYTES { continue; }
                let key = s.key_expr().as_str().to_string();
                let bytes = s.payload().to_bytes();
                let b = bound.clone();
                if let Some(d) = inbox.take_from::<Disturbance>(1, &key, &bytes, |h| {
                    b.as_ref().is_none_or(|(src, inc)| *src == h.source && *inc <= h.incarnation)
                }) {
                    if d.nu.is_some() {
                        nu = d.nu;
                    }
                }
            }
            _ = report.tick() => {
                tracing::debug!(states = counts.states, puts = ?counts.puts, "ros2 bridge");
            }
            ev = arm_event(&mut arm) => {
                if let Some(a) = arm.as_mut() {
                    a.handle(ev, &opts.ros.joint_names, &src, &mut counts).await;
                }
            }
        }
    }
    if let Some(a) = arm.as_mut() {
        // The forward controller keeps its last input: leave it at zero.
        a.stop(&mut counts).await;
    }
    tracing::info!(
        states = counts.states,
        puts = ?counts.puts,
        put_errors = counts.put_errors,
        dropped = ?inbox.counts(),
        "ros2 bridge done"
    );
    Ok(counts)
}

fn count(ok: bool, counts: &mut BridgeCounts, i: usize) {
    if ok {
        counts.puts[i] += 1;
    } else {
        counts.put_errors += 1;
    }
}
