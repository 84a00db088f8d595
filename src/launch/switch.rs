//! `auvms switch` and `auvms task`: an operator's queries to the planner (a predictor from the
//! next tick on; the task started, stopped or asked after).

use std::time::Duration;

use anyhow::bail;
use node_kit::{epoch_ns, Source};
use protocol::{decode, encode, Keys, Message, SwitchReply, SwitchRequest, TaskReply, TaskRequest};

/// Sends `req` to the planner's queryable `key` and decodes its first answer within `wait`.
async fn ask<Rep: Message>(
    session: &zenoh::Session,
    key: String,
    req: Vec<u8>,
    wait: Duration,
) -> anyhow::Result<Rep> {
    let replies = session
        .get(&key)
        .payload(req)
        .timeout(wait)
        .await
        .map_err(|e| anyhow::anyhow!("query {key}: {e}"))?;
    if let Ok(reply) = replies.recv_async().await {
        match reply.result() {
            Ok(sample) => {
                return decode::<Rep>(&sample.payload().to_bytes())
                    .map_err(|e| anyhow::anyhow!("bad reply from the planner: {e}"));
            }
            Err(e) => bail!(
                "the planner answered with an error: {}",
                String::from_utf8_lossy(&e.payload().to_bytes())
            ),
        }
    }
    bail!(
        "no planner answered on {key} within {wait:?}: is a planner running for this robot \
         (auvms ps)?"
    )
}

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
    ask(session, keys.planner_switch(), encode(&req), wait).await
}

/// `auvms task`: asks the planner to start, stop or say how its task stands.
pub async fn task(
    session: &zenoh::Session,
    keys: &Keys,
    action: &str,
    wait: Duration,
) -> anyhow::Result<TaskReply> {
    let src = Source::new("task")?;
    let req = TaskRequest {
        header: src.header(0, epoch_ns()),
        action: action.to_string(),
    };
    ask(session, keys.planner_task(), encode(&req), wait).await
}
