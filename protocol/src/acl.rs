//! Who may do what on a secure tether: Zenoh's `access_control` configuration, generated from
//! the key table.
//!
//! Every topic of [`Topic`] names its producer and its consumers ([`speakers`], one exhaustive
//! match: a new topic does not compile until it says who speaks on it), and every kind of
//! process of [`Component`] the certificate it holds ([`Role::of_component`]) and who speaks
//! as it ([`component_speakers`]). The rows the rules come from are the key table's own
//! templates ([`crate::keys::templates`], one per [`crate::keys::TopicKind`]), never a list
//! kept here. From that table, [`access`] derives what one certificate may do and
//! [`access_control`] writes the rules Zenoh enforces, by the common name of each peer's
//! certificate on a TLS link with mutual authentication. Default deny: a peer whose certificate names no role here may do nothing.
//!
//! - A key is put only by its producer, and subscribed only by its consumers and by the roles
//!   that see everything: `operator`, `viewer`, `recorder` (and `router`, see below).
//! - `forecast/<id>`, `alive/predictor/<id>/*` and `log/predictor/<id>` only by
//!   `predictor-<id>`.
//! - `planner/switch` is answered by `planner` and queried by `operator` only.
//! - `router` (Zenoh routers and the listening session of `auvms up`) forwards for everyone:
//!   it may do everything under the robot's keys. Every router applies these same rules to
//!   the peers it forwards for, so what it forwards was checked where it came in.
//! - The replay sandbox `auvms/<robot>-replay/**` (`auvms play --remap
//!   auvms/<robot>=auvms/<robot>-replay`): every role may do everything there; nothing there
//!   reaches the live robot's keys.

use serde_json::{json, Value};

use crate::keys::{templates, validate_chunk, Keys, Topic};
use crate::Component;

/// The prefix of a predictor's certificate name: `predictor-<id>`.
pub const PREDICTOR_PREFIX: &str = "predictor-";

/// A role on the bus: one certificate's common name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// `vehicle-sim`: the simulator, standing in for the vehicle and arm drivers.
    VehicleSim,
    /// `planner`: the MPC planner.
    Planner,
    /// `recorder`: the MCAP recorder.
    Recorder,
    /// `router`: a Zenoh router, or `auvms up`'s listening session.
    Router,
    /// `operator`: `auvms switch`, `ps` and `play`.
    Operator,
    /// `viewer`: subscribe only (`auvms view`, dashboards).
    Viewer,
    /// `predictor-<id>`: the predictor that publishes `forecast/<id>`.
    Predictor(String),
    /// `vehicle-mavlink`: a real vehicle's source (ArduSub over MAVLink, or BlueOS).
    VehicleMavlink,
    /// `arm-sim`: the simulated arm beside a real vehicle source.
    ArmSim,
    /// `arm-reach`: the Reach arm driver.
    ArmReach,
    /// `ros2`: the ROS 2 bridge.
    Ros2,
    /// `onboard`: the onboard loop composed into one process (`up --compose`); its rights are
    /// the union of its components': the vehicle sources', the planner's and every predictor's
    /// (one session has one identity, and delivery inside a session does not pass the access
    /// control).
    Onboard,
}

/// A certificate name that names no role.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AclError {
    /// Not one of the roles.
    #[error(
        "'{0}' is not a role of the key table: the roles are {names} and predictor-<id>",
        names = base_names_in_words()
    )]
    UnknownRole(String),
    /// `predictor-<id>` with an id that cannot be a key chunk.
    #[error("'{name}': {reason}")]
    BadPredictorId {
        /// The certificate name.
        name: String,
        /// Why the id is refused.
        reason: String,
    },
}

/// The base roles' names, comma-separated.
fn base_names_in_words() -> String {
    let names: Vec<String> = Role::BASE.iter().map(Role::cert_name).collect();
    names.join(", ")
}

impl Role {
    /// The roles every secure tether has, one certificate each, besides one
    /// `predictor-<id>` per predictor; in the order of the rules (and of `auvms certs`).
    pub const BASE: [Role; 11] = [
        Role::VehicleSim,
        Role::Planner,
        Role::Recorder,
        Role::Router,
        Role::Operator,
        Role::Viewer,
        Role::VehicleMavlink,
        Role::ArmSim,
        Role::ArmReach,
        Role::Ros2,
        Role::Onboard,
    ];

    /// The certificate a process of kind `component` holds (`id`: its id, which a
    /// predictor's certificate names). One exhaustive match: a new kind of process does not
    /// compile until it says which certificate it holds.
    pub fn of_component(component: Component, id: &str) -> Self {
        match component {
            Component::VehicleSim => Self::VehicleSim,
            Component::Planner => Self::Planner,
            Component::Predictor => Self::Predictor(id.to_string()),
            Component::Recorder => Self::Recorder,
            // The live view only subscribes: it holds the viewer's certificate.
            Component::View => Self::Viewer,
            Component::VehicleMavlink => Self::VehicleMavlink,
            Component::ArmSim => Self::ArmSim,
            Component::ArmReach => Self::ArmReach,
            Component::Ros2 => Self::Ros2,
            Component::Onboard => Self::Onboard,
        }
    }

    /// The role of a certificate name.
    pub fn parse(name: &str) -> Result<Self, AclError> {
        if let Some(role) = Self::BASE.iter().find(|r| r.cert_name() == name) {
            return Ok(role.clone());
        }
        let Some(id) = name.strip_prefix(PREDICTOR_PREFIX) else {
            return Err(AclError::UnknownRole(name.into()));
        };
        validate_chunk("predictor id", id).map_err(|reason| AclError::BadPredictorId {
            name: name.into(),
            reason,
        })?;
        Ok(Self::Predictor(id.into()))
    }

    /// The certificate's name (its common name): a component's role is named as its
    /// [`Component`] is on the wire.
    pub fn cert_name(&self) -> String {
        match self {
            Self::VehicleSim => Component::VehicleSim.as_str().into(),
            Self::Planner => Component::Planner.as_str().into(),
            Self::Recorder => Component::Recorder.as_str().into(),
            Self::Router => "router".into(),
            Self::Operator => "operator".into(),
            Self::Viewer => "viewer".into(),
            Self::Predictor(id) => format!("{PREDICTOR_PREFIX}{id}"),
            Self::VehicleMavlink => Component::VehicleMavlink.as_str().into(),
            Self::ArmSim => Component::ArmSim.as_str().into(),
            Self::ArmReach => Component::ArmReach.as_str().into(),
            Self::Ros2 => Component::Ros2.as_str().into(),
            Self::Onboard => Component::Onboard.as_str().into(),
        }
    }

    /// The base roles and one predictor role per id.
    pub fn all(predictor_ids: &[String]) -> Vec<Self> {
        let mut roles = Self::BASE.to_vec();
        roles.extend(predictor_ids.iter().map(|id| Self::Predictor(id.clone())));
        roles
    }

    /// Whether this role sees every key (subscribes to everything and watches every token).
    fn sees_everything(&self) -> bool {
        matches!(
            self,
            Self::Operator | Self::Viewer | Self::Recorder | Self::Router
        )
    }
}

/// Who may speak on a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Who {
    /// `vehicle-sim`.
    VehicleSim,
    /// `planner`.
    Planner,
    /// `recorder`.
    Recorder,
    /// `operator`.
    Operator,
    /// Every `predictor-<id>`.
    AnyPredictor,
    /// Only the predictor whose id the key names.
    NamedPredictor,
    /// `vehicle-mavlink`.
    VehicleMavlink,
    /// `arm-sim`.
    ArmSim,
    /// `arm-reach`.
    ArmReach,
    /// `ros2`: the ROS 2 bridge.
    Ros2,
    /// Every vehicle source: `vehicle-sim` and `vehicle-mavlink` (one runs at a time; which
    /// one a session runs is `up --vehicle`).
    VehicleSource,
    /// Every arm: `vehicle-sim` (which is both), `arm-sim`, `arm-reach`, and `ros2` (which
    /// drives a ROS arm with `--arm ros2`).
    Arm,
    /// Every arm process apart from the simulator: `arm-sim`, `arm-reach`, `ros2`.
    ArmDriver,
    /// `onboard`: the composed onboard process itself (its log lines).
    Onboard,
    /// Nobody on the bus (topics that exist in files only, or that no component speaks).
    Nobody,
}

/// How a topic is used on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Put by the producer, subscribed by the consumers.
    Data,
    /// A queryable: answered by the producer, queried by the consumers.
    Queryable,
    /// A liveliness token: declared by the producer, watched by the consumers.
    Token,
    /// In recordings only, never on the bus.
    FilesOnly,
}

/// The producer, the consumers (besides the roles that see everything) and the kind of a
/// topic: the key table's column of who speaks.
pub fn speakers(topic: &Topic<'_>) -> (Who, &'static [Who], Kind) {
    use Kind::*;
    use Who::*;
    let component = |c: &str| Component::parse(c).map(component_speakers);
    match topic {
        // The ROS 2 bridge turns the states into frames, odometry and joint states for ROS.
        Topic::VehicleState => (VehicleSource, &[Planner, Ros2], Data),
        Topic::Disturbance => (VehicleSource, &[Planner, AnyPredictor, Ros2], Data),
        Topic::Forecast(_) => (NamedPredictor, &[Planner], Data),
        // The vehicle source of a real vehicle takes the commands only to time them.
        Topic::ArmCommand => (Planner, &[Arm, VehicleSource], Data),
        Topic::ArmJoints => (ArmDriver, &[VehicleSource], Data),
        Topic::VehicleLink => (VehicleMavlink, &[], Data),
        Topic::Target => (VehicleSource, &[Planner], Data),
        Topic::PlannerStatus => (Planner, &[], Data),
        Topic::PlannerForecastSource => (Planner, &[], Data),
        Topic::PlannerSwitch => (Planner, &[Operator], Queryable),
        Topic::PlannerTask => (Planner, &[Operator], Queryable),
        Topic::ForecastScore(_) => (Planner, &[], Data),
        Topic::SimTruth => (VehicleSource, &[], Data),
        Topic::SimSummary => (VehicleSource, &[], Data),
        Topic::RecorderStatus => (Recorder, &[], Data),
        Topic::TaskReference => (Planner, &[], Data),
        Topic::Log { component: c, .. } => (component(c).map_or(Nobody, |s| s.speaker), &[], Data),
        Topic::Alive { component: c, .. } => match component(c) {
            Some(s) => (s.speaker, s.watchers, Token),
            None => (Nobody, &[], Token),
        },
        Topic::Frames | Topic::Scene | Topic::TargetPose | Topic::ForecastPath(_) | Topic::Logs => {
            (Nobody, &[], FilesOnly)
        }
    }
}

/// Who speaks as a kind of process (`log/<component>/..`, `alive/<component>/..`) and who
/// watches its token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ComponentSpeakers {
    /// Who may put its log lines and declare its token.
    pub speaker: Who,
    /// Who watches its token, besides the roles that see everything.
    pub watchers: &'static [Who],
}

/// Who speaks as each kind of process: one exhaustive match over [`Component`], so a new kind
/// does not compile until it says who may declare its token and put its log lines, and who
/// watches the token.
pub fn component_speakers(component: Component) -> ComponentSpeakers {
    let (speaker, watchers): (Who, &'static [Who]) = match component {
        Component::VehicleSim => (Who::VehicleSim, &[]),
        // The simulator and the arms wait for a planner's token, and take commands from it
        // only.
        Component::Planner => (Who::Planner, &[Who::VehicleSource, Who::Arm]),
        // The planner binds each forecast stream to its predictor's token.
        Component::Predictor => (Who::NamedPredictor, &[Who::Planner]),
        Component::Recorder => (Who::Recorder, &[]),
        // The live view holds the viewer's certificate, which may put nothing: on a secure
        // tether no certificate may declare its token.
        Component::View => (Who::Nobody, &[]),
        Component::VehicleMavlink => (Who::VehicleMavlink, &[]),
        // The vehicle source watches the arm's token (a state is assembled from its joints).
        Component::ArmSim => (Who::ArmSim, &[Who::VehicleSource]),
        Component::ArmReach => (Who::ArmReach, &[Who::VehicleSource]),
        // With --arm ros2 the bridge is the arm: the vehicle source watches its token.
        Component::Ros2 => (Who::Ros2, &[Who::VehicleSource]),
        // The composed process declares no token of its own (its components do).
        Component::Onboard => (Who::Onboard, &[]),
    };
    ComponentSpeakers { speaker, watchers }
}

/// The key expression of a template for a role: the predictor's own id in place of `*` when
/// the row belongs to the named predictor, and any incarnation for a token.
fn pattern(keys: &Keys, topic: &Topic<'_>, own_id: Option<&str>) -> String {
    match own_id {
        Some(id) => keys.pattern(&topic.with_id(id)),
        None => keys.pattern(topic),
    }
}

/// What one role may do, as key expressions.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Access {
    /// Keys it may put.
    pub publish: Vec<String>,
    /// Keys it may subscribe to.
    pub subscribe: Vec<String>,
    /// Liveliness tokens it may declare.
    pub tokens: Vec<String>,
    /// Liveliness tokens it may watch (subscribe to, query).
    pub watch: Vec<String>,
    /// Queryables it may answer.
    pub serve: Vec<String>,
    /// Queryables it may query.
    pub query: Vec<String>,
}

fn is(who: Who, role: &Role) -> bool {
    if *role == Role::Onboard {
        // The union of the roles of the components it may hold.
        let parts = [Role::VehicleSim, Role::VehicleMavlink, Role::Planner];
        let any_predictor = matches!(who, Who::AnyPredictor | Who::NamedPredictor);
        return who == Who::Onboard || any_predictor || parts.iter().any(|r| is(who, r));
    }
    matches!(
        (who, role),
        (Who::VehicleSim, Role::VehicleSim)
            | (Who::Planner, Role::Planner)
            | (Who::Recorder, Role::Recorder)
            | (Who::Operator, Role::Operator)
            | (Who::AnyPredictor, Role::Predictor(_))
            | (Who::NamedPredictor, Role::Predictor(_))
            | (Who::VehicleMavlink, Role::VehicleMavlink)
            | (Who::ArmSim, Role::ArmSim)
            | (Who::ArmReach, Role::ArmReach)
            | (Who::Ros2, Role::Ros2)
            | (Who::VehicleSource, Role::VehicleSim | Role::VehicleMavlink)
            | (
                Who::Arm,
                Role::VehicleSim | Role::ArmSim | Role::ArmReach | Role::Ros2
            )
            | (Who::ArmDriver, Role::ArmSim | Role::ArmReach | Role::Ros2)
    )
}

/// What a robot id gains to name its replay sandbox: robot `spir` replays into
/// `auvms/spir-replay/**`.
pub const SANDBOX_SUFFIX: &str = "-replay";

/// The replay sandbox of a robot: `auvms/<robot>-replay/**`.
pub fn sandbox(keys: &Keys) -> String {
    keys.all_with_suffix(SANDBOX_SUFFIX)
}

/// What `role` may do on `keys`, derived from [`speakers`].
pub fn access(keys: &Keys, role: &Role) -> Access {
    let mut a = Access::default();
    let own_id = match role {
        Role::Predictor(id) => Some(id.as_str()),
        _ => None,
    };
    if *role == Role::Router {
        let all = vec![keys.all(), sandbox(keys)];
        return Access {
            publish: all.clone(),
            subscribe: all.clone(),
            tokens: all.clone(),
            watch: all.clone(),
            serve: all.clone(),
            query: all,
        };
    }
    for t in templates() {
        let (producer, consumers, kind) = speakers(&t);
        let produces = is(producer, role);
        let consumes = consumers.iter().any(|w| is(*w, role));
        let own = if producer == Who::NamedPredictor {
            own_id
        } else {
            None
        };
        let key = pattern(keys, &t, own);
        let any_key = pattern(keys, &t, None);
        match kind {
            Kind::FilesOnly => {}
            Kind::Data => {
                if produces {
                    a.publish.push(key);
                }
                if consumes {
                    a.subscribe.push(any_key);
                }
            }
            Kind::Token => {
                if produces {
                    a.tokens.push(key);
                }
                if consumes {
                    a.watch.push(any_key);
                }
            }
            Kind::Queryable => {
                if produces {
                    a.serve.push(key);
                }
                if consumes {
                    a.query.push(any_key);
                }
            }
        }
    }
    if role.sees_everything() {
        a.subscribe = vec![keys.all()];
        a.watch = vec![keys.all()];
    }
    // The sandbox: everything, for every role.
    let sandbox = sandbox(keys);
    for list in [
        &mut a.publish,
        &mut a.subscribe,
        &mut a.tokens,
        &mut a.watch,
        &mut a.serve,
        &mut a.query,
    ] {
        list.push(sandbox.clone());
    }
    a
}

/// One rule of Zenoh's `access_control`.
fn rule(id: String, messages: &[&str], flow: &str, keys: &[String]) -> Value {
    json!({
        "id": id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": keys,
    })
}

/// The rules of one role, with ids `<role>/<what>`: each grant as the messages the role's
/// peer sends in (ingress) and those sent out to it (egress).
pub fn rules(keys: &Keys, role: &Role) -> Vec<Value> {
    let a = access(keys, role);
    let n = role.cert_name();
    let mut out = Vec::new();
    let mut add = |what: &str, messages: &[&str], flow: &str, k: &[String]| {
        if !k.is_empty() {
            out.push(rule(format!("{n}/{what}"), messages, flow, k));
        }
    };
    // Publishing: its puts come in. Every role learns of every subscription and every token
    // watcher (a subscription may be wider than the keys a role puts, `forecast/*` for
    // `forecast/<id>`, `**` for a recorder); the samples themselves go out only to consumers.
    let everything = [keys.all(), sandbox(keys)];
    add("publish", &["put", "delete"], "ingress", &a.publish);
    add(
        "learn-subscribers",
        &["declare_subscriber", "declare_liveliness_subscriber"],
        "egress",
        &everything,
    );
    // Subscribing: its subscription comes in; the samples go out to it.
    add(
        "subscribe",
        &["declare_subscriber"],
        "ingress",
        &a.subscribe,
    );
    add(
        "subscribe-samples",
        &["put", "delete"],
        "egress",
        &a.subscribe,
    );
    // Tokens it declares, and who watches them.
    add("tokens", &["liveliness_token"], "ingress", &a.tokens);
    add(
        "tokens-queries",
        &["liveliness_query"],
        "egress",
        &everything,
    );
    // Tokens it watches.
    add(
        "watch",
        &["declare_liveliness_subscriber", "liveliness_query"],
        "ingress",
        &a.watch,
    );
    add(
        "watch-tokens",
        &["liveliness_token", "reply"],
        "egress",
        &a.watch,
    );
    // Queryables it answers.
    add(
        "serve",
        &["declare_queryable", "reply"],
        "ingress",
        &a.serve,
    );
    add("serve-queries", &["query"], "egress", &a.serve);
    // Queryables it queries.
    add("query", &["query"], "ingress", &a.query);
    add(
        "query-replies",
        &["reply", "declare_queryable"],
        "egress",
        &a.query,
    );
    out
}

/// Zenoh's `access_control` section for the robot of `keys`: every role of `roles` as a
/// subject named by its certificate's common name, its [`rules`], default deny.
pub fn access_control(keys: &Keys, roles: &[Role]) -> Value {
    let mut all_rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for role in roles {
        let n = role.cert_name();
        let rs = rules(keys, role);
        let ids: Vec<Value> = rs.iter().map(|r| r["id"].clone()).collect();
        all_rules.extend(rs);
        subjects.push(json!({ "id": n, "cert_common_names": [n] }));
        policies.push(json!({ "id": n, "rules": ids, "subjects": [n] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": all_rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests;
