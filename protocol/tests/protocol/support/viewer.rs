//! How a Foxglove-style viewer turns a channel's JSON Schema into a message definition, written
//! from the viewers' documented behaviour (Foxglove Studio 1.x and Lichtblick, `jsonschema`
//! channels): the root is an object; each property becomes a field; `boolean`, `number`,
//! `integer` and `string` are primitives; an `object` is a nested complex type; an `array` is a
//! field marked `isArray` whose items are one primitive or one object. Anything else (a
//! reference, a type union or a missing type, an array of arrays, an array without items) is
//! refused, as those viewers refuse the whole channel.
//!
//! Shared by the protocol's schema tests and the recording tests (`#[path]`).

#![allow(dead_code)]

use std::collections::BTreeMap;

use serde_json::Value;

/// One field of a definition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// The property name.
    pub name: String,
    /// `bool`, `float64`, `string`, or the name of a complex type.
    pub ty: String,
    /// A list of `ty`.
    pub is_array: bool,
    /// `ty` names a complex type.
    pub is_complex: bool,
}

/// Every complex type of a channel, by name; the root is [`ROOT`].
pub type Definitions = BTreeMap<String, Vec<Field>>;

/// The name of the root type.
pub const ROOT: &str = "";

/// The definitions of `schema`, or why a viewer refuses it.
pub fn message_definition(schema: &Value) -> Result<Definitions, String> {
    let mut defs = Definitions::new();
    complex(schema, ROOT, &mut defs)?;
    Ok(defs)
}

fn complex(schema: &Value, name: &str, defs: &mut Definitions) -> Result<(), String> {
    if schema.get("type").and_then(Value::as_str) != Some("object") {
        return Err(format!("{name}: not an object schema"));
    }
    let props = schema
        .get("properties")
        .and_then(Value::as_object)
        .ok_or_else(|| format!("{name}: an object without properties"))?;
    let mut fields = Vec::new();
    for (prop, s) in props {
        let path = format!("{name}.{prop}");
        let ty = s
            .get("type")
            .ok_or_else(|| format!("{path}: no type (a reference or a union is unsupported)"))?;
        let ty = ty
            .as_str()
            .ok_or_else(|| format!("{path}: unsupported type {ty}"))?;
        let field = match ty {
            "array" => {
                let items = s
                    .get("items")
                    .ok_or_else(|| format!("{path}: an array without items"))?;
                match items.get("type").and_then(Value::as_str) {
                    Some("array") => {
                        return Err(format!("{path}: nested arrays are not supported"))
                    }
                    Some("object") => {
                        complex(items, &path, defs)?;
                        Field {
                            name: prop.clone(),
                            ty: path.clone(),
                            is_array: true,
                            is_complex: true,
                        }
                    }
                    Some(p) => Field {
                        name: prop.clone(),
                        ty: primitive(p, &path)?,
                        is_array: true,
                        is_complex: false,
                    },
                    None => return Err(format!("{path}: array items without one type")),
                }
            }
            "object" => {
                complex(s, &path, defs)?;
                Field {
                    name: prop.clone(),
                    ty: path.clone(),
                    is_array: false,
                    is_complex: true,
                }
            }
            p => Field {
                name: prop.clone(),
                ty: primitive(p, &path)?,
                is_array: false,
                is_complex: false,
            },
        };
        fields.push(field);
    }
    defs.insert(name.to_string(), fields);
    Ok(())
}

fn primitive(t: &str, path: &str) -> Result<String, String> {
    Ok(match t {
        "boolean" => "bool",
        "number" | "integer" => "float64",
        "string" => "string",
        other => return Err(format!("{path}: unsupported type {other}")),
    }
    .to_string())
}

/// The fields of `message` the definitions do not describe, or describe as another kind, as
/// paths; empty when a viewer shows every field of the message.
pub fn undescribed_fields(defs: &Definitions, message: &Value) -> Vec<String> {
    let mut out = Vec::new();
    walk(defs, ROOT, message, &mut out);
    out
}

fn walk(defs: &Definitions, ty: &str, v: &Value, out: &mut Vec<String>) {
    let Some(obj) = v.as_object() else {
        out.push(format!("{ty}: not an object"));
        return;
    };
    let Some(fields) = defs.get(ty) else {
        out.push(format!("{ty}: no definition"));
        return;
    };
    for (k, value) in obj {
        let path = format!("{ty}.{k}");
        let Some(f) = fields.iter().find(|f| &f.name == k) else {
            out.push(format!("{path}: not in the definition"));
            continue;
        };
        let values: Vec<&Value> = match (f.is_array, value) {
            (true, Value::Array(items)) => items.iter().collect(),
            (true, _) => {
                out.push(format!("{path}: defined as a list, is {value}"));
                continue;
            }
            (false, v) => vec![v],
        };
        for item in values {
            let fits = match (f.is_complex, f.ty.as_str(), item) {
                (true, _, Value::Object(_)) => {
                    walk(defs, &f.ty, item, out);
                    true
                }
                (false, "bool", Value::Bool(_)) => true,
                (false, "float64", Value::Number(_)) => true,
                (false, "string", Value::String(_)) => true,
                _ => false,
            };
            if !fits {
                out.push(format!("{path}: {item} is not a {}", f.ty));
            }
        }
    }
}
