//! The planner's counters summed over its incarnations.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use super::*;
use protocol::{encode, DropCounts, Header, SCHEMA_VERSION};

/// A status of incarnation `inc`, sequence `seq`, with `n` of every counter.
fn status(inc: u64, seq: u64, n: u64) -> Vec<u8> {
    encode(&PlannerStatus {
        header: Header {
            schema: SCHEMA_VERSION,
            k: seq,
            stamp_ns: 0,
            source: "planner".into(),
            incarnation: inc,
            seq,
        },
        horizon: 3,
        selected_source: "ar2".into(),
        used_source: "ar2".into(),
        fallback: false,
        forecast_shift_steps: 0,
        forecast_use: "fresh".into(),
        plan_source: "active-set".into(),
        primary_status: "Solved".into(),
        iterations: 1,
        solve_time_us: 10.0,
        step_time_us: 20.0,
        steps: n,
        fresh_ticks: n,
        reanchored_ticks: 2 * n,
        shifted_ticks: 3 * n,
        fallback_ticks: 4 * n,
        safe_stops: 5 * n,
        guard_trips: 6 * n,
        conflicting_sources: 7 * n,
        evicted_streams: 8 * n,
        dropped: DropCounts {
            malformed: n,
            foreign: n,
            ..DropCounts::default()
        },
    })
}

fn counts(n: u64) -> PlannerCounts {
    PlannerCounts {
        fresh: n,
        reanchored: 2 * n,
        shifted: 3 * n,
        fallback: 4 * n,
        safe_stops: 5 * n,
        guard_trips: 6 * n,
        dropped: 2 * n,
        conflicting: 7 * n,
        evicted: 8 * n,
    }
}

#[test]
fn the_counters_are_the_sums_of_each_incarnations_newest_status() {
    let mut s = PlannerSums::default();
    assert_eq!(s.counts(), PlannerCounts::default());
    assert!(s.last().is_none());
    s.take(&status(1, 0, 1)).unwrap();
    s.take(&status(1, 1, 10)).unwrap();
    assert_eq!(
        s.counts(),
        counts(10),
        "the newest of an incarnation, not a sum"
    );
    // A restarted planner counts from 0 again: its counts add to its predecessor's.
    s.take(&status(2, 0, 3)).unwrap();
    assert_eq!(s.counts(), counts(13));
    assert_eq!(s.last().unwrap().header.incarnation, 2);
    // A late status of the first incarnation changes no count, but is the newest received.
    let late = s.take(&status(1, 0, 1)).unwrap();
    assert_eq!(late.header.seq, 0);
    assert_eq!(s.counts(), counts(13));
    assert_eq!(s.last().unwrap().header.incarnation, 1);
    // Junk is not a status and changes nothing.
    assert!(s.take(b"not json").is_none());
    assert_eq!(s.last().unwrap().header.incarnation, 1);
}

#[test]
fn the_incarnations_summed_are_bounded() {
    let mut s = PlannerSums::default();
    for inc in 0..(MAX_PLANNER_INCARNATIONS as u64 + 10) {
        s.take(&status(inc + 1, 0, 1)).unwrap();
    }
    assert_eq!(s.counts(), counts(MAX_PLANNER_INCARNATIONS as u64));
    // A known incarnation still moves on.
    s.take(&status(1, 5, 2)).unwrap();
    assert_eq!(s.counts(), counts(MAX_PLANNER_INCARNATIONS as u64 + 1));
    assert_eq!(s.last().unwrap().header.incarnation, 1);
}
