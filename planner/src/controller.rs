//! The planning half of a control step, shared by the in-process loop and the planner
//! process: the error model at the measured state, then the recovery decision, then the MPC
//! (or the recovery law, [`crate::recovery`]).

use kinematics::so3::log_so3;
use kinematics::{Auvms, EeState, ErrorModel, Transform, JOINTS};
use nalgebra::{Vector3, Vector6};

use crate::recovery::Recovery;
use crate::task::{PileTask, RasterPath, RefPose, Reference};
use crate::{Mpc, MpcConfig, PlanCounters, PlanOutcome, PlanSource, PlannerError, QpStatus};

const MM_PER_M: f64 = 1000.0;

/// A task given to the controller: its definition, its path, and its reference once started.
#[derive(Debug, Clone)]
struct RunningTask {
    task: PileTask,
    path: RasterPath,
    reference: Option<Reference>,
}

/// The error model, the recovery and the MPC of one arm holding one target, or running a
/// task after its start step.
pub struct Controller {
    system: Auvms,
    target: Transform,
    mpc: Mpc,
    recovery: Recovery,
    recovering_steps: u64,
    task: Option<RunningTask>,
    preview: Vec<Vector6<f64>>,
    preview_on: bool,
    /// The end effector's pose measured at the last step planned.
    last_ee: Option<Transform>,
}

impl Controller {
    /// A controller holding `target` with `system` and the MPC configuration `mpc` (its
    /// nominal configuration is where the recovery returns the arm).
    pub fn new(system: Auvms, mpc: MpcConfig, target: Transform) -> Result<Self, PlannerError> {
        let mpc = Mpc::new(mpc)?;
        Ok(Self {
            recovery: Recovery::new(mpc.config()),
            system,
            target,
            mpc,
            recovering_steps: 0,
            task: None,
            preview: Vec::new(),
            preview_on: true,
            last_ee: None,
        })
    }

    /// Whether step j of the horizon is costed against the reference of step k + j (on, the
    /// default) or every step against the reference of step k (off: for comparison only).
    pub fn set_preview(&mut self, on: bool) {
        self.preview_on = on;
    }

    /// Gives the controller a task: it holds the target until the task's start step, then
    /// tracks the task's reference from wherever the end effector is.
    pub fn set_task(&mut self, task: PileTask) -> Result<(), PlannerError> {
        let path = RasterPath::new(&task.geometry, &task.raster)?;
        self.task = Some(RunningTask {
            task,
            path,
            reference: None,
        });
        Ok(())
    }

    /// Stops the task: the end effector holds the pose measured at the last step planned
    /// (the target until then, if none was), with the full attitude.
    pub fn stop_task(&mut self) {
        if let Some(ee) = self.last_ee {
            self.target = ee;
        }
        self.clear_task();
    }

    /// Takes the task away: the controller holds its target again.
    pub fn clear_task(&mut self) {
        self.task = None;
        self.mpc.set_joint_centring(0.0);
        self.mpc.set_manipulability_push(0.0, &[0.0; JOINTS]);
    }

    /// The task, if any.
    pub fn task(&self) -> Option<&PileTask> {
        self.task.as_ref().map(|t| &t.task)
    }

    /// The running task's reference (from its start step on).
    pub fn reference(&self) -> Option<&Reference> {
        self.task.as_ref()?.reference.as_ref()
    }

    /// The error model of step k, and the preview of the reference over the horizon (empty
    /// for a still target). Starts the task's reference at its start step.
    fn error_model(&mut self, k: u64, ee_state: &EeState) -> ErrorModel {
        let horizon = self.mpc.config().horizon as u64;
        self.preview.clear();
        let Some(run) = self.task.as_mut() else {
            return ErrorModel::new(ee_state, &self.target);
        };
        if k < run.task.start_step {
            return ErrorModel::new(ee_state, &self.target);
        }
        if run.reference.is_none() {
            run.reference = Some(Reference::new(
                run.path.clone(),
                k,
                ee_state.ee,
                run.task.raster.speed_m_s,
                run.task.dt_secs,
            ));
            let w = if run.task.free_rotation {
                run.task.joint_centring_weight
            } else {
                0.0
            };
            self.mpc.set_joint_centring(w);
        }
        let Some(reference) = run.reference.as_ref() else {
            return ErrorModel::new(ee_state, &self.target);
        };
        let now = reference.at(k);
        let axis = run.task.geometry.tool_axis;
        let u = axis.direction(&ee_state.ee.rotation);
        for j in 1..=horizon {
            let ahead: RefPose = reference.at(k + j);
            let dp = ahead.position - now.position;
            // How far the reference moved, in the error's coordinates (subtracted from the
            // predicted error of step j).
            let moved = if run.task.free_rotation {
                // c = u_d x u changes by (u_d' - u_d) x u when the reference axis moves.
                u.cross(&(ahead.axis - now.axis))
            } else {
                // log(R_d'^T R) ~ log(R_d^T R) - log(R_d^T R_d').
                log_so3(&(now.rotation.transpose() * ahead.rotation))
            };
            let (dp, moved) = if self.preview_on {
                (dp, moved)
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            self.preview
                .push(Vector6::new(dp.x, dp.y, dp.z, moved.x, moved.y, moved.z));
        }
        if run.task.free_rotation {
            ErrorModel::tool_axis(ee_state, &now.position, &now.axis, axis)
        } else {
            ErrorModel::new(ee_state, &now.transform())
        }
    }

    /// Plans step k from the measured joints and vehicle pose and a forecast of N rows: the
    /// MPC's command, or the recovery law's ([`PlanSource::Recovering`], no QP solved) while
    /// the end effector is far beyond what the MPC can bring back.
    pub fn plan(
        &mut self,
        k: u64,
        q_rad: &[f64; JOINTS],
        vehicle: &Transform,
        forecast: &[f64],
    ) -> Result<PlanOutcome, PlannerError> {
        let need = self.mpc.config().horizon * JOINTS;
        if forecast.len() != need {
            return Err(PlannerError::ForecastLength {
                got: forecast.len(),
                need,
            });
        }
        let ee_state = self.system.ee_state(vehicle, q_rad);
        self.last_ee = Some(ee_state.ee);
        let model = self.error_model(k, &ee_state);
        let position_error_mm = model.error.fixed_rows::<3>(0).norm() * MM_PER_M;
        let attitude = model.error.fixed_rows::<3>(3).norm();
        let attitude_error_deg = if self
            .task
            .as_ref()
            .is_some_and(|t| t.task.free_rotation && t.reference.is_some())
        {
            // |u_d x u| is the sine of the tool axis's angle error.
            attitude.min(1.0).asin().to_degrees()
        } else {
            attitude.to_degrees()
        };
        if let Some(qdot) = self
            .recovery
            .step(q_rad, position_error_mm, attitude_error_deg)
        {
            // The MPC's acceleration term starts from what the arm was last told.
            self.mpc.set_previous_command(&qdot);
            self.recovering_steps += 1;
            return Ok(PlanOutcome {
                qdot_rad_s: qdot,
                source: PlanSource::Recovering,
                primary_status: QpStatus::NotRun,
                iterations: 0,
                solve_time_us: 0.0,
            });
        }
        if let Some(w) = self
            .task
            .as_ref()
            .filter(|t| t.task.free_rotation && t.reference.is_some())
            .map(|t| t.task.manipulability_weight)
        {
            let gradient = if w > 0.0 {
                self.manipulability_gradient(q_rad)
            } else {
                [0.0; JOINTS]
            };
            self.mpc.set_manipulability_push(w, &gradient);
        }
        self.mpc
            .step_tracking(q_rad, &model, forecast, &self.preview)
    }

    /// The arm's manipulability gradient at `q_rad` (central differences), per rad.
    fn manipulability_gradient(&self, q_rad: &[f64; JOINTS]) -> [f64; JOINTS] {
        const H: f64 = 1e-6;
        std::array::from_fn(|i| {
            let (mut plus, mut minus) = (*q_rad, *q_rad);
            plus[i] += H;
            minus[i] -= H;
            (self.system.arm.manipulability(&plus) - self.system.arm.manipulability(&minus))
                / (2.0 * H)
        })
    }

    /// Outcome counts so far: the MPC's, with the recovering steps in `steps` and
    /// `recovering`.
    pub fn counters(&self) -> PlanCounters {
        let mut c = self.mpc.counters();
        c.steps += self.recovering_steps;
        c.recovering = self.recovering_steps;
        c
    }

    /// Whether the recovery law is planning (the last step was, and the next will be unless
    /// the return is done).
    pub fn is_recovering(&self) -> bool {
        self.recovery.is_recovering()
    }

    /// The MPC.
    pub fn mpc(&self) -> &Mpc {
        &self.mpc
    }

    /// The target.
    pub fn target(&self) -> &Transform {
        &self.target
    }
}
