//! Reading messages of an older schema version: recordings of version 1 stay readable
//! (`--motion FILE.mcap`, `report`, `evaluate`) and playable (`play` re-encodes them).
//!
//! Version 4 differed from version 5 only in `Forecast.recursion.periods_steps` (optional,
//! absent in every version-4 message): its messages are version 5 as they are, the header's
//! version aside.
//!
//! Version 3 differed from version 4 only in counters: no drops of foreign, jumped,
//! oversized or rate-limited messages in `DropCounts`, no `PlannerStatus.conflicting_sources`
//! nor `evicted_streams`, no `SimSummary.foreign_commands`.
//!
//! Version 2 differed from version 3 only in `PlannerStatus` (no `forecast_use` nor its
//! counters; `Forecast.recursion`, optional, did not exist).
//!
//! Version 1 differed from version 2 only in shape: `header.stamp_ns` (ns) instead of
//! `header.stamp {sec, nsec}`, incarnations of 64 bits instead of 53 (the upgrade keeps the
//! low 53), rotations and tables as arrays of arrays instead of flat arrays (tables without
//! `row_len`), optional fields as `null` instead of absent, and `PlannerStatus.guard_trips`
//! possibly absent.

use std::borrow::Cow;

use serde_json::Value;

use crate::wire::{Stamp, MAX_SAFE_INTEGER};
use crate::{DecodeError, Message, SCHEMA_VERSION};

/// The oldest schema version this build reads (by upgrading it).
pub const OLDEST_READABLE_SCHEMA_VERSION: u32 = 1;

/// A payload of `type_name` in today's schema version: the bytes themselves if they already
/// are (or are not a versioned message at all: the decoder then says why), else the message
/// rewritten from an older version, as today's encoder writes it (decoded and checked on the way).
pub fn upgrade_payload<'a>(type_name: &str, bytes: &'a [u8]) -> Result<Cow<'a, [u8]>, DecodeError> {
    match version_of(bytes) {
        Some(from @ OLDEST_READABLE_SCHEMA_VERSION..SCHEMA_VERSION) => {
            let mut v: Value =
                serde_json::from_slice(bytes).map_err(|e| DecodeError::Malformed(e.to_string()))?;
            if from == 1 {
                upgrade_v1(type_name, &mut v)?;
            }
            if from <= 2 {
                upgrade_v2(type_name, &mut v)?;
            }
            upgrade_v3(type_name, &mut v)?;
            let upgraded =
                serde_json::to_vec(&v).map_err(|e| DecodeError::Malformed(e.to_string()))?;
            crate::reencode(type_name, &upgraded).map(Cow::Owned)
        }
        _ => Ok(Cow::Borrowed(bytes)),
    }
}

/// Decodes a recorded payload of any readable schema version as today's `M`.
pub fn decode_recorded<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    crate::decode(&upgrade_payload(M::NAME, bytes)?)
}

/// The header's schema version, if the payload has one.
fn version_of(bytes: &[u8]) -> Option<u32> {
    #[derive(serde::Deserialize)]
    struct Probe {
        header: ProbeHeader,
    }
    #[derive(serde::Deserialize)]
    struct ProbeHeader {
        schema: u32,
    }
    serde_json::from_slice::<Probe>(bytes)
        .ok()
        .map(|p| p.header.schema)
}

/// Rewrites a version-1 message of `type_name` as version 2, in place.
fn upgrade_v1(type_name: &str, v: &mut Value) -> Result<(), DecodeError> {
    let invalid = |what: &str| DecodeError::Invalid(format!("version-1 {type_name}: {what}"));
    let msg = v.as_object_mut().ok_or_else(|| invalid("not an object"))?;
    let header = msg
        .get_mut("header")
        .and_then(Value::as_object_mut)
        .ok_or_else(|| invalid("no header"))?;
    let ns = header
        .remove("stamp_ns")
        .and_then(|s| s.as_u64())
        .ok_or_else(|| invalid("no header.stamp_ns"))?;
    let stamp = Stamp::from_ns(ns).ok_or_else(|| invalid("header.stamp_ns past 2106"))?;
    header.insert(
        "stamp".into(),
        serde_json::json!({"sec": stamp.sec, "nsec": stamp.nsec}),
    );
    header.insert("schema".into(), SCHEMA_VERSION.into());
    // Version-1 incarnations used all 64 bits; today's fit a JavaScript number. The low 53
    // bits keep a recording's incarnations apart (they differ in their low time bits).
    if let Some(inc) = header.get("incarnation").and_then(Value::as_u64) {
        header.insert("incarnation".into(), (inc & MAX_SAFE_INTEGER).into());
    }
    // Optional fields: absent, not null.
    msg.retain(|_, value| !value.is_null());
    // Arrays of arrays: flat, tables with their row length.
    let mut row_len = None;
    for (_, value) in msg.iter_mut() {
        if let Some(n) = flatten_nested(value) {
            row_len = Some(n);
        }
    }
    match type_name {
        "Forecast" | "ForecastScore" => {
            msg.insert("row_len".into(), row_len.unwrap_or(6).into());
        }
        "PlannerStatus" => {
            msg.entry("guard_trips").or_insert(0.into());
        }
        _ => {}
    }
    Ok(())
}

/// Rewrites a version-2 message of `type_name` as version 3, in place: a version-2
/// `PlannerStatus` says how its forecast was made from its `fallback` and
/// `forecast_shift_steps`, and has no counters of fresh, re-anchored and shifted steps.
fn upgrade_v2(type_name: &str, v: &mut Value) -> Result<(), DecodeError> {
    let invalid = |what: &str| DecodeError::Invalid(format!("version-2 {type_name}: {what}"));
    let msg = v.as_object_mut().ok_or_else(|| invalid("not an object"))?;
    if type_name == "PlannerStatus" {
        let fallback = msg.get("fallback").and_then(Value::as_bool) == Some(true);
        let shifted = msg
            .get("forecast_shift_steps")
            .and_then(Value::as_u64)
            .is_some_and(|s| s > 0);
        let used = match (fallback, shifted) {
            (true, _) => "fallback",
            (false, true) => "shifted",
            (false, false) => "fresh",
        };
        msg.entry("forecast_use").or_insert(used.into());
        for counter in ["fresh_ticks", "reanchored_ticks", "shifted_ticks"] {
            msg.entry(counter).or_insert(0.into());
        }
    }
    if let Some(header) = msg.get_mut("header").and_then(Value::as_object_mut) {
        header.insert("schema".into(), SCHEMA_VERSION.into());
    }
    Ok(())
}

/// Rewrites a version-3 (or 4) message of `type_name` as today's, in place: version 3 had no
/// counts of foreign, jumped, oversized and rate-limited messages, nor
/// `PlannerStatus.conflicting_sources`/`evicted_streams` and `SimSummary.foreign_commands`;
/// version 4 differs from 5 in an optional field only.
fn upgrade_v3(type_name: &str, v: &mut Value) -> Result<(), DecodeError> {
    let invalid = |what: &str| DecodeError::Invalid(format!("version-3 {type_name}: {what}"));
    let msg = v.as_object_mut().ok_or_else(|| invalid("not an object"))?;
    let added: &[&str] = match type_name {
        "PlannerStatus" => &["conflicting_sources", "evicted_streams"],
        "SimSummary" => &["foreign_commands"],
        _ => &[],
    };
    for field in added {
        msg.entry(*field).or_insert(0.into());
    }
    if let Some(drops) = msg.get_mut("dropped").and_then(Value::as_object_mut) {
        for field in ["foreign", "sequence_jump", "oversize", "rate_limited"] {
            drops.entry(field).or_insert(0.into());
        }
    }
    if let Some(header) = msg.get_mut("header").and_then(Value::as_object_mut) {
        header.insert("schema".into(), SCHEMA_VERSION.into());
    }
    Ok(())
}

/// Flattens an array of arrays in place; returns the inner length.
fn flatten_nested(v: &mut Value) -> Option<usize> {
    let Value::Array(rows) = v else { return None };
    // A flat array stays; an empty table has no rows to flatten (its row length is 6).
    if rows.is_empty() || !rows.iter().all(Value::is_array) {
        return None;
    }
    let n = rows.first().and_then(Value::as_array).map_or(0, Vec::len);
    let flat: Vec<Value> = rows
        .drain(..)
        .flat_map(|r| match r {
            Value::Array(a) => a,
            other => vec![other],
        })
        .collect();
    *v = Value::Array(flat);
    Some(n)
}
