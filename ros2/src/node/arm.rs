//! The bridge as the run's arm (`--arm ros2`): the planner's commands to ros2_control's
//! forward command controller, the arm driver's joint states back as `arm/joints`.

use std::time::Duration;

use node_kit::{control_publisher, put, Inbox, Source};
use protocol::{ArmJoints, Keys};
use vehicle_sim::node::{arm_subscriptions, PlannerWatch};
use vehicle_sim::ArmWatchdog;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::{Sample, SampleKind};

use super::{BridgeCounts, BridgeOptions, Inbound, RosArm, RosPublisher};
use crate::binding::{Binding, Change};
use crate::graph::{self, Entity, Kind, Node, Qos};
use crate::msgs::{Float64MultiArray, JointState, RosMessage};
use crate::types;

/// What the ROS arm's side waits on.
pub(super) enum ArmEvent {
    /// A planner's token came or went.
    Alive(Sample),
    /// A planner's command.
    Command(Sample),
    /// A period passed without a command.
    Missed,
    /// A ROS publisher's token came or went.
    RosToken(Sample),
    /// The ROS arm driver's joint state.
    RosJoints(Sample),
    /// A subscription closed.
    Closed,
}

pub(super) async fn arm_event(arm: &mut Option<ArmSide>) -> ArmEvent {
    let Some(a) = arm.as_mut() else {
        return std::future::pending().await;
    };
    let or_closed = |s: Result<Sample, _>, f: fn(Sample) -> ArmEvent| s.map_or(ArmEvent::Closed, f);
    tokio::select! {
        s = a.alive.recv_async() => or_closed(s, ArmEvent::Alive),
        s = a.commands.recv_async() => or_closed(s, ArmEvent::Command),
        _ = tokio::time::sleep_until(a.deadline) => ArmEvent::Missed,
        s = a.ros_tokens.recv_async() => or_closed(s, ArmEvent::RosToken),
        s = a.ros_joints.recv_async() => or_closed(s, ArmEvent::RosJoints),
    }
}

/// The ROS arm: each planner's command to the forward command controller as it arrives; a
/// period and a fifth after the last one without another, the held command, then zeros (the
/// driver's watchdog: [`ArmWatchdog`]); the arm driver's joint states to `arm/joints`.
pub(super) struct ArmSide {
    commands: Inbound,
    alive: Inbound,
    dt: Duration,
    deadline: tokio::time::Instant,
    planner: PlannerWatch,
    watchdog: ArmWatchdog,
    inbox: Inbox<1>,
    command_pub: RosPublisher,
    joints_pub: zenoh::pubsub::Publisher<'static>,
    ros_tokens: Inbound,
    ros_joints: Inbound,
    _subscription_token: LivelinessToken,
    /// The arm driver's joint-state publisher.
    driver: Binding,
    k: u64,
}

impl ArmSide {
    #[allow(clippy::too_many_arguments)]
    pub(super) async fn open(
        a: &RosArm,
        opts: &BridgeOptions,
        ros: &zenoh::Session,
        node: &Node,
        session: &zenoh::Session,
        keys: &Keys,
        _src: &Source,
    ) -> anyhow::Result<Self> {
        let (commands, alive) = arm_subscriptions(session, keys).await?;
        let joints_pub = control_publisher(session, keys.arm_joints()).await?;
        let entity = |id: u32, topic: &str, ros_type: &'static str, kind: Kind| Entity {
            node: node.clone(),
            id,
            kind,
            topic: topic.to_string(),
            ros_type,
            qos: Qos::DEFAULT,
        };
        let command_pub = RosPublisher::declare(
            ros,
            &entity(
                13,
                &a.command_topic,
                types::FLOAT64_MULTI_ARRAY,
                Kind::Publisher,
            ),
        )
        .await?;
        let sub = entity(
            14,
            &a.joint_states_topic,
            types::JOINT_STATE,
            Kind::Subscription,
        );
        let key = sub.key()?;
        let ros_joints = ros
            .declare_subscriber(key.clone())
            .await
            .map_err(|e| anyhow::anyhow!("ROS subscriber {key}: {e}"))?;
        let token = sub.token()?;
        let subscription_token = ros
            .liveliness()
            .declare_token(token.clone())
            .await
            .map_err(|e| anyhow::anyhow!("ROS liveliness token {token}: {e}"))?;
        let all = format!("{}/{}/**", graph::ADMIN_SPACE, opts.ros.domain);
        let ros_tokens = ros
            .liveliness()
            .declare_subscriber(&all)
            .history(true)
            .await
            .map_err(|e| anyhow::anyhow!("ROS liveliness {all}: {e}"))?;
        let dt = Duration::from_secs_f64(a.dt_secs);
        tracing::info!(commands = %a.command_topic, joints = %a.joint_states_topic, "ROS arm");
        Ok(Self {
            commands,
            alive,
            dt,
            deadline: tokio::time::Instant::now() + dt,
            planner: PlannerWatch::new(keys),
            watchdog: ArmWatchdog::new(a.command_timeout_periods, true),
            inbox: Inbox::default(),
            command_pub,
            joints_pub,
            ros_tokens,
            ros_joints,
            _subscription_token: subscription_token,
            driver: Binding::new(&a.joint_states_topic, types::JOINT_STATE, &node.zid)?,
            k: 0,
        })
    }

    async fn send(&mut self, qdot: [f64; 6], counts: &mut BridgeCounts) {
        let m = Float64MultiArray {
            data: qdot.to_vec(),
        };
        if self.command_pub.put(&m).await {
            counts.commands += 1;
        } else {
            counts.put_errors += 1;
        }
    }

    pub(super) async fn stop(&mut self, counts: &mut BridgeCounts) {
        for _ in 0..2 {
            self.send([0.0; 6], counts).await;
        }
        tracing::info!("zeros sent to the ROS arm at the end");
    }

    pub(super) async fn handle(
        &mut self,
        ev: ArmEvent,
        names: &[String; 6],
        src: &Source,
        counts: &mut BridgeCounts,
    ) {
        match ev {
            ArmEvent::Alive(s) => self.planner.track(&s),
            ArmEvent::Command(s) => {
                if let Some(c) = self.planner.command_of(&mut self.inbox, &s) {
                    let qdot = self.watchdog.command(c.qdot_rad_s);
                    self.send(qdot, counts).await;
                    self.deadline = tokio::time::Instant::now() + self.dt.mul_f64(1.2);
                }
            }
            ArmEvent::Missed => {
                let m = self.watchdog.missed(self.planner.binding.is_empty());
                if m.just_stopped {
                    tracing::warn!("no command from the planner: zeros to the ROS arm");
                }
                self.send(m.qdot_rad_s, counts).await;
                self.deadline += self.dt;
            }
            ArmEvent::RosToken(s) => self.track_driver(&s),
            ArmEvent::RosJoints(s) => self.take_joints(&s, names, src, counts).await,
            ArmEvent::Closed => {}
        }
    }

    /// The joint-state publishers (other than this session's) by their tokens; the first
    /// heard is bound until its token goes.
    fn track_driver(&mut self, s: &Sample) {
        let key = s.key_expr().as_str();
        match self.driver.token(key, s.kind() == SampleKind::Put) {
            Change::Bound(node) => tracing::info!(%node, "the ROS arm driver's joint states"),
            Change::Lost { next } => {
                tracing::warn!(token = key, ?next, "the ROS arm driver's publisher is gone")
            }
            Change::None => {}
        }
    }

    async fn take_joints(
        &mut self,
        s: &Sample,
        names: &[String; 6],
        src: &Source,
        counts: &mut BridgeCounts,
    ) {
        let drop = |counts: &mut BridgeCounts, why: &str| {
            counts.ros_dropped += 1;
            if counts.ros_dropped.is_power_of_two() {
                tracing::warn!(
                    dropped = counts.ros_dropped,
                    "ROS joint state dropped: {why}"
                );
            }
        };
        let attachment = s.attachment().map(|a| a.to_bytes());
        if let Err(e) = self.driver.check(attachment.as_deref()) {
            return drop(counts, &e.to_string());
        }
        if s.payload().len() > 64 * 1024 {
            return drop(counts, "too large");
        }
        let js = match JointState::decode(&s.payload().to_bytes()) {
            Ok(j) => j,
            Err(e) => return drop(counts, &e.to_string()),
        };
        let mut q = [0.0; 6];
        let mut qdot = [0.0; 6];
        for (i, n) in names.iter().enumerate() {
            let Some(at) = js.name.iter().position(|m| m == n) else {
                return drop(counts, &format!("no joint {n}"));
            };
            let Some(p) = js.position.get(at).copied().filter(|p| p.is_finite()) else {
                return drop(counts, &format!("no finite position of {n}"));
            };
            q[i] = p;
            qdot[i] = js
                .velocity
                .get(at)
                .copied()
                .filter(|v| v.is_finite())
                .unwrap_or(0.0);
        }
        counts.joint_states_taken += 1;
        // How old the measurement is, by its stamp (the driver's clock; a stamp from the
        // future or more than a second old, as from an unsynchronised host, counts as new).
        let now = node_kit::epoch_ns();
        let age_ns = now.saturating_sub(js.header.stamp.to_ns());
        let feedback_age_secs = if age_ns < 1_000_000_000 {
            age_ns as f64 * 1e-9
        } else {
            0.0
        };
        let msg = ArmJoints {
            header: src.header(self.k, now),
            q_rad: q,
            qdot_rad_s: qdot,
            arm_stopped: self.watchdog.stopped(),
            feedback_age_secs,
        };
        self.k += 1;
        put(&self.joints_pub, &msg).await;
    }
}
