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
use protocol::Keys;
use recorder::{RecordStats, Recorder, RecorderOptions};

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
    let (tx, rx) = sync_channel::<(String, Vec<u8>, u64)>(opts.queue.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let stop_writer = stop.clone();
    let writer = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || -> anyhow::Result<RecordStats> {
            loop {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok((key, payload, log_ns)) => rec.record(&key, &payload, log_ns)?,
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
                rec.record(&key, &payload, log_ns)?;
            }
            let (stats, mut w) = rec.finish()?;
            std::io::Write::flush(&mut w)?;
            Ok(stats)
        })
        .context("cannot start the writer thread")?;
    let d = dropped.clone();
    let subscriber = session
        .declare_subscriber(opts.keys.clone())
        .callback(move |sample| {
            let item = (
                sample.key_expr().as_str().to_string(),
                sample.payload().to_bytes().into_owned(),
                epoch_ns(),
            );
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
