//! Every schema follows the viewer rules (no `$ref`, no arrays of arrays, no type unions,
//! integers within 2^53, a `{sec, nsec}` stamp), a Foxglove-style viewer makes a definition
//! of every field of every message type out of it, and version-1 messages are still read.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::viewer;

use protocol::*;
use serde_json::{json, Value};

use crate::examples;

use examples::{examples, header, R};

#[test]
fn every_schema_follows_the_viewer_rules() {
    let all = schemas();
    assert_eq!(all.len(), MESSAGE_TYPES.len());
    for (name, schema) in &all {
        let breaches = viewer_rule_violations(schema);
        assert!(breaches.is_empty(), "{name}: {breaches:#?}");
        let stamp = &schema["properties"]["header"]["properties"]["stamp"];
        assert_eq!(
            stamp["type"], "object",
            "{name}: header.stamp is {{sec, nsec}}"
        );
        assert!(
            stamp["properties"]["sec"].is_object() && stamp["properties"]["nsec"].is_object(),
            "{name}"
        );
    }
}

#[test]
fn a_viewer_defines_every_field_of_every_message_type() {
    let examples = examples();
    let mut covered: Vec<&str> = examples.iter().map(|(n, _)| *n).collect();
    covered.sort();
    let mut types = MESSAGE_TYPES.to_vec();
    types.sort();
    assert_eq!(covered, types, "an example of every message type");
    for (name, message) in &examples {
        let schema = schema_of(name).unwrap();
        let defs = viewer::message_definition(&schema).unwrap_or_else(|e| panic!("{name}: {e}"));
        let missing = viewer::undescribed_fields(&defs, message);
        assert!(missing.is_empty(), "{name}: {missing:#?}");
        // And the check can fail: a field the schema does not have is found.
        let mut extra = message.clone();
        extra["surprise"] = json!(1);
        assert_eq!(viewer::undescribed_fields(&defs, &extra).len(), 1);
    }
}

#[test]
fn the_viewer_rule_of_the_test_refuses_what_viewers_refuse() {
    for bad in [
        json!({"type": "object", "properties": {"a": {"$ref": "#/$defs/A"}}}),
        json!({"type": "object", "properties": {"a": {"type": ["array", "null"], "items": {"type": "number"}}}}),
        json!({"type": "object", "properties": {"a": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}}}),
    ] {
        assert!(viewer::message_definition(&bad).is_err(), "{bad}");
    }
}

#[test]
fn the_wire_has_a_viewer_stamp_flat_rotations_and_tables_and_no_nulls() {
    let ex = examples();
    let get = |n: &str| ex.iter().find(|(t, _)| *t == n).unwrap().1.clone();
    let state = get("VehicleState");
    assert_eq!(
        state["header"]["stamp"],
        json!({"sec": 1_765_000_000u32, "nsec": 123_456_789u32})
    );
    assert!(state["header"].get("stamp_ns").is_none());
    assert_eq!(
        state["vehicle_rotation"],
        json!([1.0, 0.0, 0.0, 0.0, 0.5, -0.5, 0.0, 0.5, 0.5])
    );
    let f = get("Forecast");
    assert_eq!(f["row_len"], 6);
    assert_eq!(f["steps"].as_array().unwrap().len(), 12);
    let empty = Disturbance {
        header: header(0),
        sample_step: None,
        sample_t_secs: None,
        nu: None,
    };
    let text = String::from_utf8(encode(&empty)).unwrap();
    assert!(!text.contains("null") && !text.contains("nu"), "{text}");
    assert_eq!(decode::<Disturbance>(text.as_bytes()).unwrap(), empty);
}

#[test]
fn a_forecast_of_another_row_length_or_a_ragged_table_is_refused() {
    let mut f = get_forecast();
    f["row_len"] = json!(5);
    assert!(matches!(
        decode::<Forecast>(f.to_string().as_bytes()),
        Err(DecodeError::Malformed(_))
    ));
    let mut f = get_forecast();
    f["steps"].as_array_mut().unwrap().pop();
    assert!(matches!(
        decode::<Forecast>(f.to_string().as_bytes()),
        Err(DecodeError::Malformed(_))
    ));
    let mut f = get_forecast();
    f["header"]["incarnation"] = json!(MAX_SAFE_INTEGER + 1);
    assert!(matches!(
        decode::<Forecast>(f.to_string().as_bytes()),
        Err(DecodeError::Invalid(_))
    ));
}

fn get_forecast() -> Value {
    examples()
        .into_iter()
        .find(|(t, _)| *t == "Forecast")
        .unwrap()
        .1
}

/// Version-1 messages, as recordings of that version hold them.
const V1_STATE: &str = r#"{"header":{"schema":1,"k":4,"stamp_ns":1765000000200000000,"source":"sim","incarnation":12345678901234567890,"seq":4},"t_secs":0.2,"q_rad":[0,0.1,0.2,0.3,0.4,0.5],"vehicle_position_m":[1,2,3],"vehicle_rotation":[[1,0,0],[0,0.5,-0.5],[0,0.5,0.5]],"vehicle_eta":[1,2,3,0,0,0],"arm_stopped":false}"#;
const V1_DISTURBANCE: &str = r#"{"header":{"schema":1,"k":0,"stamp_ns":5,"source":"sim","incarnation":7,"seq":0},"sample_step":null,"sample_t_secs":null,"nu":null}"#;
const V1_FORECAST: &str = r#"{"header":{"schema":1,"k":4,"stamp_ns":5,"source":"ar2","incarnation":7,"seq":3},"model":"ar2","start_step":4,"dt_secs":0.05,"steps":[[1,2,3,4,5,6],[7,8,9,10,11,12]]}"#;
const V1_STATUS: &str = r#"{"header":{"schema":1,"k":4,"stamp_ns":5,"source":"planner","incarnation":7,"seq":3},"horizon":3,"selected_source":"ar2","used_source":"ar2","fallback":false,"forecast_shift_steps":0,"plan_source":"active-set","primary_status":"solved","iterations":2,"solve_time_us":1.5,"step_time_us":3.0,"steps":5,"fallback_ticks":0,"safe_stops":0,"dropped":{"malformed":0,"schema_version":0,"non_finite":0,"stale_sequence":0,"short_forecast":0,"invalid":0}}"#;

#[test]
fn version_one_messages_are_read_by_upgrading_them() {
    // Today's decoder refuses them as another version...
    assert_eq!(
        decode::<Forecast>(V1_FORECAST.as_bytes()),
        Err(DecodeError::SchemaVersion { got: 1 })
    );
    // ...the recording reader upgrades them.
    let f: Forecast = decode_recorded(V1_FORECAST.as_bytes()).unwrap();
    assert_eq!(
        f.steps,
        vec![
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            [7.0, 8.0, 9.0, 10.0, 11.0, 12.0]
        ]
    );
    assert_eq!(f.header.schema, SCHEMA_VERSION);
    assert_eq!(f.header.stamp_ns, 5);
    let d: Disturbance = decode_recorded(V1_DISTURBANCE.as_bytes()).unwrap();
    assert_eq!((d.sample_step, d.nu), (None, None));
    let s: PlannerStatus = decode_recorded(V1_STATUS.as_bytes()).unwrap();
    assert_eq!(s.guard_trips, 0);
    // A version-1 incarnation past 2^53 keeps its low 53 bits.
    let v: VehicleState = decode_recorded(V1_STATE.as_bytes()).unwrap();
    assert_eq!(
        v.header.incarnation,
        12_345_678_901_234_567_890 & MAX_SAFE_INTEGER
    );
    let state = V1_STATE.replace("12345678901234567890", "99");
    let v: VehicleState = decode_recorded(state.as_bytes()).unwrap();
    assert_eq!(v.header.incarnation, 99);
    assert_eq!(v.vehicle_rotation, R);
    assert_eq!(v.header.stamp_ns, 1_765_000_000_200_000_000);
    // The upgraded bytes are today's message, byte for byte what today's encoder writes.
    let up = upgrade_payload("VehicleState", state.as_bytes()).unwrap();
    assert_eq!(up.as_ref(), encode(&v).as_slice());
    // Today's messages pass through untouched.
    let now = encode(&v);
    assert!(matches!(
        upgrade_payload("VehicleState", &now).unwrap(),
        std::borrow::Cow::Borrowed(_)
    ));
}

#[test]
fn version_two_messages_are_read_by_upgrading_them() {
    // A version-2 planner status: no forecast_use, no counters of fresh, re-anchored and
    // shifted steps; how its forecast was made follows from `fallback` and the shift.
    let examples = examples();
    let (_, today) = examples
        .iter()
        .find(|(name, _)| *name == "PlannerStatus")
        .expect("a PlannerStatus example");
    for (fallback, shift, want) in [
        (false, 0, "fresh"),
        (false, 1, "shifted"),
        (true, 0, "fallback"),
    ] {
        let mut v2 = today.clone();
        let msg = v2.as_object_mut().unwrap();
        for field in [
            "forecast_use",
            "fresh_ticks",
            "reanchored_ticks",
            "shifted_ticks",
        ] {
            msg.remove(field);
        }
        msg.insert("fallback".into(), fallback.into());
        msg.insert("forecast_shift_steps".into(), shift.into());
        msg["header"]["schema"] = 2.into();
        let bytes = serde_json::to_vec(&v2).unwrap();
        assert_eq!(
            decode::<PlannerStatus>(&bytes),
            Err(DecodeError::SchemaVersion { got: 2 })
        );
        let s: PlannerStatus = decode_recorded(&bytes).unwrap();
        assert_eq!(s.forecast_use, want);
        assert_eq!(
            (s.fresh_ticks, s.reanchored_ticks, s.shifted_ticks),
            (0, 0, 0)
        );
        assert_eq!(s.header.schema, SCHEMA_VERSION);
    }
    // A version-2 forecast has no recursion: read as one without a model.
    let mut f2 = get_forecast();
    f2["header"]["schema"] = 2.into();
    f2.as_object_mut().unwrap().remove("recursion");
    let f: Forecast = decode_recorded(&serde_json::to_vec(&f2).unwrap()).unwrap();
    assert_eq!(f.recursion, None);
}

#[test]
fn every_derived_foxglove_schema_follows_the_viewer_rules() {
    use protocol::foxglove::*;
    for name in [
        FRAME_TRANSFORM,
        SCENE_UPDATE,
        POSE_IN_FRAME,
        POSES_IN_FRAME,
        LOG,
    ] {
        let schema = schema_of(name).unwrap_or_else(|| panic!("{name}"));
        let breaches = viewer_rule_violations(&schema);
        assert!(breaches.is_empty(), "{name}: {breaches:#?}");
        viewer::message_definition(&schema).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}
