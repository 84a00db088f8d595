//! The stall rules, with an explicit clock.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use super::*;
use protocol::Keys;

/// The liveliness key of `component`/`id` of incarnation `inc`.
fn key(component: Component, id: &str, inc: u64) -> String {
    Keys::new("spir")
        .unwrap()
        .alive(component.as_str(), id, inc)
}

const P: Duration = Duration::from_millis(50);

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

fn watch(lockstep: bool) -> (StallWatch, Instant) {
    let mut w = StallWatch::new(
        StallRules {
            lockstep,
            period: P,
            recorder_period: RECORDER_STATUS_PERIOD,
            newcomer_grace: ms(1000),
        },
        "ar2",
    );
    // The tokens 2 s before the run (a newcomer's grace is over by then).
    let tokens = Instant::now();
    let t0 = tokens + ms(2000);
    for (c, id) in [
        (Component::VehicleSim, "sim"),
        (Component::Planner, "planner"),
        (Component::Predictor, "ar2"),
        (Component::Predictor, "last"),
        (Component::View, "view"),
    ] {
        assert_eq!(w.token(c, id, &key(c, id, 1), true, tokens), None);
    }
    (w, t0)
}

/// One realtime step k at `at`: the state, then the forecast and the status a few ms later.
fn step(w: &mut StallWatch, k: u64, at: Instant, planner: bool, predictor: bool) {
    assert_eq!(w.output(Output::State { k }, at), vec![]);
    if predictor {
        w.output(Output::Forecast { id: "ar2", k }, at + ms(1));
        // Another predictor's forecasts are not the selected stream's.
        w.output(Output::Forecast { id: "last", k }, at + ms(1));
    }
    if planner {
        w.output(Output::PlannerStatus { k, selected: "ar2" }, at + ms(2));
    }
}

/// Checks every 10 ms in [from, to); returns the events with their times.
fn checks(w: &mut StallWatch, from: Instant, to: Instant) -> Vec<(Instant, StallEvent)> {
    let mut out = Vec::new();
    let mut t = from;
    while t < to {
        out.extend(w.check(t).into_iter().map(|e| (t, e)));
        t += ms(10);
    }
    out
}

fn started(part: Part, e: &StallEvent) -> bool {
    matches!(e, StallEvent::Started { part: p, .. } if *p == part)
}

fn recorder_alive(w: &mut StallWatch, at: Instant) {
    w.token(
        Component::Recorder,
        "recorder",
        &key(Component::Recorder, "recorder", 1),
        true,
        at,
    );
}

#[test]
fn a_clean_realtime_run_has_no_stall() {
    let (mut w, t0) = watch(false);
    recorder_alive(&mut w, t0);
    for k in 0..200 {
        let at = t0 + P * k as u32;
        step(&mut w, k, at, true, true);
        if k % 20 == 0 {
            w.output(Output::RecorderStatus, at);
        }
        assert_eq!(checks(&mut w, at, at + P), vec![]);
    }
    assert_eq!(w.total(), 0);
    assert!(w.episodes().is_empty());
}

#[test]
fn before_the_first_state_nothing_is_stalled_but_the_recorder() {
    let (mut w, t0) = watch(false);
    recorder_alive(&mut w, t0);
    w.output(Output::RecorderStatus, t0);
    assert_eq!(checks(&mut w, t0, t0 + ms(1990)), vec![]);
    let e = checks(&mut w, t0 + ms(1990), t0 + ms(2100));
    assert_eq!(e.len(), 1, "{e:?}");
    assert!(started(Part::Recorder, &e[0].1));
    assert_eq!(e[0].0, t0 + ms(2010), "more than 2 of its periods");
    let ended = w.output(Output::RecorderStatus, t0 + ms(3000));
    assert_eq!(
        ended,
        vec![StallEvent::Ended {
            part: Part::Recorder,
            id: String::new(),
            silent: ms(3000),
            gone: false
        }]
    );
    assert_eq!(w.episodes()["recorder"], 1);
}

#[test]
fn a_stopped_realtime_planner_is_stalled_within_2_periods_and_only_it() {
    let (mut w, t0) = watch(false);
    for k in 0..10 {
        step(&mut w, k, t0 + P * k as u32, true, true);
    }
    // The planner answered step 9 at 452 ms and then stops; the simulator goes on.
    let stop = t0 + ms(452);
    let mut events = Vec::new();
    for k in 10..30 {
        let at = t0 + P * k as u32;
        step(&mut w, k, at, false, true);
        events.extend(checks(&mut w, at, at + P));
    }
    assert_eq!(events.len(), 1, "{events:?}");
    let (at, e) = &events[0];
    assert!(started(Part::Planner, e), "{e:?}");
    assert!(
        *at - stop > 2 * P && *at - stop <= 2 * P + ms(10),
        "{:?}",
        *at - stop
    );
    assert_eq!(w.stalled_now(), vec![Part::Planner]);
    // It answers again: the episode ends with the silence's length.
    let back = t0 + ms(1502);
    let ended = w.output(
        Output::PlannerStatus {
            k: 30,
            selected: "ar2",
        },
        back,
    );
    assert!(
        matches!(&ended[..], [StallEvent::Ended { part: Part::Planner, silent, gone: false, .. }] if *silent == back - stop),
        "{ended:?}"
    );
    assert!(w.stalled_now().is_empty());
    for k in 31..60 {
        let at = t0 + P * k as u32;
        step(&mut w, k, at, true, true);
        assert_eq!(checks(&mut w, at, at + P), vec![]);
    }
    assert_eq!(w.episodes(), BTreeMap::from([("planner".to_string(), 1)]));
}

#[test]
fn a_stopped_realtime_simulator_stalls_only_itself() {
    let (mut w, t0) = watch(false);
    for k in 0..10 {
        step(&mut w, k, t0 + P * k as u32, true, true);
    }
    // Step 9 at 450 ms was the last; nothing for 1 s.
    let last = t0 + ms(450);
    let events = checks(&mut w, last, last + ms(1000));
    assert_eq!(events.len(), 1, "{events:?}");
    assert!(started(Part::Simulator, &events[0].1));
    assert_eq!(events[0].0, last + ms(110));
    // It steps again (catching up quickly): the planner and predictor answer at once and
    // are not stalled for the simulator's silence.
    let mut t = last + ms(1000);
    let mut after = Vec::new();
    for k in 10..40 {
        let ended = w.output(Output::State { k }, t);
        if k == 10 {
            assert!(matches!(
                &ended[..],
                [StallEvent::Ended {
                    part: Part::Simulator,
                    ..
                }]
            ));
        }
        after.extend(checks(&mut w, t, t + ms(1)));
        w.output(Output::Forecast { id: "ar2", k }, t + ms(1));
        w.output(Output::PlannerStatus { k, selected: "ar2" }, t + ms(2));
        after.extend(checks(&mut w, t + ms(2), t + ms(10)));
        t += ms(10);
    }
    assert_eq!(after, vec![]);
    assert_eq!(
        w.episodes(),
        BTreeMap::from([("vehicle-sim".to_string(), 1)])
    );
}

#[test]
fn a_stopped_selected_predictor_is_stalled_and_another_one_is_not_watched() {
    let (mut w, t0) = watch(false);
    for k in 0..10 {
        step(&mut w, k, t0 + P * k as u32, true, true);
    }
    let mut events = Vec::new();
    for k in 10..20 {
        let at = t0 + P * k as u32;
        // The planner plans on its re-anchored or shifted forecast meanwhile.
        step(&mut w, k, at, true, false);
        events.extend(checks(&mut w, at, at + P));
    }
    assert_eq!(events.len(), 1, "{events:?}");
    assert!(
        matches!(&events[0].1, StallEvent::Started { part: Part::Predictor, id, .. } if id == "ar2")
    );
    // Its token goes: the episode ends (supervision's business now), no new one.
    let gone = w.token(
        Component::Predictor,
        "ar2",
        &key(Component::Predictor, "ar2", 1),
        false,
        t0 + ms(1000),
    );
    assert!(
        matches!(gone, Some(StallEvent::Ended { gone: true, .. })),
        "{gone:?}"
    );
    let mut t = t0 + ms(1000);
    for k in 20..40 {
        step(&mut w, k, t, true, false);
        assert_eq!(checks(&mut w, t, t + P), vec![]);
        t += P;
    }
    // The planner switches to `last`, which answers: no stall; then `last` stops.
    w.output(
        Output::PlannerStatus {
            k: 40,
            selected: "last",
        },
        t,
    );
    assert_eq!(w.selected(), "last");
    let mut events = Vec::new();
    for k in 41..50 {
        w.output(Output::State { k }, t);
        if k < 45 {
            w.output(Output::Forecast { id: "last", k }, t + ms(1));
        }
        w.output(
            Output::PlannerStatus {
                k,
                selected: "last",
            },
            t + ms(2),
        );
        events.extend(checks(&mut w, t, t + P));
        t += P;
    }
    assert_eq!(events.len(), 1, "{events:?}");
    assert!(
        matches!(&events[0].1, StallEvent::Started { part: Part::Predictor, id, episodes: 2, .. } if id == "last")
    );
}

#[test]
fn a_restarted_realtime_planner_is_not_a_stall() {
    let (mut w, t0) = watch(false);
    for k in 0..10 {
        step(&mut w, k, t0 + P * k as u32, true, true);
    }
    // Killed: its token goes at once; a new one appears 1.5 s later and answers from the
    // first state after the next target, 0.9 s after its token.
    assert_eq!(
        w.token(
            Component::Planner,
            "planner",
            &key(Component::Planner, "planner", 1),
            false,
            t0 + ms(460)
        ),
        None
    );
    let mut t = t0 + ms(500);
    let mut events = Vec::new();
    for k in 10..80 {
        if k == 40 {
            w.token(
                Component::Planner,
                "planner",
                &key(Component::Planner, "planner", 1),
                true,
                t - ms(10),
            );
        }
        step(&mut w, k, t, k >= 58, true);
        events.extend(checks(&mut w, t, t + P));
        t += P;
    }
    assert_eq!(events, vec![]);
}

#[test]
fn in_lockstep_the_loops_missing_output_is_the_stall() {
    let (mut w, t0) = watch(true);
    // A fast loop: a step every 2 ms.
    let mut t = t0;
    for k in 0..100 {
        w.output(Output::State { k }, t);
        w.output(Output::Forecast { id: "ar2", k }, t + ms(1));
        w.output(Output::PlannerStatus { k, selected: "ar2" }, t + ms(1));
        assert_eq!(w.check(t + ms(1)), vec![]);
        t += ms(2);
    }
    // The planner stops at step 100: the state is resent every 200 ms (no progress), the
    // forecast is there. A stall of the planner after 2 periods, and of nobody else.
    w.output(Output::State { k: 100 }, t);
    w.output(Output::Forecast { id: "ar2", k: 100 }, t + ms(1));
    let mut events = Vec::new();
    for i in 0..100 {
        let now = t + ms(1) + ms(10) * i;
        if i % 20 == 0 {
            w.output(Output::State { k: 100 }, now);
            w.output(Output::Forecast { id: "ar2", k: 100 }, now);
        }
        events.extend(w.check(now).into_iter().map(|e| (now, e)));
    }
    assert_eq!(events.len(), 1, "{events:?}");
    assert!(started(Part::Planner, &events[0].1));
    assert_eq!(events[0].0 - (t + ms(1)), ms(110));
    let ended = w.output(
        Output::PlannerStatus {
            k: 100,
            selected: "ar2",
        },
        t + ms(1100),
    );
    assert!(
        matches!(
            &ended[..],
            [StallEvent::Ended {
                part: Part::Planner,
                ..
            }]
        ),
        "{ended:?}"
    );
    // The simulator stops after the command of step 101; then the predictor before its
    // forecast of step 102.
    let t = t + ms(1100);
    w.output(Output::State { k: 101 }, t);
    w.output(Output::Forecast { id: "ar2", k: 101 }, t);
    w.output(
        Output::PlannerStatus {
            k: 101,
            selected: "ar2",
        },
        t,
    );
    let e = checks(&mut w, t, t + ms(500));
    assert!(
        matches!(
            &e[..],
            [(
                _,
                StallEvent::Started {
                    part: Part::Simulator,
                    ..
                }
            )]
        ),
        "{e:?}"
    );
    let t = t + ms(500);
    w.output(Output::State { k: 102 }, t);
    let e = checks(&mut w, t, t + ms(500));
    assert!(
        matches!(
            &e[..],
            [(
                _,
                StallEvent::Started {
                    part: Part::Predictor,
                    ..
                }
            )]
        ),
        "{e:?}"
    );
    assert_eq!(
        w.episodes(),
        BTreeMap::from([
            ("planner".to_string(), 1),
            ("predictor".to_string(), 1),
            ("vehicle-sim".to_string(), 1)
        ])
    );
}

#[test]
fn in_lockstep_a_gone_component_is_waited_for_not_stalled() {
    let (mut w, t0) = watch(true);
    w.output(Output::State { k: 0 }, t0);
    w.output(Output::Forecast { id: "ar2", k: 0 }, t0);
    w.output(
        Output::PlannerStatus {
            k: 0,
            selected: "ar2",
        },
        t0,
    );
    w.output(Output::State { k: 1 }, t0 + ms(1));
    w.output(Output::Forecast { id: "ar2", k: 1 }, t0 + ms(1));
    // The planner is killed before its answer; its restart takes 2 s.
    w.token(
        Component::Planner,
        "planner",
        &key(Component::Planner, "planner", 1),
        false,
        t0 + ms(2),
    );
    assert_eq!(checks(&mut w, t0, t0 + ms(2000)), vec![]);
    w.token(
        Component::Planner,
        "planner",
        &key(Component::Planner, "planner", 1),
        true,
        t0 + ms(2000),
    );
    // The state of step 1 is resent within 200 ms; the new planner answers at once.
    assert_eq!(checks(&mut w, t0 + ms(2000), t0 + ms(2290)), vec![]);
    w.output(
        Output::PlannerStatus {
            k: 1,
            selected: "ar2",
        },
        t0 + ms(2200),
    );
    // The predictor's token goes before its forecast of step 2: the planner falls back at
    // once, and the loop goes on.
    w.output(Output::State { k: 2 }, t0 + ms(2201));
    w.token(
        Component::Predictor,
        "ar2",
        &key(Component::Predictor, "ar2", 1),
        false,
        t0 + ms(2202),
    );
    assert_eq!(checks(&mut w, t0 + ms(2201), t0 + ms(2205)), vec![]);
    w.output(
        Output::PlannerStatus {
            k: 2,
            selected: "ar2",
        },
        t0 + ms(2205),
    );
    assert_eq!(checks(&mut w, t0 + ms(2205), t0 + ms(2210)), vec![]);
    assert_eq!(w.total(), 0);
}

#[test]
fn tokens_of_unwatched_components_and_a_flood_are_bounded() {
    let (mut w, t0) = watch(false);
    // A second token of the planner (a restart seen before the old token's loss): alive
    // until both are gone.
    w.token(
        Component::Planner,
        "planner",
        &key(Component::Planner, "planner", 2),
        true,
        t0,
    );
    w.token(
        Component::Planner,
        "planner",
        &key(Component::Planner, "planner", 1),
        false,
        t0,
    );
    assert!(w.is_alive(Part::Planner));
    for i in 0..1000 {
        w.token(
            Component::Predictor,
            &format!("p{i}"),
            &key(Component::Predictor, &format!("p{i}"), 1),
            true,
            t0,
        );
    }
    assert!(w.tokens.len() <= MAX_TOKENS);
    // A component the stall rules do not watch (the live view) is not followed.
    let view = key(Component::View, "x", 1);
    assert_eq!(w.token(Component::View, "x", &view, true, t0), None);
    assert!(!w.tokens.contains_key(&view));
}
