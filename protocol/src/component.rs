//! The kinds of auvms process on the bus: the one list that the launcher, the stall rules, the
//! certificates' defaults and the access control follow.
//!
//! A new kind (a vehicle source, an arm driver, a ROS 2 bridge, a composed onboard process) is
//! added here; every `match` on [`Component`] elsewhere is exhaustive, so the places that must
//! say what the new kind does fail to compile until they do.

use std::fmt;

/// A kind of auvms process: the `<component>` chunk of `log/<component>/<id>` and
/// `alive/<component>/<id>/<incarnation>`, and the key of `up --json`'s `restarts`, `stalls`
/// and `killed_children`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Component {
    /// `vehicle-sim`: the simulator, standing in for the vehicle and arm drivers.
    VehicleSim,
    /// `planner`: the MPC planner.
    Planner,
    /// `predictor`: one forecast stream's predictor.
    Predictor,
    /// `recorder`: the MCAP recorder.
    Recorder,
    /// `view`: the live view (Foxglove WebSocket server).
    View,
    /// `vehicle-mavlink`: a real vehicle's motion from its autopilot over MAVLink (ArduSub),
    /// or from BlueOS's MAVLink-over-Zenoh: a vehicle source.
    VehicleMavlink,
    /// `arm-sim`: the simulated arm alone (beside a real vehicle source).
    ArmSim,
    /// `arm-reach`: a Reach arm over its serial protocol (serial or UDP).
    ArmReach,
    /// `ros2`: the ROS 2 bridge (rmw_zenoh): the run's frames, odometry and joints to ROS,
    /// and with `--arm ros2` the arm (the planner's commands to a ros2_control controller).
    Ros2,
    /// `onboard`: the onboard control loop composed into one process (`up --compose`): the
    /// vehicle source, the planner and the onboard predictors as components of one Zenoh
    /// session. Its components declare their own tokens and speak on their own keys; the
    /// process itself holds the `onboard` certificate and publishes its log lines.
    Onboard,
}

impl Component {
    /// Every kind, in the order `up` starts them (the recorder and the view first, then the
    /// simulator, the predictors and the planner: see `src/launch`).
    pub const ALL: [Component; 10] = [
        Component::VehicleSim,
        Component::Planner,
        Component::Predictor,
        Component::Recorder,
        Component::View,
        Component::VehicleMavlink,
        Component::ArmSim,
        Component::ArmReach,
        Component::Ros2,
        Component::Onboard,
    ];

    /// Its one spelling on the wire, in keys and in `up --json`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::VehicleSim => "vehicle-sim",
            Self::Planner => "planner",
            Self::Predictor => "predictor",
            Self::Recorder => "recorder",
            Self::View => "view",
            Self::VehicleMavlink => "vehicle-mavlink",
            Self::ArmSim => "arm-sim",
            Self::ArmReach => "arm-reach",
            Self::Ros2 => "ros2",
            Self::Onboard => "onboard",
        }
    }

    /// Whether it is a vehicle source: it publishes `vehicle/state` and `disturbance`, paces
    /// the run's steps, and its exit ends the run (the composed onboard process holds one).
    pub const fn is_vehicle_source(self) -> bool {
        match self {
            Self::VehicleSim | Self::VehicleMavlink | Self::Onboard => true,
            Self::Planner
            | Self::Predictor
            | Self::Recorder
            | Self::View
            | Self::ArmSim
            | Self::ArmReach
            | Self::Ros2 => false,
        }
    }

    /// Whether it drives the arm: it takes `arm/command` (the simulator does both).
    pub const fn is_arm(self) -> bool {
        match self {
            Self::VehicleSim | Self::ArmSim | Self::ArmReach | Self::Onboard => true,
            Self::Planner
            | Self::Predictor
            | Self::Recorder
            | Self::View
            | Self::VehicleMavlink
            | Self::Ros2 => false,
        }
    }

    /// The kind of a spelling, if it is one.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.as_str() == s)
    }
}

impl fmt::Display for Component {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_listed_once_and_parses_back() {
        // An exhaustive match: a kind added to the enum but not to ALL fails here.
        let index = |c: Component| match c {
            Component::VehicleSim => 0,
            Component::Planner => 1,
            Component::Predictor => 2,
            Component::Recorder => 3,
            Component::View => 4,
            Component::VehicleMavlink => 5,
            Component::ArmSim => 6,
            Component::ArmReach => 7,
            Component::Ros2 => 8,
            Component::Onboard => 9,
        };
        for (i, c) in Component::ALL.into_iter().enumerate() {
            assert_eq!(index(c), i, "{c} out of place in ALL");
            assert_eq!(Component::parse(c.as_str()), Some(c));
        }
        assert_eq!(Component::parse("router"), None);
    }
}
