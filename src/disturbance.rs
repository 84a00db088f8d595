//! Where a run's disturbance comes from: a motion file through the scenario's pipeline, or the
//! built-in seeded synthetic sea.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use anyhow::Context;
use vehicle_sim::{read_motion_csv, MotionSeries};

use crate::config::Scenario;

/// The whole disturbance series for a scenario: from `motion` when given, else the synthetic
/// sea of `seed`, long enough for the scenario's start and duration. The pipeline (mean
/// removal, yaw scale, amplitude scale) has been applied; window it with
/// [`MotionSeries::window`].
pub fn load(scn: &Scenario, motion: Option<&Path>, seed: u64) -> anyhow::Result<MotionSeries> {
    let pipeline = scn.pipeline();
    match motion {
        Some(path) => {
            let name = path.display().to_string();
            let file = File::open(path).with_context(|| {
                format!("cannot open motion file {name}: give a CSV with a header t,u,v,w,p,q,r")
            })?;
            let raw = read_motion_csv(BufReader::new(file), &name)?;
            Ok(pipeline.apply(&raw)?)
        }
        None => {
            let dt = scn.timing.dt_secs;
            let steps = ((scn.timing.start_secs + scn.timing.duration_secs) / dt).round() as usize;
            let raw = scn.disturbance.sea.generate(seed, dt, steps)?;
            Ok(pipeline.finish(&format!("built-in sea (seed {seed})"), raw))
        }
    }
}
