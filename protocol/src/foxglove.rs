//! Foxglove's messages in their published JSON form, the subset auvms writes:
//! `foxglove.FrameTransform` (the frames of the 3D panel), `foxglove.SceneUpdate` (the arm and
//! the hull, [`scene`]), `foxglove.PoseInFrame` and `foxglove.PosesInFrame` (the target and
//! the forecast path) and `foxglove.Log` ([`poses`]). The recorder derives them from the wire
//! messages so that a recording opened in Foxglove or Lichtblick shows the vehicle, the arm,
//! the target and the forecast; they are a file format only: no Zenoh key carries them. Every
//! schema is written by hand with the fields and types of Foxglove's published schema,
//! self-contained (no `$ref`, no arrays of arrays).

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

pub mod poses;
pub mod scene;

pub use poses::{
    log_schema, pose_in_frame_schema, poses_in_frame_schema, Log, LogLevel, Pose, PoseInFrame,
    PosesInFrame, LOG, POSES_IN_FRAME, POSE_IN_FRAME,
};
pub use scene::{
    scene_update_schema, Color, CubePrimitive, CylinderPrimitive, Duration, SceneEntity,
    SceneUpdate, SpherePrimitive, SCENE_UPDATE,
};

/// The schema name Foxglove recognises.
pub const FRAME_TRANSFORM: &str = "foxglove.FrameTransform";

/// The inertial frame {I}, north-east-down (the parent of the body and end-effector frames).
pub const FRAME_WORLD: &str = "world";
/// An east-north-up frame for viewers whose up is +z (Foxglove's 3D panel): the parent of
/// [`FRAME_WORLD`]; choose it as the display frame to see the scene upright.
pub const FRAME_MAP: &str = "map";
/// The vehicle body frame {B}.
pub const FRAME_BODY: &str = "body";
/// The end-effector frame {E}.
pub const FRAME_EE: &str = "end_effector";

/// A time, as Foxglove writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds, 0..=999,999,999.
    pub nsec: u32,
}

impl Time {
    /// From ns since the epoch (saturating at u32 seconds).
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A vector, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (the scalar part).
    pub w: f64,
}

/// The pose of `child_frame_id` in `parent_frame_id` at `timestamp`: a point `p` of the child
/// frame is `rotation * p + translation` in the parent frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// When.
    pub timestamp: Time,
    /// The parent frame.
    pub parent_frame_id: Cow<'static, str>,
    /// The child frame.
    pub child_frame_id: Cow<'static, str>,
    /// The child frame's origin in the parent frame, m.
    pub translation: Vector3,
    /// The child frame's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// The arm base frame {O} (the parent of `link1`).
pub const FRAME_ARM_BASE: &str = "arm_base";
/// The frames of the arm's links, `link1` .. `link6`: frame i of the DH table (the parent of
/// link i+1; `link6` is the parent of [`FRAME_EE`]).
pub const FRAME_LINKS: [&str; 6] = ["link1", "link2", "link3", "link4", "link5", "link6"];

/// Whether a schema name is one of Foxglove's (a message derived for viewers, not a wire
/// message).
pub fn is_foxglove_schema(name: &str) -> bool {
    name.starts_with("foxglove.")
}

/// The schema of a [`Time`] (Foxglove's `time`).
pub(crate) fn time_schema() -> serde_json::Value {
    serde_json::json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": { "type": "integer", "minimum": 0, "maximum": u32::MAX },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
        },
        "required": ["sec", "nsec"]
    })
}

/// The schema of a [`Vector3`].
pub(crate) fn vector3_schema() -> serde_json::Value {
    let number = || serde_json::json!({ "type": "number" });
    serde_json::json!({
        "title": "foxglove.Vector3",
        "type": "object",
        "properties": { "x": number(), "y": number(), "z": number() },
        "required": ["x", "y", "z"]
    })
}

/// The schema of a [`Quaternion`].
pub(crate) fn quaternion_schema() -> serde_json::Value {
    let number = || serde_json::json!({ "type": "number" });
    serde_json::json!({
        "title": "foxglove.Quaternion",
        "type": "object",
        "properties": { "x": number(), "y": number(), "z": number(), "w": number() },
        "required": ["x", "y", "z", "w"]
    })
}

/// The JSON Schema of a Foxglove message auvms writes, by schema name.
pub fn schema_of(name: &str) -> Option<serde_json::Value> {
    Some(match name {
        FRAME_TRANSFORM => frame_transform_schema(),
        SCENE_UPDATE => scene_update_schema(),
        POSE_IN_FRAME => pose_in_frame_schema(),
        POSES_IN_FRAME => poses_in_frame_schema(),
        LOG => log_schema(),
        _ => return None,
    })
}

/// The JSON Schema of [`FrameTransform`] (the fields and types of Foxglove's published schema).
pub fn frame_transform_schema() -> serde_json::Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": FRAME_TRANSFORM,
        "description": "The pose of a child frame in its parent frame: translation, then rotation.",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "parent_frame_id": { "type": "string" },
            "child_frame_id": { "type": "string" },
            "translation": vector3_schema(),
            "rotation": quaternion_schema()
        },
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_splits_ns() {
        assert_eq!(Time::from_ns(3_000_000_007), Time { sec: 3, nsec: 7 });
    }

    /// Checks `value` against the parts of `schema` these hand-written schemas use (type,
    /// properties, required, items, minimum, maximum, const, oneOf), and that the schema has no
    /// `$ref` and no array whose items are arrays.
    fn conforms(schema: &serde_json::Value, value: &serde_json::Value, at: &str) {
        use serde_json::Value;
        assert!(schema.get("$ref").is_none(), "{at}: $ref");
        if let Some(t) = schema.get("type").and_then(Value::as_str) {
            let ok = match t {
                "object" => value.is_object(),
                "array" => value.is_array(),
                "string" => value.is_string(),
                "number" => value.is_number(),
                "integer" => value.is_u64() || value.is_i64(),
                "boolean" => value.is_boolean(),
                other => panic!("{at}: type {other}"),
            };
            assert!(ok, "{at}: {value} is not {t}");
        }
        if let (Some(min), Some(v)) = (schema.get("minimum"), value.as_f64()) {
            assert!(v >= min.as_f64().unwrap_or(f64::MIN), "{at}: {v} < {min}");
        }
        if let (Some(max), Some(v)) = (schema.get("maximum"), value.as_f64()) {
            assert!(v <= max.as_f64().unwrap_or(f64::MAX), "{at}: {v} > {max}");
        }
        if let Some(c) = schema.get("const") {
            assert_eq!(c, value, "{at}");
        }
        if let Some(options) = schema.get("oneOf").and_then(Value::as_array) {
            let matching = options.iter().filter(|o| o.get("const") == Some(value));
            assert_eq!(matching.count(), 1, "{at}: {value} matches one option");
        }
        if let Some(required) = schema.get("required").and_then(Value::as_array) {
            for r in required {
                let r = r.as_str().unwrap_or_default();
                assert!(value.get(r).is_some(), "{at}: {r} missing from {value}");
            }
        }
        if let Some(props) = schema.get("properties").and_then(Value::as_object) {
            for (name, s) in props {
                if let Some(v) = value.get(name) {
                    conforms(s, v, &format!("{at}.{name}"));
                }
            }
        }
        if let Some(items) = schema.get("items") {
            assert_ne!(
                items.get("type"),
                Some(&Value::from("array")),
                "{at}: array of arrays"
            );
            for (i, v) in value.as_array().into_iter().flatten().enumerate() {
                conforms(items, v, &format!("{at}[{i}]"));
            }
        }
    }

    #[test]
    fn foxglove_messages_conform_to_their_hand_written_schemas() {
        let t = Time::from_ns(1_000_000_002);
        let color = Color {
            r: 0.1,
            g: 0.2,
            b: 0.3,
            a: 1.0,
        };
        let size = Vector3 {
            x: 0.1,
            y: 0.2,
            z: 0.3,
        };
        let mut entity = SceneEntity::attached(t, FRAME_BODY.into(), "hull".into());
        entity.cubes.push(CubePrimitive {
            pose: Pose::IDENTITY,
            size,
            color,
        });
        entity.spheres.push(SpherePrimitive {
            pose: Pose::IDENTITY,
            size,
            color,
        });
        entity.cylinders.push(CylinderPrimitive {
            pose: Pose::IDENTITY,
            size,
            bottom_scale: 1.0,
            top_scale: 1.0,
            color,
        });
        let scene = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![entity],
        };
        let pose = PoseInFrame {
            timestamp: t,
            frame_id: FRAME_WORLD.into(),
            pose: Pose::IDENTITY,
        };
        let path = PosesInFrame {
            timestamp: t,
            frame_id: FRAME_WORLD.into(),
            poses: vec![Pose::IDENTITY; 3],
        };
        let log = Log {
            timestamp: t,
            level: LogLevel::Warning,
            message: "m".into(),
            name: "planner/p".into(),
            file: "f.rs".into(),
            line: 7,
        };
        let frame = FrameTransform {
            timestamp: t,
            parent_frame_id: FRAME_MAP.into(),
            child_frame_id: FRAME_WORLD.into(),
            translation: size,
            rotation: Pose::IDENTITY.orientation,
        };
        let samples = [
            (SCENE_UPDATE, serde_json::to_value(&scene)),
            (POSE_IN_FRAME, serde_json::to_value(&pose)),
            (POSES_IN_FRAME, serde_json::to_value(&path)),
            (LOG, serde_json::to_value(&log)),
            (FRAME_TRANSFORM, serde_json::to_value(&frame)),
        ];
        for (name, value) in samples {
            let schema = schema_of(name).unwrap_or_default();
            assert_eq!(schema["title"], name);
            conforms(&schema, &value.unwrap_or_default(), name);
            assert!(is_foxglove_schema(name));
        }
        assert_eq!(serde_json::to_value(&log).unwrap_or_default()["level"], 3);
        assert!(schema_of("VehicleState").is_none());
    }
}
