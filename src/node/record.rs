//! `auvms record`: every sample on the selected key expressions into an MCAP file. The Zenoh
//! callback only copies the payload into a bounded channel (a full channel is a counted drop,
//! never silent); a writer thread owns the file, closes a chunk at least once a second, and
//! writes the summary and index when the process is told to stop (SIGINT, SIGTERM).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use protocol::{foxglove, Keys, Message, VehicleState};
use recorder::{FrameTransform, RecordStats, Recorder, RecorderOptions};

use crate::node::epoch_ns;

/// Options of the recorder process.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The output file.
    pub out: PathBuf,
    /// The key expression to record.
    pub keys: String,
    /// Capacity of the channel between the subscriber and the writer, messages.
    pub queue: usize,
    /// The `auvms` metadata record.
    pub metadata: BTreeMap<String, String>,
    /// Component id (liveliness token `alive/recorder/<id>`).
    pub id: String,
    /// The vehicle-manipulator whose frames to derive from each `vehicle/state`
    /// (`foxglove.FrameTransform` of the body and the end effector); `None`: no frames.
    pub frames: Option<kinematics::Auvms>,
}

/// The frames of one vehicle state: the body and the end effector in the inertial frame
/// (north-east-down), and that frame in an east-north-up one for viewers whose up is +z.
pub fn frames_of(system: &kinematics::Auvms, s: &VehicleState) -> [FrameTransform; 3] {
    let r = &s.vehicle_rotation;
    let rotation = nalgebra::Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    );
    let body = kinematics::Transform {
        rotation,
        translation: nalgebra::Vector3::from(s.vehicle_position_m),
    };
    let ee = system.ee_transform(&body, &s.q_rad);
    let frame = |child: &'static str, t: &kinematics::Transform| {
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(
            &nalgebra::Rotation3::from_matrix_unchecked(t.rotation),
        );
        FrameTransform {
            timestamp: foxglove::Time::from_ns(s.header.stamp_ns),
            parent_frame_id: foxglove::FRAME_WORLD.into(),
            child_frame_id: child.into(),
            translation: foxglove::Vector3 {
                x: t.translation.x,
                y: t.translation.y,
                z: t.translation.z,
            },
            rotation: foxglove::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    };
    // NED in ENU: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned (a proper rotation: the
    // half turn about the axis (1, 1, 0) / sqrt 2).
    let ned_in_enu = FrameTransform {
        timestamp: foxglove::Time::from_ns(s.header.stamp_ns),
        parent_frame_id: foxglove::FRAME_MAP.into(),
        child_frame_id: foxglove::FRAME_WORLD.into(),
        translation: foxglove::Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        rotation: foxglove::Quaternion {
            x: std::f64::consts::FRAC_1_SQRT_2,
            y: std::f64::consts::FRAC_1_SQRT_2,
            z: 0.0,
            w: 0.0,
        },
    };
    [
        ned_in_enu,
        frame(foxglove::FRAME_BODY, &body),
        frame(foxglove::FRAME_EE, &ee),
    ]
}

/// What a recording did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordReport {
    /// Written.
    pub stats: RecordStats,
    /// Dropped because the writer fell behind.
    pub dropped: u64,
}

/// The default file name: `recordings/<robot>-<UTC time>.mcap`.
pub fn default_path(robot: &str) -> PathBuf {
    let t = humantime::format_rfc3339_seconds(std::time::SystemTime::now())
        .to_string()
        .replace(':', "-");
    PathBuf::from("recordings").join(format!("{robot}-{t}.mcap"))
}

/// Records until `shutdown`.
pub async fn run(
    opts: RecordOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<RecordReport> {
    if let Some(dir) = opts.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let file =
        File::create(&opts.out).with_context(|| format!("cannot create {}", opts.out.display()))?;
    let mut rec = Recorder::new(
        BufWriter::new(file),
        RecorderOptions {
            metadata: opts.metadata.clone(),
            ..RecorderOptions::default()
        },
    )?;
    // The callback hands over the key (shared through a bounded cache) and the payload as
    // received (reference-counted, not copied); the writer thread does the rest.
    let (tx, rx) = sync_channel::<(Arc<str>, zenoh::bytes::ZBytes, u64)>(opts.queue.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let stop_writer = stop.clone();
    let system = opts.frames.clone();
    // The frames topic of each state key, made once (for a bounded number of keys).
    let mut frames_topics: std::collections::HashMap<Arc<str>, String> =
        std::collections::HashMap::new();
    let mut write = move |rec: &mut Recorder<_>, key: &Arc<str>, payload: &[u8], log_ns: u64| {
        let prefix = key.strip_suffix("/vehicle/state");
        let (Some(system), Some(prefix), Some(VehicleState::NAME)) =
            (&system, prefix, protocol::type_of_key(key))
        else {
            rec.record(key, payload, log_ns)?;
            return anyhow::Ok(());
        };
        // A state: decoded once, for its channel and for its frames.
        match protocol::decode::<VehicleState>(payload) {
            Err(_) => rec.record(key, payload, log_ns)?, // its raw channel
            Ok(state) => {
                rec.record_valid(
                    key,
                    VehicleState::NAME,
                    state.header.stamp_ns,
                    payload,
                    log_ns,
                )?;
                let frames = frames_of(system, &state);
                if frames_topics.len() < 64 && !frames_topics.contains_key(key) {
                    frames_topics.insert(key.clone(), format!("{prefix}/frames"));
                }
                let uncached;
                let topic = match frames_topics.get(key) {
                    Some(t) => t.as_str(),
                    None => {
                        uncached = format!("{prefix}/frames");
                        uncached.as_str()
                    }
                };
                rec.record_frames(topic, &frames, state.header.stamp_ns, log_ns)?;
            }
        }
        anyhow::Ok(())
    };
    let writer = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || -> anyhow::Result<RecordStats> {
            loop {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok((key, payload, log_ns)) => {
                        write(&mut rec, &key, &payload.to_bytes(), log_ns)?
                    }
                    Err(RecvTimeoutError::Timeout) => {
                        if stop_writer.load(Ordering::Acquire) {
                            break;
                        }
                        rec.tick(epoch_ns())?;
                    }
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
            // Whatever was queued before the stop is written too.
            while let Ok((key, payload, log_ns)) = rx.try_recv() {
                write(&mut rec, &key, &payload.to_bytes(), log_ns)?;
            }
            let (stats, mut w) = rec.finish()?;
            std::io::Write::flush(&mut w)?;
            Ok(stats)
        })
        .context("cannot start the writer thread")?;
    let d = dropped.clone();
    // Keys seen so far, shared: a key is allocated once, not once per message.
    let mut known: std::collections::HashMap<String, Arc<str>> = std::collections::HashMap::new();
    let subscriber = session
        .declare_subscriber(opts.keys.clone())
        .callback_mut(move |sample| {
            let key = sample.key_expr().as_str();
            let shared = match known.get(key) {
                Some(k) => k.clone(),
                None => {
                    let k: Arc<str> = Arc::from(key);
                    // Bounded: a flood of distinct keys is recorded, not cached.
                    if known.len() < 4096 {
                        known.insert(key.to_string(), k.clone());
                    }
                    k
                }
            };
            let item = (shared, sample.payload().clone(), epoch_ns());
            if tx.try_send(item).is_err() {
                d.fetch_add(1, Ordering::Relaxed);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {}: {e}", opts.keys))?;
    let _token = session
        .liveliness()
        .declare_token(keys.alive("recorder", &opts.id))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    shutdown.await;
    if let Err(e) = subscriber.undeclare().await {
        tracing::warn!("undeclaring the subscriber: {e}");
    }
    stop.store(true, Ordering::Release);
    let stats = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))??;
    let report = RecordReport {
        stats,
        dropped: dropped.load(Ordering::Relaxed),
    };
    if report.dropped > 0 {
        tracing::warn!(
            dropped = report.dropped,
            "the writer fell behind: messages dropped"
        );
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};

    fn rotation(q: &foxglove::Quaternion) -> nalgebra::Matrix3<f64> {
        UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z))
            .to_rotation_matrix()
            .into_inner()
    }

    #[test]
    fn frames_put_the_body_and_end_effector_where_the_kinematics_do() {
        let system = crate::config::Scenario::reference().system().unwrap();
        let eta = [0.3, -0.2, 1.5, 0.1, -0.05, 0.7];
        let body = kinematics::transform_from_eta(&eta.into());
        let r = body.rotation;
        let state = VehicleState {
            header: protocol::Header {
                schema: protocol::SCHEMA_VERSION,
                k: 3,
                stamp_ns: 1_500_000_123,
                source: "sim".into(),
                incarnation: 1,
                seq: 3,
            },
            t_secs: 0.15,
            q_rad: [0.1, -0.4, 0.8, 0.2, 0.3, -0.1],
            vehicle_position_m: body.translation.into(),
            vehicle_rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            vehicle_eta: eta,
            arm_stopped: false,
        };
        let [enu, b, e] = frames_of(&system, &state);
        assert_eq!(
            b.timestamp,
            foxglove::Time {
                sec: 1,
                nsec: 500_000_123
            }
        );
        assert!((rotation(&b.rotation) - r).abs().max() < 1e-12);
        let ee = system.ee_transform(&body, &state.q_rad);
        assert!((rotation(&e.rotation) - ee.rotation).abs().max() < 1e-12);
        let p = Vector3::new(e.translation.x, e.translation.y, e.translation.z);
        assert!((p - ee.translation).abs().max() < 1e-12);
        // North is the viewer's +y, east its +x, down its -z.
        let m = rotation(&enu.rotation);
        assert!((m * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert!((m * Vector3::y() - Vector3::x()).norm() < 1e-12);
        assert!((m * Vector3::z() + Vector3::z()).norm() < 1e-12);
        assert_eq!(
            (enu.parent_frame_id.as_ref(), enu.child_frame_id.as_ref()),
            ("map", "world")
        );
    }
}
