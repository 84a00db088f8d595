//! Pure kinematics of an underwater vehicle-manipulator system (AUVMS): a standard-DH 6R arm,
//! its mount on the vehicle, vehicle pose and body velocity in the marine convention
//! (NED inertial frame, Z-Y-X Euler angles), and the exact end-effector velocity map that the
//! planner linearises. No I/O.
//!
//! The paper's printed velocity map contains errors; kinematics/README.md lists each place
//! where this crate differs from it and why. Every map here is checked against finite
//! differences of the exact pose map in the crate's tests.

pub mod arm;
pub mod auvms;
#[cfg(any(test, feature = "test-fixtures"))]
pub mod fixtures;
pub mod so3;

pub use arm::{Arm, DhRow, Transform, JOINTS};
pub use auvms::{
    angle_error_rad, eta_from_transform, eta_rate, integrate_body_velocity, pose_error,
    tool_axis_error, transform_from_eta, Auvms, BodyVelocity, EeState, ErrorModel, Eta, Mount,
    ToolAxis,
};

/// Errors of the kinematics crate.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum KinematicsError {
    /// A parameter that must be finite is not.
    #[error("{what} is not finite")]
    NonFinite {
        /// What was not finite.
        what: String,
    },
}
