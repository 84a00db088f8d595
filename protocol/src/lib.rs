//! The auvms wire format, owned here and nowhere else: every message type, every key
//! expression, the single encode/decode pair (JSON, so that a Zenoh client in any language can
//! read it), a JSON Schema per type and the schema version.
//!
//! Every message starts with a [`Header`]: the control step `k`, a stamp in ns on the run's
//! clock, the source id, an incarnation id that changes each time a process starts, and a
//! sequence number per source and incarnation. Floats survive the wire bit for bit (shortest
//! round-trip printing, `float_roundtrip` parsing).

pub mod acl;
mod component;
#[cfg(any(test, feature = "test-fixtures"))]
pub mod fixtures;
mod forecast_use;
pub mod foxglove;
pub mod keys;
mod log;
mod messages;
mod recorder_status;
pub mod schema;
mod task;
mod upgrade;
mod validate;
pub mod wire;

pub use component::Component;
pub use forecast_use::{ForecastUse, FORECAST_USES};
pub use keys::{validate_chunk, Keys, Token, Topic};
pub use log::{LogLine, LOG_LEVELS, MAX_LOG_MESSAGE_BYTES, MAX_LOG_NAME_BYTES};
pub use messages::*;
pub use recorder_status::{RecorderStatus, MAX_RECORDER_ERROR_BYTES};
pub use schema::viewer_rule_violations;
pub use task::{
    TaskGeometry, TaskReference, TaskReply, TaskRequest, ToolPose, MAX_PREVIEW,
    MAX_TASK_MESSAGE_BYTES, TASK_ACTIONS, TASK_PHASES,
};
pub use upgrade::{decode_recorded, upgrade_payload, OLDEST_READABLE_SCHEMA_VERSION};
pub use validate::{
    Announced, Binding, DropCounter, DropKind, SeqTracker, SeqVerdict, MAX_TRACKED_SOURCES,
    MAX_WAITING_ANNOUNCEMENTS, SEQ_RESYNC_AFTER, SEQ_WINDOW,
};
pub use wire::{Stamp, MAX_SAFE_INTEGER};

/// The version of the message schemas; a message with another version is dropped (a
/// recording of an older readable version is upgraded when read: [`decode_recorded`]).
///
/// Version 2: every schema follows the viewer rules of [`schema`] (`header.stamp {sec, nsec}`,
/// flat rotations and tables, absent optional fields). Version 1 had `header.stamp_ns`,
/// arrays of arrays and `null` optional fields. Version 3 added a forecast's model
/// (`Forecast.recursion`, optional) and how each step's forecast was made
/// (`PlannerStatus.forecast_use` and its counters). Version 4 added the drops of foreign,
/// jumped, oversized and rate-limited messages (`DropCounts`), `PlannerStatus.conflicting_sources`
/// and `evicted_streams`, and `SimSummary.foreign_commands`. Version 5 added a multi-rate
/// model's periods (`Forecast.recursion.periods_steps`, optional).
pub const SCHEMA_VERSION: u32 = 5;

/// Bytes a number takes at most on the wire (shortest round-trip printing) with its comma.
const MAX_NUMBER_BYTES: usize = 25;

/// The largest payload a [`Forecast`] of `rows` rows with a model of the highest order
/// ([`MAX_RECURSION_ORDER`]) and ids of at most 256 bytes takes: a receiver drops a larger
/// payload before decoding it.
pub fn forecast_size_bound(rows: usize) -> usize {
    4096 + MAX_NUMBER_BYTES
        * 6
        * (rows + 1 + messages::MULTI_RATE_ESTIMATORS * MAX_RECURSION_ORDER as usize)
}

/// Why a payload could not be taken.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum DecodeError {
    /// Not JSON of the expected type.
    #[error("malformed payload: {0}")]
    Malformed(String),
    /// Another schema version.
    #[error("schema version {got}, this build speaks {SCHEMA_VERSION}")]
    SchemaVersion {
        /// The version in the message.
        got: u32,
    },
    /// A NaN or infinite number (where JSON allowed one through, e.g. by overflow).
    #[error("non-finite value in {field}")]
    NonFinite {
        /// The field.
        field: &'static str,
    },
    /// A message whose content is inconsistent.
    #[error("invalid message: {0}")]
    Invalid(String),
}

impl DecodeError {
    /// The counter this error goes to.
    pub fn kind(&self) -> DropKind {
        match self {
            Self::Malformed(_) => DropKind::Malformed,
            Self::SchemaVersion { .. } => DropKind::SchemaVersion,
            Self::NonFinite { .. } => DropKind::NonFinite,
            Self::Invalid(_) => DropKind::Invalid,
        }
    }
}

/// A message type of the protocol. Implemented for every type by [`message_types!`], from
/// its [`Validate`] checks; the list of types is written once, there.
pub trait Message: serde::Serialize + serde::de::DeserializeOwned + schemars::JsonSchema {
    /// The type's name, as in the schema.
    const NAME: &'static str;
    /// The header.
    fn header(&self) -> &Header;
    /// Checks finiteness and consistency after parsing.
    fn check(&self) -> Result<(), DecodeError>;
}

/// The checks of a message type after parsing (finite numbers, consistent fields); none by
/// default.
pub trait Validate {
    /// Checks the parsed message.
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}

/// Implements [`Message`] for every listed type (each with a `header` field and a
/// [`Validate`] impl), and the functions that go over all of them: [`MESSAGE_TYPES`],
/// [`schemas`], [`check_payload`].
macro_rules! message_types {
    ($($t:ident),* $(,)?) => {
        $(impl Message for $t {
            const NAME: &'static str = stringify!($t);
            fn header(&self) -> &Header {
                &self.header
            }
            fn check(&self) -> Result<(), DecodeError> {
                Validate::validate(self)
            }
        })*

        /// The name of every message type.
        pub const MESSAGE_TYPES: &[&str] = &[$(stringify!($t)),*];

        /// The JSON Schema of every message type, by name.
        pub fn schemas() -> Vec<(&'static str, serde_json::Value)> {
            vec![$(($t::NAME, schema::generate::<$t>())),*]
        }

        /// A payload of the named type decoded, checked and encoded again: the bytes today's
        /// encoder writes for it.
        pub(crate) fn reencode(type_name: &str, bytes: &[u8]) -> Result<Vec<u8>, DecodeError> {
            match type_name {
                $(stringify!($t) => decode::<$t>(bytes).map(|m| encode(&m)),)*
                other => Err(DecodeError::Invalid(format!("unknown message type {other}"))),
            }
        }

        /// Decodes and checks a payload as the named message type; returns its header.
        pub fn check_payload(type_name: &str, bytes: &[u8]) -> Result<Header, DecodeError> {
            match type_name {
                $(stringify!($t) => decode::<$t>(bytes).map(|m| m.header().clone()),)*
                other => Err(DecodeError::Invalid(format!("unknown message type {other}"))),
            }
        }
    };
}

message_types!(
    VehicleState,
    Disturbance,
    Forecast,
    ArmCommand,
    ArmJoints,
    VehicleLink,
    Target,
    PlannerStatus,
    ForecastSource,
    ForecastScore,
    SimTruth,
    SimSummary,
    SwitchRequest,
    SwitchReply,
    RecorderStatus,
    LogLine,
    TaskReference,
    TaskRequest,
    TaskReply,
);

/// Encodes a message as JSON.
pub fn encode<M: Message>(msg: &M) -> Vec<u8> {
    // Serialising these plain data types cannot fail (no maps with non-string keys).
    serde_json::to_vec(msg).unwrap_or_default()
}

/// Decodes and checks a message: JSON of the type, this schema version, finite numbers.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    // Another version's message is reported as such even when its fields changed: when the
    // message does not decode, its header alone is read for the version. (Read only then: a
    // second parse of every message was 8 % of a composed loop's time.)
    #[derive(serde::Deserialize)]
    struct Probe {
        header: ProbeHeader,
    }
    #[derive(serde::Deserialize)]
    struct ProbeHeader {
        schema: u32,
    }
    let wrong_version =
        |got: u32| (got != SCHEMA_VERSION).then_some(DecodeError::SchemaVersion { got });
    let msg: M = match serde_json::from_slice(bytes) {
        Ok(m) => m,
        Err(e) => {
            let probe = serde_json::from_slice::<Probe>(bytes).ok();
            return Err(probe
                .and_then(|p| wrong_version(p.header.schema))
                .unwrap_or_else(|| DecodeError::Malformed(e.to_string())));
        }
    };
    if let Some(e) = wrong_version(msg.header().schema) {
        return Err(e);
    }
    let h = msg.header();
    if h.k > MAX_SAFE_INTEGER || h.seq > MAX_SAFE_INTEGER || h.incarnation > MAX_SAFE_INTEGER {
        return Err(DecodeError::Invalid(
            "header.k, seq and incarnation must be at most 2^53 - 1".into(),
        ));
    }
    msg.check()?;
    Ok(msg)
}

/// The message types whose `header.k` is not a control step (a count of their own, or none):
/// a recording in lockstep logs them at the newest step's time, not at `start + k dT`.
pub const STEPLESS_TYPES: &[&str] = &["RecorderStatus", "LogLine", "SwitchRequest", "SwitchReply"];

/// Whether `header.k` of the named type is the control step the message belongs to.
pub fn header_k_is_step(type_name: &str) -> bool {
    !STEPLESS_TYPES.contains(&type_name)
}

/// The message type carried on a key of this protocol (`auvms/<robot>/...`), if any.
pub fn type_of_key(key: &str) -> Option<&'static str> {
    Topic::parse(key).and_then(|(_, t)| t.type_name())
}

/// The JSON Schema of the named message type.
pub fn schema_of(type_name: &str) -> Option<serde_json::Value> {
    schemas()
        .into_iter()
        .find(|(n, _)| *n == type_name)
        .map(|(_, s)| s)
}

#[cfg(test)]
mod key_type_tests {
    use super::*;

    #[test]
    fn every_published_key_has_its_type() {
        let k = Keys::new("spir").expect("valid");
        assert_eq!(type_of_key(&k.vehicle_state()), Some("VehicleState"));
        assert_eq!(type_of_key(&k.forecast("ar2")), Some("Forecast"));
        assert_eq!(type_of_key(&k.forecast_score("ar2")), Some("ForecastScore"));
        assert_eq!(type_of_key(&k.sim_summary()), Some("SimSummary"));
        assert_eq!(type_of_key(&k.recorder_status()), Some("RecorderStatus"));
        assert_eq!(type_of_key("auvms/spir/forecast/a/b"), None);
        assert_eq!(type_of_key("other/spir/target"), None);
        assert!(schema_of("Forecast").is_some());
        assert!(matches!(
            check_payload("ArmCommand", b"x"),
            Err(DecodeError::Malformed(_))
        ));
    }
}
