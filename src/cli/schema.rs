//! `auvms schema`: the JSON Schema of every message type.

/// Runs `auvms schema`.
pub fn run() -> anyhow::Result<()> {
    let all: serde_json::Map<String, serde_json::Value> = protocol::schemas()
        .into_iter()
        .map(|(name, schema)| (name.to_string(), schema))
        .collect();
    let doc = serde_json::json!({ "schema_version": protocol::SCHEMA_VERSION, "types": all });
    println!("{}", serde_json::to_string_pretty(&doc)?);
    Ok(())
}
