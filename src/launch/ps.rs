//! `auvms ps`: the live components of a robot, from their liveliness tokens.

use std::collections::BTreeSet;
use std::time::Duration;

use protocol::Keys;

/// `auvms ps`: the live components of a robot, from their liveliness tokens.
pub async fn ps(
    session: &zenoh::Session,
    keys: &Keys,
    wait: Duration,
) -> anyhow::Result<BTreeSet<(String, String)>> {
    let replies = session
        .liveliness()
        .get(keys.alive_all())
        .timeout(wait)
        .await
        .map_err(|e| anyhow::anyhow!("liveliness query: {e}"))?;
    let mut out = BTreeSet::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            if let Some((c, id)) = keys.parse_alive(sample.key_expr().as_str()) {
                out.insert((c.to_string(), id.to_string()));
            }
        }
    }
    Ok(out)
}
