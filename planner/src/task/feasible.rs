//! The check before a run that the task's path is within the arm's reach and speed: the
//! arm's inverse kinematics along the reference (the vehicle at its nominal pose), step by
//! step from the nominal configuration, every joint inside its limits and its speed along
//! the reference within [`SPEED_SHARE`] of its limit (the rest is left for the waves).

use kinematics::{Auvms, ErrorModel, Transform, JOINTS};
use nalgebra::{Matrix6, Vector6};

use super::{Phase, PileTask, RasterPath, RefPose, Reference};
use crate::PlannerError;

/// The share of each joint's speed limit the reference alone may use.
pub const SPEED_SHARE: f64 = 0.8;

/// What the check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feasibility {
    /// The largest joint speed along the reference as a share of its limit.
    pub max_speed_share: f64,
    /// The smallest distance of a joint from its nearer limit along the reference, rad.
    pub min_margin_rad: f64,
}

/// The arm's limits the check holds the path to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmLimits {
    /// Joint speed limits, rad/s.
    pub qdot_max_rad_s: [f64; JOINTS],
    /// Lower joint limits, rad.
    pub q_min_rad: [f64; JOINTS],
    /// Upper joint limits, rad.
    pub q_max_rad: [f64; JOINTS],
}

const IK_ITERATIONS: usize = 200;
const IK_POSITION_M: f64 = 1e-4;
const IK_AXIS: f64 = 1e-4;
const IK_STEP_RAD: f64 = 0.2;

/// Inverse kinematics of one reference pose from `q`: damped least squares, each step at
/// most [`IK_STEP_RAD`] per joint. The joints, or the residual (m, sine of the axis angle or
/// rotation angle) where it stopped.
fn solve(
    system: &Auvms,
    vehicle: &Transform,
    task: &PileTask,
    r: &RefPose,
    mut q: [f64; JOINTS],
) -> Result<[f64; JOINTS], (f64, f64)> {
    let mut residual = (f64::INFINITY, f64::INFINITY);
    for _ in 0..IK_ITERATIONS {
        let s = system.ee_state(vehicle, &q);
        let m = if task.free_rotation {
            ErrorModel::tool_axis(&s, &r.position, &r.axis, task.geometry.tool_axis)
        } else {
            ErrorModel::new(&s, &r.transform())
        };
        residual = (
            m.error.fixed_rows::<3>(0).norm(),
            m.error.fixed_rows::<3>(3).norm(),
        );
        if residual.0 < IK_POSITION_M && residual.1 < IK_AXIS {
            return Ok(q);
        }
        let a = m.a_q;
        let damped: Matrix6<f64> = a * a.transpose() + Matrix6::identity() * 1e-6;
        let Some(inv) = damped.try_inverse() else {
            break;
        };
        let dq: Vector6<f64> = -(a.transpose() * inv * m.error);
        let scale = (IK_STEP_RAD / dq.amax()).min(1.0);
        for i in 0..JOINTS {
            q[i] += scale * dq[i];
        }
    }
    Err(residual)
}

fn out_of_reach(where_: &str, residual: (f64, f64)) -> PlannerError {
    PlannerError::Invalid {
        field: "task (pile_axis_m, patch_*, standoff_m)".into(),
        message: format!(
            "the patch is out of the arm's reach: {where_} the arm comes no closer than {:.1} mm \
             and {:.1} deg to the reference; move the pile or make the patch smaller",
            residual.0 * 1000.0,
            residual.1.min(1.0).asin().to_degrees()
        ),
    }
}

/// Checks `task` for the arm `system` on a vehicle at `vehicle`, starting at `q_nominal_rad`:
/// first that every point of the path is within reach, then the joints' limits and speeds
/// along the whole reference (approach included). The error names the field to change and
/// why.
pub fn check_reach(
    system: &Auvms,
    vehicle: &Transform,
    q_nominal_rad: &[f64; JOINTS],
    task: &PileTask,
    limits: &ArmLimits,
) -> Result<Feasibility, PlannerError> {
    let path = RasterPath::new(&task.geometry, &task.raster)?;
    let start = system.ee_transform(vehicle, q_nominal_rad);
    let reference = Reference::new(path.clone(), 0, start, task.raster.speed_m_s, task.dt_secs);
    // Reach: the path's points a step apart, each solved from the last.
    let ds = task.raster.speed_m_s * task.dt_secs;
    let mut q = *q_nominal_rad;
    let mut s_m = 0.0;
    loop {
        let (position, azimuth) = path.at(s_m);
        let rotation = path.geometry().rotation_at(azimuth);
        let r = RefPose {
            position,
            rotation,
            axis: path.geometry().tool_axis.direction(&rotation),
            phase: Phase::Path,
            path_m: s_m,
        };
        q = solve(system, vehicle, task, &r, q)
            .map_err(|res| out_of_reach(&format!("{s_m:.3} m along the path"), res))?;
        if s_m >= path.length_m() {
            break;
        }
        s_m = (s_m + ds).min(path.length_m());
    }
    let mut q = *q_nominal_rad;
    let mut found = Feasibility {
        max_speed_share: 0.0,
        min_margin_rad: f64::INFINITY,
    };
    for k in 1.. {
        let r = reference.at(k);
        let prev = q;
        let (lane_m, phase) = (r.path_m, r.phase);
        let where_ = match phase {
            Phase::Approach => "on the approach to the path's start".to_string(),
            _ => format!("{lane_m:.3} m along the path"),
        };
        q = solve(system, vehicle, task, &r, q).map_err(|res| out_of_reach(&where_, res))?;
        for i in 0..JOINTS {
            let margin = (q[i] - limits.q_min_rad[i]).min(limits.q_max_rad[i] - q[i]);
            if margin < 0.0 {
                return Err(PlannerError::Invalid {
                    field: "task (pile_axis_m, patch_*, standoff_m)".into(),
                    message: format!(
                        "the patch is out of the arm's reach within its joint limits: {where_} \
                         joint {} would be at {:.3} rad, outside [{}, {}]",
                        i + 1,
                        q[i],
                        limits.q_min_rad[i],
                        limits.q_max_rad[i]
                    ),
                });
            }
            found.min_margin_rad = found.min_margin_rad.min(margin);
            let speed = (q[i] - prev[i]).abs() / task.dt_secs;
            let share = speed / limits.qdot_max_rad_s[i];
            if share > SPEED_SHARE {
                return Err(PlannerError::Invalid {
                    field: "task.speed_m_s".into(),
                    message: format!(
                        "{} m/s is too fast for the arm: {where_} joint {} would turn at {speed:.2} \
                         rad/s, {:.0} % of its limit {} rad/s (at most {:.0} %, the rest is left \
                         for the waves); lower it",
                        task.raster.speed_m_s,
                        i + 1,
                        share * 100.0,
                        limits.qdot_max_rad_s[i],
                        SPEED_SHARE * 100.0
                    ),
                });
            }
            found.max_speed_share = found.max_speed_share.max(share);
        }
        if phase == Phase::Done {
            break;
        }
    }
    Ok(found)
}
