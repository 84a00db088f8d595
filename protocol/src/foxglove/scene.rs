//! `foxglove.SceneUpdate` and the primitives auvms draws with (cubes, spheres, cylinders), in
//! Foxglove's published JSON form, and a hand-written JSON Schema of that subset.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

use super::{quaternion_schema, time_schema, vector3_schema, Pose, Time, Vector3};

/// The schema name Foxglove recognises.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";

/// A length of time, as Foxglove writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0..=999,999,999.
    pub nsec: u32,
}

/// A colour, each channel 0..=1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha (1: opaque).
    pub a: f64,
}

/// A box: its centre and orientation in the entity's frame, and its size along each axis, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CubePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Size along x, y and z, m.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A sphere or ellipsoid: its centre and orientation, and its diameters along each axis, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpherePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Diameter along x, y and z, m.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A cylinder (or truncated cone) whose axis is the z axis of its pose, centred on it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CylinderPrimitive {
    /// Centre and orientation (the flat faces are perpendicular to its z axis).
    pub pose: Pose,
    /// Size of its bounding box, m (z: its length).
    pub size: Vector3,
    /// Ratio of the bottom face's diameter to the bounding box's, 0..=1.
    pub bottom_scale: f64,
    /// Ratio of the top face's diameter to the bounding box's, 0..=1.
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// A visual element of the scene: primitives that share one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    /// When.
    pub timestamp: Time,
    /// The frame the primitives are given in.
    pub frame_id: Cow<'static, str>,
    /// Its id: an entity replaces any earlier one of the same id on the same topic.
    pub id: String,
    /// How long it stays after `timestamp`; zero: until replaced or deleted.
    pub lifetime: Duration,
    /// Whether it moves with its frame when the frame moves (true: it is attached to it).
    pub frame_locked: bool,
    /// Key-value metadata (none written).
    pub metadata: Vec<serde_json::Value>,
    /// Arrow primitives (none written).
    pub arrows: Vec<serde_json::Value>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres.
    pub spheres: Vec<SpherePrimitive>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// Line primitives (none written).
    pub lines: Vec<serde_json::Value>,
    /// Triangle lists (none written).
    pub triangles: Vec<serde_json::Value>,
    /// Texts (none written).
    pub texts: Vec<serde_json::Value>,
    /// Models (none written).
    pub models: Vec<serde_json::Value>,
}

impl SceneEntity {
    /// An entity in `frame_id` attached to it, forever, with no primitives yet.
    pub fn attached(timestamp: Time, frame_id: Cow<'static, str>, id: String) -> Self {
        Self {
            timestamp,
            frame_id,
            id,
            lifetime: Duration::default(),
            frame_locked: true,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// An update of the scene: entities to delete (none written), entities to add or replace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneUpdate {
    /// Deletions (none written).
    pub deletions: Vec<serde_json::Value>,
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}

/// The schema of a [`Pose`].
pub(crate) fn pose_schema() -> serde_json::Value {
    serde_json::json!({
        "title": "foxglove.Pose",
        "type": "object",
        "properties": { "position": vector3_schema(), "orientation": quaternion_schema() },
        "required": ["position", "orientation"]
    })
}

fn color_schema() -> serde_json::Value {
    let channel = || serde_json::json!({ "type": "number", "minimum": 0, "maximum": 1 });
    serde_json::json!({
        "title": "foxglove.Color",
        "type": "object",
        "properties": { "r": channel(), "g": channel(), "b": channel(), "a": channel() },
        "required": ["r", "g", "b", "a"]
    })
}

/// A primitive of `pose`, `size`, `color` (and `extra` properties, all required).
fn primitive_schema(title: &str, extra: &[(&str, serde_json::Value)]) -> serde_json::Value {
    let mut properties = serde_json::Map::new();
    properties.insert("pose".into(), pose_schema());
    properties.insert("size".into(), vector3_schema());
    properties.insert("color".into(), color_schema());
    let mut required = vec!["pose", "size", "color"];
    for (name, schema) in extra {
        properties.insert((*name).into(), schema.clone());
        required.push(name);
    }
    serde_json::json!({
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required
    })
}

/// The JSON Schema of [`SceneUpdate`]: the fields and types of Foxglove's published
/// `foxglove.SceneUpdate`, with the primitives auvms draws (cubes, spheres, cylinders) in full
/// and the others as arrays of objects (auvms writes them empty).
pub fn scene_update_schema() -> serde_json::Value {
    let other = |title: &str| {
        serde_json::json!({
            "type": "array",
            "description": format!("{title} (auvms writes none)"),
            "items": { "type": "object", "properties": {} }
        })
    };
    let array = |items: serde_json::Value| serde_json::json!({ "type": "array", "items": items });
    let scale = || serde_json::json!({ "type": "number", "minimum": 0, "maximum": 1 });
    let entity = serde_json::json!({
        "title": "foxglove.SceneEntity",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "frame_id": { "type": "string" },
            "id": { "type": "string" },
            "lifetime": {
                "title": "duration",
                "type": "object",
                "properties": {
                    "sec": { "type": "integer", "minimum": i32::MIN, "maximum": i32::MAX },
                    "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
                },
                "required": ["sec", "nsec"]
            },
            "frame_locked": { "type": "boolean" },
            "metadata": other("foxglove.KeyValuePair"),
            "arrows": other("foxglove.ArrowPrimitive"),
            "cubes": array(primitive_schema("foxglove.CubePrimitive", &[])),
            "spheres": array(primitive_schema("foxglove.SpherePrimitive", &[])),
            "cylinders": array(primitive_schema(
                "foxglove.CylinderPrimitive",
                &[("bottom_scale", scale()), ("top_scale", scale())],
            )),
            "lines": other("foxglove.LinePrimitive"),
            "triangles": other("foxglove.TriangleListPrimitive"),
            "texts": other("foxglove.TextPrimitive"),
            "models": other("foxglove.ModelPrimitive")
        },
        "required": [
            "timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
            "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"
        ]
    });
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SCENE_UPDATE,
        "description": "An update to the entities displayed in a 3D scene.",
        "type": "object",
        "properties": {
            "deletions": other("foxglove.SceneEntityDeletion"),
            "entities": array(entity)
        },
        "required": ["deletions", "entities"]
    })
}
