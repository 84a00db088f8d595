//! The vehicle source's link to a ROS 2 stack (`--address ros2[:<endpoint>]`): mavros's pose
//! and body velocity over rmw_zenoh, on a session of their own on the ROS host's router.
//!
//! The source is a ROS node (`<[ros2] node>_vehicle`) with a subscription token per topic, so
//! that `ros2 topic info` lists it. Each topic is taken from one publisher, the first whose
//! token announces it ([`Binding`]); another's samples are dropped and counted as foreign, a
//! sample without rmw_zenoh's attachment or that does not decode as malformed. Each
//! velocity, with the newest pose (within a second of it), becomes the LOCAL_POSITION_NED and
//! the ATTITUDE mavros made them from, with the velocity's stamp: the steps follow it, by the
//! same causal and staleness rules as MAVLink. mavros has no request for its rates here: the
//! README says how to raise them (its message-interval service).

use std::sync::Mutex;

use ros2::binding::{Binding, Change, Refusal};
use ros2::graph::{Entity, Kind, Node, Qos};
use ros2::mavros::{self, PoseNed};
use ros2::msgs::{PoseStamped, RosMessage, TwistStamped};
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::SampleKind;

use super::link::check_plain_router;
use super::*;

/// The address prefix of a ROS 2 vehicle: `ros2` (the router of `[ros2]`) or
/// `ros2:<endpoint of the ROS host's Zenoh router>`.
pub const ROS2_PREFIX: &str = "ros2";

/// The vehicle, as the source names it (mavros speaks for one system).
const VEHICLE: Sender = Sender {
    system_id: 1,
    component_id: 1,
};

/// A pose older than this (by the stamps) is not paired with a velocity, ns.
const POSE_PAIRING_NS: u64 = 1_000_000_000;

/// Where mavros is, and what it publishes.
#[derive(Debug, Clone, PartialEq)]
pub struct RosVehicle {
    /// The ROS host's Zenoh router (`rmw_zenohd`), e.g. `tcp/127.0.0.1:7447`.
    pub router: String,
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The node's namespace.
    pub namespace: String,
    /// The node's name (the source's is this and `_vehicle`).
    pub node: String,
    /// The vehicle's pose (geometry_msgs/PoseStamped, ENU/FLU).
    pub pose_topic: String,
    /// Its body velocity (geometry_msgs/TwistStamped, FLU).
    pub velocity_topic: String,
}

/// The router of `ros2[:<endpoint>]`, `None` if the address is not a ROS one.
pub fn ros_router<'a>(address: &'a str, ros: &'a RosVehicle) -> Option<&'a str> {
    match address.strip_prefix(ROS2_PREFIX)? {
        "" => Some(&ros.router),
        rest => rest.strip_prefix(':'),
    }
}

/// Checks the ROS host's router: `tcp/HOST:PORT`; under `--secure` on this computer's
/// loopback only (its bus is plain, and the vehicle's motion steers the control loop).
pub fn check_ros_router(endpoint: &str, secure: bool) -> Result<(), String> {
    check_plain_router(
        endpoint,
        secure,
        "the ROS host's router",
        "ROS's",
        "tcp/127.0.0.1:7447",
    )
}

/// What the callbacks share: the two bindings and the newest pose.
struct Shared {
    pose: Binding,
    velocity: Binding,
    newest_pose: Option<PoseNed>,
    announced: bool,
}

/// The counters the callbacks update.
#[derive(Clone)]
pub(super) struct Counters {
    pub(super) dropped: Arc<AtomicU64>,
    pub(super) malformed: Arc<AtomicU64>,
    pub(super) foreign: Arc<AtomicU64>,
}

impl Counters {
    fn refused(&self, topic: &str, why: &Refusal) {
        // Not the bound publisher's (another one's, or no announced one's): foreign; no
        // attachment, or one that does not read: malformed.
        let n = match why {
            Refusal::Another | Refusal::NoPublisher => &self.foreign,
            Refusal::NoAttachment | Refusal::Attachment(_) => &self.malformed,
        };
        let n = n.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            tracing::warn!(topic, count = n, "ROS sample dropped: {why}");
        }
    }

    fn bad(&self, topic: &str, why: &str) {
        let n = self.malformed.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            tracing::warn!(topic, malformed = n, "ROS sample dropped: {why}");
        }
    }

    fn send(&self, tx: &tokio::sync::mpsc::Sender<Arrival>, r: Reading, at: Instant) -> bool {
        let sent = tx.try_send((VEHICLE, r, at)).is_ok();
        if !sent {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        sent
    }
}

/// The open link: its session, subscriptions and tokens.
pub(super) struct RosLink {
    _session: zenoh::Session,
    _subscribers: Vec<Subscriber<()>>,
    _tokens: Vec<LivelinessToken>,
}

/// Joins the ROS host's router at `endpoint` and subscribes to mavros's two topics.
pub(super) async fn open(
    endpoint: &str,
    ros: &RosVehicle,
    tx: tokio::sync::mpsc::Sender<Arrival>,
    counters: Counters,
) -> anyhow::Result<RosLink> {
    let session = ros2::node::open_ros_client(&[endpoint.to_string()], None).await?;
    let node = Node {
        domain: ros.domain,
        zid: session.zid().to_string(),
        nid: 0,
        enclave: "/".into(),
        namespace: ros.namespace.clone(),
        name: format!("{}_vehicle", ros.node),
    };
    let zid = node.zid.clone();
    let shared = Arc::new(Mutex::new(Shared {
        pose: Binding::new(&ros.pose_topic, ros2::types::POSE_STAMPED, &zid)?,
        velocity: Binding::new(&ros.velocity_topic, ros2::types::TWIST_STAMPED, &zid)?,
        newest_pose: None,
        announced: false,
    }));
    let token = |key: String| {
        let s = &session;
        async move {
            s.liveliness()
                .declare_token(key.clone())
                .await
                .map_err(|e| anyhow::anyhow!("ROS liveliness token {key}: {e}"))
        }
    };
    // The publishers' tokens first, so that the first samples find their publisher known.
    let all = format!("{}/{}/**", ros2::graph::ADMIN_SPACE, ros.domain);
    let sh = shared.clone();
    let tokens_sub = session
        .liveliness()
        .declare_subscriber(&all)
        .history(true)
        .callback(move |s: Sample| {
            let mut guard = sh.lock().unwrap_or_else(|e| e.into_inner());
            let sh = &mut *guard;
            let key = s.key_expr().as_str();
            let alive = s.kind() == SampleKind::Put;
            for (what, b) in [("pose", &mut sh.pose), ("velocity", &mut sh.velocity)] {
                match b.token(key, alive) {
                    Change::Bound(node) => tracing::info!(what, %node, "mavros's publisher bound"),
                    Change::Lost { next } => {
                        tracing::warn!(what, ?next, "mavros's publisher is gone")
                    }
                    Change::None => {}
                }
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("ROS liveliness {all}: {e}"))?;
    let mut subscribers = vec![tokens_sub];
    let mut tokens = vec![token(node.token()).await?];
    for (id, topic, ros_type) in [
        (1, &ros.pose_topic, ros2::types::POSE_STAMPED),
        (2, &ros.velocity_topic, ros2::types::TWIST_STAMPED),
    ] {
        let entity = Entity {
            node: node.clone(),
            id,
            kind: Kind::Subscription,
            topic: topic.clone(),
            ros_type,
            qos: Qos::SENSOR_DATA,
        };
        let key = entity.key()?;
        let (shared, tx, counters) = (shared.clone(), tx.clone(), counters.clone());
        let is_pose = id == 1;
        let s = session
            .declare_subscriber(&key)
            .callback(move |sample: Sample| {
                let at = Instant::now();
                let mut sh = shared.lock().unwrap_or_else(|e| e.into_inner());
                let binding = if is_pose { &sh.pose } else { &sh.velocity };
                let attachment = sample.attachment().map(|a| a.to_bytes());
                if let Err(why) = binding.check(attachment.as_deref()) {
                    return counters.refused(binding.topic(), &why);
                }
                let len = sample.payload().len();
                if len > MAX_INBOUND_BYTES {
                    return counters.bad(binding.topic(), &format!("{len} bytes"));
                }
                let topic = binding.topic().to_string();
                let payload = sample.payload().to_bytes();
                if is_pose {
                    match PoseStamped::decode(&payload)
                        .ok()
                        .as_ref()
                        .and_then(mavros::pose_ned)
                    {
                        Some(p) => sh.newest_pose = Some(p),
                        None => counters.bad(&topic, "not a finite PoseStamped"),
                    }
                    return;
                }
                let decoded = TwistStamped::decode(&payload).ok();
                let Some((t, (v_frd, pqr))) = decoded
                    .as_ref()
                    .and_then(|t| mavros::body_twist_frd(t).map(|v| (t, v)))
                else {
                    return counters.bad(&topic, "not a finite TwistStamped");
                };
                let stamp = t.header.stamp.to_ns();
                let Some(pose) = sh
                    .newest_pose
                    .filter(|p| stamp.abs_diff(p.stamp_ns) <= POSE_PAIRING_NS)
                else {
                    return; // No pose of that time yet: nothing to say.
                };
                if !sh.announced {
                    sh.announced = counters.send(&tx, Reading::Heartbeat { autopilot: true }, at);
                }
                let v_ned = pose.rotation * nalgebra::Vector3::from(v_frd);
                counters.send(
                    &tx,
                    Reading::Position {
                        time_boot_ms: mavros::boot_ms(stamp),
                        ned_m: pose.ned_m,
                        v_ned_m_s: v_ned.into(),
                    },
                    at,
                );
                counters.send(
                    &tx,
                    Reading::Attitude {
                        time_boot_ms: mavros::boot_ms(stamp),
                        rpy_rad: pose.rpy_rad,
                        pqr_rad_s: pqr,
                    },
                    at,
                );
            })
            .await
            .map_err(|e| anyhow::anyhow!("ROS subscriber {key}: {e}"))?;
        subscribers.push(s);
        tokens.push(token(entity.token()?).await?);
    }
    tracing::info!(endpoint, pose = %ros.pose_topic, velocity = %ros.velocity_topic, "joined the ROS host's router");
    Ok(RosLink {
        _session: session,
        _subscribers: subscribers,
        _tokens: tokens,
    })
}
