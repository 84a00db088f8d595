//! `auvms record`: every sample on the selected key expressions into an MCAP file. The Zenoh
//! callback only copies the payload into a bounded channel (a full channel is a counted drop,
//! never silent); a writer thread owns the file, closes a chunk at least once a second, and
//! writes the summary and index when the process is told to stop (SIGINT, SIGTERM).

use std::collections::BTreeMap;
use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crate::{Derived, Deriver, RecordStats, Recorder, RecorderOptions};
use anyhow::Context;
use protocol::Keys;

use node_kit::epoch_ns;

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

type Item = (Arc<str>, zenoh::bytes::ZBytes, u64);
type FileRecorder = Recorder<BufWriter<File>>;

/// The writer thread's side: the recorder, and what it derives for viewers from each sample.
struct Writer {
    rec: FileRecorder,
    deriver: Option<Deriver>,
    derived: Vec<Derived>,
}

impl Writer {
    fn write(&mut self, key: &Arc<str>, payload: &[u8], log_ns: u64) -> anyhow::Result<()> {
        self.rec.record(key, payload, log_ns)?;
        if let Some(deriver) = &mut self.deriver {
            self.derived.clear();
            deriver.derive(key, payload, &mut self.derived);
            for d in &self.derived {
                self.rec.record_derived(d, log_ns)?;
            }
        }
        Ok(())
    }

    /// Writes what arrives on `rx` until `stop` (and what was queued before it), closing a
    /// chunk when one has been open long enough; then the summary and index.
    fn spawn(
        mut self,
        rx: Receiver<Item>,
        stop: Arc<AtomicBool>,
    ) -> anyhow::Result<JoinHandle<anyhow::Result<RecordStats>>> {
        let body = move || -> anyhow::Result<RecordStats> {
            loop {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok((key, payload, log_ns)) => self.write(&key, &payload.to_bytes(), log_ns)?,
                    Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Acquire) => break,
                    Err(RecvTimeoutError::Timeout) => self.rec.tick(epoch_ns())?,
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
            while let Ok((key, payload, log_ns)) = rx.try_recv() {
                self.write(&key, &payload.to_bytes(), log_ns)?;
            }
            let (stats, mut w) = self.rec.finish()?;
            std::io::Write::flush(&mut w)?;
            Ok(stats)
        };
        let thread = std::thread::Builder::new().name("mcap-writer".into());
        thread.spawn(body).context("cannot start the writer thread")
    }
}

/// The subscriber's callback: hands over the key (shared through a bounded cache) and the
/// payload as received (reference-counted, not copied); a full queue is a counted drop.
fn hand_over(
    tx: SyncSender<Item>,
    dropped: Arc<AtomicU64>,
) -> impl FnMut(zenoh::sample::Sample) + Send + Sync + 'static {
    // Keys seen so far, shared: a key is allocated once, not once per message.
    let mut known: HashMap<String, Arc<str>> = HashMap::new();
    move |sample| {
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
        if tx
            .try_send((shared, sample.payload().clone(), epoch_ns()))
            .is_err()
        {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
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
    let options = RecorderOptions {
        metadata: opts.metadata.clone(),
        ..RecorderOptions::default()
    };
    let rec = Recorder::new(BufWriter::new(file), options)?;
    let (tx, rx) = sync_channel::<Item>(opts.queue.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let writer = Writer {
        rec,
        deriver: opts.frames.clone().map(Deriver::new),
        derived: Vec::new(),
    };
    let writer = writer.spawn(rx, stop.clone())?;
    let subscriber = session
        .declare_subscriber(opts.keys.clone())
        .callback_mut(hand_over(tx, dropped.clone()))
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
    let joined = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
    let report = RecordReport {
        stats: joined?,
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
