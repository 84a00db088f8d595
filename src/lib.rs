//! auvms: keeps the end effector of an underwater vehicle-manipulator system still in the
//! inertial frame while waves move the vehicle, after Woolfrey, Liu and Carmichael (ICRA 2016):
//! an AR(p) model refit on a moving window forecasts the vehicle's body velocity, and an MPC
//! chooses the arm's joint velocities over the horizon.
//!
//! This crate is the command-line shell and the glue between the pure libraries
//! (`kinematics`, `predictor`, `planner`, `vehicle-sim`): configuration, the in-process closed
//! loop, the Table 2 sweep, the forecast tool, plots and benchmarks.

pub mod bench;
pub mod closed_loop;
pub mod config;
pub mod disturbance;
pub mod node;
pub mod paper;
pub mod plot;
pub mod predict;
pub mod report;
pub mod stats;
pub mod sweep;
