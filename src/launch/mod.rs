//! The launcher: `up` starts every component as its own process and watches the run; `ps`
//! lists the live components; `switch` changes the planner's predictor.
//!
//! `up` by what flows through it: [`plan`] (options, checks, endpoints, every child's command
//! line: pure), [`children`] (spawn, restart, stop), [`monitor`] (what is received: metrics,
//! the live line; with [`planner_sums`], [`recorder_watch`] and [`stall`]), [`live`] (the bar
//! and what is printed above it), [`metrics`] (`up --json`), and [`up`] (the loop and its
//! finish).

pub mod children;
pub mod live;
pub mod metrics;
pub mod monitor;
pub mod plan;
pub mod planner_sums;
pub mod ps;
pub mod recorder_watch;
pub mod restart;
pub mod stall;
pub mod switch;
pub mod up;

pub use ps::ps;
pub use switch::switch;
