//! The views a recording of `up` derives for Foxglove (the frames of every link, the arm's
//! scene, the target pose, the forecast path, the processes' log lines), read back by the
//! Python `mcap` library with every message checked against its channel's JSON Schema, and
//! the Foxglove layout, whose every topic must be a channel of such a recording.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::collections::{BTreeMap, BTreeSet};

/// Counts per topic and per schema, every message validated against its channel's schema.
const CHECK: &str = r#"
import json, sys, collections
import jsonschema
from mcap.reader import make_reader
topics = collections.Counter()
schemas = collections.Counter()
with open(sys.argv[1], "rb") as f:
    validators = {}
    for schema, channel, message in make_reader(f).iter_messages():
        topics[channel.topic] += 1
        if schema is None:
            continue
        if schema.id not in validators:
            s = json.loads(schema.data)
            # Every schema is self-contained (the viewer rules; tests/recording.rs checks
            # them all on a recorded session).
            assert "$ref" not in json.dumps(s), schema.name
            validators[schema.id] = jsonschema.Draft202012Validator(s)
        validators[schema.id].validate(json.loads(message.data))
        schemas[schema.name] += 1
print(json.dumps({"topics": topics, "schemas": schemas}))
"#;

/// The topic of a Foxglove message path: `"quoted topic".field...`.
fn path_topic(path: &str) -> String {
    let rest = path.strip_prefix('"').expect("a quoted topic");
    rest[..rest.find('"').expect("closing quote")].to_string()
}

/// Every topic the layout names: the 3D panel's topics, the plots' paths, the Log panel's.
pub(crate) fn layout_topics(layout: &serde_json::Value) -> BTreeSet<String> {
    let mut topics = BTreeSet::new();
    let panels = layout["configById"].as_object().expect("configById");
    for (id, config) in panels {
        if id.starts_with("3D!") {
            assert_eq!(config["followTf"], "map", "the display frame is map");
            topics.extend(config["topics"].as_object().unwrap().keys().cloned());
        } else if id.starts_with("Plot!") {
            for p in config["paths"].as_array().unwrap() {
                topics.insert(path_topic(p["value"].as_str().unwrap()));
            }
        } else if id.starts_with("RosOut!") {
            topics.insert(config["topicToRender"].as_str().unwrap().to_string());
        }
    }
    topics
}

#[test]
fn an_up_recording_has_the_scene_and_the_layout_names_only_its_channels() {
    let _any = common::parallel();
    let layout_text = std::fs::read_to_string(
        common::workspace_root().join("configs/foxglove/auvms-layout.json"),
    )
    .unwrap();
    let layout: serde_json::Value = serde_json::from_str(&layout_text).expect("the layout is JSON");
    let kinds: BTreeSet<&str> = layout["configById"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.split('!').next().unwrap())
        .collect();
    assert_eq!(kinds, BTreeSet::from(["3D", "Plot", "RosOut"]));
    // Every panel of the configuration is placed in the layout tree.
    let placed = layout["layout"].to_string();
    for id in layout["configById"].as_object().unwrap().keys() {
        assert!(placed.contains(&format!("\"{id}\"")), "{id} is not placed");
    }
    let plots = layout["configById"].to_string();
    for field in ["pos_error_mm", "ang_error_deg", ".nu[2]", ".steps[2]"] {
        assert!(plots.contains(field), "{field} plotted");
    }

    // The layout's robot and predictor are up's defaults (spir, ar2); the port is free and
    // scouting is off, so this run is alone on its session.
    let (_dir, rec, _) = common::recorded_in_temp("spir", "scene.mcap", "10");
    if !common::python_has("mcap, jsonschema", "pip install mcap jsonschema") {
        return;
    }
    let counts = common::python_json(CHECK, &[rec.to_str().unwrap()]);
    let topics: BTreeMap<String, u64> = serde_json::from_value(counts["topics"].clone()).unwrap();
    let schemas: BTreeMap<String, u64> = serde_json::from_value(counts["schemas"].clone()).unwrap();
    let n = |t: &str| topics.get(&format!("auvms/spir/{t}")).copied().unwrap_or(0);
    // 200 states: ten frames each (map, world, body, arm base, six links, end effector).
    assert_eq!(n("vehicle/state"), 200);
    assert_eq!(n("frames"), 2000);
    assert_eq!(schemas["foxglove.FrameTransform"], 2000);
    // The scene is attached to the frames: one update at the first state (the run's clock
    // covers 9.95 s, under the 10 s resend period).
    assert_eq!(n("scene"), 1);
    assert_eq!(schemas["foxglove.SceneUpdate"], 1);
    // One pose per target message.
    assert!(n("target") >= 10, "{topics:?}");
    assert_eq!(n("target-pose"), n("target"));
    // One path per forecast, but the one made after the last step (no state follows it).
    let (forecasts, paths) = (n("forecast/ar2"), n("forecast-path/ar2"));
    assert!(forecasts >= 200, "{topics:?}");
    assert!(
        paths + 1 >= forecasts && paths <= forecasts,
        "{paths} paths of {forecasts}"
    );
    assert_eq!(schemas["foxglove.PosesInFrame"], paths);
    // Each process's log lines on its own key, and each also as a foxglove.Log.
    let lines: u64 = topics
        .iter()
        .filter(|(t, _)| t.starts_with("auvms/spir/log/"))
        .map(|(_, c)| c)
        .sum();
    assert!(lines >= 1, "no log line recorded: {topics:?}");
    assert_eq!(schemas["LogLine"], lines);
    assert_eq!(n("logs"), lines);
    assert_eq!(schemas["foxglove.Log"], lines);
    // Every topic of the layout is a channel of the recording.
    for t in layout_topics(&layout) {
        assert!(
            topics.contains_key(&t),
            "the layout names {t}, not in the recording: {topics:?}"
        );
    }
}
