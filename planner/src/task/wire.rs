//! The task's reference as the wire's `TaskReference` (protocol), and back.

use kinematics::{ToolAxis, Transform};
use nalgebra::{Matrix3, Vector3};
use protocol::{Header, TaskGeometry, TaskReference, ToolPose};

use super::{Phase, PileTask, RefPose, Reference};

fn tool_pose(r: &RefPose) -> ToolPose {
    ToolPose {
        position_m: r.position.into(),
        axis: r.axis.into(),
    }
}

/// The task's geometry as on the wire.
pub fn geometry_message(task: &PileTask) -> TaskGeometry {
    let g = &task.geometry;
    TaskGeometry {
        kind: super::TaskKind::PileRaster.as_str().into(),
        pile_axis_m: g.pile_axis_m,
        pile_radius_m: g.pile_radius_m,
        patch_azimuth_deg: g.patch_azimuth_rad.to_degrees(),
        patch_centre_z_m: g.patch_centre_z_m,
        patch_arc_deg: g.patch_arc_rad.to_degrees(),
        patch_height_m: g.patch_height_m,
        standoff_m: g.standoff_m,
        tool_axis: g.tool_axis.as_str().into(),
        lane_spacing_m: task.raster.lane_spacing_m,
        speed_m_s: task.raster.speed_m_s,
        jet_radius_m: task.cleaning.jet_radius_m,
        standoff_tol_m: task.cleaning.standoff_tol_m,
        angle_tol_deg: task.cleaning.angle_tol_deg,
        free_rotation: task.free_rotation,
    }
}

/// The message of step `k`: the reference then and over the `horizon` steps after it.
pub fn reference_message(
    header: Header,
    reference: &Reference,
    task: &PileTask,
    horizon: usize,
) -> TaskReference {
    let k = header.k;
    let now = reference.at(k);
    let (_, rotation) = Transform {
        rotation: now.rotation,
        translation: now.position,
    }
    .to_arrays();
    TaskReference {
        header,
        phase: now.phase.as_str().into(),
        path_m: now.path_m,
        now: tool_pose(&now),
        rotation,
        preview: (1..=horizon as u64)
            .map(|j| tool_pose(&reference.at(k + j)))
            .collect(),
        geometry: geometry_message(task),
    }
}

/// The reference of step `header.k` of a message (its phase spelt as on the wire).
pub fn reference_of(m: &TaskReference) -> RefPose {
    let phase = match m.phase.as_str() {
        "approach" => Phase::Approach,
        "path" => Phase::Path,
        _ => Phase::Done,
    };
    RefPose {
        position: Vector3::from(m.now.position_m),
        rotation: Matrix3::from_fn(|r, c| m.rotation[r][c]),
        axis: Vector3::from(m.now.axis),
        phase,
        path_m: m.path_m,
    }
}

/// The tool axis a message names (`y` when it names none we know; messages are checked).
pub fn tool_axis_of(g: &TaskGeometry) -> ToolAxis {
    g.tool_axis.parse().unwrap_or(ToolAxis::Y)
}
