//! `up --vehicle` and `up --arm`: which process is the run's vehicle source and which drives
//! the arm. The simulator is both by default; a real vehicle or arm splits its roles.

use std::fmt;

use drivers::node::mavlink::{check_blueos_endpoint, BLUEOS_DEFAULT_ENDPOINT, BLUEOS_PREFIX};
use node_kit::ClockKind;

/// Where the vehicle's motion comes from (`--vehicle`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum VehicleChoice {
    /// The simulator (`vehicle-sim`): the sea moves the simulated vehicle.
    #[default]
    Sim,
    /// ArduSub over MAVLink at this address (`vehicle-mavlink --address`).
    Mavlink(String),
    /// BlueOS's MAVLink over Zenoh: the `vehicle-mavlink --address`, `blueos:<endpoint of
    /// BlueOS's Zenoh router>` (see [`VehicleChoice::blueos`]).
    Blueos(String),
    /// mavros's pose and body velocity over rmw_zenoh, on `[ros2]`'s router and topics
    /// (`vehicle-mavlink --address ros2`).
    Ros2,
}

/// Which arm the planner drives (`--arm`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ArmChoice {
    /// The simulated arm: inside the simulator, or `arm-sim` beside a real vehicle.
    #[default]
    Sim,
    /// A Reach arm over its serial protocol at this address (`udp:HOST:PORT` or
    /// `serial:DEVICE`).
    Reach(String),
    /// A ros2_control arm behind the ROS 2 bridge (`ros2 --arm`).
    Ros2,
}

impl std::str::FromStr for VehicleChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sim" => Ok(Self::Sim),
            "blueos" => Ok(Self::blueos(BLUEOS_DEFAULT_ENDPOINT)),
            "ros2" => Ok(Self::Ros2),
            _ => {
                if let Some(endpoint) = s.strip_prefix(BLUEOS_PREFIX) {
                    check_blueos_endpoint(endpoint, false)?;
                    return Ok(Self::blueos(endpoint));
                }
                match s.strip_prefix("mavlink:") {
                    Some(addr) if !addr.starts_with(BLUEOS_PREFIX) => {
                        drivers::node::mavlink::check_address(addr)?;
                        Ok(Self::Mavlink(addr.to_string()))
                    }
                    _ => Err(format!(
                        "'{s}': give sim, mavlink:<address> (e.g. mavlink:udpin:0.0.0.0:14770), \
                         blueos[:tcp/HOST:PORT] or ros2"
                    )),
                }
            }
        }
    }
}

impl std::str::FromStr for ArmChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sim" => Ok(Self::Sim),
            "ros2" => Ok(Self::Ros2),
            _ => match s.strip_prefix("reach:") {
                Some(addr) => {
                    addr.parse::<drivers::node::reach::ReachAddress>()?;
                    Ok(Self::Reach(addr.to_string()))
                }
                None => Err(format!(
                    "'{s}': give sim, reach:udp:HOST:PORT (e.g. reach:udp:192.168.2.4:6789), \
                     reach:serial:DEVICE or ros2"
                )),
            },
        }
    }
}

impl fmt::Display for VehicleChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sim => f.write_str("sim"),
            Self::Mavlink(a) => write!(f, "mavlink:{a}"),
            Self::Blueos(_) if self.blueos_endpoint() == Some(BLUEOS_DEFAULT_ENDPOINT) => {
                f.write_str("blueos")
            }
            Self::Blueos(a) => f.write_str(a),
            Self::Ros2 => f.write_str("ros2"),
        }
    }
}

impl fmt::Display for ArmChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sim => f.write_str("sim"),
            Self::Reach(a) => write!(f, "reach:{a}"),
            Self::Ros2 => f.write_str("ros2"),
        }
    }
}

impl VehicleChoice {
    /// BlueOS's router at `endpoint`.
    pub fn blueos(endpoint: &str) -> Self {
        Self::Blueos(format!("{BLUEOS_PREFIX}{endpoint}"))
    }

    /// The endpoint of BlueOS's router, for `--vehicle blueos`.
    pub fn blueos_endpoint(&self) -> Option<&str> {
        match self {
            Self::Blueos(a) => a.strip_prefix(BLUEOS_PREFIX),
            _ => None,
        }
    }

    /// The `vehicle-mavlink --address` of a real vehicle source (`None`: the simulator).
    pub fn mavlink_address(&self) -> Option<&str> {
        match self {
            Self::Mavlink(a) | Self::Blueos(a) => Some(a),
            Self::Ros2 => Some(drivers::node::mavlink::ROS2_PREFIX),
            Self::Sim => None,
        }
    }
}

/// The endpoint up listens on under `--secure` when BlueOS's router holds the default port.
pub const SECURE_BESIDE_BLUEOS: &str = "tls/127.0.0.1:7448";

/// up's own endpoints when the command line names none: `(listen, connect)`. It listens on
/// `default_listen`, except beside BlueOS: plain, it joins BlueOS's router (which holds
/// 7447 on the vehicle's computer) rather than fight it for the port; under `--secure` the
/// run keeps a TLS session of its own, on [`SECURE_BESIDE_BLUEOS`] when BlueOS's router is on
/// the same port.
pub fn default_endpoints(
    vehicle: &VehicleChoice,
    secure: bool,
    default_listen: &str,
) -> (Vec<String>, Vec<String>) {
    let port = |e: &str| e.rsplit_once(':').map(|(_, p)| p.to_string());
    match vehicle.blueos_endpoint() {
        Some(e) if !secure => (Vec::new(), vec![e.to_string()]),
        Some(e) if port(e) == port(default_listen) => {
            (vec![SECURE_BESIDE_BLUEOS.into()], Vec::new())
        }
        _ => (vec![default_listen.into()], Vec::new()),
    }
}

/// Checks a choice of vehicle and arm against the clock and the security: real hardware runs
/// in realtime only (lockstep is the simulator's alone),
/// and under `--secure` BlueOS's plain router is reached on loopback only.
pub fn check_hardware(
    vehicle: &VehicleChoice,
    arm: &ArmChoice,
    clock: ClockKind,
    secure: bool,
) -> Result<(), String> {
    if let Some(endpoint) = vehicle.blueos_endpoint() {
        check_blueos_endpoint(endpoint, secure)?;
    }
    let real = *vehicle != VehicleChoice::Sim || *arm != ArmChoice::Sim;
    if real && clock == ClockKind::Lockstep {
        return Err(format!(
            "--vehicle {vehicle} --arm {arm} with --clock lockstep: lockstep is the simulator's \
             alone (real hardware paces itself); use --clock realtime"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_parse_and_print_back() {
        for s in [
            "sim",
            "mavlink:udpin:0.0.0.0:14770",
            "mavlink:serial:/dev/ttyACM0:115200",
            "blueos",
            "blueos:tcp/192.168.2.2:7447",
        ] {
            let v: VehicleChoice = s.parse().expect(s);
            assert_eq!(v.to_string(), s);
        }
        for s in [
            "sim",
            "reach:udp:192.168.2.4:6789",
            "reach:serial:/dev/ttyUSB0",
        ] {
            let a: ArmChoice = s.parse().expect(s);
            assert_eq!(a.to_string(), s);
        }
        assert!("mavlink:14770".parse::<VehicleChoice>().is_err());
        assert!("blueos:udp/127.0.0.1:7447"
            .parse::<VehicleChoice>()
            .is_err());
        assert!("mavlink:blueos:tcp/127.0.0.1:7447"
            .parse::<VehicleChoice>()
            .is_err());
        assert_eq!(
            "blueos".parse::<VehicleChoice>().unwrap().mavlink_address(),
            Some("blueos:tcp/127.0.0.1:7447")
        );
        assert!("reach:udp:host".parse::<ArmChoice>().is_err());
        assert!("bluerov"
            .parse::<VehicleChoice>()
            .unwrap_err()
            .contains("mavlink:"));
    }

    #[test]
    fn real_hardware_is_realtime() {
        let m = VehicleChoice::Mavlink("udpin:0.0.0.0:14770".into());
        let check =
            |v: &VehicleChoice, clock, secure| check_hardware(v, &ArmChoice::Sim, clock, secure);
        assert!(check(&m, ClockKind::Realtime, false).is_ok());
        let e = check(&m, ClockKind::Lockstep, false).unwrap_err();
        assert!(e.contains("--clock realtime"), "{e}");
        assert!(check(&VehicleChoice::Sim, ClockKind::Lockstep, false).is_ok());
        assert!(check(&VehicleChoice::Ros2, ClockKind::Realtime, false).is_ok());
        assert!(check(&VehicleChoice::Ros2, ClockKind::Lockstep, false).is_err());
        let ros_arm = |clock| check_hardware(&VehicleChoice::Sim, &ArmChoice::Ros2, clock, false);
        assert!(ros_arm(ClockKind::Realtime).is_ok());
        assert!(ros_arm(ClockKind::Lockstep).is_err());
        let b = VehicleChoice::blueos(BLUEOS_DEFAULT_ENDPOINT);
        assert!(check(&b, ClockKind::Realtime, true).is_ok());
        assert!(check(&b, ClockKind::Lockstep, false).is_err());
    }

    #[test]
    fn a_ros_hosts_router_beyond_loopback_is_refused_under_secure() {
        use drivers::node::mavlink::{check_address, check_ros_router};
        assert!(check_ros_router("tcp/127.0.0.1:7447", true).is_ok());
        let e = check_ros_router("tcp/192.168.2.1:7447", true).unwrap_err();
        assert!(e.contains("loopback only"), "{e}");
        assert!(check_ros_router("tcp/192.168.2.1:7447", false).is_ok());
        assert!(check_ros_router("udp/192.168.2.1:7447", false).is_err());
        assert!(check_address("ros2").is_ok() && check_address("ros2:tcp/10.0.0.2:7447").is_ok());
        assert!(check_address("ros2:udp/10.0.0.2:7447").is_err());
    }

    #[test]
    fn blueos_beyond_loopback_is_refused_under_secure() {
        for e in [
            "tcp/192.168.2.2:7447",
            "tcp/0.0.0.0:7447",
            "tcp/blueos.local:7447",
        ] {
            let b = VehicleChoice::blueos(e);
            assert!(check_hardware(&b, &ArmChoice::Sim, ClockKind::Realtime, false).is_ok());
            let err = check_hardware(&b, &ArmChoice::Sim, ClockKind::Realtime, true).unwrap_err();
            assert!(err.contains("loopback only"), "{err}");
        }
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/[::1]:7447",
            "tcp/localhost:17447",
        ] {
            let b = VehicleChoice::blueos(e);
            assert!(
                check_hardware(&b, &ArmChoice::Sim, ClockKind::Realtime, true).is_ok(),
                "{e}"
            );
        }
    }

    #[test]
    fn up_joins_blueos_router_rather_than_fight_it_for_the_port() {
        let b = VehicleChoice::blueos(BLUEOS_DEFAULT_ENDPOINT);
        let plain = "tcp/127.0.0.1:7447";
        let tls = "tls/127.0.0.1:7447";
        assert_eq!(
            default_endpoints(&b, false, plain),
            (vec![], vec![BLUEOS_DEFAULT_ENDPOINT.to_string()])
        );
        assert_eq!(
            default_endpoints(&b, true, tls),
            (vec![SECURE_BESIDE_BLUEOS.to_string()], vec![])
        );
        let elsewhere = VehicleChoice::blueos("tcp/127.0.0.1:17447");
        assert_eq!(
            default_endpoints(&elsewhere, true, tls),
            (vec![tls.to_string()], vec![])
        );
        assert_eq!(
            default_endpoints(&VehicleChoice::Sim, false, plain),
            (vec![plain.to_string()], vec![])
        );
    }
}
