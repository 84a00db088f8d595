//! Test fixtures shared by the planner's tests (behind the `test-fixtures` feature, which only
//! dev-dependencies enable: no production build contains this module).

use crate::{ActiveSetSettings, Backend, ClarabelSettings, MpcConfig};

/// A small MPC for the reference arm: horizon 3 at 20 Hz, the reference weights and speed
/// limits, joints free over one turn, the active-set backend with default settings.
pub fn small_mpc() -> MpcConfig {
    MpcConfig {
        horizon: 3,
        dt_secs: 0.05,
        w_position_per_mm2: 1.0,
        w_attitude_per_deg2: 200.0,
        w_acceleration_per_rad2_s4: 1.0,
        qdot_max_rad_s: [1.2; 6],
        q_min_rad: [-std::f64::consts::PI; 6],
        q_max_rad: [std::f64::consts::PI; 6],
        q_nominal_rad: [0.0, -1.2, 1.6, -0.4, 1.5, 0.0],
        backend: Backend::ActiveSet,
        active_set: ActiveSetSettings::default(),
        clarabel: ClarabelSettings::default(),
    }
}
