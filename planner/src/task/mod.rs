//! The cleaning task: a patch of a vertical pile's surface, the raster path over it that the
//! tool follows at a stand-off, the reference that moves along it step by step, and the task's
//! metrics. Pure: the planner process and the in-process loop compute the same reference from
//! the same step numbers, so lockstep `up` equals `sweep`.
//!
//! Frames: the inertial frame {I} is north-east-down, so the pile's axis is parallel to z and
//! "up" is -z. An azimuth is the angle around the pile's axis from x (north) towards y (east).
//! A height on the patch is measured up from the patch's centre.

mod feasible;
mod join;
mod metrics;
mod path;
mod reference;
pub mod wire;

pub use feasible::{check_reach, ArmLimits, Feasibility, SPEED_SHARE};
pub use join::{TaskJoin, MAX_PENDING};
pub use metrics::{CoverageGrid, TaskMetrics, TaskScore, TaskStep, CELL_M};
pub use path::{Piece, RasterPath};
pub use reference::{Phase, RefPose, Reference};

use kinematics::{ToolAxis, Transform};
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use crate::PlannerError;

/// What the planner does with the end effector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    /// Hold the end effector's nominal pose (the paper's task).
    #[default]
    Hold,
    /// Clean a patch of a pile: a raster over it at a stand-off.
    PileRaster,
}

impl TaskKind {
    /// Every kind.
    pub const ALL: [TaskKind; 2] = [TaskKind::Hold, TaskKind::PileRaster];

    /// Its spelling (`hold`, `pile-raster`) in a configuration, a flag and on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Hold => "hold",
            Self::PileRaster => "pile-raster",
        }
    }
}

impl std::str::FromStr for TaskKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| format!("'{s}' is not a task: use hold or pile-raster"))
    }
}

/// The pile, the patch on it and the tool's stand-off, resolved (every default filled in).
#[derive(Debug, Clone, PartialEq)]
pub struct PileGeometry {
    /// Where the pile's axis crosses the horizontal plane, `[x, y]` in {I}, m.
    pub pile_axis_m: [f64; 2],
    /// The pile's radius, m.
    pub pile_radius_m: f64,
    /// The azimuth of the patch's centre around the axis, rad.
    pub patch_azimuth_rad: f64,
    /// The z coordinate (down) of the patch's centre in {I}, m.
    pub patch_centre_z_m: f64,
    /// The patch's width around the pile, rad.
    pub patch_arc_rad: f64,
    /// The patch's height, m.
    pub patch_height_m: f64,
    /// The tool point's distance from the surface, m.
    pub standoff_m: f64,
    /// Which axis of the end-effector frame is the tool's (the jet's) axis.
    pub tool_axis: ToolAxis,
    /// The reference rotation of the end effector at the patch's centre (its tool axis along
    /// the inward normal there); elsewhere it is this rotation turned about the pile's axis.
    pub centre_rotation: Matrix3<f64>,
}

/// The path over the patch and how fast it is run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RasterSettings {
    /// Distance between lanes, m.
    pub lane_spacing_m: f64,
    /// The tool point's speed along the path (approach and lane changes included), m/s.
    pub speed_m_s: f64,
}

/// What makes a cell of the patch cleaned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CleaningSettings {
    /// The jet's radius on the surface, m.
    pub jet_radius_m: f64,
    /// The largest stand-off error at which the jet cleans, m.
    pub standoff_tol_m: f64,
    /// The largest tool-axis angle error at which the jet cleans, deg.
    pub angle_tol_deg: f64,
}

/// A whole pile-cleaning task, ready for the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct PileTask {
    /// The geometry.
    pub geometry: PileGeometry,
    /// The path.
    pub raster: RasterSettings,
    /// What cleans.
    pub cleaning: CleaningSettings,
    /// Whether the rotation about the tool axis is left free (the attitude cost then holds
    /// only the tool axis's direction, and the freed degree of freedom keeps the joints from
    /// their limits).
    pub free_rotation: bool,
    /// The weight of the joint-centring cost used with `free_rotation`, per squared joint
    /// offset from the middle of its range in half-ranges, per step of the horizon.
    pub joint_centring_weight: f64,
    /// The weight of the manipulability reward used with `free_rotation`, per unit of
    /// manipulability per step of the horizon.
    pub manipulability_weight: f64,
    /// The control period, s.
    pub dt_secs: f64,
    /// The step at which the task starts (the first step of the metrics, after the warm-up).
    pub start_step: u64,
}

impl PileGeometry {
    /// The geometry that puts the nominal tool point at the stand-off from the patch's
    /// centre, on the surface's normal there, with the tool axis along it: the pile's axis at
    /// `standoff + radius` along the nominal tool axis (made horizontal), the patch's centre
    /// at the nominal tool point's height. `pile_axis_m`, `patch_azimuth_rad` and
    /// `patch_centre_z_m` replace the derived values when given.
    #[allow(clippy::too_many_arguments)]
    pub fn placed(
        nominal_ee: &Transform,
        tool_axis: ToolAxis,
        pile_radius_m: f64,
        standoff_m: f64,
        patch_arc_rad: f64,
        patch_height_m: f64,
        given: Placement,
    ) -> Result<Self, PlannerError> {
        let bad = |field: &str, message: String| PlannerError::Invalid {
            field: format!("task.{field}"),
            message,
        };
        let u = tool_axis.direction(&nominal_ee.rotation);
        let horizontal = Vector3::new(u.x, u.y, 0.0);
        let p = nominal_ee.translation;
        let pile_axis_m = match given.pile_axis_m {
            Some(a) => a,
            None => {
                if horizontal.norm() < 0.5 {
                    return Err(bad(
                        "tool_axis",
                        format!(
                            "the {} axis of the end effector is within 30 deg of vertical at the \
                             nominal configuration: it cannot point at a vertical pile; choose \
                             another tool_axis or give pile_axis_m",
                            tool_axis.as_str()
                        ),
                    ));
                }
                let n = horizontal.normalize();
                let a = p + n * (standoff_m + pile_radius_m);
                [a.x, a.y]
            }
        };
        let to_tool = Vector3::new(p.x - pile_axis_m[0], p.y - pile_axis_m[1], 0.0);
        let patch_azimuth_rad = given
            .patch_azimuth_rad
            .unwrap_or_else(|| to_tool.y.atan2(to_tool.x));
        let patch_centre_z_m = given.patch_centre_z_m.unwrap_or(p.z);
        // The centre's reference rotation: the nominal one turned (the least) so that its tool
        // axis is the inward normal at the patch's centre.
        let normal = -Vector3::new(patch_azimuth_rad.cos(), patch_azimuth_rad.sin(), 0.0);
        let turn = Rotation3::rotation_between(&u, &normal).unwrap_or_else(|| {
            // u = -normal: half a turn about the vertical.
            Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::z()), std::f64::consts::PI)
        });
        let geometry = Self {
            pile_axis_m,
            pile_radius_m,
            patch_azimuth_rad,
            patch_centre_z_m,
            patch_arc_rad,
            patch_height_m,
            standoff_m,
            tool_axis,
            centre_rotation: turn.matrix() * nominal_ee.rotation,
        };
        if to_tool.norm() <= pile_radius_m {
            return Err(bad(
                "pile_axis_m",
                format!(
                    "the nominal tool point is {:.3} m from the pile's axis, inside the pile \
                     (radius {pile_radius_m} m): move the pile",
                    to_tool.norm()
                ),
            ));
        }
        Ok(geometry)
    }

    /// The point at the stand-off from the surface at an azimuth and a z, in {I}.
    pub fn standoff_point(&self, azimuth_rad: f64, z_m: f64) -> Vector3<f64> {
        let r = self.pile_radius_m + self.standoff_m;
        Vector3::new(
            self.pile_axis_m[0] + r * azimuth_rad.cos(),
            self.pile_axis_m[1] + r * azimuth_rad.sin(),
            z_m,
        )
    }

    /// The inward normal of the surface at an azimuth (the reference tool axis), in {I}.
    pub fn inward_normal(azimuth_rad: f64) -> Vector3<f64> {
        -Vector3::new(azimuth_rad.cos(), azimuth_rad.sin(), 0.0)
    }

    /// The end effector's reference rotation at an azimuth: the centre's turned about the
    /// pile's axis.
    pub fn rotation_at(&self, azimuth_rad: f64) -> Matrix3<f64> {
        let turn = Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::z()),
            azimuth_rad - self.patch_azimuth_rad,
        );
        turn.matrix() * self.centre_rotation
    }

    /// The azimuth of a point around the pile's axis, rad.
    pub fn azimuth_of(&self, p: &Vector3<f64>) -> f64 {
        (p.y - self.pile_axis_m[1]).atan2(p.x - self.pile_axis_m[0])
    }

    /// A point's horizontal distance from the pile's axis, m.
    pub fn radius_of(&self, p: &Vector3<f64>) -> f64 {
        (p.x - self.pile_axis_m[0]).hypot(p.y - self.pile_axis_m[1])
    }

    /// The patch unrolled: a point of the surface (or near it) as `(arc length from the
    /// centre's azimuth along the surface, height above the centre)`, m.
    pub fn unrolled(&self, p: &Vector3<f64>) -> (f64, f64) {
        let d = kinematics::so3::wrap_angle(self.azimuth_of(p) - self.patch_azimuth_rad);
        (self.pile_radius_m * d, self.patch_centre_z_m - p.z)
    }

    /// Where a ray from `from` along `dir` first meets the pile's surface, if it does.
    pub fn hit_point(&self, from: &Vector3<f64>, dir: &Vector3<f64>) -> Option<Vector3<f64>> {
        let (ox, oy) = (from.x - self.pile_axis_m[0], from.y - self.pile_axis_m[1]);
        let a = dir.x * dir.x + dir.y * dir.y;
        if a < 1e-12 {
            return None;
        }
        let b = 2.0 * (ox * dir.x + oy * dir.y);
        let c = ox * ox + oy * oy - self.pile_radius_m * self.pile_radius_m;
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return None;
        }
        let t = (-b - disc.sqrt()) / (2.0 * a);
        (t >= 0.0).then(|| from + dir * t)
    }
}

/// The parts of the placement a configuration may give (the rest is derived).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Placement {
    /// The pile's axis `[x, y]`, m.
    pub pile_axis_m: Option<[f64; 2]>,
    /// The patch centre's azimuth, rad.
    pub patch_azimuth_rad: Option<f64>,
    /// The patch centre's z, m.
    pub patch_centre_z_m: Option<f64>,
}

#[cfg(test)]
mod tests;
