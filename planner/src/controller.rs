//! The planning half of a control step, shared by the in-process loop and the planner
//! process: the error model at the measured state, then the MPC.

use kinematics::{Auvms, ErrorModel, Transform, JOINTS};

use crate::{Mpc, MpcConfig, PlanOutcome, PlannerError};

/// The error model and the MPC of one arm holding one target.
pub struct Controller {
    system: Auvms,
    target: Transform,
    mpc: Mpc,
}

impl Controller {
    /// A controller holding `target` with `system` and the MPC configuration `mpc`.
    pub fn new(system: Auvms, mpc: MpcConfig, target: Transform) -> Result<Self, PlannerError> {
        Ok(Self {
            system,
            target,
            mpc: Mpc::new(mpc)?,
        })
    }

    /// Plans step k from the measured joints and vehicle pose and a forecast of N rows.
    pub fn plan(
        &mut self,
        q_rad: &[f64; JOINTS],
        vehicle: &Transform,
        forecast: &[f64],
    ) -> Result<PlanOutcome, PlannerError> {
        let ee_state = self.system.ee_state(vehicle, q_rad);
        let model = ErrorModel::new(&ee_state, &self.target);
        self.mpc.step(q_rad, &model, forecast)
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
