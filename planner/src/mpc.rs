//! The MPC of the paper's section IV.
//!
//! Decision variables `z = [qdot_0 .. qdot_{N-1}]` (6N), body velocity control `nu = 0`. With the
//! linearised error model `e_dot = A_q qdot + A_nu nu` held fixed over the horizon (evaluated
//! at the measured state), the predicted error of step `j = 1..N` is
//!
//! `e_j = e_0 + dT sum_{i<j} (A_q qdot_i + A_nu d_i)`, with `d_i` the forecast disturbance.
//!
//! Cost: `sum_{j=1..N} w1 |e_pos,j|^2 (mm^2) + w2 |e_att,j|^2 (deg^2)
//!        + w3 sum_{j=0..N-1} |(qdot_j - qdot_{j-1}) / dT|^2`, with `qdot_{-1}` the previous
//! command. Constraints: `|qdot_j| <= qdot_max` and `q_min <= q_k + dT sum_{i<=j} qdot_i <= q_max`
//! for every step of the horizon.
//!
//! The safe command, used when every backend fails, is zero joint velocity: it holds the
//! arm where it is, which always satisfies both the speed and the joint limits.

use std::time::Instant;

use kinematics::ErrorModel;
use nalgebra::{Matrix6, Vector6};

use crate::active_set::{ActiveSetSettings, ActiveSetSolver};
use crate::clarabel_backend::{ClarabelSettings, ClarabelSolver};
use crate::qp::{DenseQp, QpSolver, QpStatus};
use crate::PlannerError;

/// Number of joints.
pub const JOINTS: usize = 6;

/// Which backend solves the QP first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// The dense Goldfarb-Idnani solver, certified by a KKT check, with Clarabel as fallback.
    ActiveSet,
    /// Clarabel alone.
    Clarabel,
}

impl std::str::FromStr for Backend {
    type Err = PlannerError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "active-set" => Ok(Self::ActiveSet),
            "clarabel" => Ok(Self::Clarabel),
            other => Err(PlannerError::Invalid {
                field: "mpc.backend".into(),
                message: format!("'{other}' is not a backend: use active-set or clarabel"),
            }),
        }
    }
}

/// The MPC's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcConfig {
    /// Horizon N, steps.
    pub horizon: usize,
    /// Control period, s.
    pub dt_secs: f64,
    /// Weight on squared position error, per mm^2.
    pub w_position_per_mm2: f64,
    /// Weight on squared attitude error, per deg^2.
    pub w_attitude_per_deg2: f64,
    /// Weight on squared joint acceleration, per (rad/s^2)^2.
    pub w_acceleration_per_rad2_s4: f64,
    /// Joint speed limits, rad/s.
    pub qdot_max_rad_s: [f64; JOINTS],
    /// Lower joint limits, rad.
    pub q_min_rad: [f64; JOINTS],
    /// Upper joint limits, rad.
    pub q_max_rad: [f64; JOINTS],
    /// The nominal joint configuration, rad: where the recovery law returns the arm when the
    /// MPC cannot bring the end effector back ([`crate::recovery`]); inside the limits.
    pub q_nominal_rad: [f64; JOINTS],
    /// First backend.
    pub backend: Backend,
    /// Active-set settings.
    pub active_set: ActiveSetSettings,
    /// Clarabel settings.
    pub clarabel: ClarabelSettings,
}

impl MpcConfig {
    /// Checks every field; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), PlannerError> {
        let bad = |field: &str, message: String| {
            Err(PlannerError::Invalid {
                field: field.into(),
                message,
            })
        };
        if !(1..=200).contains(&self.horizon) {
            return bad(
                "mpc.horizon",
                format!("{} is outside 1..=200", self.horizon),
            );
        }
        if !(self.dt_secs.is_finite() && self.dt_secs > 0.0) {
            return bad("timing.dt_secs", format!("{} must be > 0", self.dt_secs));
        }
        for (field, v) in [
            ("mpc.w_position_per_mm2", self.w_position_per_mm2),
            ("mpc.w_attitude_per_deg2", self.w_attitude_per_deg2),
            (
                "mpc.w_acceleration_per_rad2_s4",
                self.w_acceleration_per_rad2_s4,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, format!("{v} must be finite and >= 0"));
            }
        }
        if self.w_acceleration_per_rad2_s4 <= 0.0 {
            return bad(
                "mpc.w_acceleration_per_rad2_s4",
                "must be > 0: it keeps the QP strictly convex".into(),
            );
        }
        for i in 0..JOINTS {
            let v = self.qdot_max_rad_s[i];
            if !(v.is_finite() && v >= 0.0) {
                return bad(
                    "arm.qdot_max_rad_s",
                    format!("joint {}: {v} must be finite and >= 0", i + 1),
                );
            }
            let (lo, hi) = (self.q_min_rad[i], self.q_max_rad[i]);
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return bad(
                    "arm.q_min_rad / arm.q_max_rad",
                    format!(
                        "joint {}: need finite q_min <= q_max, got [{lo}, {hi}]",
                        i + 1
                    ),
                );
            }
            let q0 = self.q_nominal_rad[i];
            if !(lo <= q0 && q0 <= hi) {
                return bad(
                    "arm.q0_rad",
                    format!("joint {}: {q0} is outside its limits [{lo}, {hi}]", i + 1),
                );
            }
        }
        if self.active_set.max_iterations == 0 || self.clarabel.max_iterations == 0 {
            return bad("mpc.max_iterations", "must be >= 1".into());
        }
        if !(self.clarabel.time_limit_secs.is_finite() && self.clarabel.time_limit_secs > 0.0) {
            return bad(
                "mpc.clarabel_time_limit_secs",
                format!("{} must be finite and > 0", self.clarabel.time_limit_secs),
            );
        }
        Ok(())
    }
}

/// Which path produced a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlanSource {
    /// The active-set solver, certified.
    ActiveSet,
    /// Clarabel as the configured backend.
    Clarabel,
    /// Clarabel after the active-set solver failed.
    ClarabelFallback,
    /// Every backend failed: zero joint velocity.
    SafeStop,
    /// No QP this step: the recovery law is returning the arm towards its nominal
    /// configuration, the end effector being far beyond what the MPC's linear model can bring
    /// back ([`crate::recovery`]).
    Recovering,
}

impl PlanSource {
    /// Every source.
    pub const ALL: [PlanSource; 5] = [
        PlanSource::ActiveSet,
        PlanSource::Clarabel,
        PlanSource::ClarabelFallback,
        PlanSource::SafeStop,
        PlanSource::Recovering,
    ];

    /// Its one spelling on the wire (`PlannerStatus.plan_source`, kebab-case).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::ActiveSet => "active-set",
            Self::Clarabel => "clarabel",
            Self::ClarabelFallback => "clarabel-fallback",
            Self::SafeStop => "safe-stop",
            Self::Recovering => "recovering",
        }
    }
}

/// The result of one planning step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanOutcome {
    /// The joint velocity command for this step, rad/s.
    pub qdot_rad_s: [f64; JOINTS],
    /// Which path produced it.
    pub source: PlanSource,
    /// Status of the first backend tried.
    pub primary_status: QpStatus,
    /// Iterations of every backend tried.
    pub iterations: u32,
    /// Time spent in the QP solver(s), microseconds (reported, never acted on).
    pub solve_time_us: f64,
}

/// Counts of outcomes since construction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PlanCounters {
    /// Steps planned.
    pub steps: u64,
    /// Steps where the first backend failed.
    pub primary_failures: u64,
    /// Steps solved by the Clarabel fallback.
    pub fallbacks: u64,
    /// Steps that ended in the safe command.
    pub safe_stops: u64,
    /// Steps planned by the recovery law instead of the MPC (counted in `steps` too).
    pub recovering: u64,
}

/// The MPC planner with its QP and solvers, built once and updated every step.
pub struct Mpc {
    cfg: MpcConfig,
    qp: DenseQp,
    active_set: ActiveSetSolver,
    clarabel: ClarabelSolver,
    z: Vec<f64>,
    /// Cumulative predicted errors c_j, scratch (N entries).
    c_sum: Vec<Vector6<f64>>,
    qdot_prev: [f64; JOINTS],
    counters: PlanCounters,
    /// The joint-centring weight per joint (0: off), per squared offset in rad.
    centring: [f64; JOINTS],
    /// The manipulability push of this step: weight times the gradient (0: off).
    push: [f64; JOINTS],
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("cfg", &self.cfg)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

const MM_PER_M: f64 = 1000.0;

impl Mpc {
    /// A planner for `cfg` (validated here).
    pub fn new(cfg: MpcConfig) -> Result<Self, PlannerError> {
        cfg.validate()?;
        let n = JOINTS * cfg.horizon;
        let m = 4 * n;
        let mut qp = DenseQp::new(n);
        // Constant constraint rows, four per variable; b is updated per step.
        let mut sum_row: Vec<(usize, f64)> = Vec::with_capacity(cfg.horizon);
        for j in 0..cfg.horizon {
            for i in 0..JOINTS {
                let var = j * JOINTS + i;
                qp.push_sparse_row(&[(var, 1.0)], 0.0);
                qp.push_sparse_row(&[(var, -1.0)], 0.0);
                sum_row.clear();
                sum_row.extend((0..=j).map(|l| (l * JOINTS + i, cfg.dt_secs)));
                qp.push_sparse_row(&sum_row, 0.0);
                sum_row.iter_mut().for_each(|e| e.1 = -cfg.dt_secs);
                qp.push_sparse_row(&sum_row, 0.0);
            }
        }
        debug_assert_eq!(qp.m, m);
        Ok(Self {
            active_set: ActiveSetSolver::new(cfg.active_set),
            clarabel: ClarabelSolver::new(cfg.clarabel),
            z: vec![0.0; n],
            c_sum: vec![Vector6::zeros(); cfg.horizon + 1],
            qdot_prev: [0.0; JOINTS],
            counters: PlanCounters::default(),
            centring: [0.0; JOINTS],
            push: [0.0; JOINTS],
            qp,
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// The QP of the last step (for tests and cross-checks).
    pub fn last_qp(&self) -> &DenseQp {
        &self.qp
    }

    /// Outcome counts so far.
    pub fn counters(&self) -> PlanCounters {
        self.counters
    }

    /// The command of the previous step (`qdot_{-1}` of the acceleration term).
    pub fn previous_command(&self) -> &[f64; JOINTS] {
        &self.qdot_prev
    }

    /// Sets the previous command, e.g. to what the arm actually did.
    pub fn set_previous_command(&mut self, qdot_rad_s: &[f64; JOINTS]) {
        self.qdot_prev = *qdot_rad_s;
    }

    /// Adds (weight > 0) or removes (0) the joint-centring cost: `weight` times the squared
    /// offset of each predicted joint from the nominal configuration (`q_nominal_rad`), in
    /// half-ranges of its limits, summed over the horizon. It spends what the task leaves free
    /// (the rotation about a jet's axis) on staying near the configuration the arm was chosen
    /// to work in, inside the joint limits and away from its singularities (the middle of the
    /// range is no such point: the reference arm's wrist is singular at q5 = 0).
    pub fn set_joint_centring(&mut self, weight: f64) {
        let cfg = &self.cfg;
        self.centring = std::array::from_fn(|i| {
            let half = 0.5 * (cfg.q_max_rad[i] - cfg.q_min_rad[i]);
            if weight > 0.0 && half > 0.0 {
                weight / (half * half)
            } else {
                0.0
            }
        });
    }

    /// Sets (or, with zeros, removes) the manipulability reward of the next steps: `weight`
    /// times the arm's manipulability at each predicted configuration of the horizon,
    /// linearised with its gradient at the measured joints (`gradient`, per rad).
    pub fn set_manipulability_push(&mut self, weight: f64, gradient: &[f64; JOINTS]) {
        self.push = std::array::from_fn(|i| weight * gradient[i]);
    }

    /// Builds the QP of one step into `self.qp`. `forecast` holds N rows of 6 (body velocity
    /// of steps k..k+N-1). `preview` is empty for a still target, or holds N offsets: row
    /// `j - 1` is how far the reference of step k + j has moved from that of step k, in the
    /// error's own coordinates, so that step j of the horizon is costed against its own
    /// reference.
    pub fn build_qp(
        &mut self,
        q_rad: &[f64; JOINTS],
        model: &ErrorModel,
        forecast: &[f64],
        preview: &[Vector6<f64>],
    ) -> Result<(), PlannerError> {
        let cfg = &self.cfg;
        let horizon = cfg.horizon;
        if forecast.len() != horizon * JOINTS {
            return Err(PlannerError::ForecastLength {
                got: forecast.len(),
                need: horizon * JOINTS,
            });
        }
        let dt = cfg.dt_secs;
        let deg_per_rad = 180.0 / std::f64::consts::PI;
        let scale = Vector6::new(
            MM_PER_M,
            MM_PER_M,
            MM_PER_M,
            deg_per_rad,
            deg_per_rad,
            deg_per_rad,
        );
        let w = Vector6::new(
            cfg.w_position_per_mm2,
            cfg.w_position_per_mm2,
            cfg.w_position_per_mm2,
            cfg.w_attitude_per_deg2,
            cfg.w_attitude_per_deg2,
            cfg.w_attitude_per_deg2,
        );
        // G = S A_q in mm and deg; H = G' W G.
        let g: Matrix6<f64> = Matrix6::from_diagonal(&scale) * model.a_q;
        let gtw: Matrix6<f64> = g.transpose() * Matrix6::from_diagonal(&w);
        let h: Matrix6<f64> = gtw * g;
        // c_j = S (e_0 + dT sum_{i<j} A_nu d_i), j = 1..N; then suffix sums sum_{j>a} c_j.
        if !(preview.is_empty() || preview.len() == horizon) {
            return Err(PlannerError::Invalid {
                field: "preview".into(),
                message: format!("{} rows, the horizon needs {horizon}", preview.len()),
            });
        }
        let mut acc = model.error;
        for j in 1..=horizon {
            let d = Vector6::from_column_slice(&forecast[(j - 1) * JOINTS..j * JOINTS]);
            acc += model.a_nu * d * dt;
            self.c_sum[j] = match preview.get(j - 1) {
                Some(moved) => scale.component_mul(&(acc - moved)),
                None => scale.component_mul(&acc),
            };
        }
        for j in (1..horizon).rev() {
            let next = self.c_sum[j + 1];
            self.c_sum[j] += next;
        }
        // Now c_sum[a + 1] = sum_{j = a+1..N} c_j.
        let n = self.qp.n;
        let acc_w = cfg.w_acceleration_per_rad2_s4 / (dt * dt);
        for a in 0..horizon {
            let qa = gtw * self.c_sum[a + 1] * dt;
            for i in 0..JOINTS {
                self.qp.q[a * JOINTS + i] = qa[i];
            }
            for b in 0..horizon {
                let weight = (horizon - a.max(b)) as f64 * dt * dt;
                let dtd = if a == b {
                    if a + 1 == horizon {
                        1.0
                    } else {
                        2.0
                    }
                } else if a.abs_diff(b) == 1 {
                    -1.0
                } else {
                    0.0
                };
                for r in 0..JOINTS {
                    let row = (a * JOINTS + r) * n + b * JOINTS;
                    for c in 0..JOINTS {
                        let mut v = weight * h[(r, c)];
                        if r == c {
                            v += acc_w * dtd + weight * self.centring[r];
                        }
                        self.qp.p[row + c] = v;
                    }
                }
            }
        }
        for i in 0..JOINTS {
            self.qp.q[i] -= acc_w * self.qdot_prev[i];
        }
        if self.centring.iter().any(|&w| w > 0.0) {
            // Predicted joints q_j = q_k + dT sum_{i<j} qdot_i, j = 1..N, against the nominal.
            for a in 0..horizon {
                let steps_after = (horizon - a) as f64;
                for i in 0..JOINTS {
                    let centre = cfg.q_nominal_rad[i];
                    self.qp.q[a * JOINTS + i] +=
                        self.centring[i] * steps_after * (q_rad[i] - centre) * dt;
                }
            }
        }
        if self.push.iter().any(|&g| g != 0.0) {
            // - w sum_{j=1..N} grad . (q_j - q_k): each qdot_a moves N - a predicted steps.
            for a in 0..horizon {
                let steps_after = (horizon - a) as f64;
                for i in 0..JOINTS {
                    self.qp.q[a * JOINTS + i] -= self.push[i] * steps_after * dt;
                }
            }
        }
        for j in 0..horizon {
            for i in 0..JOINTS {
                let base = 4 * (j * JOINTS + i);
                self.qp.b[base] = -cfg.qdot_max_rad_s[i];
                self.qp.b[base + 1] = -cfg.qdot_max_rad_s[i];
                self.qp.b[base + 2] = cfg.q_min_rad[i] - q_rad[i];
                self.qp.b[base + 3] = q_rad[i] - cfg.q_max_rad[i];
            }
        }
        Ok(())
    }

    /// Plans one step: builds the QP from the measured joints, the error model at the
    /// measured state and the forecast, solves it, and returns the first command.
    /// Never panics; a failed solve gives the documented safe command.
    pub fn step(
        &mut self,
        q_rad: &[f64; JOINTS],
        model: &ErrorModel,
        forecast: &[f64],
    ) -> Result<PlanOutcome, PlannerError> {
        self.step_tracking(q_rad, model, forecast, &[])
    }

    /// [`Mpc::step`] against a moving reference: `preview` as in [`Mpc::build_qp`].
    pub fn step_tracking(
        &mut self,
        q_rad: &[f64; JOINTS],
        model: &ErrorModel,
        forecast: &[f64],
        preview: &[Vector6<f64>],
    ) -> Result<PlanOutcome, PlannerError> {
        self.build_qp(q_rad, model, forecast, preview)?;
        let start = Instant::now();
        let (source, primary_status, iterations) = self.solve_built();
        let solve_time_us = start.elapsed().as_secs_f64() * 1e6;
        let mut qdot = [0.0; JOINTS];
        if source != PlanSource::SafeStop {
            qdot.copy_from_slice(&self.z[..JOINTS]);
            if matches!(source, PlanSource::Clarabel | PlanSource::ClarabelFallback) {
                // An interior-point answer meets the constraints only to its tolerance: project
                // the first command onto its exact feasible box.
                for i in 0..JOINTS {
                    let lo = (-self.cfg.qdot_max_rad_s[i])
                        .max((self.cfg.q_min_rad[i] - q_rad[i]) / self.cfg.dt_secs);
                    let hi = self.cfg.qdot_max_rad_s[i]
                        .min((self.cfg.q_max_rad[i] - q_rad[i]) / self.cfg.dt_secs);
                    qdot[i] = qdot[i].clamp(lo.min(hi), hi);
                }
            }
        }
        self.counters.steps += 1;
        if !primary_status.is_solved() || source == PlanSource::ClarabelFallback {
            self.counters.primary_failures += 1;
        }
        match source {
            PlanSource::ClarabelFallback => self.counters.fallbacks += 1,
            PlanSource::SafeStop => self.counters.safe_stops += 1,
            _ => {}
        }
        self.qdot_prev = qdot;
        Ok(PlanOutcome {
            qdot_rad_s: qdot,
            source,
            primary_status,
            iterations,
            solve_time_us,
        })
    }

    fn solve_built(&mut self) -> (PlanSource, QpStatus, u32) {
        match self.cfg.backend {
            Backend::ActiveSet => {
                let out = self.active_set.solve(&self.qp, &mut self.z);
                if out.status.is_solved() {
                    return (PlanSource::ActiveSet, out.status, out.iterations);
                }
                let fb = self.clarabel.solve(&self.qp, &mut self.z);
                let iters = out.iterations + fb.iterations;
                if fb.status.is_solved() {
                    (PlanSource::ClarabelFallback, out.status, iters)
                } else {
                    (PlanSource::SafeStop, out.status, iters)
                }
            }
            Backend::Clarabel => {
                let out = self.clarabel.solve(&self.qp, &mut self.z);
                if out.status.is_solved() {
                    (PlanSource::Clarabel, out.status, out.iterations)
                } else {
                    (PlanSource::SafeStop, out.status, out.iterations)
                }
            }
        }
    }

    /// The full solution of the last step (all N commands).
    pub fn last_solution(&self) -> &[f64] {
        &self.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `PlannerStatus.plan_source` on the wire.
    #[test]
    fn plan_sources_are_spelt_as_on_the_wire() {
        let spelt = |s: PlanSource| match s {
            PlanSource::ActiveSet => "active-set",
            PlanSource::Clarabel => "clarabel",
            PlanSource::ClarabelFallback => "clarabel-fallback",
            PlanSource::SafeStop => "safe-stop",
            PlanSource::Recovering => "recovering",
        };
        for s in PlanSource::ALL {
            assert_eq!(s.as_str(), spelt(s));
        }
    }
}
