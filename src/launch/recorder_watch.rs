//! What `up` knows of the recording: the newest status of each recorder (incarnation) of the robot
//! (`recorder/status`), a warning the moment one reports that its output failed, a note for
//! the live summary, and the figures of `up --json`.

use std::collections::BTreeMap;

use protocol::{decode, RecorderStatus};

/// Recorders followed at most (a flood of sources is not remembered).
const MAX_RECORDERS: usize = 16;

/// The recording's figures in `up --json`.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecordingHealth {
    /// Every failed write of a recorder plus every message it could not record (dropped
    /// because it fell behind, or not written after its output failed); 0 for a complete
    /// recording.
    pub recording_errors: u64,
    /// Of those, the messages missing from the recording.
    pub recording_messages_lost: u64,
    /// Whether a recorder's disk (or quota) is full.
    pub recording_disk_full: bool,
    /// The first recorder's error (the file and the OS error), if one failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording_error: Option<String>,
}

/// The newest status of each recorder incarnation (a restarted recorder is a new one: the
/// figures are sums over all).
#[derive(Debug, Default)]
pub struct RecorderWatch {
    newest: BTreeMap<(String, u64), RecorderStatus>,
    /// Malformed or inconsistent statuses, dropped.
    pub dropped: u64,
}

impl RecorderWatch {
    /// Takes one status payload; returns the warning to show at once when it is the first to
    /// report its recorder's failure.
    pub fn take(&mut self, bytes: &[u8]) -> Option<String> {
        let Ok(st) = decode::<RecorderStatus>(bytes) else {
            self.dropped += 1;
            return None;
        };
        let source = (st.header.source.clone(), st.header.incarnation);
        let known = self.newest.get(&source);
        if known.is_none() && self.newest.len() >= MAX_RECORDERS {
            self.dropped += 1;
            return None;
        }
        // A status from before the newest one of the same incarnation is old news.
        if known.is_some_and(|k| k.header.seq >= st.header.seq) {
            return None;
        }
        let newly_failed = st.write_failures > 0 && known.is_none_or(|k| k.write_failures == 0);
        let warning = newly_failed.then(|| {
            format!(
                "WARNING: the recording failed{}: {}. The run goes on without it; afterwards \
                 `auvms recover {} FIXED.mcap` makes the file complete",
                if st.disk_full {
                    " (the disk is full)"
                } else {
                    ""
                },
                st.error.as_deref().unwrap_or("no error text"),
                st.file,
            )
        });
        self.newest.insert(source, st);
        warning
    }

    /// The note for the live summary line, when a recorder has failed or lost messages.
    pub fn note(&self) -> Option<String> {
        let h = self.health();
        if h.recording_errors == 0 {
            return None;
        }
        let what = if h.recording_disk_full {
            "REC FAILED: disk full"
        } else if h.recording_error.is_some() {
            "REC FAILED"
        } else {
            "REC dropping"
        };
        Some(format!(
            "{what}, {} not recorded",
            h.recording_messages_lost
        ))
    }

    /// The figures of `up --json`.
    pub fn health(&self) -> RecordingHealth {
        let mut h = RecordingHealth::default();
        for st in self.newest.values() {
            let lost = st.messages_lost();
            h.recording_messages_lost = h.recording_messages_lost.saturating_add(lost);
            h.recording_errors = h
                .recording_errors
                .saturating_add(lost)
                .saturating_add(st.write_failures);
            h.recording_disk_full |= st.disk_full;
            if h.recording_error.is_none() {
                h.recording_error = st.error.clone();
            }
        }
        h
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used, clippy::unwrap_used)]

    use super::*;
    use protocol::{encode, Header, SCHEMA_VERSION};

    fn status(source: &str, seq: u64, unwritten: u64, failed: bool) -> RecorderStatus {
        RecorderStatus {
            header: Header {
                schema: SCHEMA_VERSION,
                k: seq,
                stamp_ns: 0,
                source: source.into(),
                incarnation: 1,
                seq,
            },
            file: "run.mcap".into(),
            messages_written: 100,
            messages_dropped: 2,
            messages_unwritten: unwritten,
            bytes_written: 4096,
            write_failures: u64::from(failed),
            disk_full: failed,
            error: failed.then(|| "run.mcap: No space left on device (os error 28)".into()),
        }
    }

    #[test]
    fn a_failure_is_warned_of_once_and_counted() {
        let mut w = RecorderWatch::default();
        assert_eq!(w.take(&encode(&status("recorder", 0, 0, false))), None);
        assert_eq!(w.health().recording_errors, 2, "the dropped messages");
        assert_eq!(w.note().unwrap(), "REC dropping, 2 not recorded");
        let warning = w.take(&encode(&status("recorder", 1, 7, true))).unwrap();
        assert!(warning.contains("the disk is full"), "{warning}");
        assert!(warning.contains("No space left on device"), "{warning}");
        assert_eq!(w.take(&encode(&status("recorder", 2, 9, true))), None);
        // An older status of the same incarnation changes nothing.
        assert_eq!(w.take(&encode(&status("recorder", 1, 7, true))), None);
        let h = w.health();
        assert_eq!(h.recording_messages_lost, 11);
        assert_eq!(h.recording_errors, 12);
        assert!(h.recording_disk_full);
        assert!(h.recording_error.unwrap().contains("run.mcap"));
        assert_eq!(w.note().unwrap(), "REC FAILED: disk full, 11 not recorded");
        w.take(b"not json");
        assert_eq!(w.dropped, 1);
        let json = serde_json::to_value(RecordingHealth::default()).unwrap();
        assert!(json.get("recording_error").is_none(), "{json}");
        assert_eq!(json["recording_errors"], 0);
    }

    #[test]
    fn the_recorders_followed_are_bounded() {
        let mut w = RecorderWatch::default();
        for i in 0..100 {
            w.take(&encode(&status(&format!("r{i}"), 0, 0, false)));
        }
        assert_eq!(w.newest.len(), MAX_RECORDERS);
        assert_eq!(w.dropped, 100 - MAX_RECORDERS as u64);
    }
}
