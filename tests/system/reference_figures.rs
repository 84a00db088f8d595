//! The closed loop against the figures of an independent implementation on the reference
//! scenario (REFERENCE_SCENARIO.md): N = 3, 60 s from the start of the file, mean position
//! error in mm for none / last / AR(2) / AR(3) / AR(4), within 15 %, and AR(2) < last < none.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use auvms::lab::closed_loop::{self, RunSpec};
use auvms::scenario::Scenario;
use auvms::sea_source;
use predictor::PredictorSpec;

const SPECS: [PredictorSpec; 5] = [
    PredictorSpec::None,
    PredictorSpec::Last,
    PredictorSpec::Ar(2),
    PredictorSpec::Ar(3),
    PredictorSpec::Ar(4),
];

fn check(file: &str, reference_mm: [f64; 5]) {
    let Some(path) = common::shared_data(file) else {
        return;
    };
    let scn = Scenario::reference();
    let series = sea_source::load(&scn, Some(&path), 0).expect("motion file loads");
    let window = series
        .window(scn.timing.start_secs, scn.timing.duration_secs)
        .expect("60 s available");
    let mut got = [0.0; 5];
    for (i, predictor) in SPECS.into_iter().enumerate() {
        let r = closed_loop::run(&scn, window, RunSpec::new(predictor, 3), false, |_| {})
            .expect("run completes");
        assert_eq!(r.metrics.steps, 1180, "t >= 1 s of 60 s at 20 Hz");
        assert_eq!(r.metrics.limit_violations, 0);
        got[i] = r.metrics.pos_mean_mm;
    }
    println!("{file}: N=3 mean position error mm {got:?} vs reference {reference_mm:?}");
    for i in 0..5 {
        let rel = (got[i] - reference_mm[i]).abs() / reference_mm[i];
        assert!(
            rel <= 0.15,
            "{file} {}: {:.3} mm vs reference {:.3} mm ({:.1} % off)",
            SPECS[i],
            got[i],
            reference_mm[i],
            rel * 100.0
        );
    }
    assert!(
        got[2] < got[1] && got[1] < got[0],
        "{file}: need AR(2) < last < none: {got:?}"
    );
}

#[test]
fn synthetic_sea_matches_the_reference_figures() {
    let _any = common::parallel();
    check("synthetic-sea-seed1.csv", [14.18, 3.84, 3.12, 2.64, 2.73]);
}

#[test]
fn morro_bay_matches_the_reference_figures() {
    let _any = common::parallel();
    check(
        "morro-bay-small-vehicle.csv",
        [10.34, 1.215, 0.281, 0.271, 0.264],
    );
}

#[test]
fn the_built_in_sea_orders_the_predictors_and_is_deterministic() {
    let _any = common::parallel();
    let scn = Scenario::reference();
    let series = sea_source::load(&scn, None, scn.disturbance.seed).expect("sea");
    let again = sea_source::load(&scn, None, scn.disturbance.seed).expect("sea");
    assert_eq!(series, again, "the synthetic sea is deterministic per seed");
    let other = sea_source::load(&scn, None, scn.disturbance.seed + 1).expect("sea");
    assert_ne!(series.samples, other.samples, "another seed, another sea");
    let window = series.window(0.0, 60.0).expect("60 s");
    let run = |p| {
        closed_loop::run(&scn, window, RunSpec::new(p, 3), false, |_| {})
            .expect("run")
            .metrics
    };
    let (none, last, ar2) = (
        run(PredictorSpec::None),
        run(PredictorSpec::Last),
        run(PredictorSpec::Ar(2)),
    );
    println!(
        "built-in sea N=3: none {:.3} last {:.3} ar2 {:.3} mm",
        none.pos_mean_mm, last.pos_mean_mm, ar2.pos_mean_mm
    );
    assert!(ar2.pos_mean_mm < last.pos_mean_mm && last.pos_mean_mm < none.pos_mean_mm);
    let ar2_again = run(PredictorSpec::Ar(2));
    assert_eq!(
        ar2.pos_mean_mm.to_bits(),
        ar2_again.pos_mean_mm.to_bits(),
        "bit-identical reruns"
    );
    assert_eq!(ar2.ang_mean_deg.to_bits(), ar2_again.ang_mean_deg.to_bits());
}
