//! `foxglove.FrameTransform`, the message Foxglove's 3D panel reads frames from, in its
//! published JSON form. The recorder writes these (derived from each `vehicle/state`) so that
//! a recording opened in Foxglove shows the vehicle body and the end effector in the inertial
//! frame. They are a file format only: no Zenoh key carries them.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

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

/// The JSON Schema of [`FrameTransform`] (the fields and types of Foxglove's published schema).
pub fn frame_transform_schema() -> serde_json::Value {
    let number = || serde_json::json!({ "type": "number" });
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": FRAME_TRANSFORM,
        "description": "The pose of a child frame in its parent frame: translation, then rotation.",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object",
                "title": "time",
                "properties": {
                    "sec": { "type": "integer", "minimum": 0, "maximum": u32::MAX },
                    "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
                },
                "required": ["sec", "nsec"]
            },
            "parent_frame_id": { "type": "string" },
            "child_frame_id": { "type": "string" },
            "translation": {
                "title": "foxglove.Vector3",
                "type": "object",
                "properties": { "x": number(), "y": number(), "z": number() },
                "required": ["x", "y", "z"]
            },
            "rotation": {
                "title": "foxglove.Quaternion",
                "type": "object",
                "properties": { "x": number(), "y": number(), "z": number(), "w": number() },
                "required": ["x", "y", "z", "w"]
            }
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
}
