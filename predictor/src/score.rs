//! Shadow scoring: every forecast stream scored against the disturbance that then actually
//! happened, per horizon step and axis, as RMSE over a sliding window of forecasts. Lets a
//! user see which predictor would do better before switching to it.

use std::collections::{HashMap, VecDeque};

/// Channels scored (the 6-DOF body velocity).
pub const AXES: usize = 6;

#[derive(Debug, Clone, Default)]
struct Stream {
    /// Forecasts still waiting for some of their truth: (start step, rows).
    pending: VecDeque<(u64, Vec<[f64; AXES]>)>,
    /// Per horizon step: squared errors of the newest `window` forecasts, and their sum.
    errors: Vec<(VecDeque<[f64; AXES]>, [f64; AXES])>,
}

/// The scores of every stream.
#[derive(Debug, Clone)]
pub struct ShadowScorer {
    horizon: usize,
    window: usize,
    streams: HashMap<String, Stream>,
}

/// One stream's score.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Squared errors held per horizon step.
    pub samples: Vec<u64>,
    /// RMSE per horizon step and axis.
    pub rmse: Vec<[f64; AXES]>,
}

impl ShadowScorer {
    /// Scores the first `horizon` steps of each forecast over the newest `window` forecasts.
    pub fn new(horizon: usize, window: usize) -> Self {
        Self {
            horizon: horizon.max(1),
            window: window.max(1),
            streams: HashMap::new(),
        }
    }

    /// Takes a forecast of stream `id` whose first row is for `start_step`.
    pub fn add_forecast(&mut self, id: &str, start_step: u64, rows: &[[f64; AXES]]) {
        let horizon = self.horizon;
        let s = self
            .streams
            .entry(id.to_string())
            .or_insert_with(|| Stream {
                pending: VecDeque::new(),
                errors: (0..horizon)
                    .map(|_| (VecDeque::new(), [0.0; AXES]))
                    .collect(),
            });
        if s.pending
            .back()
            .is_some_and(|(start, _)| *start >= start_step)
        {
            return; // a resend, or out of order
        }
        let n = rows.len().min(horizon);
        s.pending.push_back((start_step, rows[..n].to_vec()));
    }

    /// Takes the disturbance that actually happened at `step`.
    pub fn add_actual(&mut self, step: u64, nu: &[f64; AXES]) {
        let window = self.window;
        for s in self.streams.values_mut() {
            for (start, rows) in &s.pending {
                if *start <= step && step < start + rows.len() as u64 {
                    let h = (step - start) as usize;
                    let mut sq = [0.0; AXES];
                    for a in 0..AXES {
                        sq[a] = (rows[h][a] - nu[a]).powi(2);
                    }
                    let (ring, sum) = &mut s.errors[h];
                    ring.push_back(sq);
                    for a in 0..AXES {
                        sum[a] += sq[a];
                    }
                    if ring.len() > window {
                        if let Some(old) = ring.pop_front() {
                            for a in 0..AXES {
                                sum[a] -= old[a];
                            }
                        }
                    }
                }
            }
            while s
                .pending
                .front()
                .is_some_and(|(start, rows)| start + rows.len() as u64 <= step + 1)
            {
                s.pending.pop_front();
            }
        }
    }

    /// The ids scored.
    pub fn ids(&self) -> impl Iterator<Item = &str> {
        self.streams.keys().map(String::as_str)
    }

    /// Forgets stream `id` (its publisher is gone, or it was evicted).
    pub fn remove(&mut self, id: &str) {
        self.streams.remove(id);
    }

    /// The score of stream `id`.
    pub fn score(&self, id: &str) -> Option<Score> {
        let s = self.streams.get(id)?;
        let samples = s.errors.iter().map(|(r, _)| r.len() as u64).collect();
        let rmse = s
            .errors
            .iter()
            .map(|(r, sum)| {
                let n = r.len().max(1) as f64;
                std::array::from_fn(|a| (sum[a].max(0.0) / n).sqrt())
            })
            .collect();
        Some(Score { samples, rmse })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_per_step_against_what_happened() {
        let mut s = ShadowScorer::new(2, 10);
        // Truth: nu = step on axis 0. Stream "good" forecasts it exactly, "off" by +1.
        for k in 0..20u64 {
            let good = [
                [k as f64, 0., 0., 0., 0., 0.],
                [(k + 1) as f64, 0., 0., 0., 0., 0.],
            ];
            let off = [
                [k as f64 + 1.0, 0., 0., 0., 0., 0.],
                [(k + 1) as f64 + 2.0, 0., 0., 0., 0., 0.],
            ];
            s.add_forecast("good", k, &good);
            s.add_forecast("off", k, &off);
            s.add_forecast("off", k, &off); // a resend is ignored
            s.add_actual(k, &[k as f64, 0., 0., 0., 0., 0.]);
        }
        let g = s.score("good").expect("scored");
        let o = s.score("off").expect("scored");
        assert_eq!(g.rmse[0][0], 0.0);
        assert_eq!(g.rmse[1][0], 0.0);
        assert!((o.rmse[0][0] - 1.0).abs() < 1e-12);
        assert!((o.rmse[1][0] - 2.0).abs() < 1e-12);
        assert_eq!(o.samples, vec![10, 10], "sliding window of 10");
    }
}
