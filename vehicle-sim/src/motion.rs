//! Motion files (`t,u,v,w,p,q,r` CSV at any rate) and the reference scenario's pipeline:
//! linear resampling onto the control grid, per-axis mean removal, yaw-rate scale, amplitude
//! scale. Parsing takes any reader; the caller opens the file.

use std::io::Read;

use crate::SimError;

/// The columns a motion file must have, in the body frame {B}: s, m/s, rad/s.
pub const MOTION_COLUMNS: [&str; 7] = ["t", "u", "v", "w", "p", "q", "r"];

/// A motion series as read: strictly increasing times and one body velocity per row.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMotion {
    /// Where it came from (a file name), for errors.
    pub source: String,
    /// Sample times, s.
    pub t_secs: Vec<f64>,
    /// Body velocities `[u v w p q r]`.
    pub nu: Vec<[f64; 6]>,
    /// The file line of each row (1-based, the header is line 1).
    pub lines: Vec<u64>,
}

/// The reference scenario's motion pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionPipeline {
    /// Control period to resample onto, s.
    pub dt_secs: f64,
    /// Factor on the yaw rate r after mean removal.
    pub yaw_scale: f64,
    /// Factor on every axis after the yaw scale.
    pub amplitude_scale: f64,
}

/// A disturbance series on the control grid: sample `k` is the body velocity held over
/// `[t0 + k dT, t0 + (k+1) dT)`.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionSeries {
    /// Where it came from.
    pub source: String,
    /// Grid period, s.
    pub dt_secs: f64,
    /// One body velocity per step.
    pub samples: Vec<[f64; 6]>,
}

impl MotionSeries {
    /// Duration covered, s.
    pub fn duration_secs(&self) -> f64 {
        self.samples.len() as f64 * self.dt_secs
    }

    /// The samples of a run of `duration_secs` starting `start_secs` into the series.
    pub fn window(&self, start_secs: f64, duration_secs: f64) -> Result<&[[f64; 6]], SimError> {
        let bad = |message: String| SimError::Window {
            source_name: self.source.clone(),
            message,
        };
        if !(start_secs.is_finite() && start_secs >= 0.0) {
            return Err(bad(format!("--start {start_secs} s must be >= 0")));
        }
        if !(duration_secs.is_finite() && duration_secs > 0.0) {
            return Err(bad(format!("--duration {duration_secs} s must be > 0")));
        }
        let k0 = (start_secs / self.dt_secs).round() as usize;
        let steps = (duration_secs / self.dt_secs).round() as usize;
        if k0 + steps > self.samples.len() {
            return Err(bad(format!(
                "the run needs {:.3} s from start {:.3} s (to {:.3} s) but the series covers \
                 only {:.3} s: lower --start or --duration",
                duration_secs,
                start_secs,
                start_secs + duration_secs,
                self.duration_secs()
            )));
        }
        Ok(&self.samples[k0..k0 + steps])
    }
}

/// Reads a motion file: a header naming at least `t,u,v,w,p,q,r` (in any order, other
/// columns ignored), then one row per sample with strictly increasing, finite t.
pub fn read_motion_csv<R: Read>(reader: R, source: &str) -> Result<RawMotion, SimError> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .comment(Some(b'#'))
        .from_reader(reader);
    let headers = rdr
        .headers()
        .map_err(|e| SimError::Csv {
            source_name: source.to_string(),
            line: 1,
            message: e.to_string(),
        })?
        .clone();
    if headers.is_empty() || (headers.len() == 1 && headers[0].is_empty()) {
        return Err(SimError::Csv {
            source_name: source.to_string(),
            line: 1,
            message: "empty file: expected a header line t,u,v,w,p,q,r".into(),
        });
    }
    let mut idx = [0usize; 7];
    for (slot, name) in idx.iter_mut().zip(MOTION_COLUMNS) {
        *slot = headers
            .iter()
            .position(|h| h.eq_ignore_ascii_case(name))
            .ok_or_else(|| SimError::Csv {
                source_name: source.to_string(),
                line: 1,
                message: format!(
                    "missing column '{name}' in the header ({}): a motion file needs \
                     t,u,v,w,p,q,r",
                    headers.iter().collect::<Vec<_>>().join(",")
                ),
            })?;
    }
    let mut out = RawMotion {
        source: source.to_string(),
        t_secs: Vec::new(),
        nu: Vec::new(),
        lines: Vec::new(),
    };
    let mut record = csv::StringRecord::new();
    loop {
        let more = rdr.read_record(&mut record).map_err(|e| SimError::Csv {
            source_name: source.to_string(),
            line: e.position().map_or(0, |p| p.line()),
            message: e.to_string(),
        })?;
        if !more {
            break;
        }
        let line = record.position().map_or(0, |p| p.line());
        if record.len() == 1 && record[0].is_empty() {
            continue;
        }
        if record.len() != headers.len() {
            return Err(SimError::Csv {
                source_name: source.to_string(),
                line,
                message: format!(
                    "row has {} fields, the header has {}",
                    record.len(),
                    headers.len()
                ),
            });
        }
        let mut vals = [0.0; 7];
        for (k, (v, &col)) in vals.iter_mut().zip(&idx).enumerate() {
            let cell = &record[col];
            *v = cell
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| SimError::Csv {
                    source_name: source.to_string(),
                    line,
                    message: format!(
                        "column '{}' is '{cell}', not a finite number",
                        MOTION_COLUMNS[k]
                    ),
                })?;
        }
        if let Some(&prev) = out.t_secs.last() {
            if vals[0] <= prev {
                return Err(SimError::Csv {
                    source_name: source.to_string(),
                    line,
                    message: format!(
                        "t = {} s is not after the previous row's t = {prev} s: rows must be in \
                         strictly increasing time",
                        vals[0]
                    ),
                });
            }
        }
        out.t_secs.push(vals[0]);
        out.nu
            .push([vals[1], vals[2], vals[3], vals[4], vals[5], vals[6]]);
        out.lines.push(line);
    }
    if out.t_secs.len() < 2 {
        return Err(SimError::Csv {
            source_name: source.to_string(),
            line: out.lines.last().copied().unwrap_or(1),
            message: format!(
                "{} data rows: a motion file needs at least 2",
                out.t_secs.len()
            ),
        });
    }
    Ok(out)
}

impl MotionPipeline {
    /// Checks the pipeline's parameters.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.dt_secs.is_finite() && self.dt_secs > 0.0) {
            return Err(SimError::invalid("timing.dt_secs", "must be > 0"));
        }
        if !self.yaw_scale.is_finite() {
            return Err(SimError::invalid("disturbance.yaw_scale", "must be finite"));
        }
        if !self.amplitude_scale.is_finite() {
            return Err(SimError::invalid(
                "disturbance.amplitude_scale",
                "must be finite",
            ));
        }
        Ok(())
    }

    /// Applies the pipeline: linear resampling onto `t0 + k dT` (a sample within 1e-9 s of a
    /// grid point taken as is), the mean of each axis over the whole series removed, `r`
    /// multiplied by the yaw scale, every axis by the amplitude scale.
    pub fn apply(&self, raw: &RawMotion) -> Result<MotionSeries, SimError> {
        self.validate()?;
        let t0 = raw.t_secs[0];
        let t_end = raw.t_secs[raw.t_secs.len() - 1];
        let steps = ((t_end - t0) / self.dt_secs + 1e-9).floor() as usize + 1;
        let mut samples = Vec::with_capacity(steps);
        let mut seg = 0usize;
        for k in 0..steps {
            let t = t0 + k as f64 * self.dt_secs;
            while seg + 2 < raw.t_secs.len() && raw.t_secs[seg + 1] < t - 1e-9 {
                seg += 1;
            }
            let (ta, tb) = (raw.t_secs[seg], raw.t_secs[seg + 1]);
            let s = if (t - ta).abs() <= 1e-9 {
                raw.nu[seg]
            } else if (t - tb).abs() <= 1e-9 {
                raw.nu[seg + 1]
            } else {
                let f = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
                let (a, b) = (&raw.nu[seg], &raw.nu[seg + 1]);
                std::array::from_fn(|i| a[i] + f * (b[i] - a[i]))
            };
            samples.push(s);
        }
        Ok(self.finish(&raw.source, samples))
    }

    /// Mean removal, yaw scale and amplitude scale on a series already on the grid.
    pub fn finish(&self, source: &str, mut samples: Vec<[f64; 6]>) -> MotionSeries {
        let len = samples.len().max(1) as f64;
        let mut mean = [0.0; 6];
        for s in &samples {
            for i in 0..6 {
                mean[i] += s[i];
            }
        }
        mean.iter_mut().for_each(|m| *m /= len);
        for s in &mut samples {
            for i in 0..6 {
                s[i] -= mean[i];
            }
            s[5] *= self.yaw_scale;
            for v in s.iter_mut() {
                *v *= self.amplitude_scale;
            }
        }
        MotionSeries {
            source: source.to_string(),
            dt_secs: self.dt_secs,
            samples,
        }
    }
}
