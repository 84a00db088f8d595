//! `auvms switch`: asks the planner to use another predictor from the next tick on.

use std::time::Duration;

use anyhow::bail;
use node_kit::{epoch_ns, Source};
use protocol::{decode, encode, Keys, SwitchReply, SwitchRequest};

/// `auvms switch`: asks the planner to use another predictor.
pub async fn switch(
    session: &zenoh::Session,
    keys: &Keys,
    predictor_id: &str,
    wait: Duration,
) -> anyhow::Result<SwitchReply> {
    protocol::validate_chunk("--predictor", predictor_id).map_err(anyhow::Error::msg)?;
    let src = Source::new("switch")?;
    let req = SwitchRequest {
        header: src.header(0, epoch_ns()),
        predictor_id: predictor_id.to_string(),
    };
    let replies = session
        .get(keys.planner_switch())
        .payload(encode(&req))
        .timeout(wait)
        .await
        .map_err(|e| anyhow::anyhow!("query {}: {e}", keys.planner_switch()))?;
    if let Ok(reply) = replies.recv_async().await {
        match reply.result() {
            Ok(sample) => {
                return decode::<SwitchReply>(&sample.payload().to_bytes())
                    .map_err(|e| anyhow::anyhow!("bad reply from the planner: {e}"));
            }
            Err(e) => bail!(
                "the planner answered with an error: {}",
                String::from_utf8_lossy(&e.payload().to_bytes())
            ),
        }
    }
    bail!(
        "no planner answered on {} within {:?}: is a planner running for this robot (auvms ps)?",
        keys.planner_switch(),
        wait
    )
}
