//! JSON Schemas that every viewer parses, and the rules they follow.
//!
//! Foxglove Studio 1.x and Lichtblick turn a channel's JSON Schema into a message definition
//! (object -> fields, array -> a list of a primitive or an object, primitive types) and reject
//! what does not map. So every schema of this protocol is:
//!
//! 1. self-contained: no `$ref`, no `$defs`;
//! 2. free of arrays whose items are arrays (a rotation is 9 row-major numbers, a table one
//!    flat array with its `row_len`);
//! 3. free of type unions: an optional field is absent, never `null`, and its schema has one
//!    type;
//! 4. made of integers a JavaScript number holds (`maximum` at most 2^53 - 1);
//! 5. stamped the way viewers read time: `header.stamp` is `{sec, nsec}`.
//!
//! [`generate`] makes every schema this way; [`viewer_rule_violations`] checks a schema
//! against the rules independently of how it was made (the tests run it on every schema and
//! on every channel of a recording).

use schemars::{generate::SchemaSettings, JsonSchema};
use serde_json::{Map, Value};

use crate::wire::MAX_SAFE_INTEGER;

/// The JSON Schema of `T`, following the viewer rules.
pub fn generate<T: JsonSchema>() -> Value {
    let generator = SchemaSettings::draft2020_12()
        .with(|s| s.inline_subschemas = true)
        .into_generator();
    let mut schema = generator.into_root_schema_for::<T>().to_value();
    make_viewer_safe(&mut schema);
    schema
}

/// Drops `null` from type unions (optional fields are absent, not null) and bounds every
/// integer by what its format and a JavaScript number hold.
fn make_viewer_safe(v: &mut Value) {
    match v {
        Value::Object(o) => {
            drop_null_type(o);
            for key in ["anyOf", "oneOf"] {
                collapse_null_alternative(o, key);
            }
            if o.get("type").and_then(Value::as_str) == Some("integer") {
                let cap = match o.get("format").and_then(Value::as_str) {
                    Some("uint8") => u64::from(u8::MAX),
                    Some("uint16") => u64::from(u16::MAX),
                    Some("uint32") => u64::from(u32::MAX),
                    _ => MAX_SAFE_INTEGER,
                };
                let max = o
                    .get("maximum")
                    .and_then(Value::as_u64)
                    .map_or(cap, |m| m.min(cap));
                o.insert("maximum".into(), max.into());
            }
            for child in o.values_mut() {
                make_viewer_safe(child);
            }
        }
        Value::Array(a) => a.iter_mut().for_each(make_viewer_safe),
        _ => {}
    }
}

fn drop_null_type(o: &mut Map<String, Value>) {
    let Some(Value::Array(types)) = o.get_mut("type") else {
        return;
    };
    types.retain(|t| t != "null");
    if types.len() == 1 {
        let only = types.remove(0);
        o.insert("type".into(), only);
    }
}

fn collapse_null_alternative(o: &mut Map<String, Value>, key: &str) {
    let Some(Value::Array(alts)) = o.get_mut(key) else {
        return;
    };
    alts.retain(|a| a.get("type").and_then(Value::as_str) != Some("null"));
    if alts.len() == 1 {
        if let Some(Value::Object(only)) = alts.pop() {
            o.remove(key);
            for (k, v) in only {
                o.entry(k).or_insert(v);
            }
        }
    }
}

/// Where `schema` breaks the viewer rules, one line per breach naming the JSON pointer; empty
/// if it follows them all.
pub fn viewer_rule_violations(schema: &Value) -> Vec<String> {
    let mut out = Vec::new();
    check(schema, "", &mut out);
    out
}

fn check(v: &Value, at: &str, out: &mut Vec<String>) {
    match v {
        Value::Object(o) => {
            for key in ["$ref", "$defs", "definitions", "$dynamicRef"] {
                if o.contains_key(key) {
                    out.push(format!(
                        "{at}: has {key} (viewers do not follow references)"
                    ));
                }
            }
            match o.get("type") {
                Some(Value::Array(_)) => out.push(format!(
                    "{at}: type union {} (use an absent field)",
                    o["type"]
                )),
                Some(Value::String(t)) if t == "null" => {
                    out.push(format!("{at}: type null (use an absent field)"))
                }
                Some(Value::String(t)) if t == "array" => {
                    let items = o.get("items");
                    let item_type = items.and_then(|i| i.get("type"));
                    if item_type.and_then(Value::as_str) == Some("array") {
                        out.push(format!("{at}: an array of arrays (flatten it)"));
                    }
                    if items.is_none() || o.contains_key("prefixItems") {
                        out.push(format!("{at}: an array without one item type"));
                    }
                }
                Some(Value::String(t)) if t == "integer" => {
                    match o.get("maximum").and_then(Value::as_u64) {
                        Some(m) if m <= MAX_SAFE_INTEGER => {}
                        _ => out.push(format!(
                            "{at}: an integer without a maximum of at most 2^53 - 1"
                        )),
                    }
                }
                _ => {}
            }
            for key in ["anyOf", "oneOf", "allOf"] {
                if o.contains_key(key) {
                    out.push(format!("{at}: {key} (viewers need one type per field)"));
                }
            }
            for (k, child) in o {
                check(child, &format!("{at}/{k}"), out);
            }
        }
        Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                check(child, &format!("{at}/{i}"), out);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_checker_finds_each_breach() {
        let bad = json!({
            "type": "object",
            "properties": {
                "a": { "$ref": "#/$defs/A" },
                "b": { "type": ["array", "null"], "items": { "type": "number" } },
                "c": { "type": "array", "items": { "type": "array", "items": { "type": "number" } } },
                "d": { "type": "integer" },
                "e": { "anyOf": [{ "type": "number" }, { "type": "string" }] }
            },
            "$defs": { "A": { "type": "number" } }
        });
        let found = viewer_rule_violations(&bad);
        for needle in [
            "/properties/a: has $ref",
            "/properties/b: type union",
            "/properties/c: an array of arrays",
            "/properties/d: an integer",
            "/properties/e: anyOf",
            ": has $defs",
        ] {
            assert!(
                found.iter().any(|f| f.contains(needle)),
                "{needle} not in {found:?}"
            );
        }
        assert_eq!(found.len(), 6, "{found:?}");
    }

    #[test]
    fn the_transform_removes_null_unions_and_bounds_integers() {
        let mut s = json!({
            "type": "object",
            "properties": {
                "b": { "type": ["array", "null"], "items": { "type": "number" } },
                "n": { "type": ["integer", "null"], "format": "uint64", "minimum": 0 },
                "m": { "anyOf": [{ "type": "string" }, { "type": "null" }] },
                "k": { "type": "integer", "format": "uint32" }
            }
        });
        make_viewer_safe(&mut s);
        assert!(viewer_rule_violations(&s).is_empty(), "{s}");
        assert_eq!(s["properties"]["n"]["maximum"], json!(MAX_SAFE_INTEGER));
        assert_eq!(s["properties"]["k"]["maximum"], json!(u32::MAX));
        assert_eq!(s["properties"]["m"]["type"], json!("string"));
    }
}
