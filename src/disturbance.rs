//! Where a run's disturbance comes from: a motion file (CSV) through the scenario's pipeline,
//! a recorded session's disturbance stream (an auvms MCAP recording, replayed as it was), or
//! the built-in seeded synthetic sea.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use anyhow::{bail, Context};
use protocol::{decode, Disturbance};
use recorder::Recording;
use vehicle_sim::{read_motion_csv, MotionSeries};

use crate::config::Scenario;

/// The most steps a recorded sea may hold (a bound on what a corrupt step number allocates).
pub const MAX_REPLAY_STEPS: usize = 10_000_000;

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
            let name = path.display().to_string();
            let bytes = std::fs::read(path).with_context(|| format!("cannot read {name}"))?;
            let rec = recorder::read_recording(&name, &bytes)?;
            recorded_motion(&name, &rec, scn)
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

/// The disturbance a recorded session's vehicle moved under: its `disturbance` stream, one
/// body velocity per step from step 0, exactly as recorded (the recorded run's pipeline has
/// already been applied; none is applied again). Sample `k` of the series is step `k` of the
/// recorded run, so `timing.start_secs` counts from the recording's first step.
///
/// The recorded velocity is the vehicle's total body velocity, so it already holds the
/// recorded run's station keeping: replaying with station keeping on would apply it twice,
/// and is refused. The control period must be the recording's.
pub fn recorded_motion(
    name: &str,
    rec: &Recording,
    scn: &Scenario,
) -> anyhow::Result<MotionSeries> {
    let dt = scn.timing.dt_secs;
    if scn.disturbance.station_keeping_tau_secs > 0.0 {
        bail!(
            "{name}: a recorded disturbance already includes the recorded run's station keeping; \
             replay it with disturbance.station_keeping_tau_secs = 0 (or without --station-keeping)"
        );
    }
    if let Some(text) = rec.metadata.get("configuration") {
        let recorded =
            Scenario::from_toml_str(text, &format!("{name} (its configuration metadata)"))?;
        if recorded.timing.dt_secs != dt {
            bail!(
                "{name}: recorded at timing.dt_secs = {} s, but the scenario has {} s: replay it \
                 with the recording's control period",
                recorded.timing.dt_secs,
                dt
            );
        }
    }
    let mut by_step: Vec<Option<[f64; 6]>> = Vec::new();
    let mut seen = 0usize;
    for m in &rec.messages {
        if m.schema.as_deref() != Some("Disturbance") || !m.topic.ends_with("/disturbance") {
            continue;
        }
        let Ok(d) = decode::<Disturbance>(&m.data) else {
            continue;
        };
        let (Some(k), Some(nu)) = (d.sample_step, d.nu) else {
            continue;
        };
        let k = usize::try_from(k).unwrap_or(usize::MAX);
        if k >= MAX_REPLAY_STEPS {
            bail!(
                "{name}: a disturbance sample for step {k}: a replay holds at most \
                 {MAX_REPLAY_STEPS} steps (over 5 days at 20 Hz)"
            );
        }
        if by_step.len() <= k {
            by_step.resize(k + 1, None);
        }
        match by_step[k] {
            None => {
                by_step[k] = Some(nu);
                seen += 1;
            }
            // A resent sample is the same sample again.
            Some(prev) if prev == nu => {}
            Some(_) => bail!(
                "{name}: two different disturbance samples for step {k} on {}: a recording of \
                 more than one run cannot be replayed as one sea",
                m.topic
            ),
        }
    }
    if seen == 0 {
        bail!("{name}: no disturbance samples (auvms/<robot>/disturbance): nothing to replay");
    }
    let mut samples = Vec::with_capacity(by_step.len());
    for (k, s) in by_step.iter().enumerate() {
        match s {
            Some(nu) => samples.push(*nu),
            None => {
                let gap_end = by_step[k..]
                    .iter()
                    .position(Option::is_some)
                    .map_or(k, |n| k + n - 1);
                bail!(
                    "{name}: the disturbance samples of steps {k}..={gap_end} are missing (the \
                     recorder dropped them?): the recorded sea has a gap"
                );
            }
        }
    }
    Ok(MotionSeries {
        source: format!("{name} (recorded, {} steps)", samples.len()),
        dt_secs: dt,
        samples,
    })
}
