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
            let (name, rec) = crate::report::read_recording_file(path)?;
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
    if let Some(recorded) = crate::report::recorded_scenario(name, rec)? {
        if recorded.timing.dt_secs != dt {
            bail!(
                "{name}: recorded at timing.dt_secs = {} s, but the scenario has {} s: replay it \
                 with the recording's control period",
                recorded.timing.dt_secs,
                dt
            );
        }
    }
    // (step, sample, topic), in file order; memory in proportion to the messages, whatever
    // step numbers a file holds.
    let mut found: Vec<(u64, [f64; 6], &str)> = Vec::new();
    for m in &rec.messages {
        if m.schema.as_deref() != Some("Disturbance") || !m.topic.ends_with("/disturbance") {
            continue;
        }
        let Ok(d) = decode::<Disturbance>(&m.data) else {
            continue;
        };
        if let (Some(k), Some(nu)) = (d.sample_step, d.nu) {
            found.push((k, nu, &m.topic));
        }
    }
    if found.is_empty() {
        bail!("{name}: no disturbance samples (auvms/<robot>/disturbance): nothing to replay");
    }
    found.sort_by_key(|(k, _, _)| *k); // stable: file order within a step
    let mut samples: Vec<[f64; 6]> = Vec::with_capacity(found.len());
    for (k, nu, topic) in found {
        let next = samples.len() as u64;
        if k + 1 == next {
            // A resent sample is the same sample again.
            if samples[samples.len() - 1] != nu {
                bail!(
                    "{name}: two different disturbance samples for step {k} on {topic}: a \
                     recording of more than one run cannot be replayed as one sea"
                );
            }
        } else if k == next {
            samples.push(nu);
        } else {
            bail!(
                "{name}: the disturbance samples of steps {next}..={} are missing (the recorder \
                 dropped them?): the recorded sea has a gap",
                k - 1
            );
        }
    }
    Ok(MotionSeries {
        source: format!("{name} (recorded, {} steps)", samples.len()),
        dt_secs: dt,
        samples,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use protocol::{encode, Header, SCHEMA_VERSION};
    use recorder::RecordedMessage;

    /// A recording of the samples `(step, u)`, in this order.
    fn rec(samples: &[(u64, f64)]) -> Recording {
        let messages = samples
            .iter()
            .enumerate()
            .map(|(seq, &(k, u))| {
                let d = Disturbance {
                    header: Header {
                        schema: SCHEMA_VERSION,
                        k: k + 1,
                        stamp_ns: k,
                        source: "sim".into(),
                        incarnation: 1,
                        seq: seq as u64,
                    },
                    sample_step: Some(k),
                    sample_t_secs: Some(k as f64 * 0.05),
                    nu: Some([u, 0.0, 0.0, 0.0, 0.0, 0.0]),
                };
                RecordedMessage {
                    topic: "auvms/spir/disturbance".into(),
                    schema: Some("Disturbance".into()),
                    log_time_ns: k,
                    publish_time_ns: k,
                    data: encode(&d),
                }
            })
            .collect();
        Recording {
            messages,
            metadata: Default::default(),
            complete: true,
        }
    }

    #[test]
    fn samples_come_back_by_step_with_resends_merged() {
        let scn = Scenario::reference();
        let s = recorded_motion(
            "r.mcap",
            &rec(&[(1, 0.2), (0, 0.1), (1, 0.2), (2, 0.3)]),
            &scn,
        )
        .unwrap();
        let u: Vec<f64> = s.samples.iter().map(|x| x[0]).collect();
        assert_eq!(u, [0.1, 0.2, 0.3]);
        assert_eq!(s.dt_secs, scn.timing.dt_secs);
    }

    #[test]
    fn gaps_conflicts_and_empty_recordings_are_errors() {
        let scn = Scenario::reference();
        let err = |samples: &[(u64, f64)]| {
            recorded_motion("r.mcap", &rec(samples), &scn)
                .unwrap_err()
                .to_string()
        };
        assert!(
            err(&[(0, 0.1), (3, 0.2)]).contains("steps 1..=2 are missing"),
            "{}",
            err(&[(0, 0.1), (3, 0.2)])
        );
        assert!(err(&[(1, 0.1)]).contains("steps 0..=0 are missing"));
        assert!(err(&[(0, 0.1), (0, 0.2)]).contains("two different disturbance samples for step 0"));
        assert!(err(&[]).contains("nothing to replay"));
        // A step number from a corrupt file costs nothing: an error, not an allocation.
        assert!(err(&[(0, 0.1), (u64::MAX / 2, 0.2)]).contains("are missing"));
    }

    #[test]
    fn another_control_period_or_station_keeping_is_refused() {
        let mut recorded = Scenario::reference();
        recorded.timing.dt_secs = 0.1;
        let mut r = rec(&[(0, 0.1)]);
        r.metadata
            .insert("configuration".into(), toml::to_string(&recorded).unwrap());
        let e = recorded_motion("r.mcap", &r, &Scenario::reference())
            .unwrap_err()
            .to_string();
        assert!(e.contains("recorded at timing.dt_secs = 0.1 s"), "{e}");
        let mut keeping = Scenario::reference();
        keeping.disturbance.station_keeping_tau_secs = 10.0;
        let e = recorded_motion("r.mcap", &rec(&[(0, 0.1)]), &keeping)
            .unwrap_err()
            .to_string();
        assert!(e.contains("station_keeping_tau_secs = 0"), "{e}");
    }
}
