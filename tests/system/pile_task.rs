//! The pile-cleaning task in the closed loop (`[task] kind = "pile-raster"`): the figures the
//! README quotes, on the built-in sea and the shared seas, and the bad tasks refused before a
//! run.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::Path;

use auvms::lab::closed_loop::{self, RunSpec};
use auvms::scenario::Scenario;
use auvms::sea_source;
use planner::task::{TaskKind, TaskMetrics};
use predictor::PredictorSpec;

use crate::common;

fn pile(extra: &str) -> Scenario {
    let mut s = Scenario::from_toml_str(extra, "test.toml").expect("valid");
    s.task.kind = TaskKind::PileRaster;
    s
}

fn run(scn: &Scenario, motion: Option<&Path>, p: PredictorSpec) -> TaskMetrics {
    let series = sea_source::load(scn, motion, scn.disturbance.seed).expect("the sea");
    let window = series
        .window(scn.timing.start_secs, scn.timing.duration_secs)
        .expect("60 s");
    let r = closed_loop::run(scn, window, RunSpec::new(p, 3), false, |_| {}).expect("runs");
    assert_eq!(r.metrics.limit_violations, 0, "{p}");
    r.metrics.task.expect("a task run has task metrics")
}

#[test]
fn in_calm_water_the_path_is_tracked_within_a_millimetre_and_the_patch_cleaned() {
    let _any = common::parallel();
    let scn = pile("[disturbance]\namplitude_scale = 0.0\n");
    let m = run(&scn, None, PredictorSpec::None);
    println!("calm: {m:?}");
    assert!(m.track_pos_mean_mm < 1.0, "{m:?}");
    assert_eq!(m.coverage_pct, 100.0, "{m:?}");
    // 5 lanes of 0.45 m x 30 deg and 4 changes of 0.04 m at 0.05 m/s.
    let path_s = (5.0 * 0.45 * 30f64.to_radians() + 0.16) / 0.05;
    assert!((m.task_time_s - path_s).abs() <= 0.05 + 1e-9, "{m:?}");
}

/// rls16 at least 80 % below no prediction, coverage at least 99 %, at least 85 % of the
/// perfect forecast's gain.
fn check_sea(motion: Option<&Path>, what: &str) {
    let scn = pile("");
    let none = run(&scn, motion, PredictorSpec::None);
    let rls = run(&scn, motion, PredictorSpec::Rls(16));
    let oracle = run(&scn, motion, PredictorSpec::Oracle);
    println!("{what}: none {none:?}\nrls16 {rls:?}\noracle {oracle:?}");
    let below = 1.0 - rls.track_pos_mean_mm / none.track_pos_mean_mm;
    assert!(
        below >= 0.80,
        "{what}: rls16 only {:.1} % below none",
        below * 100.0
    );
    assert!(rls.coverage_pct >= 99.0, "{what}: {rls:?}");
    let share = (none.track_pos_mean_mm - rls.track_pos_mean_mm)
        / (none.track_pos_mean_mm - oracle.track_pos_mean_mm);
    assert!(
        share >= 0.85,
        "{what}: rls16 reaches {:.1} % of the perfect forecast's gain",
        share * 100.0
    );
}

#[test]
fn under_the_built_in_sea_rls16_tracks_and_cleans_as_the_readme_says() {
    let _any = common::parallel();
    check_sea(None, "built-in sea");
}

#[test]
fn under_the_shared_seas_rls16_tracks_and_cleans_as_the_readme_says() {
    let _any = common::parallel();
    for file in [
        "synthetic-sea-seed1.csv",
        "morro-bay-small-vehicle-causal.csv",
    ] {
        let Some(path) = common::shared_data(file) else {
            return;
        };
        check_sea(Some(&path), file);
    }
}

#[test]
fn the_free_tool_rotation_raises_the_manipulability_and_keeps_the_tracking() {
    let _any = common::parallel();
    let free = run(&pile(""), None, PredictorSpec::Rls(16));
    let fixed = run(
        &pile("[task]\nfree_rotation = false\n"),
        None,
        PredictorSpec::Rls(16),
    );
    // Free, with nothing spending the freed degree of freedom: the arm drifts along it.
    let adrift = run(
        &pile("[task]\nmanipulability_weight = 0.0\n"),
        None,
        PredictorSpec::Rls(16),
    );
    println!("free {free:?}\nfixed {fixed:?}\nadrift {adrift:?}");
    assert!(
        free.min_manipulability > fixed.min_manipulability,
        "free {free:?}\nfixed {fixed:?}"
    );
    assert!(
        free.track_pos_mean_mm <= 1.05 * fixed.track_pos_mean_mm,
        "free {free:?}\nfixed {fixed:?}"
    );
    assert!(
        adrift.min_manipulability < 0.5 * free.min_manipulability,
        "{adrift:?}"
    );
}

#[test]
fn a_patch_out_of_reach_a_standoff_inside_the_pile_and_a_path_too_fast_are_refused() {
    let _any = common::parallel();
    let refused = |toml: &str, field: &str, why: &str| {
        let e = Scenario::from_toml_str(toml, "bad.toml")
            .and_then(|s| s.pile_task().map(|_| ()))
            .expect_err(toml)
            .to_string();
        assert!(e.contains(field) && e.contains(why), "{toml}: {e}");
    };
    let kind = "[task]\nkind = \"pile-raster\"\n";
    refused(
        &format!("{kind}pile_axis_m = [2.5, 0.0]\n"),
        "task (pile_axis_m",
        "out of the arm's reach",
    );
    refused(
        &format!("{kind}standoff_m = -0.05\n"),
        "task.standoff_m",
        "inside the pile",
    );
    refused(
        &format!("{kind}speed_m_s = 0.5\n"),
        "task.speed_m_s",
        "too fast for the arm",
    );
    refused(
        &format!("{kind}tool_axis = \"w\"\n"),
        "task.tool_axis",
        "use x, y or z",
    );
    refused(
        &format!("{kind}lane_spacing_m = 0.3\n"),
        "task.lane_spacing_m",
        "no lane fits",
    );
    // And on the command line, before anything runs.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("far.toml");
    std::fs::write(&bad, "[task]\npile_axis_m = [2.5, 0.0]\n").unwrap();
    let out = common::auvms(&[
        "sweep",
        "--task",
        "pile-raster",
        "--config",
        bad.to_str().unwrap(),
        "--horizons",
        "3",
        "--predictors",
        "none",
    ]);
    common::assert_fails_saying(&out, &["out of the arm's reach", "far.toml"]);
}
