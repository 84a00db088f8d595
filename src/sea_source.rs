//! Where a run's sea comes from: a motion file (CSV) through the scenario's pipeline, a
//! recorded session's disturbance stream (an auvms MCAP recording, replayed as it was: see
//! [`crate::recording`]), or the built-in seeded synthetic sea.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use anyhow::Context;
use vehicle_sim::{read_motion_csv, MotionSeries};

use crate::scenario::Scenario;

/// The first bytes of every MCAP file.
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Whether `path` starts with the MCAP magic (a recording rather than a CSV motion file).
pub fn is_mcap(path: &Path) -> bool {
    let mut head = [0u8; 8];
    File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| head == MCAP_MAGIC)
}

/// The whole disturbance series for a scenario: from `motion` when given (a CSV motion file
/// through the pipeline, or an MCAP recording's disturbance stream as recorded), else the
/// synthetic sea of `seed`, long enough for the scenario's start and duration. Window it with
/// [`MotionSeries::window`].
pub fn load(scn: &Scenario, motion: Option<&Path>, seed: u64) -> anyhow::Result<MotionSeries> {
    let pipeline = scn.pipeline();
    match motion {
        Some(path) if is_mcap(path) => {
            let (name, rec) = crate::recording::read_recording_file(path)?;
            crate::recording::recorded_motion(&name, &rec, scn)
        }
        Some(path) => {
            let name = path.display().to_string();
            let file = File::open(path).with_context(|| {
                format!(
                    "cannot open motion file {name}: give a CSV with a header t,u,v,w,p,q,r \
                     or an auvms recording (.mcap)"
                )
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
