//! Message sources and publishers.

use std::sync::atomic::{AtomicU64, Ordering};

use protocol::{Header, SCHEMA_VERSION};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

use crate::epoch_ns;

/// A message source: id, incarnation and sequence numbers.
#[derive(Debug)]
pub struct Source {
    id: String,
    incarnation: u64,
    seq: AtomicU64,
}

impl Source {
    /// A source with a fresh incarnation id.
    pub fn new(id: &str) -> anyhow::Result<Self> {
        protocol::validate_chunk("component id", id).map_err(anyhow::Error::msg)?;
        // Within 53 bits, like every integer on the wire (a viewer's JavaScript number).
        let incarnation =
            (epoch_ns() ^ (u64::from(std::process::id()) << 32)) & protocol::MAX_SAFE_INTEGER;
        Ok(Self {
            id: id.to_string(),
            incarnation,
            seq: AtomicU64::new(0),
        })
    }

    /// The id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The incarnation every header of this source carries.
    pub fn incarnation(&self) -> u64 {
        self.incarnation
    }

    /// The key of this source's liveliness token as a `component`: it announces the id and
    /// the incarnation, so that receivers take the component's messages from this process only.
    pub fn token_key(&self, keys: &protocol::Keys, component: &str) -> String {
        keys.alive(component, &self.id, self.incarnation)
    }

    /// The next header for step `k` stamped `stamp_ns`.
    pub fn header(&self, k: u64, stamp_ns: u64) -> Header {
        Header {
            schema: SCHEMA_VERSION,
            k,
            stamp_ns,
            source: self.id.clone(),
            incarnation: self.incarnation,
            seq: self.seq.fetch_add(1, Ordering::Relaxed),
        }
    }
}

/// Declares a publisher on the control path: express, real-time priority, blocking congestion
/// control (never drop a control message).
pub async fn control_publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .express(true)
        .priority(Priority::RealTime)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare a publisher on {key}: {e}"))
}

/// Declares a publisher for status and telemetry (data priority).
pub async fn data_publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .priority(Priority::Data)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare a publisher on {key}: {e}"))
}

/// Publishes a message from async code, logging (not failing on) a transport error.
pub async fn put<M: protocol::Message>(publisher: &zenoh::pubsub::Publisher<'_>, msg: &M) {
    if let Err(e) = publisher.put(protocol::encode(msg)).await {
        tracing::warn!(key = %publisher.key_expr(), "publish failed: {e}");
    }
}

/// Publishes a message from a subscriber's callback (no await), logging a transport error.
pub fn publish<M: protocol::Message>(publisher: &zenoh::pubsub::Publisher<'_>, msg: &M) {
    if let Err(e) = publisher.put(protocol::encode(msg)).wait() {
        tracing::warn!(key = %publisher.key_expr(), "publish failed: {e}");
    }
}
