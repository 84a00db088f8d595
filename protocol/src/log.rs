//! A process's log line on the wire (`log/<component>/<id>`): the tracing events a process
//! logs, published by node-kit's log layer (bounded, rate-capped, never blocking the thread
//! that logs) so that a recording and any monitor see every process's log in one place.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::{DecodeError, Header, Validate};

/// The longest message a log line carries, bytes (the publisher cuts longer ones at a
/// character boundary).
pub const MAX_LOG_MESSAGE_BYTES: usize = 4096;
/// The longest target or file name a log line carries, bytes.
pub const MAX_LOG_NAME_BYTES: usize = 256;

/// The levels a log line may have, most severe first (tracing's).
pub const LOG_LEVELS: [&str; 5] = ["ERROR", "WARN", "INFO", "DEBUG", "TRACE"];

/// One log line of a process (`log/<component>/<id>`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LogLine {
    /// Header; `k` is 0 (a log line belongs to no step), the stamp is wall-clock epoch time
    /// when the event was logged.
    pub header: Header,
    /// `ERROR`, `WARN`, `INFO`, `DEBUG` or `TRACE`.
    pub level: String,
    /// Where it was logged: the tracing target (the module path, e.g. `planner::node`).
    pub target: String,
    /// The message, then the event's other fields as `name=value`.
    pub message: String,
    /// The source file, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// The line in the file, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line: Option<u32>,
    /// Log lines this process dropped so far (publisher queue full, or over the rate cap).
    pub dropped: u64,
}

impl Validate for LogLine {
    fn validate(&self) -> Result<(), DecodeError> {
        if !LOG_LEVELS.contains(&self.level.as_str()) {
            return Err(DecodeError::Invalid(format!(
                "log level '{}' is not one of {LOG_LEVELS:?}",
                self.level.escape_default()
            )));
        }
        if self.message.len() > MAX_LOG_MESSAGE_BYTES {
            return Err(DecodeError::Invalid(format!(
                "a log message of {} bytes is over {MAX_LOG_MESSAGE_BYTES}",
                self.message.len()
            )));
        }
        let file_len = self.file.as_ref().map_or(0, String::len);
        if self.target.len() > MAX_LOG_NAME_BYTES || file_len > MAX_LOG_NAME_BYTES {
            return Err(DecodeError::Invalid(format!(
                "a log target or file name is over {MAX_LOG_NAME_BYTES} bytes"
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(level: &str, message: &str) -> LogLine {
        LogLine {
            header: Header {
                schema: crate::SCHEMA_VERSION,
                k: 0,
                stamp_ns: 5,
                source: "p".into(),
                incarnation: 1,
                seq: 0,
            },
            level: level.into(),
            target: "planner::node".into(),
            message: message.into(),
            file: None,
            line: Some(3),
            dropped: 0,
        }
    }

    #[test]
    fn log_lines_round_trip_and_bad_ones_are_refused() {
        let ok = line("WARN", "late forecast");
        let bytes = crate::encode(&ok);
        assert!(!String::from_utf8_lossy(&bytes).contains("\"file\""));
        assert_eq!(crate::decode::<LogLine>(&bytes), Ok(ok));
        for bad in [
            line("LOUD", "x"),
            line("INFO", &"x".repeat(MAX_LOG_MESSAGE_BYTES + 1)),
        ] {
            assert!(matches!(
                crate::decode::<LogLine>(&crate::encode(&bad)),
                Err(DecodeError::Invalid(_))
            ));
        }
    }
}
