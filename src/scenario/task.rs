//! `[task]`: what the planner does with the end effector (hold its nominal pose, or clean a
//! patch of a pile), every field with its unit; its checks, and the task the planner runs.

use kinematics::{ToolAxis, Transform};
use planner::task::{
    ArmLimits, CleaningSettings, Feasibility, PileGeometry, PileTask, Placement, RasterSettings,
    TaskKind,
};
use serde::{Deserialize, Serialize};

use super::{Bad, ConfigError, Scenario};

/// `[task]`. Every field has a default (configs/reference.toml's), so configurations stored
/// in older recordings (without this section) still load, as a hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskSection {
    /// `hold` or `pile-raster`.
    pub kind: TaskKind,
    /// The pile's axis `[x, y]` in {I}, m [default: placed from the nominal tool pose].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pile_axis_m: Option<[f64; 2]>,
    /// The pile's radius, m.
    pub pile_radius_m: f64,
    /// The patch centre's azimuth around the pile's axis, from x towards y, deg [default:
    /// the nominal tool point's].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch_azimuth_deg: Option<f64>,
    /// The patch centre's z in {I} (down), m [default: the nominal tool point's].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch_centre_z_m: Option<f64>,
    /// The patch's width around the pile, deg.
    pub patch_arc_deg: f64,
    /// The patch's height, m.
    pub patch_height_m: f64,
    /// The tool point's distance from the surface, m.
    pub standoff_m: f64,
    /// The end-effector axis that is the tool's: `x`, `y` or `z`.
    pub tool_axis: String,
    /// Distance between the raster's lanes, m.
    pub lane_spacing_m: f64,
    /// The tool point's speed along the path, m/s.
    pub speed_m_s: f64,
    /// The jet's radius on the surface, m.
    pub jet_radius_m: f64,
    /// The largest stand-off error at which the jet cleans, m.
    pub standoff_tol_m: f64,
    /// The largest tool-axis angle error at which the jet cleans, deg.
    pub angle_tol_deg: f64,
    /// Leave the rotation about the tool axis free (the attitude cost then holds only the
    /// tool axis's direction).
    pub free_rotation: bool,
    /// With `free_rotation`: the weight of keeping the joints near the nominal `arm.q0_rad`, per squared offset
    /// in half-ranges, per horizon step (0 = off).
    pub joint_centring_weight: f64,
    /// With `free_rotation`: the weight of the arm's manipulability, per unit, per horizon
    /// step (0 = off).
    pub manipulability_weight: f64,
}

impl Default for TaskSection {
    fn default() -> Self {
        Self {
            kind: TaskKind::Hold,
            pile_axis_m: None,
            pile_radius_m: 0.35,
            patch_azimuth_deg: None,
            patch_centre_z_m: None,
            patch_arc_deg: 30.0,
            patch_height_m: 0.20,
            standoff_m: 0.10,
            tool_axis: "y".into(),
            lane_spacing_m: 0.04,
            speed_m_s: 0.05,
            jet_radius_m: 0.025,
            standoff_tol_m: 0.01,
            angle_tol_deg: 5.0,
            free_rotation: true,
            joint_centring_weight: 0.0,
            manipulability_weight: 1000.0,
        }
    }
}

impl Scenario {
    /// `[task]`: every value in its range (the geometry's reach is [`Scenario::pile_task`]'s).
    pub(super) fn check_task(&self, bad: &Bad<'_>) -> Result<(), ConfigError> {
        let t = &self.task;
        let positive = [
            ("task.pile_radius_m", t.pile_radius_m),
            ("task.patch_height_m", t.patch_height_m),
            ("task.lane_spacing_m", t.lane_spacing_m),
            ("task.speed_m_s", t.speed_m_s),
            ("task.jet_radius_m", t.jet_radius_m),
            ("task.standoff_tol_m", t.standoff_tol_m),
            ("task.angle_tol_deg", t.angle_tol_deg),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be finite and > 0"));
            }
        }
        if !(t.standoff_m.is_finite() && t.standoff_m > 0.0) {
            return bad(
                "task.standoff_m",
                format!(
                    "{} m puts the tool on or inside the pile's surface: it must be > 0",
                    t.standoff_m
                ),
            );
        }
        if !(t.patch_arc_deg.is_finite() && t.patch_arc_deg > 0.0 && t.patch_arc_deg <= 180.0) {
            return bad(
                "task.patch_arc_deg",
                format!("{} is outside (0, 180] deg", t.patch_arc_deg),
            );
        }
        if t.lane_spacing_m > t.patch_height_m {
            return bad(
                "task.lane_spacing_m",
                format!(
                    "{} m is more than the patch's height {} m: no lane fits",
                    t.lane_spacing_m, t.patch_height_m
                ),
            );
        }
        if !(t.joint_centring_weight.is_finite() && t.joint_centring_weight >= 0.0) {
            return bad(
                "task.joint_centring_weight",
                format!("{} must be finite and >= 0", t.joint_centring_weight),
            );
        }
        if !(t.manipulability_weight.is_finite() && t.manipulability_weight >= 0.0) {
            return bad(
                "task.manipulability_weight",
                format!("{} must be finite and >= 0", t.manipulability_weight),
            );
        }
        if let Err(e) = t.tool_axis.parse::<ToolAxis>() {
            return bad("task.tool_axis", e);
        }
        let given = [
            t.pile_axis_m.map(|a| a[0]),
            t.pile_axis_m.map(|a| a[1]),
            t.patch_azimuth_deg,
            t.patch_centre_z_m,
        ];
        if given.iter().flatten().any(|v| !v.is_finite()) {
            return bad(
                "task.pile_axis_m / task.patch_azimuth_deg / task.patch_centre_z_m",
                "every value must be finite".into(),
            );
        }
        Ok(())
    }

    /// The pile-cleaning task the planner runs (None for `hold`), placed and checked: the
    /// path's reach and speed along the reference through the arm's inverse kinematics
    /// ([`planner::task::check_reach`]). The error names the field and why.
    pub fn pile_task(&self) -> Result<Option<(PileTask, Feasibility)>, ConfigError> {
        if self.task.kind == TaskKind::Hold {
            return Ok(None);
        }
        self.task_definition().map(Some)
    }

    /// The `[task]` section's pile-cleaning task whatever `task.kind` says (what `auvms task
    /// start` starts on a running system), placed and checked as [`Scenario::pile_task`].
    pub fn task_definition(&self) -> Result<(PileTask, Feasibility), ConfigError> {
        let invalid = |e: planner::PlannerError| {
            let (field, message) = match e {
                planner::PlannerError::Invalid { field, message } => (field, message),
                other => ("task".to_string(), other.to_string()),
            };
            ConfigError::Invalid {
                file: "configuration".into(),
                field,
                message,
            }
        };
        let t = &self.task;
        let system = self.system()?;
        let vehicle = kinematics::transform_from_eta(&nalgebra::Vector6::from(self.vehicle.eta0));
        let nominal: Transform = system.ee_transform(&vehicle, &self.arm.q0_rad);
        let tool_axis = t.tool_axis.parse::<ToolAxis>().map_err(|m| {
            invalid(planner::PlannerError::Invalid {
                field: "task.tool_axis".into(),
                message: m,
            })
        })?;
        let geometry = PileGeometry::placed(
            &nominal,
            tool_axis,
            t.pile_radius_m,
            t.standoff_m,
            t.patch_arc_deg.to_radians(),
            t.patch_height_m,
            Placement {
                pile_axis_m: t.pile_axis_m,
                patch_azimuth_rad: t.patch_azimuth_deg.map(f64::to_radians),
                patch_centre_z_m: t.patch_centre_z_m,
            },
        )
        .map_err(invalid)?;
        let dt = self.timing.dt_secs;
        let task = PileTask {
            geometry,
            raster: RasterSettings {
                lane_spacing_m: t.lane_spacing_m,
                speed_m_s: t.speed_m_s,
            },
            cleaning: CleaningSettings {
                jet_radius_m: t.jet_radius_m,
                standoff_tol_m: t.standoff_tol_m,
                angle_tol_deg: t.angle_tol_deg,
            },
            free_rotation: t.free_rotation,
            joint_centring_weight: t.joint_centring_weight,
            manipulability_weight: t.manipulability_weight,
            dt_secs: dt,
            start_step: (self.timing.metrics_from_secs / dt - 1e-9).ceil().max(0.0) as u64,
        };
        let limits = ArmLimits {
            qdot_max_rad_s: self.arm.qdot_max_rad_s,
            q_min_rad: self.arm.q_min_rad,
            q_max_rad: self.arm.q_max_rad,
        };
        let found = planner::task::check_reach(&system, &vehicle, &self.arm.q0_rad, &task, &limits)
            .map_err(invalid)?;
        Ok((task, found))
    }

    /// The task's metrics over the messages of a run (None for `hold`): `up`'s monitor and
    /// `report` feed it each step's reference, true end-effector pose and joints.
    pub fn task_join(&self) -> Result<Option<planner::task::TaskJoin>, ConfigError> {
        let Some((task, _)) = self.pile_task()? else {
            return Ok(None);
        };
        self.join_of(&task).map(Some)
    }

    /// [`Scenario::task_join`] of the `[task]` section whatever `task.kind` says (a task
    /// started on request), or None if it is not a task the arm can run.
    pub fn task_join_any(&self) -> Option<planner::task::TaskJoin> {
        let (task, _) = self.task_definition().ok()?;
        self.join_of(&task).ok()
    }

    fn join_of(&self, task: &PileTask) -> Result<planner::task::TaskJoin, ConfigError> {
        let score = planner::task::TaskScore::new(
            &task.geometry,
            task.cleaning,
            self.timing.dt_secs,
            self.arm.q_min_rad,
            self.arm.q_max_rad,
        );
        Ok(planner::task::TaskJoin::new(score, self.system()?.arm))
    }
}
