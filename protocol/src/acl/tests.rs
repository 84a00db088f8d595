//! The access control's rules, role by role.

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
            matches!(role, Role::Planner | Role::Router | Role::Onboard),
            "{role:?}"
        );
        assert_eq!(
            includes(&a.publish, &k.forecast("ar2")),
            matches!(&role, Role::Router | Role::Onboard) || role == Role::Predictor("ar2".into()),
            "{role:?}"
        );
        assert_eq!(
            includes(&a.tokens, &k.alive("predictor", "ar2", 7)),
            matches!(&role, Role::Router | Role::Onboard) || role == Role::Predictor("ar2".into()),
            "{role:?}"
        );
        assert_eq!(
            includes(&a.query, &k.planner_switch()),
            matches!(role, Role::Operator | Role::Router),
            "{role:?}"
        );
        assert_eq!(
            includes(&a.serve, &k.planner_switch()),
            matches!(role, Role::Planner | Role::Router | Role::Onboard),
            "{role:?}"
        );
        assert_eq!(
            includes(&a.tokens, &k.alive("planner", "planner", 1)),
            matches!(role, Role::Planner | Role::Router | Role::Onboard),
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
        // The live view holds the viewer's certificate: nobody may speak as it.
        let silent = matches!(
            t,
            Topic::Log { component, .. } | Topic::Alive { component, .. }
                if component_speakers(Component::parse(component).unwrap()).speaker == Who::Nobody
        );
        assert_eq!(
            producer == Who::Nobody,
            kind == Kind::FilesOnly || silent,
            "{t:?}"
        );
    }
}

#[test]
fn every_kind_of_process_holds_a_certificate_the_tether_has_and_speaks_as_itself() {
    for c in Component::ALL {
        let role = Role::of_component(c, "p");
        assert!(
            Role::BASE.contains(&role) || role == Role::Predictor("p".into()),
            "{c}: {role:?}"
        );
        // Whoever may speak as the kind is the role its processes hold.
        let speaker = component_speakers(c).speaker;
        assert!(
            speaker == Who::Nobody || is(speaker, &role),
            "{c}: {speaker:?}"
        );
        // Its token and log lines are rows of the rules.
        for t in [
            Topic::Log {
                component: c.as_str(),
                id: "*",
            },
            Topic::Alive {
                component: c.as_str(),
                id: "*",
                incarnation: 0,
            },
        ] {
            assert!(templates().contains(&t), "{t:?}");
        }
    }
    assert_eq!(
        speakers(&Topic::Alive {
            component: "nosuch",
            id: "x",
            incarnation: 1
        }),
        (Who::Nobody, &[][..], Kind::Token)
    );
}

/// The `access_control` section of configs/zenoh/secure/router.json5 (generated by `auvms acl
/// --router` with the predictors ar2 and topside; tests/zenoh_configs.rs regenerates the
/// whole file): the rules are byte for byte what the generator makes.
#[test]
fn the_rules_are_those_of_the_shipped_router_configuration() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/zenoh/secure/router.json5"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let json: String = (text.lines())
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    let shipped: Value = serde_json::from_str(&json).unwrap();
    let roles = Role::all(&["ar2".into(), "topside".into()]);
    let made = access_control(&keys(), &roles);
    let pretty = |v: &Value| serde_json::to_string_pretty(v).unwrap();
    assert_eq!(pretty(&shipped["access_control"]), pretty(&made));
}

#[test]
fn roles_parse_and_refuse_what_is_not_in_the_table() {
    let names: Vec<String> = Role::BASE.iter().map(Role::cert_name).collect();
    assert_eq!(
        names,
        [
            "vehicle-sim",
            "planner",
            "recorder",
            "router",
            "operator",
            "viewer",
            "vehicle-mavlink",
            "arm-sim",
            "arm-reach",
            "ros2",
            "onboard"
        ],
        "the certificates' names and their order (the rules' order) are on the wire"
    );
    for n in &names {
        assert_eq!(Role::parse(n).unwrap().cert_name(), *n);
    }
    assert_eq!(
        Role::parse("admin").unwrap_err().to_string(),
        "'admin' is not a role of the key table: the roles are vehicle-sim, planner, recorder, \
         router, operator, viewer, vehicle-mavlink, arm-sim, arm-reach, ros2, onboard and \
         predictor-<id>"
    );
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

/// The composed onboard process's one certificate may do what each of its components may (the
/// vehicle sources, the planner, any predictor), its own log lines, and nothing more.
#[test]
fn the_onboard_role_is_the_union_of_its_components_and_no_more() {
    let k = keys();
    let onboard = access(&k, &Role::Onboard);
    let parts = [
        Role::VehicleSim,
        Role::VehicleMavlink,
        Role::Planner,
        Role::Predictor("ar2".into()),
        Role::Predictor("fast".into()),
    ];
    let union = |f: fn(&Access) -> &Vec<String>| -> Vec<String> {
        let mut v: Vec<String> = parts
            .iter()
            .flat_map(|r| f(&access(&k, r)).clone())
            .collect();
        v.sort();
        v.dedup();
        v
    };
    type Field = fn(&Access) -> &Vec<String>;
    let fields: [(&str, Field); 6] = [
        ("publish", |a| &a.publish),
        ("subscribe", |a| &a.subscribe),
        ("tokens", |a| &a.tokens),
        ("watch", |a| &a.watch),
        ("serve", |a| &a.serve),
        ("query", |a| &a.query),
    ];
    for (name, f) in fields {
        let mine = f(&onboard);
        // Everything a component may do, the onboard process may.
        for key in union(f) {
            let concrete = key.replace("/**", "/x").replace('*', "ar2");
            assert!(includes(mine, &concrete), "{name}: {key} missing");
        }
        // And nothing else: each of its patterns is a component's, with `*` for the
        // predictor's id, or its own log lines and token.
        for key in mine {
            let theirs = union(f);
            let own_log =
                key == &k.pattern(&Topic::Log {
                    component: "onboard",
                    id: "*",
                }) || key == &k.alive_of("onboard", "*");
            let any_id = theirs.contains(&key.replace("/*", "/ar2"))
                || theirs.iter().any(|t| t.replace("/ar2", "/*") == *key);
            assert!(
                theirs.contains(key) || own_log || any_id,
                "{name}: {key} is more"
            );
        }
    }
    assert!(
        !includes(&onboard.publish, &k.arm_joints()),
        "the arm drivers stay apart"
    );
    assert!(!includes(&onboard.publish, &k.recorder_status()));
}
