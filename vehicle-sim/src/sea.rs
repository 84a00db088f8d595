//! A seeded synthetic sea state: per axis, a random-phase sum of sinusoids whose amplitudes
//! follow the velocity spectrum of a JONSWAP sea, plus a white part, scaled to a target
//! standard deviation.
//! Deterministic for a seed (ChaCha8, whose stream is fixed across versions).
//!
//! For axis `a` with target standard deviation `sigma_a`:
//! - `components` frequencies, one drawn uniformly inside each of equal bins spanning
//!   `[f_min_factor * f_p, f_max_factor * f_p]` with `f_p = 1 / peak_period_secs`;
//! - amplitude `sqrt(2 S_v(f) df)` with `S_v(f) = (2 pi f)^2 S(f)` the spectrum of the velocity
//!   of a sea whose elevation has the JONSWAP spectrum
//!   `S(f) = f^-5 exp(-5/4 (f_p/f)^4) gamma^exp(-(f - f_p)^2 / (2 s^2 f_p^2))`
//!   (`s = 0.07` below the peak, `0.09` above): a body riding the waves moves with their
//!   orbital velocity, whose spectrum falls as `f^-3`. A uniform random phase per component;
//! - the sum rescaled to standard deviation `sqrt(1 - w^2) sigma_a`, plus Gaussian white noise
//!   of standard deviation `w sigma_a` with `w = white_std_fraction` (so the total has
//!   standard deviation `sigma_a`).
//!
//! Axes are independent. The result is a raw series: the motion pipeline (mean removal, yaw
//! scale, amplitude) applies on top, as for a motion file.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::SimError;

/// Parameters of the synthetic sea.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeaState {
    /// Spectral peak period, s.
    pub peak_period_secs: f64,
    /// JONSWAP peak enhancement factor (1 = Pierson-Moskowitz).
    pub gamma: f64,
    /// Standard deviation of `[u v w p q r]` before the yaw scale, m/s and rad/s.
    pub std: [f64; 6],
    /// Standard deviation of the white part as a fraction of each axis' standard deviation,
    /// 0..1.
    pub white_std_fraction: f64,
    /// Sinusoids per axis.
    pub components: usize,
    /// Lowest frequency as a multiple of the peak frequency.
    pub f_min_factor: f64,
    /// Highest frequency as a multiple of the peak frequency.
    pub f_max_factor: f64,
}

impl SeaState {
    /// Checks every field; errors name the field (under `disturbance.sea`).
    pub fn validate(&self, dt_secs: f64) -> Result<(), SimError> {
        let f = |n: &str| format!("disturbance.sea.{n}");
        if !(self.peak_period_secs.is_finite() && self.peak_period_secs > 0.0) {
            return Err(SimError::invalid(&f("peak_period_secs"), "must be > 0"));
        }
        if !(self.gamma.is_finite() && self.gamma >= 1.0) {
            return Err(SimError::invalid(&f("gamma"), "must be >= 1"));
        }
        if !self.std.iter().all(|s| s.is_finite() && *s >= 0.0) {
            return Err(SimError::invalid(&f("std"), "every entry must be >= 0"));
        }
        if !(0.0..=1.0).contains(&self.white_std_fraction) {
            return Err(SimError::invalid(
                &f("white_std_fraction"),
                "must be in 0..=1",
            ));
        }
        if !(1..=100_000).contains(&self.components) {
            return Err(SimError::invalid(&f("components"), "must be in 1..=100000"));
        }
        let nyquist_factor = 0.5 / dt_secs * self.peak_period_secs;
        if !(self.f_min_factor > 0.0
            && self.f_max_factor > self.f_min_factor
            && self.f_max_factor <= nyquist_factor)
        {
            return Err(SimError::invalid(
                &format!("{} / {}", f("f_min_factor"), f("f_max_factor")),
                &format!("need 0 < f_min_factor < f_max_factor <= {nyquist_factor:.3} (Nyquist)"),
            ));
        }
        Ok(())
    }

    fn spectrum(&self, f_hz: f64) -> f64 {
        let fp = 1.0 / self.peak_period_secs;
        let s = if f_hz <= fp { 0.07 } else { 0.09 };
        let r = (-(f_hz - fp).powi(2) / (2.0 * s * s * fp * fp)).exp();
        let elevation = f_hz.powi(-5) * (-1.25 * (fp / f_hz).powi(4)).exp() * self.gamma.powf(r);
        (std::f64::consts::TAU * f_hz).powi(2) * elevation
    }

    /// `steps` samples on a grid of `dt_secs` for `seed`.
    pub fn generate(
        &self,
        seed: u64,
        dt_secs: f64,
        steps: usize,
    ) -> Result<Vec<[f64; 6]>, SimError> {
        self.validate(dt_secs)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let fp = 1.0 / self.peak_period_secs;
        let (f_lo, f_hi) = (self.f_min_factor * fp, self.f_max_factor * fp);
        let df = (f_hi - f_lo) / self.components as f64;
        let mut out = vec![[0.0; 6]; steps];
        let mut axis = vec![0.0; steps];
        let unit = Normal::new(0.0, 1.0)
            .map_err(|e| SimError::invalid("disturbance.sea", &e.to_string()))?;
        for a in 0..6 {
            axis.fill(0.0);
            for c in 0..self.components {
                let f = f_lo + (c as f64 + rng.random::<f64>()) * df;
                let amp = (2.0 * self.spectrum(f) * df).sqrt();
                let phase = rng.random::<f64>() * std::f64::consts::TAU;
                let w = std::f64::consts::TAU * f;
                for (k, v) in axis.iter_mut().enumerate() {
                    *v += amp * (w * k as f64 * dt_secs + phase).cos();
                }
            }
            let n = steps.max(1) as f64;
            let mean = axis.iter().sum::<f64>() / n;
            let var = axis.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            let w = self.white_std_fraction;
            let wave_std = self.std[a] * (1.0 - w * w).sqrt();
            let white_std = self.std[a] * w;
            let gain = if var > 0.0 {
                wave_std / var.sqrt()
            } else {
                0.0
            };
            for (k, v) in axis.iter().enumerate() {
                out[k][a] = (v - mean) * gain + white_std * unit.sample(&mut rng);
            }
        }
        Ok(out)
    }
}
