//! The recorder's writer thread: it owns the file, writes what the subscriber hands over,
//! derives what viewers show (frames, scene, poses, logs: [`crate::Deriver`]), closes a chunk at least once a second, and writes the summary and
//! index at the end. At the first failed write (a full disk) it logs the error at once, tells
//! the status publisher, and from then on only counts what it receives: the process goes on
//! to the end of the run, and the file stays readable to its last complete chunk.

use std::fs::File;
use std::io::BufWriter;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::status::Shared;
use crate::{Derived, Deriver, RecordStats, Recorder, RecorderError};
use anyhow::Context;
use node_kit::epoch_ns;

/// What the subscriber hands over: the key (shared), the payload, the receive time in ns.
pub(crate) type Item = (Arc<str>, zenoh::bytes::ZBytes, u64);
type FileRecorder = Recorder<BufWriter<File>>;

/// The writer thread's side: the recorder, and what it derives for viewers from each sample.
pub(crate) struct Writer {
    rec: FileRecorder,
    /// The file, for messages.
    file: String,
    deriver: Option<Deriver>,
    /// The messages derived from the current sample (reused).
    derived: Vec<Derived>,
    shared: Arc<Shared>,
    /// Whether the output has failed: nothing more is written.
    failed: bool,
    /// When a refused message was last logged (at most once a second).
    last_refusal_log: Option<Instant>,
}

impl Writer {
    /// A writer of `rec` (recording into `file`) that reports into `shared`.
    pub fn new(
        rec: FileRecorder,
        file: String,
        system: Option<kinematics::Auvms>,
        shared: Arc<Shared>,
    ) -> Self {
        Self {
            rec,
            file,
            deriver: system.map(Deriver::new),
            derived: Vec::new(),
            shared,
            failed: false,
            last_refusal_log: None,
        }
    }

    /// Writes one sample and what is derived from it; returns how many messages it meant to
    /// write and the first error.
    fn write(
        &mut self,
        key: &Arc<str>,
        payload: &[u8],
        log_ns: u64,
    ) -> (u64, Result<(), RecorderError>) {
        if let Err(e) = self.rec.record(key, payload, log_ns) {
            return (1, Err(e));
        }
        let Some(deriver) = &mut self.deriver else {
            return (1, Ok(()));
        };
        self.derived.clear();
        deriver.derive(key, payload, &mut self.derived);
        let intended = 1 + self.derived.len() as u64;
        for d in &self.derived {
            if let Err(e) = self.rec.record_derived(d, log_ns) {
                return (intended, Err(e));
            }
        }
        (intended, Ok(()))
    }

    /// Takes one sample: written, or (once the output has failed) counted.
    fn take(&mut self, key: &Arc<str>, payload: &zenoh::bytes::ZBytes, log_ns: u64) {
        if self.failed {
            self.shared.unwritten.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let before = self.rec.stats().messages;
        let (intended, result) = self.write(key, &payload.to_bytes(), log_ns);
        if let Err(e) = result {
            let accepted = self.rec.stats().messages - before;
            self.refused(intended.saturating_sub(accepted), &e, key);
        }
        self.publish_counts();
    }

    /// Closes the open chunk if it has been open for the interval (when nothing arrives).
    fn idle(&mut self) {
        if self.failed {
            return;
        }
        if let Err(e) = self.rec.tick(epoch_ns()) {
            self.refused(0, &e, "the chunk closed when idle");
        }
        self.publish_counts();
    }

    fn publish_counts(&self) {
        let s = self.rec.stats();
        self.shared
            .written
            .store(s.messages_in_closed_chunks, Ordering::Relaxed);
        self.shared
            .bytes
            .store(self.rec.bytes_written(), Ordering::Relaxed);
    }

    /// Counts `messages` not written because of `e` (on `what`, a key); the output's
    /// failure stops the writing for good, and is logged and reported at once.
    fn refused(&mut self, messages: u64, e: &RecorderError, what: &str) {
        self.shared.unwritten.fetch_add(messages, Ordering::Relaxed);
        let RecorderError::WriteFailed { disk_full, .. } = e else {
            // One message refused (too large, or the MCAP writer would not take it): the
            // recording goes on.
            let now = Instant::now();
            if self
                .last_refusal_log
                .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
            {
                self.last_refusal_log = Some(now);
                tracing::warn!(file = %self.file, "a message on {what} was not recorded: {e}");
            }
            return;
        };
        self.failed = true;
        // What the open chunk held is lost with it.
        let s = self.rec.stats();
        let lost = s.messages - s.messages_in_closed_chunks;
        self.shared.unwritten.fetch_add(lost, Ordering::Relaxed);
        self.publish_counts();
        let text = format!("{}: {e}", self.file);
        if self.shared.fail(*disk_full, text) {
            let what_to_do = if *disk_full {
                "free space on that disk (or record elsewhere with --record / --out) for the \
                 next run"
            } else {
                "check the disk and the file's permissions before the next run"
            };
            tracing::error!(
                file = %self.file,
                "recording stopped: {e}. The run goes on and the recorder counts what it \
                 cannot write; {what_to_do}; `auvms recover {} FIXED.mcap` makes this file \
                 complete (summary and index) afterwards",
                self.file
            );
        }
    }

    /// Writes what arrives on `rx` until `stop` (and what was queued before it), closing a
    /// chunk when one has been open long enough; then the summary and index, unless the
    /// output has failed.
    pub fn spawn(
        mut self,
        rx: Receiver<Item>,
        stop: Arc<AtomicBool>,
    ) -> anyhow::Result<JoinHandle<RecordStats>> {
        let body = move || -> RecordStats {
            loop {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok((key, payload, log_ns)) => self.take(&key, &payload, log_ns),
                    Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Acquire) => break,
                    Err(RecvTimeoutError::Timeout) => self.idle(),
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
            while let Ok((key, payload, log_ns)) = rx.try_recv() {
                self.take(&key, &payload, log_ns);
            }
            self.finish()
        };
        let thread = std::thread::Builder::new().name("mcap-writer".into());
        thread.spawn(body).context("cannot start the writer thread")
    }

    /// The summary and index, unless the output has failed (then the file is left as it is:
    /// complete chunks, then at most one partial record).
    fn finish(mut self) -> RecordStats {
        // The open chunk first, so that a failure there counts its messages as unwritten.
        if !self.failed {
            if let Err(e) = self.rec.tick(u64::MAX) {
                self.refused(0, &e, "the last chunk");
            }
        }
        if self.failed {
            let stats = self.rec.stats();
            // Not even the buffer's last bytes: the file stays as it was when writing failed.
            let (_file, _unwritten) = self.rec.abandon().into_parts();
            return stats;
        }
        let stats = self.rec.stats();
        let file = self.file.clone();
        let finished = self.rec.finish().and_then(|(stats, mut w)| {
            std::io::Write::flush(&mut w).map_err(|e| RecorderError::WriteFailed {
                bytes_written: 0,
                disk_full: e.kind() == std::io::ErrorKind::StorageFull,
                kind: e.kind(),
                message: e.to_string(),
            })?;
            Ok(stats)
        });
        match finished {
            Ok(stats) => {
                self.shared
                    .written
                    .store(stats.messages_in_closed_chunks, Ordering::Relaxed);
                stats
            }
            Err(e) => {
                // The messages are in the file's chunks; its summary and index are not.
                let disk_full = matches!(
                    e,
                    RecorderError::WriteFailed {
                        disk_full: true,
                        ..
                    }
                );
                let text = format!("{file}: writing the summary and index: {e}");
                if self.shared.fail(disk_full, text) {
                    tracing::error!(
                        file = %file,
                        "the recording's summary and index could not be written: {e}; \
                         `auvms recover {file} FIXED.mcap` makes the file complete"
                    );
                }
                stats
            }
        }
    }
}
