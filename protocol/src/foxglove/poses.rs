//! `foxglove.PoseInFrame`, `foxglove.PosesInFrame` and `foxglove.Log` in Foxglove's published
//! JSON form, with hand-written JSON Schemas.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

use super::scene::pose_schema;
use super::{quaternion_schema, time_schema, vector3_schema, Quaternion, Time, Vector3};

/// The schema name of [`PoseInFrame`].
pub const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
/// The schema name of [`PosesInFrame`].
pub const POSES_IN_FRAME: &str = "foxglove.PosesInFrame";
/// The schema name of [`Log`].
pub const LOG: &str = "foxglove.Log";

/// A position and an orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation (a unit quaternion).
    pub orientation: Quaternion,
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Self = Self {
        position: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
    };
}

/// A pose in a frame at a time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInFrame {
    /// When.
    pub timestamp: Time,
    /// The frame the pose is given in.
    pub frame_id: Cow<'static, str>,
    /// The pose.
    pub pose: Pose,
}

/// A sequence of poses in a frame at a time (a path).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PosesInFrame {
    /// When.
    pub timestamp: Time,
    /// The frame the poses are given in.
    pub frame_id: Cow<'static, str>,
    /// The poses.
    pub poses: Vec<Pose>,
}

/// The level of a [`Log`] line, as Foxglove numbers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum LogLevel {
    /// Unknown.
    Unknown = 0,
    /// Debug (and trace).
    Debug = 1,
    /// Info.
    Info = 2,
    /// Warning.
    Warning = 3,
    /// Error.
    Error = 4,
    /// Fatal.
    Fatal = 5,
}

impl Serialize for LogLevel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(*self as u8)
    }
}

impl<'de> Deserialize<'de> for LogLevel {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(match u8::deserialize(d)? {
            1 => Self::Debug,
            2 => Self::Info,
            3 => Self::Warning,
            4 => Self::Error,
            5 => Self::Fatal,
            _ => Self::Unknown,
        })
    }
}

/// A log line, for Foxglove's Log panel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    /// When.
    pub timestamp: Time,
    /// Level.
    pub level: LogLevel,
    /// The message.
    pub message: String,
    /// The process or node that logged it.
    pub name: String,
    /// The source file (empty if unknown).
    pub file: String,
    /// The line in the file (0 if unknown).
    pub line: u32,
}

/// The JSON Schema of [`PoseInFrame`].
pub fn pose_in_frame_schema() -> serde_json::Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": POSE_IN_FRAME,
        "description": "A timestamped pose in a frame.",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "frame_id": { "type": "string" },
            "pose": pose_schema()
        },
        "required": ["timestamp", "frame_id", "pose"]
    })
}

/// The JSON Schema of [`PosesInFrame`].
pub fn poses_in_frame_schema() -> serde_json::Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": POSES_IN_FRAME,
        "description": "An array of timestamped poses in a frame.",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "frame_id": { "type": "string" },
            "poses": {
                "type": "array",
                "items": {
                    "title": "foxglove.Pose",
                    "type": "object",
                    "properties": {
                        "position": vector3_schema(),
                        "orientation": quaternion_schema()
                    },
                    "required": ["position", "orientation"]
                }
            }
        },
        "required": ["timestamp", "frame_id", "poses"]
    })
}

/// The JSON Schema of [`Log`].
pub fn log_schema() -> serde_json::Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": LOG,
        "description": "A log message.",
        "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "level": {
                "title": "foxglove.LogLevel",
                "description": "Log level: 0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL (one integer type, as every viewer parses it)",
                "type": "integer",
                "minimum": 0,
                "maximum": 5
            },
            "message": { "type": "string" },
            "name": { "type": "string" },
            "file": { "type": "string" },
            "line": { "type": "integer", "minimum": 0, "maximum": 4_294_967_295_u32 }
        },
        "required": ["timestamp", "level", "message", "name", "file", "line"]
    })
}
