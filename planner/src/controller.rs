//! The planning half of a control step, shared by the in-process loop and the planner
//! process: the error model at the measured state, then the recovery decision, then the MPC
//! (or the recovery law, [`crate::recovery`]).

use kinematics::{Auvms, ErrorModel, Transform, JOINTS};

use crate::recovery::Recovery;
use crate::{Mpc, MpcConfig, PlanCounters, PlanOutcome, PlanSource, PlannerError, QpStatus};

const MM_PER_M: f64 = 1000.0;

/// The error model, the recovery and the MPC of one arm holding one target.
pub struct Controller {
    system: Auvms,
    target: Transform,
    mpc: Mpc,
    recovery: Recovery,
    recovering_steps: u64,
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
        })
    }

    /// Plans step k from the measured joints and vehicle pose and a forecast of N rows: the
    /// MPC's command, or the recovery law's ([`PlanSource::Recovering`], no QP solved) while
    /// the end effector is far beyond what the MPC can bring back.
    pub fn plan(
        &mut self,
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
        let model = ErrorModel::new(&ee_state, &self.target);
        let position_error_mm = model.error.fixed_rows::<3>(0).norm() * MM_PER_M;
        let attitude_error_deg = model.error.fixed_rows::<3>(3).norm().to_degrees();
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
        self.mpc.step(q_rad, &model, forecast)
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
