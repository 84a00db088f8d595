//! `[sensing]`: what the predictors and the planner see of the vehicle's body velocity
//! (`vehicle_sim::sensing`), and the named presets of `--sensing`.

use serde::{Deserialize, Serialize};
use vehicle_sim::{SensingModel, SensorGroup};

/// `[sensing.linear]`: `u v w`, on a real vehicle a DVL through the autopilot's filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinearSensing {
    /// White noise, standard deviation per axis, m/s.
    pub noise_std_m_s: [f64; 3],
    /// Bias random walk per axis, m/s per square root of a second.
    pub bias_walk_m_s_per_sqrt_s: [f64; 3],
    /// Samples per second, Hz (0: one per control step).
    pub rate_hz: f64,
    /// From measurement to availability, s.
    pub latency_secs: f64,
}

/// `[sensing.angular]`: `p q r`, on a real vehicle the gyro through the autopilot's filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AngularSensing {
    /// White noise, standard deviation per axis, rad/s.
    pub noise_std_rad_s: [f64; 3],
    /// Bias random walk per axis, rad/s per square root of a second.
    pub bias_walk_rad_s_per_sqrt_s: [f64; 3],
    /// Samples per second, Hz (0: one per control step).
    pub rate_hz: f64,
    /// From measurement to availability, s.
    pub latency_secs: f64,
}

impl Default for LinearSensing {
    fn default() -> Self {
        Self::from(SensorGroup::EXACT)
    }
}

impl Default for AngularSensing {
    fn default() -> Self {
        Self::from(SensorGroup::EXACT)
    }
}

impl From<SensorGroup> for LinearSensing {
    fn from(g: SensorGroup) -> Self {
        Self {
            noise_std_m_s: g.noise_std,
            bias_walk_m_s_per_sqrt_s: g.bias_walk_per_sqrt_s,
            rate_hz: g.rate_hz,
            latency_secs: g.latency_secs,
        }
    }
}

impl From<SensorGroup> for AngularSensing {
    fn from(g: SensorGroup) -> Self {
        Self {
            noise_std_rad_s: g.noise_std,
            bias_walk_rad_s_per_sqrt_s: g.bias_walk_per_sqrt_s,
            rate_hz: g.rate_hz,
            latency_secs: g.latency_secs,
        }
    }
}

/// `[sensing]`. The defaults change nothing: exact samples at the control rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensingSection {
    /// Seed of the noise and the bias walks.
    pub seed: u64,
    /// `u v w`.
    pub linear: LinearSensing,
    /// `p q r`.
    pub angular: AngularSensing,
}

impl SensingSection {
    /// The model the simulator and `sweep` apply.
    pub fn model(&self) -> SensingModel {
        let l = &self.linear;
        let a = &self.angular;
        SensingModel {
            linear: SensorGroup {
                noise_std: l.noise_std_m_s,
                bias_walk_per_sqrt_s: l.bias_walk_m_s_per_sqrt_s,
                rate_hz: l.rate_hz,
                latency_secs: l.latency_secs,
            },
            angular: SensorGroup {
                noise_std: a.noise_std_rad_s,
                bias_walk_per_sqrt_s: a.bias_walk_rad_s_per_sqrt_s,
                rate_hz: a.rate_hz,
                latency_secs: a.latency_secs,
            },
            seed: self.seed,
        }
    }
}

/// A named sensing of `--sensing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensingPreset {
    /// Exact samples at the control rate (the default).
    Exact,
    /// A small ROV: a DVL's velocity through the autopilot at a few hertz, late and noisy; the
    /// gyro at the control rate, slightly noisy (values and sources in the README).
    RovDvl,
}

/// Every preset, in the order `--help` lists them.
pub const SENSING_PRESETS: [SensingPreset; 2] = [SensingPreset::Exact, SensingPreset::RovDvl];

impl SensingPreset {
    /// Its one spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::RovDvl => "rov-dvl",
        }
    }

    /// Its `[sensing]`.
    pub fn section(self) -> SensingSection {
        match self {
            Self::Exact => SensingSection::default(),
            Self::RovDvl => SensingSection {
                seed: 1,
                linear: LinearSensing {
                    noise_std_m_s: [0.042; 3],
                    bias_walk_m_s_per_sqrt_s: [5e-5; 3],
                    rate_hz: 5.0,
                    latency_secs: 0.06,
                },
                angular: AngularSensing {
                    noise_std_rad_s: [4.4e-4; 3],
                    bias_walk_rad_s_per_sqrt_s: [0.0; 3],
                    rate_hz: 0.0,
                    latency_secs: 0.02,
                },
            },
        }
    }
}

impl std::str::FromStr for SensingPreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SENSING_PRESETS
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<_> = SENSING_PRESETS.iter().map(|p| p.as_str()).collect();
                format!("'{s}' is not a sensing preset: give {}", names.join(" or "))
            })
    }
}

impl std::fmt::Display for SensingPreset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
