//! The auvms planner: an MPC that chooses the arm's joint velocities over a horizon so that
//! the end effector stays still in the inertial frame while the vehicle moves (the paper's
//! section IV), and the QP solvers behind it.
//!
//! Two backends behind one [`QpSolver`] interface: a dense Goldfarb-Idnani active-set solver
//! whose every answer is certified by a KKT check (the control-loop backend), and Clarabel,
//! reused across steps with its data-update API (the reference in tests and the fallback).
//! The [`Controller`] is the planning half of a control step (the MPC, or the [`recovery`]
//! law while the end effector is far beyond what the MPC can bring back); the [`ForecastSupervisor`]
//! decides which forecast a step is planned on. No I/O; the Zenoh process is [`node`], behind
//! the `node` feature.

pub mod active_set;
pub mod clarabel_backend;
pub mod controller;
#[cfg(any(test, feature = "test-fixtures"))]
pub mod fixtures;
pub mod mpc;
#[cfg(feature = "node")]
pub mod node;
pub mod qp;
pub mod recovery;
pub mod supervisor;
pub mod task;

pub use active_set::{ActiveSetSettings, ActiveSetSolver};
pub use clarabel_backend::{ClarabelSettings, ClarabelSolver};
pub use controller::Controller;
pub use mpc::{Backend, Mpc, MpcConfig, PlanCounters, PlanOutcome, PlanSource, JOINTS};
pub use qp::{DenseQp, KktCertificate, QpOutcome, QpSolver, QpStatus};
pub use recovery::Recovery;
pub use supervisor::{ForecastSupervisor, SupervisorConfig, FALLBACK_SOURCE};

/// Errors of the planner crate.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum PlannerError {
    /// A configuration value outside its allowed range.
    #[error("invalid {field}: {message}")]
    Invalid {
        /// The configuration field.
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A forecast whose length does not match the horizon.
    #[error("forecast holds {got} values, the horizon needs {need} (N x 6)")]
    ForecastLength {
        /// Values given.
        got: usize,
        /// Values needed.
        need: usize,
    },
}
