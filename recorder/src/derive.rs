//! What a recording (or a live viewer) derives from the wire messages for Foxglove: pure, no
//! I/O. A [`Deriver`] holds the system and, per robot, the newest state and the forecasts
//! waiting for a state; for each sample `(key, payload)` it appends the derived messages:
//!
//! | from | topic (under `auvms/<robot>/`) | schema |
//! |---|---|---|
//! | `vehicle/state` | `frames` ([`crate::frames::FRAMES_PER_STATE`] per state, [`crate::frames`]) | `foxglove.FrameTransform` |
//! | the first `vehicle/state`, then every [`SCENE_RESEND_NS`] | `scene` ([`crate::scene`]) | `foxglove.SceneUpdate` |
//! | `target` | `target-pose` (in `world`) | `foxglove.PoseInFrame` |
//! | `forecast/<id>` and the newest state | `forecast-path/<id>` (in `world`) | `foxglove.PosesInFrame` |
//! | `log/<component>/<id>` | `logs` | `foxglove.Log` |
//!
//! Every cache is bounded: [`MAX_ROBOTS`] robots, [`MAX_FORECAST_STREAMS`] forecast streams per
//! robot, [`MAX_WAITING_PER_STREAM`] waiting forecasts per stream, [`MAX_PATH_STEPS`] steps per path; what is beyond a
//! bound is counted in [`DeriveStats`] and derives nothing. A payload that does not decode
//! derives nothing (the recorder keeps it on its raw channel).

use std::collections::BTreeMap;

use protocol::foxglove::{self, Log, LogLevel, PoseInFrame, PosesInFrame, Time};
use protocol::{Forecast, LogLine, Target, Topic, VehicleState};

use crate::frames::{frames_of, pose_of};

/// Robots whose messages are derived from; a further robot's are not (counted).
pub const MAX_ROBOTS: usize = 8;
/// Forecast streams per robot whose paths are derived; a further stream's are not (counted).
pub const MAX_FORECAST_STREAMS: usize = 16;

/// Forecasts of one stream that may wait for the state of their first step (messages of
/// different publishers may reach the recorder out of order); beyond it the oldest is
/// dropped and counted.
pub const MAX_WAITING_PER_STREAM: usize = 64;
/// The most forecast steps a path integrates (a longer forecast's path stops there).
pub const MAX_PATH_STEPS: usize = 256;
/// The scene is sent again once this much of the states' clock has passed since it was last
/// sent (or when that clock goes back), ns: for viewers that join late and players without a
/// backfill of the newest message.
pub const SCENE_RESEND_NS: u64 = 10_000_000_000;
/// The longest step of a forecast a path is integrated with, s (a longer or non-positive one
/// derives no path).
pub const MAX_PATH_DT_SECS: f64 = 10.0;

/// One derived message.
#[derive(Debug, Clone, PartialEq)]
pub struct Derived {
    /// The topic it is recorded on, `auvms/<robot>/<derived topic>`.
    pub topic: String,
    /// Its schema name (a Foxglove one, [`protocol::foxglove::schema_of`] gives the schema).
    pub schema: &'static str,
    /// The message as JSON.
    pub json: Vec<u8>,
    /// Its stamp (the stamp of the message it was derived from), ns.
    pub stamp_ns: u64,
}

/// What the deriver left out, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeriveStats {
    /// Messages of a robot beyond [`MAX_ROBOTS`].
    pub robots_over_bound: u64,
    /// Forecasts of a stream beyond [`MAX_FORECAST_STREAMS`].
    pub streams_over_bound: u64,
    /// Forecasts dropped while waiting for their state: the oldest of a stream with
    /// [`MAX_WAITING_PER_STREAM`] waiting.
    pub forecasts_superseded: u64,
    /// Forecasts that derived no path: every step before the newest state, a step `dt_secs`
    /// out of range, or a path that left the finite numbers.
    pub forecasts_unusable: u64,
}

#[derive(Debug, Default)]
struct RobotView {
    state: Option<VehicleState>,
    /// The newest states by step (at most [`MAX_WAITING_PER_STREAM`]): a forecast that reaches
    /// the recorder after later states starts its path at the state of its own first step.
    recent: std::collections::VecDeque<VehicleState>,
    /// Per stream id, the newest forecast that waits for a state of its first step.
    waiting: BTreeMap<String, std::collections::VecDeque<Forecast>>,
    /// The stream ids seen (at most [`MAX_FORECAST_STREAMS`]).
    streams: std::collections::BTreeSet<String>,
    scene_sent_ns: Option<u64>,
    task_scene_sent_ns: Option<u64>,
}

/// Derives Foxglove's views from the wire messages (see the module's rustdoc).
#[derive(Debug)]
pub struct Deriver {
    system: kinematics::Auvms,
    robots: BTreeMap<String, RobotView>,
    stats: DeriveStats,
}

fn push<T: serde::Serialize>(
    out: &mut Vec<Derived>,
    topic: String,
    schema: &'static str,
    msg: &T,
    stamp_ns: u64,
) {
    // Plain numbers and strings: serialising cannot fail.
    if let Ok(json) = serde_json::to_vec(msg) {
        out.push(Derived {
            topic,
            schema,
            json,
            stamp_ns,
        });
    }
}

/// The rows of a forecast: body velocity `[u v w p q r]` of steps `start_step, start_step + 1,
/// ...` (the one place that reads the forecast's layout).
fn forecast_rows(f: &Forecast) -> impl Iterator<Item = [f64; 6]> + '_ {
    f.steps.iter().copied()
}

/// The vehicle path a forecast predicts from a state: the state's body pose, then the pose
/// after each forecast step from the state's step on, `T_{j+1} = T_j Exp(dt_secs nu_j)` (exact
/// SE(3) integration of the forecast body velocity, as the simulator integrates the vehicle),
/// in `world`. `None` if no step is at or after the state's, `dt_secs` is out of
/// (0, [`MAX_PATH_DT_SECS`]], or a pose is not finite.
pub fn forecast_path(state: &VehicleState, f: &Forecast) -> Option<Vec<foxglove::Pose>> {
    if !(f.dt_secs > 0.0 && f.dt_secs <= MAX_PATH_DT_SECS) {
        return None;
    }
    let skip = usize::try_from(state.header.k.checked_sub(f.start_step)?).ok()?;
    let mut pose =
        kinematics::Transform::from_arrays(&state.vehicle_position_m, &state.vehicle_rotation);
    let mut poses = vec![pose_of(&pose)];
    for nu in forecast_rows(f).skip(skip).take(MAX_PATH_STEPS) {
        pose = kinematics::integrate_body_velocity(&pose, &nu.into(), f.dt_secs);
        poses.push(pose_of(&pose));
    }
    let finite = poses.iter().all(|p| {
        let (v, q) = (&p.position, &p.orientation);
        [v.x, v.y, v.z, q.x, q.y, q.z, q.w]
            .iter()
            .all(|x| x.is_finite())
    });
    (poses.len() > 1 && finite).then_some(poses)
}

impl Deriver {
    /// A deriver for the vehicle-manipulator `system`.
    pub fn new(system: kinematics::Auvms) -> Self {
        Self {
            system,
            robots: BTreeMap::new(),
            stats: DeriveStats::default(),
        }
    }

    /// What was left out so far.
    pub fn stats(&self) -> DeriveStats {
        self.stats
    }

    fn robot(&mut self, robot: &str) -> Option<&mut RobotView> {
        view_of(&mut self.robots, &mut self.stats, robot)
    }

    /// Appends to `out` what the sample `payload` received on `key` derives (nothing for the
    /// keys of the table above's other types, for keys outside the protocol and for payloads
    /// that do not decode).
    pub fn derive(&mut self, key: &str, payload: &[u8], out: &mut Vec<Derived>) {
        let Some((robot, topic)) = Topic::parse(key) else {
            return;
        };
        let at = |t: Topic<'_>| t.key_of(robot);
        match topic {
            Topic::VehicleState => {
                if let Ok(s) = protocol::decode::<VehicleState>(payload) {
                    self.derive_state(robot, s, out);
                }
            }
            Topic::Target => {
                let Ok(t) = protocol::decode::<Target>(payload) else {
                    return;
                };
                if self.robot(robot).is_none() {
                    return;
                }
                let pose = PoseInFrame {
                    timestamp: Time::from_ns(t.header.stamp_ns),
                    frame_id: foxglove::FRAME_WORLD.into(),
                    pose: pose_of(&kinematics::Transform::from_arrays(
                        &t.position_m,
                        &t.rotation,
                    )),
                };
                push(
                    out,
                    at(Topic::TargetPose),
                    foxglove::POSE_IN_FRAME,
                    &pose,
                    t.header.stamp_ns,
                );
            }
            Topic::Forecast(id) => {
                if let Ok(f) = protocol::decode::<Forecast>(payload) {
                    self.derive_forecast(robot, id, f, out);
                }
            }
            Topic::TaskReference => {
                let Ok(r) = protocol::decode::<protocol::TaskReference>(payload) else {
                    return;
                };
                let Some(view) = self.robot(robot) else {
                    return;
                };
                let stamp = r.header.stamp_ns;
                let resend = match view.task_scene_sent_ns {
                    None => true,
                    Some(sent) => stamp < sent || stamp - sent >= SCENE_RESEND_NS,
                };
                if resend {
                    view.task_scene_sent_ns = Some(stamp);
                    let scene = crate::task_scene::task_scene(&r, stamp);
                    push(out, at(Topic::Scene), foxglove::SCENE_UPDATE, &scene, stamp);
                }
            }
            Topic::Log { component, id } => {
                let Ok(l) = protocol::decode::<LogLine>(payload) else {
                    return;
                };
                if self.robot(robot).is_none() {
                    return;
                }
                let level = match l.level.as_str() {
                    "ERROR" => LogLevel::Error,
                    "WARN" => LogLevel::Warning,
                    "INFO" => LogLevel::Info,
                    "DEBUG" | "TRACE" => LogLevel::Debug,
                    _ => LogLevel::Unknown,
                };
                let log = Log {
                    timestamp: Time::from_ns(l.header.stamp_ns),
                    level,
                    message: format!("{}: {}", l.target, l.message),
                    name: format!("{component}/{id}"),
                    file: l.file.unwrap_or_default(),
                    line: l.line.unwrap_or(0),
                };
                push(out, at(Topic::Logs), foxglove::LOG, &log, l.header.stamp_ns);
            }
            _ => {}
        }
    }

    fn derive_state(&mut self, robot: &str, s: VehicleState, out: &mut Vec<Derived>) {
        let Self {
            system,
            robots,
            stats,
        } = self;
        let Some(view) = view_of(robots, stats, robot) else {
            return;
        };
        let stamp = s.header.stamp_ns;
        let frames_topic = Topic::Frames.key_of(robot);
        for f in frames_of(system, &s) {
            push(
                out,
                frames_topic.clone(),
                foxglove::FRAME_TRANSFORM,
                &f,
                stamp,
            );
        }
        let resend = match view.scene_sent_ns {
            None => true,
            Some(sent) => stamp < sent || stamp - sent >= SCENE_RESEND_NS,
        };
        if resend {
            let scene = crate::scene::arm_scene(system, stamp);
            push(
                out,
                Topic::Scene.key_of(robot),
                foxglove::SCENE_UPDATE,
                &scene,
                stamp,
            );
            view.scene_sent_ns = Some(stamp);
        }
        // The forecasts that waited for a state of their first step.
        let mut unusable = 0;
        for (id, queue) in view.waiting.iter_mut() {
            while queue.front().is_some_and(|f| f.start_step <= s.header.k) {
                if let Some(f) = queue.pop_front() {
                    if !path(robot, id, &s, &f, out) {
                        unusable += 1;
                    }
                }
            }
        }
        view.waiting.retain(|_, q| !q.is_empty());
        if view.recent.back().is_none_or(|r| r.header.k < s.header.k) {
            if view.recent.len() >= MAX_WAITING_PER_STREAM {
                view.recent.pop_front();
            }
            view.recent.push_back(s.clone());
        }
        view.state = Some(s);
        stats.forecasts_unusable += unusable;
    }

    fn derive_forecast(&mut self, robot: &str, id: &str, f: Forecast, out: &mut Vec<Derived>) {
        let Some(view) = view_of(&mut self.robots, &mut self.stats, robot) else {
            return;
        };
        if !view.streams.contains(id) {
            if view.streams.len() >= MAX_FORECAST_STREAMS {
                self.stats.streams_over_bound += 1;
                return;
            }
            view.streams.insert(id.to_string());
        }
        // The state of the forecast's own first step if it is still held, else the newest.
        let own = view.recent.iter().find(|r| r.header.k == f.start_step);
        match own.or(view.state.as_ref()) {
            Some(s) if s.header.k >= f.start_step => {
                if !path(robot, id, s, &f, out) {
                    self.stats.forecasts_unusable += 1;
                }
            }
            _ => {
                let queue = view.waiting.entry(id.to_string()).or_default();
                if queue.len() >= MAX_WAITING_PER_STREAM {
                    queue.pop_front();
                    self.stats.forecasts_superseded += 1;
                }
                queue.push_back(f);
            }
        }
    }
}

/// The view of `robot`, made on its first message while there are fewer than [`MAX_ROBOTS`].
fn view_of<'a>(
    robots: &'a mut BTreeMap<String, RobotView>,
    stats: &mut DeriveStats,
    robot: &str,
) -> Option<&'a mut RobotView> {
    if !robots.contains_key(robot) {
        if robots.len() >= MAX_ROBOTS {
            stats.robots_over_bound += 1;
            return None;
        }
        robots.insert(robot.to_string(), RobotView::default());
    }
    robots.get_mut(robot)
}

/// Appends the path of forecast `f` of stream `id` from state `s`; false if it has none.
fn path(robot: &str, id: &str, s: &VehicleState, f: &Forecast, out: &mut Vec<Derived>) -> bool {
    let Some(poses) = forecast_path(s, f) else {
        return false;
    };
    let msg = PosesInFrame {
        timestamp: Time::from_ns(f.header.stamp_ns),
        frame_id: foxglove::FRAME_WORLD.into(),
        poses,
    };
    let topic = Topic::ForecastPath(id).key_of(robot);
    push(
        out,
        topic,
        foxglove::POSES_IN_FRAME,
        &msg,
        f.header.stamp_ns,
    );
    true
}

#[cfg(test)]
#[path = "derive_tests.rs"]
mod tests;
