//! The task's reference (`task/reference`): what the planner tracks at a step, the poses it
//! plans the horizon on, and the task's whole geometry, so that a recording holds everything
//! needed to check the task's metrics.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::{DecodeError, Header, Rotation, Validate};

/// The most preview poses a reference carries (the MPC's longest horizon).
pub const MAX_PREVIEW: usize = 200;

/// The pile, the patch, the path and what cleans, in the units of the scenario's `[task]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskGeometry {
    /// The task: `pile-raster`.
    pub kind: String,
    /// Where the pile's axis (parallel to z) crosses the horizontal plane, `[x, y]` in {I}, m.
    pub pile_axis_m: [f64; 2],
    /// The pile's radius, m.
    pub pile_radius_m: f64,
    /// The patch centre's azimuth around the axis, from x towards y, deg.
    pub patch_azimuth_deg: f64,
    /// The patch centre's z in {I} (down), m.
    pub patch_centre_z_m: f64,
    /// The patch's width around the pile, deg.
    pub patch_arc_deg: f64,
    /// The patch's height, m.
    pub patch_height_m: f64,
    /// The tool point's distance from the surface, m.
    pub standoff_m: f64,
    /// The end-effector axis that is the tool's: `x`, `y` or `z`.
    pub tool_axis: String,
    /// Distance between lanes, m.
    pub lane_spacing_m: f64,
    /// The tool point's speed along the path, m/s.
    pub speed_m_s: f64,
    /// The jet's radius on the surface, m.
    pub jet_radius_m: f64,
    /// The largest stand-off error at which the jet cleans, m.
    pub standoff_tol_m: f64,
    /// The largest tool-axis angle error at which the jet cleans, deg.
    pub angle_tol_deg: f64,
    /// Whether the rotation about the tool axis is free.
    pub free_rotation: bool,
}

/// One reference pose of the tool.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ToolPose {
    /// The tool point in {I}, m.
    pub position_m: [f64; 3],
    /// The tool axis in {I}, a unit vector.
    pub axis: [f64; 3],
}

/// The reference of step k (`header.k`) of a running task, published by the planner with
/// each command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskReference {
    /// Header.
    pub header: Header,
    /// `approach`, `path` (every task metric covers these steps only) or `done`.
    pub phase: String,
    /// The length along the path, m (0 on the approach).
    pub path_m: f64,
    /// The reference of step k.
    pub now: ToolPose,
    /// The end effector's reference rotation at step k, row-major (the whole attitude, held
    /// when the rotation about the tool axis is not free).
    #[serde(with = "crate::wire::rotation")]
    #[schemars(with = "[f64; 9]")]
    pub rotation: Rotation,
    /// The references of steps k+1 .. k+N the horizon is costed against.
    pub preview: Vec<ToolPose>,
    /// The task.
    pub geometry: TaskGeometry,
}

/// The phases of a task, as spelt on the wire.
pub const TASK_PHASES: [&str; 3] = ["approach", "path", "done"];

fn finite(field: &'static str, v: impl IntoIterator<Item = f64>) -> Result<(), DecodeError> {
    if v.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        Err(DecodeError::NonFinite { field })
    }
}

impl Validate for TaskReference {
    fn validate(&self) -> Result<(), DecodeError> {
        let invalid = |m: String| Err(DecodeError::Invalid(m));
        if !TASK_PHASES.contains(&self.phase.as_str()) {
            return invalid(format!(
                "task phase '{:.32}' is not one of {TASK_PHASES:?}",
                self.phase
            ));
        }
        if self.preview.len() > MAX_PREVIEW {
            return invalid(format!(
                "{} preview poses, at most {MAX_PREVIEW}",
                self.preview.len()
            ));
        }
        let g = &self.geometry;
        if g.kind != "pile-raster" {
            return invalid(format!("task kind '{:.32}' is not pile-raster", g.kind));
        }
        if !["x", "y", "z"].contains(&g.tool_axis.as_str()) {
            return invalid(format!("tool axis '{:.8}' is not x, y or z", g.tool_axis));
        }
        finite("path_m", [self.path_m])?;
        finite("rotation", self.rotation.iter().flatten().copied())?;
        for p in std::iter::once(&self.now).chain(&self.preview) {
            finite("position_m", p.position_m)?;
            finite("axis", p.axis)?;
        }
        finite(
            "geometry",
            [
                g.pile_axis_m[0],
                g.pile_axis_m[1],
                g.pile_radius_m,
                g.patch_azimuth_deg,
                g.patch_centre_z_m,
                g.patch_arc_deg,
                g.patch_height_m,
                g.standoff_m,
                g.lane_spacing_m,
                g.speed_m_s,
                g.jet_radius_m,
                g.standoff_tol_m,
                g.angle_tol_deg,
            ],
        )
    }
}

/// What an operator asks of the planner's task (`planner/task`).
pub const TASK_ACTIONS: [&str; 3] = ["start", "stop", "status"];

/// The longest [`TaskReply::message`] accepted, bytes.
pub const MAX_TASK_MESSAGE_BYTES: usize = 4096;

/// A request to the planner's task queryable (`planner/task`): start the scenario's task
/// from the next step, stop it (the tool holds where it is), or say how it stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskRequest {
    /// Header.
    pub header: Header,
    /// `start`, `stop` or `status`.
    pub action: String,
}

impl Validate for TaskRequest {
    fn validate(&self) -> Result<(), DecodeError> {
        if TASK_ACTIONS.contains(&self.action.as_str()) {
            Ok(())
        } else {
            Err(DecodeError::Invalid(format!(
                "task action '{:.16}' is not one of {TASK_ACTIONS:?}",
                self.action
            )))
        }
    }
}

/// The planner's answer to a task request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskReply {
    /// Header.
    pub header: Header,
    /// Whether the request was carried out.
    pub ok: bool,
    /// What happened, or why not.
    pub message: String,
    /// The task after the request: `hold` or `pile-raster`.
    pub task: String,
    /// The running task's phase (`approach`, `path`, `done`; none while it waits for its
    /// start step, or under `hold`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<String>,
    /// How far along the path the reference is, m.
    pub path_m: f64,
    /// The path's length, m (0 under `hold`).
    pub path_length_m: f64,
}

impl Validate for TaskReply {
    fn validate(&self) -> Result<(), DecodeError> {
        if self.message.len() > MAX_TASK_MESSAGE_BYTES {
            return Err(DecodeError::Invalid(format!(
                "task reply message over {MAX_TASK_MESSAGE_BYTES} bytes"
            )));
        }
        if !["hold", "pile-raster"].contains(&self.task.as_str()) {
            return Err(DecodeError::Invalid(format!(
                "task '{:.16}' is not hold or pile-raster",
                self.task
            )));
        }
        if let Some(p) = &self.phase {
            if !TASK_PHASES.contains(&p.as_str()) {
                return Err(DecodeError::Invalid(format!(
                    "task phase '{p:.16}' is unknown"
                )));
            }
        }
        finite("path_m", [self.path_m, self.path_length_m])
    }
}
