//! What the recorder process tells the rest of the system (`recorder/status`): counters the
//! writer thread and the subscriber's callback update with plain atomic stores, the output's
//! failure set once, and a wake-up so that a failure is published at once, not at the next
//! second.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use node_kit::{epoch_ns, Source};
use protocol::{RecorderStatus, MAX_RECORDER_ERROR_BYTES};

/// The output's failure, as the status reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputFailure {
    /// Whether the disk (or the quota) is full.
    pub disk_full: bool,
    /// The file and the OS error.
    pub text: String,
}

/// The counters and the failure shared between the recorder's threads.
#[derive(Debug, Default)]
pub(crate) struct Shared {
    /// Messages in chunks flushed to the output.
    pub written: AtomicU64,
    /// Messages dropped by the callback (a full queue).
    pub dropped: AtomicU64,
    /// Messages that reached the writer but were not written.
    pub unwritten: AtomicU64,
    /// The recording's bytes on the output.
    pub bytes: AtomicU64,
    failure: OnceLock<OutputFailure>,
    /// Woken when the output fails (a permit is kept if nobody waits yet).
    pub failed_now: tokio::sync::Notify,
}

impl Shared {
    /// Records the output's failure (the first one only) and wakes the status publisher;
    /// whether this was the first.
    pub fn fail(&self, disk_full: bool, text: String) -> bool {
        let mut text = text;
        if text.len() > MAX_RECORDER_ERROR_BYTES {
            let mut cut = MAX_RECORDER_ERROR_BYTES;
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text.truncate(cut);
        }
        let first = self.failure.set(OutputFailure { disk_full, text }).is_ok();
        if first {
            self.failed_now.notify_one();
        }
        first
    }

    /// The output's failure, if it failed.
    pub fn failure(&self) -> Option<&OutputFailure> {
        self.failure.get()
    }

    /// The status to publish now, numbered `k`, for `file`.
    pub fn status(&self, source: &Source, k: u64, file: &str) -> RecorderStatus {
        let failure = self.failure();
        let mut file = file.to_string();
        if file.len() > MAX_RECORDER_ERROR_BYTES {
            // A name that long is shown by its end, where the file's own name is.
            let mut cut = file.len() - MAX_RECORDER_ERROR_BYTES;
            while !file.is_char_boundary(cut) {
                cut += 1;
            }
            file = file[cut..].to_string();
        }
        RecorderStatus {
            header: source.header(k, epoch_ns()),
            file,
            messages_written: self.written.load(Ordering::Relaxed),
            messages_dropped: self.dropped.load(Ordering::Relaxed),
            messages_unwritten: self.unwritten.load(Ordering::Relaxed),
            bytes_written: self.bytes.load(Ordering::Relaxed),
            write_failures: u64::from(failure.is_some()),
            disk_full: failure.is_some_and(|f| f.disk_full),
            error: failure.map(|f| f.text.clone()),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]

    use super::*;

    #[test]
    fn a_status_is_valid_before_and_after_a_failure_and_the_first_failure_stays() {
        let shared = Shared::default();
        let source = Source::new("recorder").unwrap();
        let ok = shared.status(&source, 0, "run.mcap");
        assert_eq!(
            protocol::decode::<RecorderStatus>(&protocol::encode(&ok)).unwrap(),
            ok
        );
        assert!(ok.error.is_none() && !ok.disk_full && ok.write_failures == 0);
        assert!(shared.fail(true, "x".repeat(3 * MAX_RECORDER_ERROR_BYTES)));
        assert!(!shared.fail(false, "a later one".into()));
        shared.unwritten.store(5, Ordering::Relaxed);
        let failed = shared.status(&source, 1, &"é".repeat(MAX_RECORDER_ERROR_BYTES));
        let back: RecorderStatus = protocol::decode(&protocol::encode(&failed)).unwrap();
        assert_eq!(back, failed);
        assert!(back.disk_full && back.write_failures == 1 && back.messages_unwritten == 5);
        assert_eq!(back.error.unwrap().len(), MAX_RECORDER_ERROR_BYTES);
        assert!(back.file.len() <= MAX_RECORDER_ERROR_BYTES);
    }
}
