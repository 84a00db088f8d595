//! The scenario configuration: TOML, with configs/reference.toml built in as the default.
//! Precedence: the built-in reference, then the file given with `--config` (only the fields it
//! names), then command-line flags. Validated once; an error names the file, the field and the
//! allowed range.

use kinematics::so3::rotation_from_euler;
use kinematics::{Arm, Auvms, DhRow, Mount, Transform, JOINTS};
use nalgebra::{Vector3, Vector6};
use planner::{ActiveSetSettings, ClarabelSettings, MpcConfig};

use serde::{Deserialize, Serialize};
use vehicle_sim::{MotionPipeline, SimConfig};

/// The reference scenario, as shipped in configs/reference.toml.
pub const REFERENCE_TOML: &str = include_str!("../configs/reference.toml");

/// Errors of loading or checking a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be parsed or has an unknown field.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A value outside its allowed range.
    #[error("{file}: invalid {field}: {message}")]
    Invalid {
        /// The file the value came from (or "command line").
        file: String,
        /// The field, as `table.key`.
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

mod sections;
mod sensing;
mod task;

pub use sections::*;
pub use sensing::{AngularSensing, LinearSensing, SensingPreset, SensingSection, SENSING_PRESETS};
pub use task::TaskSection;

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// `[timing]`.
    pub timing: Timing,
    /// `[arm]`.
    pub arm: ArmConfig,
    /// `[mount]`.
    pub mount: MountConfig,
    /// `[vehicle]`.
    pub vehicle: VehicleConfig,
    /// `[initial]` (optional: a run starts at the nominal configuration without it).
    #[serde(default)]
    pub initial: InitialSection,
    /// `[mpc]`.
    pub mpc: MpcSection,
    /// `[predictor]`.
    pub predictor: PredictorSection,
    /// `[disturbance]`.
    pub disturbance: DisturbanceSection,
    /// `[noise]`.
    pub noise: NoiseSection,
    /// `[runtime]`.
    #[serde(default)]
    pub runtime: RuntimeSection,
    /// `[task]` (optional: a hold without it).
    #[serde(default)]
    pub task: TaskSection,
    /// `[reach]`: the Reach arm's joint map.
    #[serde(default)]
    pub reach: sections::ReachSection,
    /// `[ros2]`: the ROS 2 bridge.
    #[serde(default)]
    pub ros2: sections::Ros2Section,
    /// `[sensing]`: what the predictors and the planner see of the body velocity.
    #[serde(default)]
    pub sensing: SensingSection,
}

fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) if slot.is_table() && v.is_table() => merge(slot, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// How a check reports a bad value: the field and what is wrong (the file is the caller's).
type Bad<'a> = dyn Fn(&str, String) -> Result<(), ConfigError> + 'a;

impl Scenario {
    /// The built-in reference scenario.
    pub fn reference() -> Self {
        // The embedded file is checked by a test; a failure here is a build defect.
        #[allow(clippy::expect_used)]
        Self::from_toml_str(REFERENCE_TOML, "configs/reference.toml")
            .expect("the built-in reference configuration is valid")
    }

    /// The reference scenario overlaid with the TOML text of `file`.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let parse = |t: &str, f: &str| {
            t.parse::<toml::Table>()
                .map(toml::Value::Table)
                .map_err(|e| ConfigError::Parse {
                    file: f.to_string(),
                    message: e.to_string(),
                })
        };
        let mut base = parse(REFERENCE_TOML, "configs/reference.toml")?;
        let over = parse(text, file)?;
        merge(&mut base, over);
        let s: Scenario = base
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse {
                file: file.to_string(),
                message: e.to_string(),
            })?;
        s.validate(file)?;
        Ok(s)
    }

    /// Checks every value; `file` is named in the error.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |field: &str, message: String| {
            Err(ConfigError::Invalid {
                file: file.to_string(),
                field: field.to_string(),
                message,
            })
        };
        self.check_timing(&bad)?;
        self.check_arm(&bad)?;
        self.check_models(&bad)?;
        self.check_runtime_and_noise(&bad)?;
        self.check_ros2(&bad)?;
        (self.sensing.model().check(self.timing.dt_secs))
            .or_else(|e| bad("sensing", e.to_string()))?;
        self.check_task(&bad)
    }

    /// `[ros2]`: ROS's naming rules.
    fn check_ros2(&self, bad: &Bad<'_>) -> Result<(), ConfigError> {
        let r = &self.ros2;
        ros2::names::check_domain(r.domain).or_else(|m| bad("ros2.domain", m))?;
        ros2::names::check_namespace(&r.namespace).or_else(|m| bad("ros2.namespace", m))?;
        ros2::names::check_token(&r.node).or_else(|m| bad("ros2.node", m))?;
        for (field, topic) in [
            ("ros2.tf_topic", &r.tf_topic),
            ("ros2.odometry_topic", &r.odometry_topic),
            ("ros2.joint_states_topic", &r.joint_states_topic),
            ("ros2.command_topic", &r.command_topic),
            ("ros2.pose_topic", &r.pose_topic),
            ("ros2.velocity_topic", &r.velocity_topic),
        ] {
            ros2::names::check_topic(topic).or_else(|m| bad(field, m))?;
        }
        for (i, n) in r.joint_names.iter().enumerate() {
            if n.is_empty() || n.contains(['/', '"']) {
                return bad(
                    "ros2.joint_names",
                    format!("joint {}: '{n}' is not a name", i + 1),
                );
            }
        }
        for (field, f) in [
            ("ros2.map_frame", &r.map_frame),
            ("ros2.base_frame", &r.base_frame),
            ("ros2.arm_base_frame", &r.arm_base_frame),
            ("ros2.link_frame_prefix", &r.link_frame_prefix),
            ("ros2.end_effector_frame", &r.end_effector_frame),
        ] {
            ros2::names::check_token(f).or_else(|m| bad(field, m))?;
        }
        if r.router.trim().is_empty() {
            return bad(
                "ros2.router",
                "empty: give the ROS host's router, e.g. tcp/127.0.0.1:7447".into(),
            );
        }
        Ok(())
    }

    /// `[timing]`.
    fn check_timing(&self, bad: &Bad<'_>) -> Result<(), ConfigError> {
        let t = &self.timing;
        if !(t.dt_secs.is_finite() && t.dt_secs > 0.0 && t.dt_secs <= 10.0) {
            return bad(
                "timing.dt_secs",
                format!("{} is outside (0, 10] s", t.dt_secs),
            );
        }
        if !(t.duration_secs.is_finite() && t.duration_secs >= t.dt_secs) {
            return bad(
                "timing.duration_secs",
                format!(
                    "{} must be at least one period ({} s)",
                    t.duration_secs, t.dt_secs
                ),
            );
        }
        if !(t.start_secs.is_finite() && t.start_secs >= 0.0) {
            return bad(
                "timing.start_secs",
                format!("{} must be >= 0", t.start_secs),
            );
        }
        if !(t.metrics_from_secs.is_finite() && t.metrics_from_secs >= 0.0) {
            return bad(
                "timing.metrics_from_secs",
                format!("{} must be >= 0", t.metrics_from_secs),
            );
        }
        if t.metrics_from_secs >= t.duration_secs {
            return bad(
                "timing.metrics_from_secs",
                format!(
                    "{} s leaves no step to measure in a run of {} s",
                    t.metrics_from_secs, t.duration_secs
                ),
            );
        }
        Ok(())
    }

    /// `[arm]`, `[mount]`, `[vehicle]`.
    fn check_arm(&self, bad: &Bad<'_>) -> Result<(), ConfigError> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (i, row) in self.arm.dh.iter().enumerate() {
            if !finite(row) {
                return bad("arm.dh", format!("row {} has a non-finite value", i + 1));
            }
        }
        for i in 0..JOINTS {
            let (lo, hi, q0) = (
                self.arm.q_min_rad[i],
                self.arm.q_max_rad[i],
                self.arm.q0_rad[i],
            );
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return bad(
                    "arm.q_min_rad / arm.q_max_rad",
                    format!(
                        "joint {}: need finite q_min <= q_max, got [{lo}, {hi}]",
                        i + 1
                    ),
                );
            }
            if !(lo <= q0 && q0 <= hi) {
                return bad(
                    "arm.q0_rad",
                    format!("joint {}: {q0} is outside its limits [{lo}, {hi}]", i + 1),
                );
            }
            let v = self.arm.qdot_max_rad_s[i];
            if !(v.is_finite() && v >= 0.0) {
                return bad(
                    "arm.qdot_max_rad_s",
                    format!("joint {}: {v} must be finite and >= 0", i + 1),
                );
            }
        }
        if !finite(&self.mount.r_bo_m) || !finite(&self.mount.rpy_rad) {
            return bad("mount", "every value must be finite".into());
        }
        if !finite(&self.vehicle.eta0) {
            return bad("vehicle.eta0", "every value must be finite".into());
        }
        self.check_initial(bad)
    }

    /// `[initial]`: finite, the joints inside their limits.
    fn check_initial(&self, bad: &Bad<'_>) -> Result<(), ConfigError> {
        if let Some(q) = &self.initial.q_rad {
            for (i, &v) in q.iter().enumerate() {
                let (lo, hi) = (self.arm.q_min_rad[i], self.arm.q_max_rad[i]);
                if !(v.is_finite() && lo <= v && v <= hi) {
                    return bad(
                        "initial.q_rad",
                        format!("joint {}: {v} is outside its limits [{lo}, {hi}]", i + 1),
                    );
                }
            }
        }
        if let Some(eta) = &self.initial.eta {
            if let Some(i) = eta.iter().position(|v| !v.is_finite()) {
                return bad(
                    "initial.eta",
                    format!("value {} ({}) must be finite", i + 1, eta[i]),
                );
            }
        }
        Ok(())
    }

    /// The joints a run starts at, rad: `initial.q_rad`, else the nominal `arm.q0_rad`.
    pub fn initial_q_rad(&self) -> [f64; JOINTS] {
        self.initial.q_rad.unwrap_or(self.arm.q0_rad)
    }

    /// The vehicle pose a run starts at: `initial.eta`, else the nominal `vehicle.eta0`.
    pub fn initial_eta(&self) -> [f64; 6] {
        self.initial.eta.unwrap_or(self.vehicle.eta0)
    }

    /// `[disturbance]`, `[predictor]`, `[mpc]`, the pipeline and the sea.
    fn check_models(&self, bad: &Bad<'_>) -> Result<(), ConfigError> {
        let d = &self.disturbance;
        if !(d.station_keeping_tau_secs.is_finite() && d.station_keeping_tau_secs >= 0.0) {
            return bad(
                "disturbance.station_keeping_tau_secs",
                format!("{} must be >= 0 (0 = off)", d.station_keeping_tau_secs),
            );
        }
        let p = &self.predictor;
        if !(1..=10_000).contains(&p.window) {
            return bad(
                "predictor.window",
                format!("{} is outside 1..=10000", p.window),
            );
        }
        if !p.model.is_runtime() {
            return bad(
                "predictor.model",
                "oracle is offline only (sweep and evaluate): choose none, last, arP, rlsP or mrP"
                    .into(),
            );
        }
        if let Err(e) = predictor::check_forgetting(p.forgetting) {
            return bad("predictor.forgetting", e.to_string());
        }
        if let Err(e) = p.model.check_window(p.window) {
            return bad("predictor.window", e.to_string());
        }
        if let Err(e) = self.mpc_config(self.mpc.horizon).validate() {
            return bad("mpc", e.to_string());
        }
        if let Err(e) = self.pipeline().validate() {
            return bad("disturbance", e.to_string());
        }
        if let Err(e) = d.sea.validate(self.timing.dt_secs) {
            return bad("disturbance.sea", e.to_string());
        }
        Ok(())
    }

    /// `[runtime]` and `[noise]`, and the seeds (TOML integers are 64-bit signed: a resolved
    /// scenario is written to a file for every process of `up`, and recorded).
    fn check_runtime_and_noise(&self, bad: &Bad<'_>) -> Result<(), ConfigError> {
        for (field, v) in [
            ("disturbance.seed", self.disturbance.seed),
            ("noise.seed", self.noise.seed),
        ] {
            if v > i64::MAX as u64 {
                return bad(
                    field,
                    format!("{v} is beyond {} (a TOML integer)", i64::MAX),
                );
            }
        }
        let r = &self.runtime;
        for (field, v, lo, hi) in [
            (
                "runtime.resend_period_secs",
                r.resend_period_secs,
                0.001,
                60.0,
            ),
            (
                "runtime.lockstep_timeout_secs",
                r.lockstep_timeout_secs,
                0.001,
                3600.0,
            ),
            (
                "runtime.forecast_wait_periods",
                r.forecast_wait_periods,
                0.0,
                1.0,
            ),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return bad(field, format!("{v} is outside [{lo}, {hi}]"));
            }
        }
        for (field, v, lo, hi) in [
            (
                "runtime.command_timeout_periods",
                u64::from(r.command_timeout_periods),
                1,
                1000,
            ),
            (
                "runtime.stale_forecast_periods",
                r.stale_forecast_periods,
                0,
                1000,
            ),
            (
                "runtime.model_stale_periods",
                r.model_stale_periods,
                0,
                1000,
            ),
            ("runtime.score_window", r.score_window as u64, 1, 1_000_000),
            (
                "runtime.score_every_steps",
                r.score_every_steps,
                1,
                1_000_000,
            ),
        ] {
            if !(lo..=hi).contains(&v) {
                return bad(field, format!("{v} is outside {lo}..={hi}"));
            }
        }
        for (field, v) in [
            ("noise.joint_rate_rad_s", self.noise.joint_rate_rad_s),
            ("noise.position_m", self.noise.position_m),
            ("noise.attitude_rad", self.noise.attitude_rad),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, format!("{v} must be finite and >= 0 (0 = off)"));
            }
        }
        Ok(())
    }

    /// The arm and its mount.
    pub fn system(&self) -> Result<Auvms, ConfigError> {
        let rows = self.arm.dh.map(|r| DhRow {
            a_m: r[0],
            alpha_rad: r[1],
            d_m: r[2],
            theta_offset_rad: r[3],
        });
        let arm = Arm::new(rows).map_err(|e| ConfigError::Invalid {
            file: "configuration".into(),
            field: "arm.dh".into(),
            message: e.to_string(),
        })?;
        Ok(Auvms {
            arm,
            mount: Mount {
                body_to_base: Transform {
                    rotation: rotation_from_euler(&Vector3::from(self.mount.rpy_rad)),
                    translation: Vector3::from(self.mount.r_bo_m),
                },
            },
        })
    }

    /// The predictors' construction parameters (window, forgetting factor).
    pub fn predictor_params(&self) -> predictor::PredictorParams {
        predictor::PredictorParams {
            window: self.predictor.window,
            forgetting: self.predictor.forgetting,
        }
    }

    /// The MPC configuration for horizon `horizon`.
    pub fn mpc_config(&self, horizon: usize) -> MpcConfig {
        MpcConfig {
            horizon,
            dt_secs: self.timing.dt_secs,
            w_position_per_mm2: self.mpc.w_position_per_mm2,
            w_attitude_per_deg2: self.mpc.w_attitude_per_deg2,
            w_acceleration_per_rad2_s4: self.mpc.w_acceleration_per_rad2_s4,
            qdot_max_rad_s: self.arm.qdot_max_rad_s,
            q_min_rad: self.arm.q_min_rad,
            q_max_rad: self.arm.q_max_rad,
            q_nominal_rad: self.arm.q0_rad,
            backend: self.mpc.backend,
            active_set: ActiveSetSettings {
                max_iterations: self.mpc.active_set_max_iterations,
                ..ActiveSetSettings::default()
            },
            clarabel: ClarabelSettings {
                max_iterations: self.mpc.clarabel_max_iterations,
                time_limit_secs: self.mpc.clarabel_time_limit_secs,
                ..ClarabelSettings::default()
            },
        }
    }

    /// The simulator configuration.
    pub fn sim_config(&self) -> Result<SimConfig, ConfigError> {
        let tau = self.disturbance.station_keeping_tau_secs;
        Ok(SimConfig {
            dt_secs: self.timing.dt_secs,
            system: self.system()?,
            q0_rad: self.arm.q0_rad,
            eta0: Vector6::from(self.vehicle.eta0),
            q_initial_rad: self.initial_q_rad(),
            eta_initial: Vector6::from(self.initial_eta()),
            qdot_max_rad_s: self.arm.qdot_max_rad_s,
            q_min_rad: self.arm.q_min_rad,
            q_max_rad: self.arm.q_max_rad,
            station_keeping_tau_secs: (tau > 0.0).then_some(tau),
            joint_rate_noise_rad_s: self.noise.joint_rate_rad_s,
            position_noise_m: self.noise.position_m,
            attitude_noise_rad: self.noise.attitude_rad,
            noise_seed: self.noise.seed,
        })
    }

    /// The motion-file pipeline.
    pub fn pipeline(&self) -> MotionPipeline {
        MotionPipeline {
            dt_secs: self.timing.dt_secs,
            yaw_scale: self.disturbance.yaw_scale,
            amplitude_scale: self.disturbance.amplitude_scale,
        }
    }

    /// The speed and joint limits every command is held to.
    pub fn limits(&self) -> vehicle_sim::JointLimits {
        vehicle_sim::JointLimits {
            dt_secs: self.timing.dt_secs,
            qdot_max_rad_s: self.arm.qdot_max_rad_s,
            q_min_rad: self.arm.q_min_rad,
            q_max_rad: self.arm.q_max_rad,
        }
    }

    /// The error metrics of a run of `steps` steps.
    pub fn error_metrics(&self, steps: usize) -> vehicle_sim::ErrorMetrics {
        vehicle_sim::ErrorMetrics::new(self.timing.metrics_from_secs, self.timing.dt_secs, steps)
    }

    /// A controller holding `target` at horizon `horizon`.
    pub fn controller(
        &self,
        horizon: usize,
        target: Transform,
    ) -> Result<planner::Controller, ConfigError> {
        let invalid = |field: &str, message: String| ConfigError::Invalid {
            file: "configuration".into(),
            field: field.into(),
            message,
        };
        planner::Controller::new(self.system()?, self.mpc_config(horizon), target)
            .map_err(|e| invalid("mpc", e.to_string()))
    }

    /// Number of control steps in a run.
    pub fn steps(&self) -> usize {
        (self.timing.duration_secs / self.timing.dt_secs).round() as usize
    }

    /// Steps of a predictor's forecast: the horizon N and [`FORECAST_EXTRA_ROWS`] more. The
    /// one place this rule is written; a predictor started by `up` reads N from the resolved
    /// scenario file.
    pub fn forecast_steps(&self) -> usize {
        self.mpc.horizon + FORECAST_EXTRA_ROWS
    }
}

/// Rows a forecast carries beyond the horizon, so that a late one can still be shifted.
pub const FORECAST_EXTRA_ROWS: usize = 2;

/// Where a scenario came from, in messages: its `--config` file, or the built-in reference.
pub fn source_name(config: Option<&std::path::Path>) -> String {
    config.map_or_else(
        || "the built-in reference scenario".to_string(),
        |p| p.display().to_string(),
    )
}

#[cfg(test)]
mod tests;
