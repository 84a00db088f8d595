//! auvms: keeps the end effector of an underwater vehicle-manipulator system still in the
//! inertial frame while waves move the vehicle, after Woolfrey, Liu and Carmichael (ICRA 2016):
//! an AR(p) model refit on a moving window forecasts the vehicle's body velocity, and an MPC
//! chooses the arm's joint velocities over the horizon.
//!
//! This package is the command line over the component crates (`planner`, `predictor`,
//! `vehicle-sim`, `recorder`, each of which owns its Zenoh process): the scenario and where
//! its sea comes from, reading recordings back, the launcher (`up`, `ps`, `switch`), the lab
//! (the in-process closed loop, the Table 2 sweep, evaluate, report, plots, benchmarks) and
//! one file per command under `cli/`.

pub mod certs;
pub mod cli;
pub mod lab;
pub mod launch;
pub mod recording;
pub mod scenario;
pub mod sea_source;
pub mod table;
