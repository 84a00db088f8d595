//! The plan of an `up` session, pure: its options, the checks of the flags, the endpoints, and
//! the one builder of every child's command line ([`children`]). A new kind of child is a
//! variant of [`Child`] (its name, its kind and its arguments are then asked for by the
//! compiler); a new flag of a child is a line of [`Child::args`].

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use node_kit::ClockKind;
use protocol::Component;

mod checks;
mod endpoints;
pub mod hardware;

pub use hardware::{
    check_hardware, default_endpoints, ArmChoice, VehicleChoice, SECURE_BESIDE_BLUEOS,
};

pub use checks::{
    check_foxglove, check_secure_robot, check_up_cert, check_wait, session_predictors,
};
pub use endpoints::{child_endpoints, is_loopback_endpoint, remote_hint};

/// One predictor to start: its spec and id.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PredictorLaunch {
    /// `none`, `last`, `arP`.
    pub spec: predictor::PredictorSpec,
    /// Its id (default: the spec).
    pub id: String,
}

impl std::str::FromStr for PredictorLaunch {
    type Err = String;
    /// `SPEC` or `SPEC:ID` (`ar2`, `ar3:topside-ar3`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (spec, id) = s.split_once(':').unwrap_or((s, s));
        let spec: predictor::PredictorSpec = spec.parse().map_err(|e| format!("{e}"))?;
        let id = if id == s {
            spec.to_string()
        } else {
            id.to_string()
        };
        protocol::validate_chunk("predictor id", &id)?;
        Ok(Self { spec, id })
    }
}

/// A predictor of the session: started by `up`, or expected to join over the network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SessionPredictor {
    /// A child process of `up`.
    Local(PredictorLaunch),
    /// No process: a predictor with this id joins from another host.
    Remote(String),
}

impl SessionPredictor {
    /// Its id.
    pub fn id(&self) -> &str {
        match self {
            Self::Local(p) => &p.id,
            Self::Remote(id) => id,
        }
    }
}

/// Options of `up`.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// The auvms executable to start the components with.
    pub exe: PathBuf,
    /// The resolved scenario every component is started with (`--config FILE`).
    pub config_file: PathBuf,
    /// The sea (`--motion FILE`), if not the built-in one.
    pub motion: Option<PathBuf>,
    /// The command line the user typed after `auvms up`, for the recording's metadata
    /// (`scenario_flags`).
    pub scenario_flags: String,
    /// Robot id.
    pub robot: String,
    /// Which clock.
    pub clock: ClockKind,
    /// Horizon N.
    pub horizon: usize,
    /// Predictors, local and remote; the planner starts on the first.
    pub predictors: Vec<SessionPredictor>,
    /// Lockstep with a remote predictor selected: how long to wait for it to join.
    pub remote_wait: Duration,
    /// Endpoints up's own session listens on (where a topside host may join).
    pub listen: Vec<String>,
    /// Endpoints up's own session connects to (a system or a router it joins).
    pub connect: Vec<String>,
    /// Endpoints the children connect to (up's own listen endpoint, or --connect).
    pub child_connect: Vec<String>,
    /// A secure tether: the certificate directory every child is started with (`--secure
    /// DIR`; each child uses its own certificate of it).
    pub secure: Option<PathBuf>,
    /// Steps in the run (for the progress display).
    pub steps: u64,
    /// The control period (stalls are counted in it).
    pub period: Duration,
    /// The simulator's resend period of a waiting lockstep step (a restarted component has at
    /// least that long more before it can stall).
    pub resend: Duration,
    /// Draw the live summary.
    pub live: bool,
    /// Record the session into this file (the recorder starts first).
    pub record: Option<PathBuf>,
    /// Serve the session live over the Foxglove WebSocket protocol on this address (the live
    /// view starts before the components, like the recorder).
    pub foxglove: Option<SocketAddr>,
    /// The task's metrics, fed by what the run publishes (a `pile-raster` task only).
    pub task: Option<planner::task::TaskJoin>,
    /// The run's vehicle source (`--vehicle`).
    pub vehicle: VehicleChoice,
    /// The run's arm (`--arm`).
    pub arm: ArmChoice,
    /// Start the ROS 2 bridge (`--ros2`).
    pub ros2: bool,
    /// Compose the onboard loop (the vehicle source, the local predictors, the planner) into
    /// one process (`--compose`).
    pub compose: bool,
    /// Real-time scheduling of the control processes (`--rt`).
    pub rt: node_kit::rt::RtArgs,
}

/// One child of a session.
#[derive(Debug, Clone, Copy)]
pub enum Child<'a> {
    /// The recorder, recording into this file (a part of the session's recording).
    Recorder(&'a Path),
    /// The live view, serving on this address.
    View(SocketAddr),
    /// A local predictor.
    Predictor(&'a PredictorLaunch),
    /// The planner, starting on the session's first predictor.
    Planner,
    /// The simulator, whose exit ends the run.
    VehicleSim,
    /// A real vehicle over MAVLink at this address: the vehicle source, whose exit ends the
    /// run.
    VehicleMavlink(&'a str),
    /// The simulated arm alone (beside a real vehicle source).
    ArmSim,
    /// A Reach arm at this address.
    ArmReach(&'a str),
    /// The ROS 2 bridge (`up --ros2`).
    Ros2,
    /// The onboard loop composed into one process (`up --compose`): the children of
    /// [`composed`] as its components. It holds the vehicle source: its exit ends the run.
    Onboard,
}

impl Child<'_> {
    /// Its kind (`up --json`'s key of its restarts).
    pub fn kind(&self) -> Component {
        match self {
            Child::Recorder(_) => Component::Recorder,
            Child::View(_) => Component::View,
            Child::Predictor(_) => Component::Predictor,
            Child::Planner => Component::Planner,
            Child::VehicleSim => Component::VehicleSim,
            Child::VehicleMavlink(_) => Component::VehicleMavlink,
            Child::ArmSim => Component::ArmSim,
            Child::ArmReach(_) => Component::ArmReach,
            Child::Ros2 => Component::Ros2,
            Child::Onboard => Component::Onboard,
        }
    }

    /// Who it is, in messages: `predictor ar2`, `planner`, ...
    pub fn name(&self) -> String {
        match self {
            Child::View(_) => "live view".to_string(),
            Child::Predictor(p) => format!("predictor {}", p.id),
            Child::Recorder(_)
            | Child::Planner
            | Child::VehicleSim
            | Child::VehicleMavlink(_)
            | Child::ArmSim
            | Child::ArmReach(_)
            | Child::Ros2 => self.kind().to_string(),
            Child::Onboard => "onboard process".to_string(),
        }
    }

    /// Whether it runs the control loop (the vehicle source, the planner, a predictor): `--rt`
    /// applies to it.
    fn is_control(&self) -> bool {
        matches!(
            self,
            Child::Predictor(_)
                | Child::Planner
                | Child::VehicleSim
                | Child::VehicleMavlink(_)
                | Child::Onboard
        )
    }

    /// Its own arguments (its subcommand first; [`command_line`] adds what every child gets),
    /// with `--rt` for the control loop's processes. The horizon is not among them: every
    /// child reads N (and a predictor its forecast's length, N + 2) from the resolved scenario
    /// file.
    pub fn args(&self, opts: &UpOptions) -> Vec<String> {
        let mut v = self.own_args(opts);
        if self.is_control() {
            v.extend(opts.rt.to_args());
        }
        v
    }

    /// Its own arguments, without `--rt`: those of the onboard process's components.
    fn own_args(&self, opts: &UpOptions) -> Vec<String> {
        let clock = opts.clock.as_str();
        match self {
            Child::Recorder(out) => strings(&[
                "record",
                "--out",
                &out.display().to_string(),
                "--clock",
                clock,
                // The flags the user typed, for the recording's metadata (its `--config` is
                // the resolved file, which is gone after the session).
                "--session-flags",
                &opts.scenario_flags,
            ]),
            Child::View(addr) => strings(&["view", "--foxglove", &addr.to_string()]),
            Child::Predictor(p) => strings(&[
                "predictor",
                "--model",
                &p.spec.to_string(),
                "--id",
                &p.id,
                "--clock",
                clock,
            ]),
            Child::Planner => {
                let mut v = strings(&[
                    "planner",
                    "--predictor",
                    opts.predictors[0].id(),
                    "--clock",
                    clock,
                ]);
                if waits_for_remote(opts) == Some(false) {
                    // Realtime: the planner starts at once on its fallback and takes the
                    // remote stream when it arrives.
                    v.extend(strings(&["--startup-timeout", "0"]));
                }
                v
            }
            Child::VehicleSim => {
                let mut v = strings(&["vehicle-sim", "--clock", clock]);
                if opts.arm != ArmChoice::Sim {
                    v.push("--external-arm".into());
                }
                v
            }
            Child::VehicleMavlink(addr) => strings(&["vehicle-mavlink", "--address", addr]),
            Child::ArmSim => strings(&["arm-sim"]),
            Child::ArmReach(addr) => strings(&["arm-reach", "--address", addr]),
            Child::Ros2 if opts.arm == ArmChoice::Ros2 => strings(&["ros2", "--arm"]),
            Child::Ros2 => strings(&["ros2"]),
            Child::Onboard => {
                let mut v = strings(&["onboard"]);
                for c in composed(opts) {
                    v.push("--component".into());
                    v.push(c.own_args(opts).join(" "));
                }
                v
            }
        }
    }
}

/// The children `up --compose` runs as components of the onboard process, in start order:
/// the local predictors, the planner and the vehicle source.
pub fn composed(opts: &UpOptions) -> Vec<Child<'_>> {
    let mut v = Vec::new();
    for p in &opts.predictors {
        if let SessionPredictor::Local(p) = p {
            v.push(Child::Predictor(p));
        }
    }
    v.push(Child::Planner);
    match opts.vehicle.mavlink_address() {
        Some(addr) => v.push(Child::VehicleMavlink(addr)),
        None => v.push(Child::VehicleSim),
    }
    v
}

/// With `--compose`: every component's arguments are one word each of its `--component`
/// argument, so none may hold a space.
pub fn check_compose(opts: &UpOptions) -> Result<(), String> {
    if !opts.compose {
        return Ok(());
    }
    for c in composed(opts) {
        if let Some(a) = c
            .own_args(opts)
            .iter()
            .find(|a| a.contains(char::is_whitespace))
        {
            return Err(format!(
                "--compose: the {}'s argument '{a}' holds a space, which a composed component                  cannot take: leave --compose out",
                c.name()
            ));
        }
    }
    Ok(())
}

/// With a remote predictor selected: whether the planner waits for it before it starts
/// (lockstep, `true`) or plans on its fallback until it joins (realtime, `false`).
pub fn waits_for_remote(opts: &UpOptions) -> Option<bool> {
    match opts.predictors.first() {
        Some(SessionPredictor::Remote(_)) => Some(opts.clock == ClockKind::Lockstep),
        _ => None,
    }
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

/// Every child of the session in start order: the recorder and the live view (each waited
/// for), the ROS 2 bridge, the local predictors, the planner, the arm of its own (if any),
/// the vehicle source; with `--compose`, one onboard process holding the predictors, the
/// planner and the vehicle source after the arm.
pub fn children(opts: &UpOptions) -> Vec<Child<'_>> {
    let mut v = Vec::new();
    v.extend(opts.record.as_deref().map(Child::Recorder));
    v.extend(opts.foxglove.map(Child::View));
    if opts.ros2 || opts.arm == ArmChoice::Ros2 {
        v.push(Child::Ros2);
    }
    let mut onboard = composed(opts);
    let source = onboard.pop();
    if !opts.compose {
        v.append(&mut onboard);
    }
    // The arm before the vehicle source, which assembles states from its joints.
    match (&opts.vehicle, &opts.arm) {
        (VehicleChoice::Sim, ArmChoice::Sim) => {}
        (_, ArmChoice::Reach(addr)) => v.push(Child::ArmReach(addr)),
        // The ROS 2 bridge is the arm.
        (_, ArmChoice::Ros2) => {}
        (_, ArmChoice::Sim) => v.push(Child::ArmSim),
    }
    match opts.compose {
        true => v.push(Child::Onboard),
        false => v.extend(source),
    }
    v
}

/// A child's whole command line (after the executable): its own arguments, then what every
/// child gets: the resolved scenario, the sea, the robot, the parent's pid, the endpoints and
/// the certificate directory.
pub fn command_line(opts: &UpOptions, args: &[String], parent_pid: u32) -> Vec<String> {
    let mut v: Vec<String> = args.to_vec();
    v.push("--config".into());
    v.push(opts.config_file.display().to_string());
    if let Some(m) = &opts.motion {
        v.push("--motion".into());
        v.push(m.display().to_string());
    }
    v.extend(["--robot".into(), opts.robot.clone()]);
    v.extend(["--parent-pid".into(), parent_pid.to_string()]);
    for e in &opts.child_connect {
        v.extend(["--connect".into(), e.clone()]);
    }
    if let Some(dir) = &opts.secure {
        v.extend(["--secure".into(), dir.display().to_string()]);
    }
    v
}

/// What to do when a child fails to start: the hint of the children `up` waits for (their
/// liveliness token) before it starts the next; `None` for the others.
pub fn ready_hint(kind: Component) -> Option<&'static str> {
    match kind {
        Component::Recorder => Some("pass --no-record to run without it"),
        Component::View => {
            Some("pass --foxglove HOST:PORT with a free port, or leave --foxglove out")
        }
        Component::VehicleSim
        | Component::Planner
        | Component::Predictor
        | Component::VehicleMavlink
        | Component::ArmSim
        | Component::ArmReach
        | Component::Ros2
        | Component::Onboard => None,
    }
}

/// The options of a test: the reference run with `ar2`, connecting to `tcp/127.0.0.1:7447`.
#[cfg(test)]
pub(crate) fn example(clock: ClockKind) -> UpOptions {
    UpOptions {
        exe: PathBuf::from("auvms"),
        config_file: PathBuf::from("run/scenario.toml"),
        motion: None,
        scenario_flags: "--seed 3".into(),
        robot: "spir".into(),
        clock,
        horizon: 3,
        predictors: vec![SessionPredictor::Local(PredictorLaunch {
            spec: predictor::PredictorSpec::Ar(2),
            id: "ar2".into(),
        })],
        remote_wait: Duration::from_secs(30),
        listen: vec!["tcp/127.0.0.1:7447".into()],
        connect: Vec::new(),
        child_connect: vec!["tcp/127.0.0.1:7447".into()],
        secure: None,
        steps: 200,
        period: Duration::from_millis(50),
        resend: Duration::from_millis(200),
        live: false,
        record: None,
        foxglove: None,
        task: None,
        vehicle: VehicleChoice::Sim,
        arm: ArmChoice::Sim,
        ros2: false,
        compose: false,
        rt: Default::default(),
    }
}

#[cfg(test)]
mod tests;
