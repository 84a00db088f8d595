//! The choice of forecast for a step (the policy): the selected stream's fresh forecast; when
//! the clock does not wait for it, after the wait a late one re-anchored on its model or
//! shifted; otherwise the last-value fallback. Pure: the stream's newest forecast, the sample
//! ring and how long the step has waited are inputs.

use std::time::Duration;

use predictor::{forecast_from_model, LinearModel};
pub use protocol::ForecastUse;

use super::ring::{SampleRing, AXES, SAMPLE_RING_LEN};

/// The supervisor's rules.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorConfig {
    /// MPC horizon N (rows a plan needs).
    pub horizon: usize,
    /// Wait for the forecast of the step however long it takes (lockstep).
    pub waits_for_forecast: bool,
    /// Otherwise: how long a step waits for its forecast before using an older one.
    pub forecast_wait: Duration,
    /// A forecast without a model more than this many steps late is stale.
    pub stale_periods: u64,
    /// A forecast with its model may be re-anchored up to this many steps late.
    pub model_stale_periods: u64,
}

/// The model a forecast came with, as the supervisor keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldModel {
    /// The per-axis recursion (6 channels).
    pub model: LinearModel,
    /// The step of the newest sample the forecast used.
    pub fit_step: u64,
}

/// A forecast as the supervisor keeps it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldForecast {
    /// The step of its first row.
    pub start_step: u64,
    /// The incarnation of the process that made it.
    pub incarnation: u64,
    /// Body velocity rows from `start_step` on.
    pub rows: Vec<[f64; 6]>,
    /// The model that made it, if it came with one.
    pub model: Option<HeldModel>,
}

/// Why a step is planned on the fallback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallbackReason {
    /// The selected predictor's liveliness token is gone (or never came).
    NotAlive,
    /// Its newest forecast is missing or too late to use.
    Stale,
    /// Its forecast has fewer rows than the horizon needs after alignment.
    Short {
        /// Rows left after the shift.
        rows: usize,
        /// Rows needed.
        need: usize,
    },
}

/// What to plan a step on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// Not yet: the selected forecast for this step may still come.
    Wait,
    /// The selected stream's newest forecast, shifted by this many steps (0 = on time).
    Use {
        /// Steps shifted.
        shift: u64,
    },
    /// The selected stream's newest model, run on the supervisor's own newest samples for a
    /// forecast this many steps late.
    Reanchor {
        /// Steps late.
        shift: u64,
    },
    /// The supervisor's own last-value forecast.
    Fallback(FallbackReason),
}

/// Whether `f`'s model can be re-anchored `shift` steps late for step `k`: a 6-axis model
/// whose samples (up to `fit_step + shift`, known before step `k`) are all held.
fn can_reanchor(
    cfg: &SupervisorConfig,
    ring: &SampleRing,
    f: &HeldForecast,
    k: u64,
    shift: u64,
) -> bool {
    let Some(m) = &f.model else { return false };
    let p = m.model.history_len();
    let end = m.fit_step.checked_add(shift);
    let ok = shift <= cfg.model_stale_periods
        && m.model.validate() == Ok(AXES)
        && p <= SAMPLE_RING_LEN
        && end.is_some_and(|end| end < k && ring.window_start(end, p).is_some());
    // A multi-rate model must also find its runs in those samples (a dropout may hide them):
    // tried here, so that a model that cannot run is shifted rather than chosen and dropped.
    ok && (!m.model.is_multi_rate()
        || end.is_some_and(|end| {
            let mut hist = [0.0; SAMPLE_RING_LEN * AXES];
            let mut row = [0.0; AXES];
            ring.window(end, p, &mut hist[..p * AXES])
                && forecast_from_model(&m.model, &hist[..p * AXES], 1, &mut row).is_ok()
        }))
}

/// What step `k` is planned on, after it has waited `waited` for its forecast: `alive`
/// whether the selected stream has a publisher, `latest` its newest forecast.
pub(crate) fn choose(
    cfg: &SupervisorConfig,
    ring: &SampleRing,
    alive: bool,
    latest: Option<&HeldForecast>,
    k: u64,
    waited: Duration,
) -> Choice {
    let n = cfg.horizon;
    if !alive {
        return Choice::Fallback(FallbackReason::NotAlive);
    }
    if let Some(f) = latest.filter(|f| f.start_step == k) {
        return if f.rows.len() >= n {
            Choice::Use { shift: 0 }
        } else {
            Choice::Fallback(FallbackReason::Short {
                rows: f.rows.len(),
                need: n,
            })
        };
    }
    if cfg.waits_for_forecast || waited < cfg.forecast_wait {
        return Choice::Wait;
    }
    match latest {
        Some(f) if f.start_step < k => {
            let shift = k - f.start_step;
            if can_reanchor(cfg, ring, f, k, shift) {
                return Choice::Reanchor { shift };
            }
            if shift > cfg.stale_periods {
                return Choice::Fallback(FallbackReason::Stale);
            }
            let rows = f.rows.len().saturating_sub(shift as usize);
            if rows >= n {
                Choice::Use { shift }
            } else {
                Choice::Fallback(FallbackReason::Short { rows, need: n })
            }
        }
        _ => Choice::Fallback(FallbackReason::Stale),
    }
}

/// Writes the rows of `choice` into `buf` (N x 6 values) from the selected stream's newest
/// forecast `latest` and the ring (`history`: scratch of [`SAMPLE_RING_LEN`] samples); returns
/// how they were made. `Wait`, or a choice that cannot be made, writes the fallback: the
/// newest sample (zero before any) over the horizon.
pub(crate) fn fill(
    choice: Choice,
    latest: Option<&HeldForecast>,
    ring: &SampleRing,
    history: &mut [f64],
    buf: &mut [f64],
) -> ForecastUse {
    match (choice, latest) {
        (Choice::Use { shift }, Some(f)) if f.rows.len() > shift as usize => {
            for (row, src) in buf.chunks_exact_mut(AXES).zip(&f.rows[shift as usize..]) {
                row.copy_from_slice(src);
            }
            if shift == 0 {
                return ForecastUse::Fresh;
            }
            return ForecastUse::Shifted;
        }
        (Choice::Reanchor { shift }, Some(f)) => {
            if let Some(m) = &f.model {
                let p = m.model.history_len().min(SAMPLE_RING_LEN);
                let hist = &mut history[..p * AXES];
                let steps = buf.len() / AXES;
                let ok = m.fit_step.checked_add(shift).is_some_and(|end| {
                    ring.window(end, p, hist)
                        && forecast_from_model(&m.model, hist, steps, buf).is_ok()
                });
                if ok {
                    return ForecastUse::Reanchored;
                }
            }
        }
        _ => {}
    }
    let last = ring.newest().map_or([0.0; 6], |(_, nu)| *nu);
    for row in buf.chunks_exact_mut(AXES) {
        row.copy_from_slice(&last);
    }
    ForecastUse::Fallback
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    fn cfg(lockstep: bool) -> SupervisorConfig {
        SupervisorConfig {
            horizon: 3,
            waits_for_forecast: lockstep,
            forecast_wait: 25 * MS,
            stale_periods: 2,
            model_stale_periods: 10,
        }
    }

    fn f(start_step: u64, rows: usize, model: Option<HeldModel>) -> HeldForecast {
        HeldForecast {
            start_step,
            incarnation: 1,
            rows: (0..rows)
                .map(|i| [(start_step + i as u64) as f64; 6])
                .collect(),
            model,
        }
    }

    /// A 6-axis AR(1) model that holds each axis (coefficient 1).
    fn hold(fit_step: u64) -> Option<HeldModel> {
        Some(HeldModel {
            model: LinearModel {
                order: 1,
                coefficients: vec![1.0; 6],
                periods_steps: Vec::new(),
            },
            fit_step,
        })
    }

    #[test]
    fn the_rules_in_their_order() {
        let ring = SampleRing::default();
        let (rt, ls) = (cfg(false), cfg(true));
        let on_time = f(7, 3, None);
        let choose =
            |c: &SupervisorConfig,
             alive: bool,
             latest: Option<&HeldForecast>,
             k: u64,
             waited: Duration| choose(c, &ring, alive, latest, k, waited);
        assert_eq!(
            choose(&ls, false, Some(&on_time), 7, MS),
            Choice::Fallback(FallbackReason::NotAlive),
            "no token: at once, even in lockstep"
        );
        assert_eq!(
            choose(&ls, true, Some(&on_time), 7, MS),
            Choice::Use { shift: 0 }
        );
        assert_eq!(
            choose(&ls, true, Some(&f(7, 2, None)), 7, MS),
            Choice::Fallback(FallbackReason::Short { rows: 2, need: 3 })
        );
        let late = f(6, 5, None);
        assert_eq!(choose(&ls, true, Some(&late), 7, 60_000 * MS), Choice::Wait);
        assert_eq!(choose(&rt, true, Some(&late), 7, 10 * MS), Choice::Wait);
        assert_eq!(
            choose(&rt, true, Some(&late), 7, 25 * MS),
            Choice::Use { shift: 1 }
        );
        assert_eq!(
            choose(&rt, true, Some(&late), 9, 25 * MS),
            Choice::Fallback(FallbackReason::Stale)
        );
        assert_eq!(
            choose(&rt, true, None, 9, 25 * MS),
            Choice::Fallback(FallbackReason::Stale)
        );
        assert_eq!(
            choose(&rt, true, Some(&f(6, 3, None)), 8, 25 * MS),
            Choice::Fallback(FallbackReason::Short { rows: 1, need: 3 })
        );
    }

    #[test]
    fn a_late_model_is_re_anchored_only_on_samples_the_ring_holds() {
        let mut ring = SampleRing::default();
        let c = cfg(false);
        let late = f(5, 5, hold(4));
        assert_eq!(
            choose(&c, &ring, true, Some(&late), 8, 25 * MS),
            Choice::Fallback(FallbackReason::Stale),
            "no samples: 3 steps is too late to shift"
        );
        for s in 0..8 {
            ring.push(s, [s as f64; 6]);
        }
        let choice = choose(&c, &ring, true, Some(&late), 8, 25 * MS);
        assert_eq!(choice, Choice::Reanchor { shift: 3 });
        let (mut history, mut buf) = ([0.0; SAMPLE_RING_LEN * AXES], [0.0; 18]);
        let used = fill(choice, Some(&late), &ring, &mut history, &mut buf);
        assert_eq!(used, ForecastUse::Reanchored);
        assert_eq!(buf, [7.0; 18], "the held model run on the newest sample, 7");
        assert_eq!(
            choose(&c, &ring, true, Some(&f(5, 5, hold(5))), 8, 25 * MS),
            Choice::Fallback(FallbackReason::Stale),
            "a fit step whose samples are after the step's own"
        );
    }

    #[test]
    fn fill_writes_the_rows_of_the_choice_or_the_newest_sample() {
        let mut ring = SampleRing::default();
        let (mut history, mut buf) = ([0.0; SAMPLE_RING_LEN * AXES], [1.0; 18]);
        let late = f(5, 5, None);
        let mut run = |choice, ring: &SampleRing| {
            let used = fill(choice, Some(&late), ring, &mut history, &mut buf);
            (used, buf[0], buf[12])
        };
        assert_eq!(run(Choice::Wait, &ring), (ForecastUse::Fallback, 0.0, 0.0));
        ring.push(3, [0.3; 6]);
        assert_eq!(
            run(Choice::Use { shift: 0 }, &ring),
            (ForecastUse::Fresh, 5.0, 7.0)
        );
        assert_eq!(
            run(Choice::Use { shift: 2 }, &ring),
            (ForecastUse::Shifted, 7.0, 9.0)
        );
        assert_eq!(
            run(Choice::Use { shift: 5 }, &ring),
            (ForecastUse::Fallback, 0.3, 0.3),
            "no rows left"
        );
        assert_eq!(
            run(Choice::Reanchor { shift: 1 }, &ring),
            (ForecastUse::Fallback, 0.3, 0.3),
            "no model"
        );
    }
}
