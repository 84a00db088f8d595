//! `auvms record`: every sample on the selected key expressions into an MCAP file. The Zenoh
//! callback only hands the payload to a bounded channel (a full channel is a counted drop,
//! never silent); a writer thread owns the file, closes a chunk at least once a second, and
//! writes the summary and index when the process is told to stop (SIGINT, SIGTERM). The
//! recorder's status (`recorder/status`) goes out once a second and at once when the output
//! fails; a failed output (a full disk) does not stop the process, which counts what it can
//! no longer write until it is told to stop.

use std::collections::BTreeMap;
use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::Arc;
use std::time::Duration;

use crate::{RecordStats, Recorder, RecorderOptions};
use anyhow::Context;
use protocol::Keys;

use node_kit::{epoch_ns, Source};

use super::status::{OutputFailure, Shared};
use super::writer::{Item, Writer};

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
    /// The vehicle-manipulator whose views to derive for Foxglove ([`Deriver`]: the frames of
    /// the body and of every link, the arm's scene, the target pose, the forecast paths, the
    /// log lines); `None`: nothing derived.
    pub frames: Option<kinematics::Auvms>,
    /// How log times are made: the receive time (realtime) or the recorder's start plus
    /// `k dT` (lockstep; see [`crate::TimeBase`]).
    pub time_base: crate::TimeBase,
}

/// What a recording did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordReport {
    /// Accepted by the recorder (all of it in the file unless the output failed; then the
    /// file holds the messages of its complete chunks, `stats.messages_in_closed_chunks`).
    pub stats: RecordStats,
    /// Dropped because the writer fell behind.
    pub dropped: u64,
    /// Reached the writer but not written: after the output failed (with what the chunk
    /// open then held), or refused (a payload too large).
    pub unwritten: u64,
    /// The output's failure, if it failed (a full disk): the file is then readable to its
    /// last complete chunk, and `auvms recover` makes it complete.
    pub failure: Option<OutputFailure>,
}

/// The default file name: `recordings/<robot>-<UTC time>.mcap`.
pub fn default_path(robot: &str) -> PathBuf {
    let t = humantime::format_rfc3339_seconds(std::time::SystemTime::now())
        .to_string()
        .replace(':', "-");
    PathBuf::from("recordings").join(format!("{robot}-{t}.mcap"))
}

/// The subscriber's callback: hands over the key (shared through a bounded cache) and the
/// payload as received (reference-counted, not copied); a full queue is a counted drop.
fn hand_over(
    tx: SyncSender<Item>,
    shared: Arc<Shared>,
) -> impl FnMut(zenoh::sample::Sample) + Send + Sync + 'static {
    // Keys seen so far, shared: a key is allocated once, not once per message.
    let mut known: HashMap<String, Arc<str>> = HashMap::new();
    move |sample| {
        let key = sample.key_expr().as_str();
        let shared_key = match known.get(key) {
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
        if tx
            .try_send((shared_key, sample.payload().clone(), epoch_ns()))
            .is_err()
        {
            shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Records until `shutdown`, publishing the recorder's status on `recorder/status` once a
/// second and at once when the output fails.
pub async fn run(
    opts: RecordOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<RecordReport> {
    if let Some(dir) = opts.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let file_name = opts.out.display().to_string();
    let file = File::create(&opts.out).with_context(|| format!("cannot create {file_name}"))?;
    let options = RecorderOptions {
        metadata: opts.metadata.clone(),
        time_base: opts.time_base,
        ..RecorderOptions::default()
    };
    let rec = Recorder::new(BufWriter::new(file), options)
        .with_context(|| format!("cannot start the recording in {file_name}"))?;
    let source = Source::new(&opts.id)?;
    let status_key = keys.recorder_status();
    let status_out = node_kit::data_publisher(session, status_key).await?;
    let (tx, rx) = sync_channel::<Item>(opts.queue.max(1));
    let shared = Arc::new(Shared::default());
    let stop = Arc::new(AtomicBool::new(false));
    let writer = Writer::new(rec, file_name.clone(), opts.frames.clone(), shared.clone());
    let writer = writer.spawn(rx, stop.clone())?;
    let subscriber = session
        .declare_subscriber(opts.keys.clone())
        .callback_mut(hand_over(tx, shared.clone()))
        .await
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {}: {e}", opts.keys))?;
    let _token = session
        .liveliness()
        .declare_token(source.token_key(keys, protocol::Component::Recorder.as_str()))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    let mut k = 0u64;
    let mut every = tokio::time::interval(Duration::from_secs(1));
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = every.tick() => {}
            // At once: the rest of the system learns of a failed recording now.
            _ = shared.failed_now.notified() => every.reset(),
        }
        node_kit::put(&status_out, &shared.status(&source, k, &file_name)).await;
        k += 1;
    }
    if let Err(e) = subscriber.undeclare().await {
        tracing::warn!("undeclaring the subscriber: {e}");
    }
    stop.store(true, Ordering::Release);
    let stats = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread of {file_name} panicked"))?;
    // The last status, with the final counts.
    node_kit::put(&status_out, &shared.status(&source, k, &file_name)).await;
    let report = RecordReport {
        stats,
        dropped: shared.dropped.load(Ordering::Relaxed),
        unwritten: shared.unwritten.load(Ordering::Relaxed),
        failure: shared.failure().cloned(),
    };
    if report.dropped > 0 {
        tracing::warn!(
            dropped = report.dropped,
            "the writer fell behind: messages dropped"
        );
    }
    Ok(report)
}
