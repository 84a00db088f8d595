//! The true world of auvms: the vehicle's pose under a body-velocity disturbance (exact SE(3)
//! integration), the arm's joints under commanded rates clamped as a driver would, optional
//! station keeping, and the disturbance sources: motion-file replay through the reference
//! scenario's pipeline, and a seeded synthetic sea; the arm driver's watchdog and the run's
//! metrics. No file or network I/O: parsers take readers. The Zenoh process is [`node`],
//! behind the `node` feature.

pub mod driver;
pub mod metrics;
pub mod motion;
#[cfg(feature = "node")]
pub mod node;
pub mod sea;
pub mod sensing;
pub mod sim;

pub use driver::ArmWatchdog;
pub use metrics::{ErrorMetrics, ErrorSummary, JointLimits};
pub use motion::{read_motion_csv, MotionPipeline, MotionSeries, RawMotion, MOTION_COLUMNS};
pub use sea::SeaState;
pub use sensing::{SensingModel, Sensor, SensorGroup};
pub use sim::{SimConfig, SimState, StepReport, VehicleSim};

/// Errors of the simulator crate.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum SimError {
    /// A malformed motion file; `line` is 1-based (the header is line 1).
    #[error("{source_name}:{line}: {message}")]
    Csv {
        /// The file.
        source_name: String,
        /// The line.
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// A run window that the series does not cover.
    #[error("{source_name}: {message}")]
    Window {
        /// The series.
        source_name: String,
        /// What is wrong.
        message: String,
    },
    /// A configuration value outside its allowed range.
    #[error("invalid {field}: {message}")]
    Invalid {
        /// The configuration field.
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

impl SimError {
    pub(crate) fn invalid(field: &str, message: &str) -> Self {
        Self::Invalid {
            field: field.to_string(),
            message: message.to_string(),
        }
    }
}
