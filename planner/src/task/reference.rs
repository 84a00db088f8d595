//! The reference of a running task, step by step: an approach from wherever the tool was when
//! the task started to the path's start, then the path, then its end held; all at the task's
//! speed. A pure function of the step number once the start pose is known.

use kinematics::Transform;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::RasterPath;

/// Where the reference is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// From the tool's pose at the task's start to the path's start (no metric counts it).
    Approach,
    /// Along the path: from the step after it leaves the path's start to the step it reaches
    /// the path's end (every task metric covers these steps only).
    Path,
    /// The path's end, held.
    Done,
}

impl Phase {
    /// Its spelling on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Approach => "approach",
            Self::Path => "path",
            Self::Done => "done",
        }
    }
}

/// The reference at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPose {
    /// The tool point's reference position in {I}, m.
    pub position: Vector3<f64>,
    /// The end effector's reference rotation in {I}.
    pub rotation: Matrix3<f64>,
    /// The reference tool axis in {I} (a unit vector).
    pub axis: Vector3<f64>,
    /// The phase.
    pub phase: Phase,
    /// The length along the path, m (0 during the approach).
    pub path_m: f64,
}

impl RefPose {
    /// As a transform.
    pub fn transform(&self) -> Transform {
        Transform {
            rotation: self.rotation,
            translation: self.position,
        }
    }
}

/// The reference of a task started at one step from one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    path: RasterPath,
    start_step: u64,
    start: Transform,
    start_q: UnitQuaternion<f64>,
    first_q: UnitQuaternion<f64>,
    approach_m: f64,
    speed_m_s: f64,
    dt_secs: f64,
}

impl Reference {
    /// The reference of `path` run at `speed_m_s`, started at step `start_step` with the end
    /// effector at `start`.
    pub fn new(
        path: RasterPath,
        start_step: u64,
        start: Transform,
        speed_m_s: f64,
        dt_secs: f64,
    ) -> Self {
        let (first, azimuth) = path.at(0.0);
        let first_rotation = path.geometry().rotation_at(azimuth);
        Self {
            start_q: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                start.rotation,
            )),
            first_q: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                first_rotation,
            )),
            approach_m: (first - start.translation).norm(),
            path,
            start_step,
            start,
            speed_m_s,
            dt_secs,
        }
    }

    /// The path.
    pub fn path(&self) -> &RasterPath {
        &self.path
    }

    /// The step the task started at.
    pub fn start_step(&self) -> u64 {
        self.start_step
    }

    /// The end effector's pose when the task started.
    pub fn start_pose(&self) -> &Transform {
        &self.start
    }

    /// The approach's length, m.
    pub fn approach_m(&self) -> f64 {
        self.approach_m
    }

    /// The reference at step `k` (steps before the start give the start pose, as approach).
    pub fn at(&self, k: u64) -> RefPose {
        let t = k.saturating_sub(self.start_step) as f64 * self.dt_secs;
        let d = self.speed_m_s * t;
        let axis_of = |r: &Matrix3<f64>| self.path.geometry().tool_axis.direction(r);
        if d <= self.approach_m {
            let f = if self.approach_m > 0.0 {
                d / self.approach_m
            } else {
                1.0
            };
            let (first, _) = self.path.at(0.0);
            let rotation = *self
                .start_q
                .try_slerp(&self.first_q, f, 1e-9)
                .unwrap_or(self.first_q)
                .to_rotation_matrix()
                .matrix();
            return RefPose {
                position: self.start.translation + (first - self.start.translation) * f,
                rotation,
                axis: axis_of(&rotation),
                phase: Phase::Approach,
                path_m: 0.0,
            };
        }
        let s = d - self.approach_m;
        let phase = if s <= self.path.length_m() {
            Phase::Path
        } else {
            Phase::Done
        };
        let (position, azimuth) = self.path.at(s);
        let rotation = self.path.geometry().rotation_at(azimuth);
        RefPose {
            position,
            rotation,
            axis: axis_of(&rotation),
            phase,
            path_m: s.min(self.path.length_m()),
        }
    }
}
