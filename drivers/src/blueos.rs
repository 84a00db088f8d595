//! BlueOS's MAVLink over Zenoh, without I/O: the JSON that BlueOS's `mavlink-server` puts on
//! `mavlink/<system>/<component>/<MESSAGE>` for every MAVLink message it routes, read into
//! the few messages a vehicle source uses, and the one message it sends on `mavlink/in`
//! (`COMMAND_LONG` asking for a message interval).
//!
//! The layout (from mavlink-server's Zenoh driver): one JSON object
//! `{"header": {"system_id", "component_id", "sequence"}, "message": {"type": "<NAME>", ...
//! fields}}`, enumerations as `{"type": "<ENUM_VALUE>"}`. Enumerations are also taken as a
//! bare name or a number, since that is how other MAVLink-to-JSON bridges write them. Only the
//! fields a vehicle source reads are decoded; anything else in the object is ignored.
//!
//! These publishers are not authenticated: anything on BlueOS's router may publish under
//! `mavlink/`. The caller keeps one system id (the key's and the header's must agree, checked
//! here) and bounds the size ([`MAX_MESSAGE_BYTES`]).

use serde_json::Value;

use crate::mavlink_link::Reading;

/// The key mavlink-server takes messages on.
pub const IN_KEY: &str = "mavlink/in";

/// The messages a vehicle source reads, by name.
pub const READ: [&str; 4] = ["HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "COMMAND_ACK"];

/// A message's JSON is a few hundred bytes; a larger payload is dropped before it is parsed.
pub const MAX_MESSAGE_BYTES: usize = 4096;

/// `MAV_CMD_SET_MESSAGE_INTERVAL`.
pub const SET_MESSAGE_INTERVAL: u32 = 511;

/// The key expression of one message of every system and component.
pub fn subscription(message: &str) -> String {
    format!("mavlink/*/*/{message}")
}

/// Who sent a message, from its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sender {
    /// MAVLink system id.
    pub system_id: u8,
    /// MAVLink component id.
    pub component_id: u8,
}

/// Why a payload was not read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum JsonError {
    /// Larger than [`MAX_MESSAGE_BYTES`].
    #[error("{0} bytes, more than {MAX_MESSAGE_BYTES}")]
    Oversize(usize),
    /// Not JSON, or not the layout above.
    #[error("not a mavlink-server message: {0}")]
    Malformed(String),
    /// The key is not `mavlink/<system>/<component>/<MESSAGE>` of this message and sender.
    #[error("key {key} does not match the message ({what})")]
    KeyMismatch {
        /// The key expression it came on.
        key: String,
        /// What disagreed.
        what: String,
    },
}

fn malformed(what: impl Into<String>) -> JsonError {
    JsonError::Malformed(what.into())
}

fn uint(v: &Value, field: &str) -> Result<u64, JsonError> {
    v.get(field)
        .and_then(Value::as_u64)
        .ok_or_else(|| malformed(format!("{field}: not an unsigned integer")))
}

fn float(v: &Value, field: &str) -> Result<f32, JsonError> {
    // A NaN is written as null by JSON writers: that is a value the caller rejects, not a
    // malformed message.
    match v.get(field) {
        Some(Value::Null) => Ok(f32::NAN),
        Some(x) => x
            .as_f64()
            .map(|x| x as f32)
            .ok_or_else(|| malformed(format!("{field}: not a number"))),
        None => Err(malformed(format!("{field}: missing"))),
    }
}

/// An enumeration value: `{"type": "NAME"}`, `"NAME"` or a number.
#[derive(Debug, Clone, PartialEq)]
enum EnumValue {
    Name(String),
    Number(u64),
}

fn enum_value(v: &Value, field: &str) -> Result<EnumValue, JsonError> {
    let x = v
        .get(field)
        .ok_or_else(|| malformed(format!("{field}: missing")))?;
    let x = x.get("type").unwrap_or(x);
    match x {
        Value::String(s) => Ok(EnumValue::Name(s.clone())),
        Value::Number(n) => n
            .as_u64()
            .map(EnumValue::Number)
            .ok_or_else(|| malformed(format!("{field}: not an enumeration value"))),
        _ => Err(malformed(format!("{field}: not an enumeration value"))),
    }
}

fn id_u8(v: &Value, field: &str) -> Result<u8, JsonError> {
    u8::try_from(uint(v, field)?).map_err(|_| malformed(format!("{field}: beyond 255")))
}

/// Reads one payload that arrived on `key`. `Ok(None)`: a valid message this source does not
/// read (another message, or the acknowledgement of another command).
pub fn parse(key: &str, payload: &[u8]) -> Result<Option<(Sender, Reading)>, JsonError> {
    if payload.len() > MAX_MESSAGE_BYTES {
        return Err(JsonError::Oversize(payload.len()));
    }
    let v: Value = serde_json::from_slice(payload).map_err(|e| malformed(e.to_string()))?;
    let header = v.get("header").ok_or_else(|| malformed("no header"))?;
    let sender = Sender {
        system_id: id_u8(header, "system_id")?,
        component_id: id_u8(header, "component_id")?,
    };
    let m = v.get("message").ok_or_else(|| malformed("no message"))?;
    let name = m
        .get("type")
        .and_then(Value::as_str)
        .ok_or_else(|| malformed("message: no type"))?;
    let expected = format!(
        "mavlink/{}/{}/{name}",
        sender.system_id, sender.component_id
    );
    if key != expected {
        return Err(JsonError::KeyMismatch {
            key: key.to_string(),
            what: format!("the header and type say {expected}"),
        });
    }
    // MAVLink carries these as f32: read as such, then widened.
    let f3 = |a: &str, b: &str, c: &str| -> Result<[f64; 3], JsonError> {
        Ok([float(m, a)?, float(m, b)?, float(m, c)?].map(f64::from))
    };
    let boot = || -> Result<u32, JsonError> {
        u32::try_from(uint(m, "time_boot_ms")?)
            .map_err(|_| malformed("time_boot_ms: beyond 32 bits"))
    };
    let message = match name {
        "HEARTBEAT" => {
            let a = enum_value(m, "autopilot")?;
            let invalid =
                a == EnumValue::Name("MAV_AUTOPILOT_INVALID".into()) || a == EnumValue::Number(8);
            Reading::Heartbeat {
                autopilot: !invalid,
            }
        }
        "ATTITUDE" => Reading::Attitude {
            time_boot_ms: boot()?,
            rpy_rad: f3("roll", "pitch", "yaw")?,
            pqr_rad_s: f3("rollspeed", "pitchspeed", "yawspeed")?,
        },
        "LOCAL_POSITION_NED" => Reading::Position {
            time_boot_ms: boot()?,
            ned_m: f3("x", "y", "z")?,
            v_ned_m_s: f3("vx", "vy", "vz")?,
        },
        "COMMAND_ACK" => {
            let ours = match enum_value(m, "command")? {
                EnumValue::Name(n) => n == "MAV_CMD_SET_MESSAGE_INTERVAL",
                EnumValue::Number(n) => n == u64::from(SET_MESSAGE_INTERVAL),
            };
            if !ours {
                return Ok(None);
            }
            let accepted = match enum_value(m, "result")? {
                EnumValue::Name(n) => n == "MAV_RESULT_ACCEPTED",
                EnumValue::Number(n) => n == 0,
            };
            Reading::IntervalAck { accepted }
        }
        _ => return Ok(None),
    };
    Ok(Some((sender, message)))
}

/// The JSON of a `COMMAND_LONG` asking `target` for `message_id` every `interval_us`, from
/// (`own_system_id`, `own_component_id`), for `mavlink/in`. `attempt` (from 0) is the
/// command's `confirmation`.
pub fn interval_request(
    own: Sender,
    target: Sender,
    message_id: u32,
    interval_us: f32,
    attempt: u8,
) -> String {
    serde_json::json!({
        "header": {
            "system_id": own.system_id,
            "component_id": own.component_id,
            "sequence": 0,
        },
        "message": {
            "type": "COMMAND_LONG",
            "target_system": target.system_id,
            "target_component": target.component_id,
            "command": {"type": "MAV_CMD_SET_MESSAGE_INTERVAL"},
            "confirmation": attempt,
            "param1": message_id as f32,
            "param2": interval_us,
            "param3": 0.0,
            "param4": 0.0,
            "param5": 0.0,
            "param6": 0.0,
            "param7": 0.0,
        }
    })
    .to_string()
}

#[cfg(test)]
mod tests;
