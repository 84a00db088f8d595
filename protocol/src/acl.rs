//! Who may do what on a secure tether: Zenoh's `access_control` configuration, generated from
//! the key table.
//!
//! Every topic of [`Topic`] names its producer and its consumers ([`speakers`], one exhaustive
//! match: a new topic does not compile until it says who speaks on it). From that table,
//! [`access`] derives what one certificate may do and [`access_control`] writes the rules
//! Zenoh enforces, by the common name of each peer's certificate on a TLS link with mutual
//! authentication. Default deny: a peer whose certificate names no role here may do nothing.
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

use crate::keys::{validate_chunk, Keys, Topic};

/// The certificates every secure tether has, besides one `predictor-<id>` per predictor.
pub const BASE_ROLES: [&str; 6] = [
    "vehicle-sim",
    "planner",
    "recorder",
    "router",
    "operator",
    "viewer",
];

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
}

/// A certificate name that names no role.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AclError {
    /// Not one of the roles.
    #[error(
        "'{0}' is not a role of the key table: the roles are vehicle-sim, planner, recorder, \
         router, operator, viewer and predictor-<id>"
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

impl Role {
    /// The role of a certificate name.
    pub fn parse(name: &str) -> Result<Self, AclError> {
        Ok(match name {
            "vehicle-sim" => Self::VehicleSim,
            "planner" => Self::Planner,
            "recorder" => Self::Recorder,
            "router" => Self::Router,
            "operator" => Self::Operator,
            "viewer" => Self::Viewer,
            n => {
                let Some(id) = n.strip_prefix(PREDICTOR_PREFIX) else {
                    return Err(AclError::UnknownRole(n.into()));
                };
                validate_chunk("predictor id", id).map_err(|reason| AclError::BadPredictorId {
                    name: n.into(),
                    reason,
                })?;
                Self::Predictor(id.into())
            }
        })
    }

    /// The certificate's name (its common name).
    pub fn cert_name(&self) -> String {
        match self {
            Self::VehicleSim => "vehicle-sim".into(),
            Self::Planner => "planner".into(),
            Self::Recorder => "recorder".into(),
            Self::Router => "router".into(),
            Self::Operator => "operator".into(),
            Self::Viewer => "viewer".into(),
            Self::Predictor(id) => format!("{PREDICTOR_PREFIX}{id}"),
        }
    }

    /// The base roles and one predictor role per id.
    pub fn all(predictor_ids: &[String]) -> Vec<Self> {
        let mut roles: Vec<Self> = BASE_ROLES
            .iter()
            .filter_map(|n| Self::parse(n).ok())
            .collect();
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
    match topic {
        Topic::VehicleState => (VehicleSim, &[Planner], Data),
        Topic::Disturbance => (VehicleSim, &[Planner, AnyPredictor], Data),
        Topic::Forecast(_) => (NamedPredictor, &[Planner], Data),
        Topic::ArmCommand => (Planner, &[VehicleSim], Data),
        Topic::Target => (VehicleSim, &[Planner], Data),
        Topic::PlannerStatus => (Planner, &[], Data),
        Topic::PlannerForecastSource => (Planner, &[], Data),
        Topic::PlannerSwitch => (Planner, &[Operator], Queryable),
        Topic::ForecastScore(_) => (Planner, &[], Data),
        Topic::SimTruth => (VehicleSim, &[], Data),
        Topic::SimSummary => (VehicleSim, &[], Data),
        Topic::RecorderStatus => (Recorder, &[], Data),
        Topic::Log { component, .. } => (component_role(component), &[], Data),
        Topic::Alive { component, .. } => {
            let consumers: &'static [Who] = match *component {
                "planner" => &[VehicleSim],
                "predictor" => &[Planner],
                _ => &[],
            };
            (component_role(component), consumers, Token)
        }
        Topic::Frames | Topic::Scene | Topic::TargetPose | Topic::ForecastPath(_) | Topic::Logs => {
            (Nobody, &[], FilesOnly)
        }
    }
}

/// The role that speaks as a component in `log/<component>/..` and `alive/<component>/..`.
fn component_role(component: &str) -> Who {
    match component {
        "vehicle-sim" => Who::VehicleSim,
        "planner" => Who::Planner,
        "predictor" => Who::NamedPredictor,
        "recorder" => Who::Recorder,
        _ => Who::Nobody,
    }
}

/// The components that declare tokens and publish logs.
const COMPONENTS: [&str; 4] = ["vehicle-sim", "planner", "predictor", "recorder"];

/// Every topic of the bus with `*` for its ids: the rows of the table the rules come from.
fn templates() -> Vec<Topic<'static>> {
    let mut t = vec![
        Topic::VehicleState,
        Topic::Disturbance,
        Topic::Forecast("*"),
        Topic::ArmCommand,
        Topic::Target,
        Topic::PlannerStatus,
        Topic::PlannerForecastSource,
        Topic::PlannerSwitch,
        Topic::ForecastScore("*"),
        Topic::SimTruth,
        Topic::SimSummary,
        Topic::RecorderStatus,
        Topic::Frames,
        Topic::Scene,
        Topic::TargetPose,
        Topic::ForecastPath("*"),
        Topic::Logs,
    ];
    for component in COMPONENTS {
        t.push(Topic::Log { component, id: "*" });
        t.push(Topic::Alive {
            component,
            id: "*",
            incarnation: 0,
        });
    }
    t
}

/// The key expression of a template for `role`: the predictor's own id in place of `*` when
/// the row belongs to the named predictor, and `*` for a token's incarnation.
fn pattern(keys: &Keys, topic: &Topic<'_>, own_id: Option<&str>) -> String {
    let id_of = |id: &str| own_id.map_or(id.to_string(), str::to_string);
    let path = match topic {
        Topic::Forecast(id) => format!("forecast/{}", id_of(id)),
        Topic::Log {
            component: "predictor",
            id,
        } => format!("log/predictor/{}", id_of(id)),
        Topic::Alive { component, id, .. } => {
            let id = if *component == "predictor" {
                id_of(id)
            } else {
                id.to_string()
            };
            format!("alive/{component}/{id}/*")
        }
        t => t.path(),
    };
    format!("{}/{path}", keys.prefix())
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
    matches!(
        (who, role),
        (Who::VehicleSim, Role::VehicleSim)
            | (Who::Planner, Role::Planner)
            | (Who::Recorder, Role::Recorder)
            | (Who::Operator, Role::Operator)
            | (Who::AnyPredictor, Role::Predictor(_))
            | (Who::NamedPredictor, Role::Predictor(_))
    )
}

/// What a robot id gains to name its replay sandbox: robot `spir` replays into
/// `auvms/spir-replay/**`.
pub const SANDBOX_SUFFIX: &str = "-replay";

/// The replay sandbox of a robot: `auvms/<robot>-replay/**`.
pub fn sandbox(keys: &Keys) -> String {
    format!("{}{SANDBOX_SUFFIX}/**", keys.prefix())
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
mod tests {
    use super::*;

    fn keys() -> Keys {
        Keys::new("spir").unwrap()
    }

    fn includes(patterns: &[String], key: &str) -> bool {
        // The patterns here use `*` for one chunk and a trailing `**` only.
        patterns.iter().any(|p| {
            let (p, tail) = match p.strip_suffix("/**") {
                Some(head) => (head, true),
                None => (p.as_str(), false),
            };
            let pc: Vec<&str> = p.split('/').collect();
            let kc: Vec<&str> = key.split('/').collect();
            if tail {
                kc.len() > pc.len() && pc.iter().zip(&kc).all(|(p, k)| *p == "*" || p == k)
            } else {
                kc.len() == pc.len() && pc.iter().zip(&kc).all(|(p, k)| *p == "*" || p == k)
            }
        })
    }

    #[test]
    fn only_the_planner_commands_the_arm_and_only_the_named_predictor_forecasts() {
        let k = keys();
        let cmd = k.arm_command();
        for role in Role::all(&["ar2".into(), "rogue".into()]) {
            let a = access(&k, &role);
            assert_eq!(
                includes(&a.publish, &cmd),
                matches!(role, Role::Planner | Role::Router),
                "{role:?}"
            );
            assert_eq!(
                includes(&a.publish, &k.forecast("ar2")),
                matches!(&role, Role::Router) || role == Role::Predictor("ar2".into()),
                "{role:?}"
            );
            assert_eq!(
                includes(&a.tokens, &k.alive("predictor", "ar2", 7)),
                matches!(&role, Role::Router) || role == Role::Predictor("ar2".into()),
                "{role:?}"
            );
            assert_eq!(
                includes(&a.query, &k.planner_switch()),
                matches!(role, Role::Operator | Role::Router),
                "{role:?}"
            );
            assert_eq!(
                includes(&a.serve, &k.planner_switch()),
                matches!(role, Role::Planner | Role::Router),
                "{role:?}"
            );
            assert_eq!(
                includes(&a.tokens, &k.alive("planner", "planner", 1)),
                matches!(role, Role::Planner | Role::Router),
                "{role:?}"
            );
        }
    }

    #[test]
    fn consumers_subscribe_and_the_viewer_only_subscribes() {
        let k = keys();
        let planner = access(&k, &Role::Planner);
        assert!(includes(&planner.subscribe, &k.vehicle_state()));
        assert!(includes(&planner.subscribe, &k.forecast("any")));
        assert!(includes(&planner.watch, &k.alive("predictor", "x", 3)));
        assert!(!includes(&planner.subscribe, &k.arm_command()));
        let sim = access(&k, &Role::VehicleSim);
        assert!(includes(&sim.subscribe, &k.arm_command()));
        assert!(includes(&sim.watch, &k.alive("planner", "planner", 3)));
        assert!(!includes(&sim.subscribe, &k.forecast("ar2")));
        let p = access(&k, &Role::Predictor("ar2".into()));
        assert!(includes(&p.subscribe, &k.disturbance()));
        assert!(!includes(&p.subscribe, &k.vehicle_state()));
        assert!(includes(&p.publish, &k.log("predictor", "ar2")));
        assert!(!includes(&p.publish, &k.log("predictor", "ar3")));
        let viewer = access(&k, &Role::Viewer);
        assert!(includes(&viewer.subscribe, &k.arm_command()));
        let live = |v: &[String]| v.iter().filter(|p| !p.contains("-replay/")).count();
        assert_eq!(live(&viewer.publish), 0);
        assert_eq!(live(&viewer.tokens), 0);
        assert_eq!(live(&viewer.serve) + live(&viewer.query), 0);
    }

    #[test]
    fn every_topic_on_the_bus_has_a_producer() {
        for t in templates() {
            let (producer, _, kind) = speakers(&t);
            assert_eq!(producer == Who::Nobody, kind == Kind::FilesOnly, "{t:?}");
        }
    }

    #[test]
    fn roles_parse_and_refuse_what_is_not_in_the_table() {
        for n in BASE_ROLES {
            assert_eq!(Role::parse(n).unwrap().cert_name(), n);
        }
        assert_eq!(
            Role::parse("predictor-ar2").unwrap(),
            Role::Predictor("ar2".into())
        );
        assert!(matches!(
            Role::parse("admin"),
            Err(AclError::UnknownRole(_))
        ));
        assert!(matches!(
            Role::parse("predictor-a/b"),
            Err(AclError::BadPredictorId { .. })
        ));
        assert!(Role::parse("predictor-").is_err());
    }

    #[test]
    fn the_configuration_has_one_subject_and_policy_per_role_and_unique_rule_ids() {
        let roles = Role::all(&["ar2".into()]);
        let v = access_control(&keys(), &roles);
        assert_eq!(v["default_permission"], "deny");
        assert_eq!(v["subjects"].as_array().unwrap().len(), roles.len());
        assert_eq!(v["policies"].as_array().unwrap().len(), roles.len());
        let ids: Vec<&str> = (v["rules"].as_array().unwrap())
            .iter()
            .map(|r| r["id"].as_str().unwrap())
            .collect();
        let mut unique = ids.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), ids.len());
        for r in v["rules"].as_array().unwrap() {
            assert!(!r["key_exprs"].as_array().unwrap().is_empty());
        }
    }
}
