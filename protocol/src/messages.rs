//! The message types. Units are in the field names; frames are the reference scenario's
//! (inertial NED {I}, body {B}).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::{DecodeError, ForecastUse, Validate};

mod forecast;
pub use forecast::{
    Forecast, ForecastWire, LinearRecursion, MAX_RECURSION_ORDER, MULTI_RATE_ESTIMATORS,
};

/// The header of every message.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Schema version ([`crate::SCHEMA_VERSION`]).
    pub schema: u32,
    /// Control step index k.
    pub k: u64,
    /// Stamp on the run's clock, ns: wall-clock epoch time in realtime, start epoch + k dT in
    /// lockstep. On the wire `stamp: {sec, nsec}`, the time viewers read.
    #[serde(rename = "stamp", with = "crate::wire::stamp")]
    #[schemars(with = "crate::wire::Stamp")]
    pub stamp_ns: u64,
    /// The source's id (a key-expression chunk).
    pub source: String,
    /// Changes each time a process starts (at most 2^53 - 1, like every integer on the wire).
    pub incarnation: u64,
    /// Sequence number per source and incarnation, from 0.
    pub seq: u64,
}

/// A 3x3 rotation, row-major (9 row-major numbers on the wire).
pub type Rotation = [[f64; 3]; 3];

pub(crate) fn finite(
    field: &'static str,
    v: impl IntoIterator<Item = f64>,
) -> Result<(), DecodeError> {
    if v.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        Err(DecodeError::NonFinite { field })
    }
}

fn flat(r: &Rotation) -> impl Iterator<Item = f64> + '_ {
    r.iter().flatten().copied()
}

/// The measured state at step k (`vehicle/state`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleState {
    /// Header; `k` is the step this state starts.
    pub header: Header,
    /// Time of the state, s from the start of the run.
    pub t_secs: f64,
    /// Joint angles, rad.
    pub q_rad: [f64; 6],
    /// Vehicle position in {I}, m.
    pub vehicle_position_m: [f64; 3],
    /// Vehicle attitude `R_IB` (body to inertial), row-major.
    #[serde(with = "crate::wire::rotation")]
    #[schemars(with = "[f64; 9]")]
    pub vehicle_rotation: Rotation,
    /// Vehicle pose as `[x, y, z, roll, pitch, yaw]`, m and rad (for viewers).
    pub vehicle_eta: [f64; 6],
    /// Whether the arm driver has stopped the arm (no command within the timeout).
    pub arm_stopped: bool,
}

impl Validate for VehicleState {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("t_secs", [self.t_secs])?;
        finite("q_rad", self.q_rad)?;
        finite("vehicle_position_m", self.vehicle_position_m)?;
        finite("vehicle_rotation", flat(&self.vehicle_rotation))?;
        finite("vehicle_eta", self.vehicle_eta)
    }
}

/// The newest disturbance sample known at step k (`disturbance`): the body velocity of step
/// k-1, observed after the fact; none at k = 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// Header; `k` is the step whose forecast this sample feeds.
    pub header: Header,
    /// The step the sample belongs to (k - 1), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_step: Option<u64>,
    /// Time of the sample's step, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_t_secs: Option<f64>,
    /// Body velocity `[u v w p q r]` in {B}, m/s and rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nu: Option<[f64; 6]>,
}

impl Validate for Disturbance {
    fn validate(&self) -> Result<(), DecodeError> {
        if let Some(nu) = self.nu {
            finite("nu", nu)?;
        }
        if let Some(t) = self.sample_t_secs {
            finite("sample_t_secs", [t])?;
        }
        if self.nu.is_some() != self.sample_step.is_some() {
            return Err(DecodeError::Invalid(
                "nu and sample_step must be both present or both absent".into(),
            ));
        }
        Ok(())
    }
}

/// A joint-rate command for one step (`arm/command`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmCommand {
    /// Header; `k` is the step the command is for.
    pub header: Header,
    /// Joint rates over `[t_k, t_k + dT)`, rad/s.
    pub qdot_rad_s: [f64; 6],
}

impl Validate for ArmCommand {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("qdot_rad_s", self.qdot_rad_s)
    }
}

/// The joints an arm process measured (`arm/joints`), one per period: the vehicle source puts
/// the newest in `vehicle/state`, and stops publishing states when they are older than its
/// staleness rule (the planner then stops the arm, as for a dead simulator).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmJoints {
    /// Header; `k` counts the arm's own periods.
    pub header: Header,
    /// Joint angles in the scenario's joint order and signs, rad.
    pub q_rad: [f64; 6],
    /// Joint rates, rad/s (measured, or the rates applied where the arm reports none).
    pub qdot_rad_s: [f64; 6],
    /// Whether the driver has stopped the arm (no command within its timeout, a joint's
    /// feedback missing, a limit crossed).
    pub arm_stopped: bool,
    /// Age of the oldest joint's newest feedback when this was sent, s (0 for a simulated
    /// arm).
    pub feedback_age_secs: f64,
}

impl Validate for ArmJoints {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("q_rad", self.q_rad)?;
        finite("qdot_rad_s", self.qdot_rad_s)?;
        finite("feedback_age_secs", [self.feedback_age_secs])
    }
}

/// A real vehicle source's link (`vehicle/link`), once a second: what it asked the autopilot
/// for and what it gets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleLink {
    /// Header; `k` is the newest step.
    pub header: Header,
    /// The rate asked for ATTITUDE and LOCAL_POSITION_NED (the control rate), Hz.
    pub requested_hz: f64,
    /// ATTITUDE's rate over the last 2 s, Hz.
    pub attitude_hz: f64,
    /// LOCAL_POSITION_NED's rate over the last 2 s, Hz.
    pub position_hz: f64,
    /// Requests sent (`MAV_CMD_SET_MESSAGE_INTERVAL`), the first ones included.
    pub interval_requests: u64,
    /// Requests acknowledged as accepted.
    pub interval_accepted: u64,
    /// Requests refused, or never acknowledged.
    pub interval_refused: u64,
    /// Steps without a fresh sample that were not published (the planner's staleness rule
    /// then applies).
    pub stale_steps: u64,
    /// Steps published on held samples (ATTITUDE slower than the control rate).
    pub held_steps: u64,
    /// Autopilot reboots seen (its boot time went back).
    pub reboots: u64,
    /// Messages from another system id than the vehicle's, dropped.
    pub foreign_messages: u64,
    /// Messages that could not be read (a bad frame, or BlueOS JSON that is not the layout,
    /// too large, or on a key that does not name its sender), dropped.
    #[serde(default)]
    pub malformed_messages: u64,
    /// The vehicle's system id, once its heartbeat was seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub system_id: Option<u8>,
    /// Whether fresh data is arriving.
    pub link_up: bool,
}

impl Validate for VehicleLink {
    fn validate(&self) -> Result<(), DecodeError> {
        finite(
            "requested_hz",
            [self.requested_hz, self.attitude_hz, self.position_hz],
        )
    }
}

/// The end-effector target pose in {I} (`target`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Header.
    pub header: Header,
    /// Target position, m.
    pub position_m: [f64; 3],
    /// Target attitude, row-major.
    #[serde(with = "crate::wire::rotation")]
    #[schemars(with = "[f64; 9]")]
    pub rotation: Rotation,
}

impl Validate for Target {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("position_m", self.position_m)?;
        finite("rotation", flat(&self.rotation))
    }
}

/// Counts of dropped messages by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DropCounts {
    /// Not JSON of the expected type.
    pub malformed: u64,
    /// Another schema version.
    pub schema_version: u64,
    /// NaN or infinite numbers.
    pub non_finite: u64,
    /// Repeated or old sequence number within one incarnation.
    pub stale_sequence: u64,
    /// A forecast shorter than the horizon after alignment.
    pub short_forecast: u64,
    /// Inconsistent content.
    pub invalid: u64,
    /// From a source or incarnation other than the one the key's liveliness token announces
    /// (a command not from the bound planner, a forecast not from its stream's predictor).
    pub foreign: u64,
    /// A sequence number beyond the window ahead of the source's newest
    /// ([`crate::SEQ_WINDOW`]): dropped, never taken as the new newest.
    pub sequence_jump: u64,
    /// Larger than the key's size bound, dropped before it was decoded.
    pub oversize: u64,
    /// Over a rate limit (switch requests).
    pub rate_limited: u64,
}

impl DropCounts {
    /// All drops.
    pub fn total(&self) -> u64 {
        self.malformed
            + self.schema_version
            + self.non_finite
            + self.stale_sequence
            + self.short_forecast
            + self.invalid
            + self.foreign
            + self.sequence_jump
            + self.oversize
            + self.rate_limited
    }
}

/// The planner's status for one step (`planner/status`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlannerStatus {
    /// Header; `k` is the step planned.
    pub header: Header,
    /// The MPC horizon N.
    pub horizon: u64,
    /// The predictor id whose forecast the planner selected.
    pub selected_source: String,
    /// The forecast source actually used at this step: the selected id, or `fallback-last`.
    pub used_source: String,
    /// Whether this step used the planner's own last-value fallback.
    pub fallback: bool,
    /// How far the used forecast was late for this step (0 = on time), whether it was shifted
    /// or re-anchored.
    pub forecast_shift_steps: u64,
    /// How the step's forecast was made ([`crate::FORECAST_USES`]): `fresh` (the selected
    /// stream's forecast for this step), `re-anchored` (a late forecast's model run on the planner's own
    /// newest samples), `shifted` (a late forecast without a usable model, its past rows
    /// dropped) or `fallback` (the planner's own last value).
    pub forecast_use: String,
    /// Which path produced the command: active-set, clarabel, clarabel-fallback, safe-stop.
    pub plan_source: String,
    /// Status of the first backend.
    pub primary_status: String,
    /// Solver iterations.
    pub iterations: u32,
    /// QP solve time, us.
    pub solve_time_us: f64,
    /// Controller work of the step (error model, QP build, solve), us.
    pub step_time_us: f64,
    /// Steps planned so far.
    pub steps: u64,
    /// Steps planned on a fresh forecast so far.
    pub fresh_ticks: u64,
    /// Steps planned on a re-anchored forecast so far.
    pub reanchored_ticks: u64,
    /// Steps planned on a shifted forecast so far.
    pub shifted_ticks: u64,
    /// Steps that used the fallback forecast so far.
    pub fallback_ticks: u64,
    /// Steps that ended in the safe command so far.
    pub safe_stops: u64,
    /// Forecasts the planner's forecast guard replaced by last value so far (beyond the bound
    /// of the recent samples, or non-finite).
    pub guard_trips: u64,
    /// Forecasts dropped so far because their source and incarnation were not the ones the
    /// stream's liveliness token announces (a second publisher on a `forecast/<id>`).
    pub conflicting_sources: u64,
    /// Forecast streams forgotten so far to keep the number tracked bounded (the oldest
    /// inactive one makes room for a new one).
    pub evicted_streams: u64,
    /// Messages dropped so far, by reason.
    pub dropped: DropCounts,
}

impl Validate for PlannerStatus {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("solve_time_us", [self.solve_time_us, self.step_time_us])?;
        if ForecastUse::parse(&self.forecast_use).is_none() {
            return Err(DecodeError::Invalid(format!(
                "forecast_use '{}' (one of {})",
                self.forecast_use,
                crate::FORECAST_USES.join(", ")
            )));
        }
        Ok(())
    }
}

/// The planner's selected forecast source (`planner/forecast-source`), published on change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ForecastSource {
    /// Header; `k` is the first step planned with it.
    pub header: Header,
    /// The selected predictor id.
    pub predictor_id: String,
}

impl Validate for ForecastSource {}

/// The shadow score of one forecast stream (`forecast-score/<predictor-id>`): RMSE against the
/// disturbance that then happened, per horizon step and axis, over a sliding window. On the
/// wire the table is one flat array with its `row_len` ([`ForecastScoreWire`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "ForecastScoreWire", try_from = "ForecastScoreWire")]
pub struct ForecastScore {
    /// Header.
    pub header: Header,
    /// The predictor id scored.
    pub predictor_id: String,
    /// Forecasts per horizon step the window holds.
    pub samples: Vec<u64>,
    /// RMSE per horizon step (row) and axis `[u v w p q r]` (m/s, rad/s).
    pub rmse: Vec<[f64; 6]>,
}

/// [`ForecastScore`] as it is on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "ForecastScore")]
pub struct ForecastScoreWire {
    /// Header.
    pub header: Header,
    /// The predictor id scored.
    pub predictor_id: String,
    /// Forecasts per horizon step the window holds.
    pub samples: Vec<u64>,
    /// Numbers per row of `rmse`: 6 (`[u v w p q r]`).
    pub row_len: u32,
    /// RMSE per horizon step and axis, row after row: horizon step `i`, axis `j` is
    /// `rmse[i * row_len + j]` (m/s, rad/s).
    pub rmse: Vec<f64>,
}

impl From<ForecastScore> for ForecastScoreWire {
    fn from(f: ForecastScore) -> Self {
        Self {
            header: f.header,
            predictor_id: f.predictor_id,
            samples: f.samples,
            row_len: 6,
            rmse: crate::wire::flatten_rows(&f.rmse),
        }
    }
}

impl TryFrom<ForecastScoreWire> for ForecastScore {
    type Error = String;
    fn try_from(w: ForecastScoreWire) -> Result<Self, String> {
        Ok(Self {
            rmse: crate::wire::rows_of("rmse", w.row_len, w.rmse)?,
            header: w.header,
            predictor_id: w.predictor_id,
            samples: w.samples,
        })
    }
}

impl JsonSchema for ForecastScore {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "ForecastScore".into()
    }
    fn json_schema(g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        ForecastScoreWire::json_schema(g)
    }
}

impl Validate for ForecastScore {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("rmse", self.rmse.iter().flatten().copied())
    }
}

/// Ground truth of the simulation at step k (`sim/truth`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimTruth {
    /// Header.
    pub header: Header,
    /// End-effector position error, mm.
    pub pos_error_mm: f64,
    /// End-effector angle error, deg.
    pub ang_error_deg: f64,
    /// End-effector position in {I}, m.
    pub ee_position_m: [f64; 3],
    /// End-effector attitude, row-major.
    #[serde(with = "crate::wire::rotation")]
    #[schemars(with = "[f64; 9]")]
    pub ee_rotation: Rotation,
    /// Whether the command for the previous step was missing (realtime).
    pub missed_tick: bool,
    /// Whether the arm is stopped.
    pub arm_stopped: bool,
    /// The errors are an estimate (a real vehicle: the measured vehicle pose and the arm's
    /// measured joints against the target), not the simulation's truth. Absent when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub estimated: bool,
    /// Under a sensing model (`[sensing]` not exact): the true body velocity `[u v w p q r]`
    /// of the step the sample published with this step stands for (k - 1; under a hold or a
    /// latency the measurement it holds is of an earlier step); shadow scores against the
    /// truth read it (`report`). Absent with exact sensing, where
    /// the sample is the truth, and on a real vehicle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_nu_truth: Option<[f64; 6]>,
}

impl Validate for SimTruth {
    fn validate(&self) -> Result<(), DecodeError> {
        finite("pos_error_mm", [self.pos_error_mm, self.ang_error_deg])?;
        if let Some(nu) = self.sample_nu_truth {
            finite("sample_nu_truth", nu)?;
        }
        finite("ee_position_m", self.ee_position_m)?;
        finite("ee_rotation", flat(&self.ee_rotation))
    }
}

/// The simulator's summary at the end of a run (`sim/summary`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimSummary {
    /// Header.
    pub header: Header,
    /// Mean position error, mm.
    pub pos_mean_mm: f64,
    /// Population std of the position error, mm.
    pub pos_std_mm: f64,
    /// Mean angle error, deg.
    pub ang_mean_deg: f64,
    /// Population std of the angle error, deg.
    pub ang_std_deg: f64,
    /// Steps the metrics cover.
    pub steps: u64,
    /// Steps simulated.
    pub ticks: u64,
    /// Ticks whose command had not arrived (realtime) or timed out (lockstep).
    pub missed_ticks: u64,
    /// Ticks on which the arm was stopped for want of commands.
    pub stopped_ticks: u64,
    /// Commands beyond a speed or joint limit by more than 1e-9.
    pub limit_violations: u64,
    /// Commands dropped because they were not from the planner the simulator is bound to (the
    /// source and incarnation its liveliness token announces).
    pub foreign_commands: u64,
    /// Messages the simulator dropped.
    pub dropped: DropCounts,
    /// State publish to command arrival, median, us.
    pub latency_p50_us: f64,
    /// State publish to command arrival, 99th percentile, us.
    pub latency_p99_us: f64,
    /// State publish to command arrival, maximum, us.
    pub latency_max_us: f64,
    /// Wall time of the run, s.
    pub wall_secs: f64,
    /// The error figures are an estimate from the measured vehicle pose and joints (a real
    /// vehicle: `ee_error_est_*` in summaries and reports). Absent when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub estimated: bool,
}

impl Validate for SimSummary {}

/// A request to the planner's switch queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SwitchRequest {
    /// Header.
    pub header: Header,
    /// The predictor id to use from the next tick on.
    pub predictor_id: String,
}

impl Validate for SwitchRequest {
    fn validate(&self) -> Result<(), DecodeError> {
        crate::validate_chunk("predictor id", &self.predictor_id).map_err(DecodeError::Invalid)
    }
}

/// The planner's answer to a switch request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SwitchReply {
    /// Header.
    pub header: Header,
    /// Whether the switch was accepted.
    pub ok: bool,
    /// What happened, or why not.
    pub message: String,
    /// The selected predictor id after the request.
    pub selected: String,
}

impl Validate for SwitchReply {}
