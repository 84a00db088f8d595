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

use crate::{RecordStats, Recorder, RecorderOptions};
use anyhow::Context;
use protocol::{Keys, Message, Topic, VehicleState};

use node_kit::epoch_ns;

use crate::frames::frames_of;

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

/// The key the frames derived from a robot's states are recorded under.
fn frames_key(robot: &str) -> String {
    format!("auvms/{robot}/{}", Topic::Frames.path())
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
        let (Some(system), Some((robot, Topic::VehicleState))) = (&system, Topic::parse(key))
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
                    frames_topics.insert(key.clone(), frames_key(robot));
                }
                let uncached;
                let topic = match frames_topics.get(key) {
                    Some(t) => t.as_str(),
                    None => {
                        uncached = frames_key(robot);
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
