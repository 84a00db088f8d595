//! `auvms switch` and `auvms task`: an operator's queries to the planner (a predictor from the
//! next tick on; the task started, stopped or asked after).

use std::time::Duration;

use anyhow::bail;
use node_kit::{epoch_ns, Source};
use protocol::{
    decode, encode, Header, Keys, Message, SwitchReply, SwitchRequest, TaskReply, TaskRequest,
};

/// Sends the request `make` builds (from the header of a source named `source`) to the
/// planner's queryable `key` and decodes its first answer within `wait`.
async fn ask<Req: Message, Rep: Message>(
    session: &zenoh::Session,
    (key, source): (String, &str),
    make: impl FnOnce(Header) -> Req,
    wait: Duration,
) -> anyhow::Result<Rep> {
    let req = make(Source::new(source)?.header(0, epoch_ns()));
    let replies = session
        .get(&key)
        .payload(encode(&req))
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
    let predictor_id = predictor_id.to_string();
    let make = |header| SwitchRequest {
        header,
        predictor_id,
    };
    ask(session, (keys.planner_switch(), "switch"), make, wait).await
}

/// `auvms task`: asks the planner to start, stop or say how its task stands.
pub async fn task(
    session: &zenoh::Session,
    keys: &Keys,
    action: &str,
    wait: Duration,
) -> anyhow::Result<TaskReply> {
    let action = action.to_string();
    let make = |header| TaskRequest { header, action };
    ask(session, (keys.planner_task(), "task"), make, wait).await
}
