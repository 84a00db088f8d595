//! Reading a recording back: the one module that `report`, `evaluate`, `play` and
//! `--motion FILE.mcap` share. It reads a file (tolerantly: see [`recorder::read_recording`]),
//! the configuration recorded with it, and the sea it holds.

use anyhow::{bail, Context};
use protocol::{
    decode_recorded, Disturbance, Forecast, Message, PlannerStatus, SimSummary, SimTruth, Topic,
    VehicleState,
};
use recorder::Recording;
use vehicle_sim::MotionSeries;

use crate::scenario::Scenario;

/// Reads the recording at `path` (tolerantly: see [`recorder::read_recording`]) with the
/// further parts of its session (`<name>.1.mcap`, ...: [`recorder::session_parts`]), one after
/// the other; returns the name errors use for it, and the recording (the first part's
/// metadata; complete when every part is).
pub fn read_recording_file(path: &std::path::Path) -> anyhow::Result<(String, Recording)> {
    let parts = recorder::session_parts(path, |p| p.is_file());
    let mut name = path.display().to_string();
    let mut rec: Option<Recording> = None;
    for part in &parts {
        let part_name = part.display().to_string();
        let bytes = std::fs::read(part).with_context(|| format!("cannot read {part_name}"))?;
        let next = recorder::read_recording(&part_name, &bytes)?;
        match rec.as_mut() {
            None => rec = Some(next),
            Some(r) => {
                r.messages.extend(next.messages);
                r.complete &= next.complete;
                for (k, v) in next.metadata {
                    r.metadata.entry(k).or_insert(v);
                }
            }
        }
    }
    match parts.len() - 1 {
        0 => {}
        1 => name = format!("{name} (and its further part)"),
        more => name = format!("{name} (and its {more} further parts)"),
    }
    let rec = rec.with_context(|| format!("cannot read {name}"))?;
    Ok((name, rec))
}

/// The configuration recorded with `rec` (its `configuration` metadata), if it has one.
pub fn recorded_scenario(name: &str, rec: &Recording) -> anyhow::Result<Option<Scenario>> {
    rec.metadata
        .get("configuration")
        .map(|text| Scenario::from_toml_str(text, &format!("{name} (its configuration metadata)")))
        .transpose()
        .map_err(Into::into)
}

fn by_step<T>(mut v: Vec<(u64, T)>) -> Vec<T> {
    v.sort_by_key(|(k, _)| *k);
    v.dedup_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, t)| t).collect()
}

/// A session's messages by type, in step order (resends removed), as read from its recording.
#[derive(Debug, Clone)]
pub struct Session {
    /// The configuration recorded with it (the reference scenario if none was).
    pub scenario: Scenario,
    /// `sim/truth`, one per step.
    pub truths: Vec<SimTruth>,
    /// `planner/status`, one per step.
    pub statuses: Vec<PlannerStatus>,
    /// `disturbance`, one per step.
    pub samples: Vec<Disturbance>,
    /// `vehicle/state`, one per step.
    pub states: Vec<VehicleState>,
    /// `forecast/<id>`: (id, forecast), in file order.
    pub forecasts: Vec<(String, Forecast)>,
    /// `sim/summary`, if the run ended.
    pub summary: Option<SimSummary>,
    /// `task/reference`, one per step of a running task.
    pub task_references: Vec<protocol::TaskReference>,
}

impl Session {
    /// The session of `rec`; `name` is used in errors.
    pub fn from_recording(name: &str, rec: &Recording) -> anyhow::Result<Self> {
        let scenario = recorded_scenario(name, rec)?.unwrap_or_else(Scenario::reference);
        let mut truths = Vec::new();
        let mut statuses = Vec::new();
        let mut samples = Vec::new();
        let mut states = Vec::new();
        let mut forecasts: Vec<(String, Forecast)> = Vec::new();
        let mut summary: Option<SimSummary> = None;
        let mut task_references = Vec::new();
        for m in &rec.messages {
            if m.schema.is_none() {
                continue; // raw channels: payloads that did not decode
            }
            let Some((_, topic)) = Topic::parse(&m.topic) else {
                continue;
            };
            match topic {
                Topic::SimTruth => {
                    if let Ok(x) = decode_recorded::<SimTruth>(&m.data) {
                        truths.push((x.header.k, x));
                    }
                }
                Topic::PlannerStatus => {
                    if let Ok(x) = decode_recorded::<PlannerStatus>(&m.data) {
                        statuses.push((x.header.k, x));
                    }
                }
                Topic::Disturbance => {
                    if let Ok(x) = decode_recorded::<Disturbance>(&m.data) {
                        samples.push((x.header.k, x));
                    }
                }
                Topic::VehicleState => {
                    if let Ok(x) = decode_recorded::<VehicleState>(&m.data) {
                        states.push((x.header.k, x));
                    }
                }
                Topic::SimSummary => summary = decode_recorded::<SimSummary>(&m.data).ok(),
                Topic::TaskReference => {
                    if let Ok(x) = decode_recorded::<protocol::TaskReference>(&m.data) {
                        task_references.push((x.header.k, x));
                    }
                }
                Topic::Forecast(id) => {
                    if let Ok(x) = decode_recorded::<Forecast>(&m.data) {
                        forecasts.push((id.to_string(), x));
                    }
                }
                _ => {}
            }
        }
        let truths = by_step(truths);
        if truths.is_empty() {
            anyhow::bail!(
                "{name}: no sim/truth messages: nothing to measure (was the simulator running?)"
            );
        }
        Ok(Self {
            scenario,
            truths,
            statuses: by_step(statuses),
            samples: by_step(samples),
            states: by_step(states),
            forecasts,
            summary,
            task_references: by_step(task_references),
        })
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
///
/// A run under a sensing model (its recorded `[sensing]` not exact) publishes no sample until
/// its sensors' first measurement is in: the steps before the first sample take that sample
/// (as the samples after it hold each measurement), and the source says so.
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
    let recorded = recorded_scenario(name, rec)?;
    let sensed = recorded
        .as_ref()
        .is_some_and(|r| !r.sensing.model().is_exact());
    if let Some(recorded) = recorded {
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
        let on_disturbance = matches!(Topic::parse(&m.topic), Some((_, Topic::Disturbance)));
        if m.schema.as_deref() != Some(Disturbance::NAME) || !on_disturbance {
            continue;
        }
        let Ok(d) = decode_recorded::<Disturbance>(&m.data) else {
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
    // Under sensing, the steps before the first measurement hold it (a late start is no gap);
    // bounded like a gap: a first step beyond the samples found is a corrupt file's.
    let held_before = match found.first() {
        Some(&(k, nu, _)) if sensed && k > 0 && k <= found.len() as u64 => {
            samples.extend(std::iter::repeat_n(nu, k as usize));
            k
        }
        _ => 0,
    };
    for (k, nu, topic) in found {
        let next = samples.len() as u64;
        if next.checked_sub(1) == Some(k) {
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
                 dropped them, or was restarted while they were sent): the recorded sea has a \
                 gap",
                k - 1
            );
        }
    }
    let held = match held_before {
        0 => String::new(),
        k => format!(", its first {k} holding the first sensed sample"),
    };
    Ok(MotionSeries {
        source: format!("{name} (recorded, {} steps{held})", samples.len()),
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
    fn under_sensing_the_steps_before_the_first_sample_hold_it() {
        let scn = Scenario::reference();
        let mut r = rec(&[(2, 0.3), (3, 0.4)]);
        r.metadata.insert(
            "configuration".into(),
            "[sensing.linear]\nrate_hz = 5.0\nlatency_secs = 0.06\n".into(),
        );
        let s = recorded_motion("r.mcap", &r, &scn).unwrap();
        let u: Vec<f64> = s.samples.iter().map(|x| x[0]).collect();
        assert_eq!(u, [0.3, 0.3, 0.3, 0.4]);
        assert!(
            s.source
                .contains("its first 2 holding the first sensed sample"),
            "{}",
            s.source
        );
        // Without sensing the same late start is a gap.
        let err = recorded_motion("r.mcap", &rec(&[(2, 0.3), (3, 0.4)]), &scn).unwrap_err();
        assert!(err.to_string().contains("steps 0..=1 are missing"), "{err}");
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
        assert!(err(&[(0, 0.1), (protocol::MAX_SAFE_INTEGER - 1, 0.2)]).contains("are missing"));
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
