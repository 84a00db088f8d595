//! The recorder's status (`recorder/status`): what it has written, what it could not, and
//! whether its output failed (a full disk), so that the rest of the system learns of a failed
//! recording at once while the run goes on.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::{DecodeError, Header, Validate};

/// The longest [`RecorderStatus::error`] accepted, bytes (an OS error with a file name fits
/// many times over).
pub const MAX_RECORDER_ERROR_BYTES: usize = 4096;

/// The recorder's status (`recorder/status`), published once a second and at once when its
/// output fails.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RecorderStatus {
    /// Header; `k` counts the recorder's statuses from 0 (the recorder has no control step),
    /// and the stamp is wall-clock epoch time.
    pub header: Header,
    /// The file being recorded (as the recorder was given it).
    pub file: String,
    /// Messages written to the file so far (received ones and derived frames).
    pub messages_written: u64,
    /// Messages dropped before the writer because it fell behind (a full queue).
    pub messages_dropped: u64,
    /// Messages that reached the writer but were not written: every one after the output
    /// failed, and any payload too large to record.
    pub messages_unwritten: u64,
    /// The recording's bytes on the output so far.
    pub bytes_written: u64,
    /// Failed writes to the output: 0 while it works, 1 once it has failed (the recorder
    /// stops writing at the first failure, so that the file stays a readable prefix).
    pub write_failures: u64,
    /// Whether the output failed because the disk (or the quota) is full.
    pub disk_full: bool,
    /// The output's error (the file and the OS error), once it has failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl RecorderStatus {
    /// Messages missing from the recording because of errors: dropped before the writer or
    /// not written by it.
    pub fn messages_lost(&self) -> u64 {
        self.messages_dropped
            .saturating_add(self.messages_unwritten)
    }
}

impl Validate for RecorderStatus {
    fn validate(&self) -> Result<(), DecodeError> {
        if self.error.as_ref().map_or(0, String::len) > MAX_RECORDER_ERROR_BYTES {
            return Err(DecodeError::Invalid(format!(
                "recorder status error text over {MAX_RECORDER_ERROR_BYTES} bytes"
            )));
        }
        if self.file.len() > MAX_RECORDER_ERROR_BYTES {
            return Err(DecodeError::Invalid(format!(
                "recorder status file name over {MAX_RECORDER_ERROR_BYTES} bytes"
            )));
        }
        if (self.write_failures > 0 || self.disk_full) != self.error.is_some() {
            return Err(DecodeError::Invalid(
                "a recorder status has an error text exactly when it reports a write failure"
                    .into(),
            ));
        }
        if self.disk_full && self.write_failures == 0 {
            return Err(DecodeError::Invalid(
                "a recorder status with disk_full must count its write failure".into(),
            ));
        }
        Ok(())
    }
}
