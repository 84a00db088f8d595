//! Messages the tests of several crates share (feature `test-fixtures`): one of each kind
//! that more than one crate's tests build.

use crate::{Header, TaskGeometry, TaskReference, ToolPose, MAX_SAFE_INTEGER, SCHEMA_VERSION};

/// A task reference of a pile-raster task at step 40, on its path, with a horizon of 3: the
/// pile 0.35 m in radius about (1.35, 0.1), the patch facing -x, the tool's y axis the jet's.
pub fn task_reference() -> TaskReference {
    let pose = |x: f64| ToolPose {
        position_m: [x, 0.1, 0.4],
        axis: [1.0, 0.0, 0.0],
    };
    TaskReference {
        header: Header {
            schema: SCHEMA_VERSION,
            k: 40,
            stamp_ns: 1_765_000_000_123_456_789,
            source: "planner".into(),
            incarnation: MAX_SAFE_INTEGER,
            seq: 40,
        },
        phase: "path".into(),
        path_m: 0.25,
        now: pose(0.9),
        rotation: [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        preview: vec![pose(0.9025), pose(0.905), pose(0.9075)],
        geometry: TaskGeometry {
            kind: "pile-raster".into(),
            pile_axis_m: [1.35, 0.1],
            pile_radius_m: 0.35,
            patch_azimuth_deg: 180.0,
            patch_centre_z_m: 0.4,
            patch_arc_deg: 30.0,
            patch_height_m: 0.2,
            standoff_m: 0.1,
            tool_axis: "y".into(),
            lane_spacing_m: 0.04,
            speed_m_s: 0.05,
            jet_radius_m: 0.025,
            standoff_tol_m: 0.01,
            angle_tol_deg: 5.0,
            free_rotation: true,
        },
    }
}
