//! The supervisor as the planner uses it: the three parts together, step by step.

use super::*;
use predictor::{forecast_from_model, LinearModel};

const MS: Duration = Duration::from_millis(1);

fn sup(lockstep: bool) -> ForecastSupervisor {
    let cfg = SupervisorConfig {
        horizon: 3,
        waits_for_forecast: lockstep,
        forecast_wait: 25 * MS,
        stale_periods: 2,
        model_stale_periods: 10,
    };
    let mut s = ForecastSupervisor::new(cfg, "ar2");
    s.announce("ar2", 1);
    s
}

fn f(start_step: u64, rows: usize) -> HeldForecast {
    HeldForecast {
        start_step,
        incarnation: 1,
        rows: (0..rows)
            .map(|i| [start_step as f64 + i as f64; 6])
            .collect(),
        model: None,
    }
}

#[test]
fn an_on_time_forecast_is_used_as_it_is() {
    let mut s = sup(false);
    assert!(s.forecast("ar2", f(7, 5)));
    assert_eq!(s.choose(7, Duration::ZERO), Choice::Use { shift: 0 });
    let mut buf = [0.0; 18];
    assert_eq!(
        s.fill(Choice::Use { shift: 0 }, &mut buf),
        ForecastUse::Fresh
    );
    assert_eq!((buf[0], buf[6], buf[12]), (7.0, 8.0, 9.0));
}

#[test]
fn a_late_forecast_is_waited_for_then_shifted() {
    let mut s = sup(false);
    s.forecast("ar2", f(5, 5));
    assert_eq!(s.choose(6, 10 * MS), Choice::Wait, "within the wait");
    assert_eq!(s.choose(6, 30 * MS), Choice::Use { shift: 1 });
    let mut buf = [0.0; 18];
    assert_eq!(
        s.fill(Choice::Use { shift: 1 }, &mut buf),
        ForecastUse::Shifted
    );
    assert_eq!((buf[0], buf[12]), (6.0, 8.0), "the past row is discarded");
    assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 2 });
    assert_eq!(
        s.choose(8, 30 * MS),
        Choice::Fallback(FallbackReason::Stale),
        "3 steps old"
    );
}

#[test]
fn a_forecast_too_short_after_the_shift_falls_back() {
    let mut s = sup(false);
    s.forecast("ar2", f(5, 3));
    assert_eq!(
        s.choose(6, 30 * MS),
        Choice::Fallback(FallbackReason::Short { rows: 2, need: 3 })
    );
    s.forecast("ar2", f(6, 2));
    assert_eq!(
        s.choose(6, Duration::ZERO),
        Choice::Fallback(FallbackReason::Short { rows: 2, need: 3 })
    );
}

#[test]
fn lockstep_waits_however_long_it_takes() {
    let mut s = sup(true);
    s.forecast("ar2", f(5, 5));
    assert_eq!(s.choose(6, Duration::from_secs(60)), Choice::Wait);
    s.forecast("ar2", f(6, 5));
    assert_eq!(s.choose(6, Duration::ZERO), Choice::Use { shift: 0 });
}

#[test]
fn a_stream_is_taken_from_its_announced_publisher_only() {
    let mut s = sup(true);
    assert!(s.from_publisher("ar2", "ar2", 1));
    assert!(!s.from_publisher("ar2", "ar2", 2), "another incarnation");
    assert!(!s.from_publisher("ar2", "rogue", 1), "another source");
    assert!(!s.from_publisher("nosuch", "nosuch", 1), "no token");
    // A second process with the same id waits until the first one's token is gone.
    s.announce("ar2", 2);
    assert!(!s.from_publisher("ar2", "ar2", 2));
    s.forecast("ar2", f(5, 5));
    assert!(!s.withdraw("ar2", 1), "the next publisher takes over");
    assert!(s.from_publisher("ar2", "ar2", 2));
    assert_eq!(
        s.choose(5, Duration::ZERO),
        Choice::Wait,
        "the old publisher's forecasts are forgotten"
    );
    assert!(s.withdraw("ar2", 2));
    assert!(!s.selected_alive());
}

#[test]
fn streams_are_bounded_and_the_selected_one_is_never_evicted() {
    let mut s = sup(true);
    s.forecast("ar2", f(1, 5));
    let mut evicted = Vec::new();
    for i in 0..100 {
        let id = format!("flood{i}");
        evicted.extend(s.announce(&id, 1));
        s.forecast(&id, f(1, 5));
        assert!(s.stream_ids().count() <= MAX_STREAMS);
    }
    assert_eq!(s.evicted_streams(), 100 + 1 - MAX_STREAMS as u64);
    assert_eq!(evicted.len() as u64, s.evicted_streams());
    assert!(!evicted.iter().any(|e| e == "ar2"));
    assert!(s.selected_alive());
    assert_eq!(s.choose(1, Duration::ZERO), Choice::Use { shift: 0 });
    assert!(
        s.latest.len() <= MAX_STREAMS,
        "forecasts of evicted streams are forgotten"
    );
    // The inactive ones went first: the newest flood streams are kept.
    assert!(s.stream_ids().any(|id| id == "flood99"));
    assert!(!s.stream_ids().any(|id| id == "flood0"));
}

#[test]
fn a_gone_stream_falls_back_at_once_and_is_taken_back_when_it_returns() {
    let mut s = sup(true);
    s.sample(4, [0.5; 6]);
    s.forecast("ar2", f(5, 5));
    assert!(s.withdraw("ar2", 1));
    let c = s.choose(5, Duration::ZERO);
    assert_eq!(
        c,
        Choice::Fallback(FallbackReason::NotAlive),
        "no wait, even in lockstep"
    );
    let mut buf = [0.0; 18];
    let used = s.fill(c, &mut buf);
    assert_eq!(s.source_of(used), FALLBACK_SOURCE);
    assert_eq!(buf, [0.5; 18], "last value held over the horizon");
    // Its forecasts were forgotten with it: the returning stream starts afresh.
    s.announce("ar2", 1);
    assert_eq!(s.choose(6, Duration::ZERO), Choice::Wait);
    s.forecast(
        "ar2",
        HeldForecast {
            incarnation: 2,
            ..f(6, 5)
        },
    );
    assert_eq!(s.choose(6, Duration::ZERO), Choice::Use { shift: 0 });
}

#[test]
fn a_stale_stream_in_realtime_falls_back_and_returns_with_a_fresh_forecast() {
    let mut s = sup(false);
    s.forecast("ar2", f(1, 5));
    assert_eq!(
        s.choose(9, 30 * MS),
        Choice::Fallback(FallbackReason::Stale)
    );
    s.forecast("ar2", f(10, 5));
    assert_eq!(s.choose(10, Duration::ZERO), Choice::Use { shift: 0 });
}

#[test]
fn an_older_forecast_of_the_same_incarnation_does_not_replace_a_newer_one() {
    let mut s = sup(false);
    s.forecast("ar2", f(8, 5));
    s.forecast("ar2", f(7, 5));
    assert_eq!(s.choose(8, Duration::ZERO), Choice::Use { shift: 0 });
    // A restarted predictor (new incarnation) is taken whatever its step.
    s.forecast(
        "ar2",
        HeldForecast {
            incarnation: 9,
            ..f(7, 5)
        },
    );
    assert_eq!(s.choose(8, 30 * MS), Choice::Use { shift: 1 });
}

#[test]
fn a_switch_to_an_unknown_id_is_refused_and_changes_nothing() {
    let mut s = sup(false);
    assert!(s.take_source_changed(), "the first source is announced");
    let e = s.switch("topside").unwrap_err();
    assert_eq!(
        e.to_string(),
        "no live predictor 'topside' with a forecast (alive: none)"
    );
    assert_eq!(s.selected(), "ar2");
    assert!(!s.take_source_changed());
    s.announce("topside", 4);
    s.forecast("ar2", f(2, 5));
    let e = s.switch("topside").unwrap_err();
    assert_eq!(
        e.to_string(),
        "no live predictor 'topside' with a forecast (alive: ar2)",
        "alive, but no forecast yet"
    );
    s.forecast("topside", f(2, 5));
    assert_eq!(s.switch("topside"), Ok(true));
    assert!(s.take_source_changed());
    assert_eq!(s.switch("topside"), Ok(false));
    assert!(
        !s.forecast("ar2", f(3, 5)),
        "ar2 is no longer the selected stream"
    );
}

#[test]
fn the_fallback_holds_the_newest_sample_only() {
    let mut s = sup(false);
    let mut buf = [1.0; 18];
    s.fill(Choice::Fallback(FallbackReason::NotAlive), &mut buf);
    assert_eq!(buf, [0.0; 18], "zero before any sample");
    assert!(s.sample(3, [0.3; 6]));
    assert!(!s.sample(2, [0.2; 6]), "an older sample is ignored");
    assert!(!s.sample(3, [0.9; 6]), "a resent sample is the same sample");
    s.fill(Choice::Fallback(FallbackReason::Stale), &mut buf);
    assert_eq!(buf, [0.3; 18]);
}

#[test]
fn resent_and_old_states_are_not_planned_twice() {
    assert_eq!(state_action(None, 0), StateAction::Plan);
    assert_eq!(state_action(Some(4), 5), StateAction::Plan);
    assert_eq!(state_action(Some(5), 5), StateAction::Resend);
    assert_eq!(state_action(Some(6), 5), StateAction::Ignore);
}

/// A fixed 6-axis AR(2) model, different on each axis.
fn ar2() -> LinearModel {
    let coefficients = (0..6)
        .flat_map(|j| [1.6 - 0.05 * j as f64, -0.7 + 0.03 * j as f64])
        .collect();
    LinearModel {
        order: 2,
        coefficients,
        periods_steps: Vec::new(),
    }
}

/// The sea of step `s`.
fn sea(s: u64) -> [f64; 6] {
    std::array::from_fn(|j| (0.3 * s as f64 + j as f64).sin() * 0.2)
}

/// The forecast an onboard predictor with `model` makes at step `k` (after sample k - 1),
/// carrying its model.
fn forecast_at(model: &LinearModel, k: u64, rows: usize) -> HeldForecast {
    let p = model.order as u64;
    let hist: Vec<f64> = (k - p..k).flat_map(sea).collect();
    let mut out = vec![0.0; rows * 6];
    forecast_from_model(model, &hist, rows, &mut out).expect("valid model");
    HeldForecast {
        start_step: k,
        incarnation: 1,
        rows: out
            .chunks_exact(6)
            .map(|c| std::array::from_fn(|i| c[i]))
            .collect(),
        model: Some(HeldModel {
            model: model.clone(),
            fit_step: k - 1,
        }),
    }
}

#[test]
fn a_late_forecast_with_its_model_is_re_anchored_on_the_newest_samples() {
    let mut s = sup(false);
    for step in 0..8 {
        s.sample(step, sea(step));
    }
    s.forecast("ar2", forecast_at(&ar2(), 5, 5));
    assert_eq!(s.choose(8, 10 * MS), Choice::Wait, "within the wait");
    assert_eq!(s.choose(8, 30 * MS), Choice::Reanchor { shift: 3 });
    let mut buf = [0.0; 18];
    assert_eq!(
        s.fill(Choice::Reanchor { shift: 3 }, &mut buf),
        ForecastUse::Reanchored
    );
    let fresh = forecast_at(&ar2(), 8, 3);
    assert_eq!(
        buf.to_vec(),
        fresh.rows.as_flattened().to_vec(),
        "bit for bit"
    );
    // Beyond the shift's 2 steps, the model keeps it usable up to 10 steps late, as long
    // as the samples are there.
    assert_eq!(
        s.choose(9, 30 * MS),
        Choice::Fallback(FallbackReason::Stale),
        "sample 8 missing: too late to shift"
    );
    for step in 8..15 {
        s.sample(step, sea(step));
    }
    assert_eq!(s.choose(15, 30 * MS), Choice::Reanchor { shift: 10 });
    s.sample(15, sea(15));
    assert_eq!(
        s.choose(16, 30 * MS),
        Choice::Fallback(FallbackReason::Stale),
        "11 steps late"
    );
}

#[test]
fn a_model_that_cannot_be_re_anchored_is_shifted() {
    let mut s = sup(false);
    for step in 0..6 {
        s.sample(step, sea(step));
    }
    // Its samples are not there: the newest sample the model would need is 5 + 1 = 6.
    s.forecast("ar2", forecast_at(&ar2(), 5, 5));
    assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 2 });
    // A model of 3 axes (a peer's mistake) is not run.
    let mut bad = forecast_at(&ar2(), 6, 5);
    bad.model = Some(HeldModel {
        model: LinearModel {
            order: 2,
            coefficients: vec![1.0; 6],
            periods_steps: Vec::new(),
        },
        fit_step: 5,
    });
    s.forecast("ar2", bad);
    assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 1 });
    // A fit step after the samples known at the step (a sample from the future) is not.
    let mut future = forecast_at(&ar2(), 6, 5);
    if let Some(m) = future.model.as_mut() {
        m.fit_step = 6;
    }
    s.sample(6, sea(6));
    s.forecast("ar2", future);
    assert_eq!(s.choose(7, 30 * MS), Choice::Use { shift: 1 });
    // A gap in the samples (one never arrived) is not filled in.
    let mut g = sup(false);
    for step in [0, 1, 2, 4, 5, 6] {
        g.sample(step, sea(step));
    }
    g.forecast("ar2", forecast_at(&ar2(), 3, 6));
    assert_eq!(
        g.choose(5, 30 * MS),
        Choice::Use { shift: 2 },
        "needs 3 and 4: 3 is missing"
    );
}

/// A predictor whose forecasts arrive d steps late, with its model, gives the same forecasts
/// (and so the same commands) as an onboard predictor with the same coefficients whose
/// forecasts are on time, scripted step by step for d = 1 to 10.
#[test]
fn a_delayed_predictor_with_its_model_plans_as_the_same_model_onboard() {
    let model = ar2();
    for d in 1..=10u64 {
        let (mut onboard, mut topside) = (sup(false), sup(false));
        for k in 2..60u64 {
            for s in [&mut onboard, &mut topside] {
                s.sample(k - 1, sea(k - 1));
            }
            onboard.forecast("ar2", forecast_at(&model, k, 5));
            if k >= 2 + d {
                topside.forecast("ar2", forecast_at(&model, k - d, 5));
            }
            let (mut a, mut b) = ([0.0; 18], [0.0; 18]);
            let ca = onboard.choose(k, 30 * MS);
            assert_eq!(onboard.fill(ca, &mut a), ForecastUse::Fresh);
            if k >= 2 + d {
                let cb = topside.choose(k, 30 * MS);
                assert_eq!(cb, Choice::Reanchor { shift: d }, "d {d} k {k}");
                assert_eq!(topside.fill(cb, &mut b), ForecastUse::Reanchored);
                assert_eq!(a, b, "d {d} k {k}: the same rows bit for bit");
            }
        }
    }
}

/// The sea as a slow sensor gives it: axes u, v, w measured every 4 steps and held.
fn held_sea(s: u64) -> [f64; 6] {
    let slow = sea(s / 4 * 4);
    let fast = sea(s);
    std::array::from_fn(|j| if j < 3 { slow[j] } else { fast[j] })
}

/// A forecast made after sample 119 (for step 120) with `model`, as a predictor publishes it.
fn made_after_119(model: &LinearModel, rows: Vec<[f64; 6]>) -> HeldForecast {
    HeldForecast {
        start_step: 120,
        incarnation: 1,
        rows,
        model: Some(HeldModel {
            model: model.clone(),
            fit_step: 119,
        }),
    }
}

#[test]
fn a_multi_rate_model_is_re_anchored_on_the_raw_samples_it_needs() {
    use predictor::{MultiRatePredictor, Predictor};
    let mut mr = MultiRatePredictor::new(6, 6, 0.999).expect("valid");
    for step in 0..120 {
        mr.observe(step as f64 * 0.05, &held_sea(step))
            .expect("valid");
    }
    let model = mr.model().expect("fitted");
    assert_eq!(model.periods_steps[..3], [4.0; 3]);
    let need = model.history_len();
    assert_eq!(need, 29);
    let mut s = sup(false);
    for step in 0..123 {
        s.sample(step, held_sea(step));
    }
    let mut rows = vec![0.0; 5 * 6];
    mr.forecast(5, &mut rows).expect("sized");
    let rows = rows
        .chunks_exact(6)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect();
    s.forecast("ar2", made_after_119(&model, rows));
    assert_eq!(s.choose(123, 30 * MS), Choice::Reanchor { shift: 3 });
    let mut buf = [0.0; 18];
    assert_eq!(
        s.fill(Choice::Reanchor { shift: 3 }, &mut buf),
        ForecastUse::Reanchored
    );
    let hist: Vec<f64> = (123 - need as u64..123).flat_map(held_sea).collect();
    let mut want = [0.0; 18];
    forecast_from_model(&model, &hist, 3, &mut want).expect("valid");
    assert_eq!(
        buf, want,
        "the model on the ring's newest samples, bit for bit"
    );
    // A model whose slowest axis is slower than the ring holds is not re-anchored.
    let mut slow = model.clone();
    slow.periods_steps[0] = 20.0;
    assert!(slow.history_len() > super::SAMPLE_RING_LEN);
    let mut s2 = sup(false);
    for step in 0..122 {
        s2.sample(step, held_sea(step));
    }
    s2.forecast("ar2", made_after_119(&slow, vec![[0.0; 6]; 5]));
    assert_eq!(
        s2.choose(122, 30 * MS),
        Choice::Use { shift: 2 },
        "shifted instead"
    );
    // Nor one whose runs a dropout hides: the slow axes held over the whole ring.
    let mut s3 = sup(false);
    for step in 0..122 {
        let mut nu = held_sea(step);
        if step >= 60 {
            nu[..3].copy_from_slice(&held_sea(60)[..3]);
        }
        s3.sample(step, nu);
    }
    s3.forecast("ar2", made_after_119(&model, vec![[0.0; 6]; 5]));
    assert_eq!(
        s3.choose(122, 30 * MS),
        Choice::Use { shift: 2 },
        "shifted, not dropped"
    );
}
