//! The live view's core: what a viewer is sent for each sample received on the robot's keys,
//! with the same channels (topic, schema name, JSON Schema, encoding, metadata) and the same
//! derived frames a recording holds. Pure: samples in, channel specifications and payloads
//! out; the process (`node::view`, feature `view`) serves them over the Foxglove WebSocket
//! protocol.
//!
//! Bounded: at most [`LiveLimits::max_channels`] channels (messages on further keys are
//! counted and dropped), payloads over [`LiveLimits::max_payload_bytes`] are counted and
//! dropped, and a payload that does not decode as its key's type (or a key outside the
//! protocol) is counted and dropped, so that every channel a viewer sees is valid.

use std::collections::{BTreeMap, HashMap};

use protocol::Topic;

use crate::{Derived, Deriver, FRAMES_SCHEMA};

/// The default of [`LiveLimits::max_channels`].
pub const DEFAULT_MAX_CHANNELS: usize = 256;

/// The default of [`LiveLimits::max_payload_bytes`]: 64 KiB (the largest message of a run,
/// a forecast of a long horizon, is a few KiB).
pub const DEFAULT_MAX_PAYLOAD_BYTES: usize = 64 * 1024;

/// The bounds of a live view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiveLimits {
    /// Channels advertised at most (derived ones included); messages on further keys are
    /// counted in [`LiveCounts::over_channel_limit`] and dropped.
    pub max_channels: usize,
    /// Payloads larger than this, bytes, are counted in [`LiveCounts::oversize`] and dropped.
    pub max_payload_bytes: usize,
}

impl Default for LiveLimits {
    fn default() -> Self {
        Self {
            max_channels: DEFAULT_MAX_CHANNELS,
            max_payload_bytes: DEFAULT_MAX_PAYLOAD_BYTES,
        }
    }
}

/// A channel as a viewer is told of it (and as a recording declares it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    /// The topic: the Zenoh key, or `auvms/<robot>/frames` for the derived frames.
    pub topic: String,
    /// The schema's name: the message type (`VehicleState`, `foxglove.FrameTransform`).
    pub schema_name: &'static str,
    /// The schema's encoding: `jsonschema`.
    pub schema_encoding: &'static str,
    /// The JSON Schema, as the recorder writes it.
    pub schema: Vec<u8>,
    /// The message encoding: `json`.
    pub message_encoding: &'static str,
    /// The channel's metadata (`auvms.type`, or `auvms.derived`).
    pub metadata: BTreeMap<String, String>,
}

impl ChannelSpec {
    /// The channel of a key that carries `type_name`.
    pub fn typed(topic: &str, type_name: &'static str) -> Self {
        let schema = protocol::schema_of(type_name).unwrap_or(serde_json::Value::Null);
        Self {
            topic: topic.to_string(),
            schema_name: type_name,
            schema_encoding: "jsonschema",
            schema: serde_json::to_vec(&schema).unwrap_or_default(),
            message_encoding: "json",
            metadata: BTreeMap::from([("auvms.type".to_string(), type_name.to_string())]),
        }
    }

    /// The channel of derived frames (`foxglove.FrameTransform`) on `topic`.
    pub fn frames(topic: &str) -> Self {
        Self::derived(topic, FRAMES_SCHEMA)
    }

    /// The channel of messages derived for viewers (a Foxglove schema) on `topic`.
    pub fn derived(topic: &str, schema_name: &'static str) -> Self {
        let schema = protocol::foxglove::schema_of(schema_name).unwrap_or(serde_json::Value::Null);
        Self {
            topic: topic.to_string(),
            schema_name,
            schema_encoding: "jsonschema",
            schema: serde_json::to_vec(&schema).unwrap_or_default(),
            message_encoding: "json",
            metadata: BTreeMap::from([("auvms.derived".to_string(), "true".to_string())]),
        }
    }
}

/// One message for the viewer.
#[derive(Debug)]
pub struct LiveMessage<'a> {
    /// Its channel's topic.
    pub topic: &'a str,
    /// The channel, the first time a message goes to it (advertise it, then send).
    pub new_channel: Option<ChannelSpec>,
    /// Log time: the header's stamp, ns since the epoch.
    pub log_time_ns: u64,
    /// The payload: the received bytes exactly, or a derived frame's JSON.
    pub payload: &'a [u8],
}

/// Why a sample was not sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LiveDrop {
    /// Its payload is over [`LiveLimits::max_payload_bytes`].
    Oversize,
    /// Its key carries no message type of the protocol (or is not a key of it).
    UnknownKey,
    /// Its payload does not decode as its key's type.
    Invalid,
    /// Its key would be a channel beyond [`LiveLimits::max_channels`].
    OverChannelLimit,
}

impl LiveDrop {
    /// What it means, for a log line.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Oversize => "payload over the live view's size cap",
            Self::UnknownKey => "key outside the protocol",
            Self::Invalid => "payload does not decode as its key's type",
            Self::OverChannelLimit => "key beyond the live view's channel limit",
        }
    }
}

/// What a live view has done.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveCounts {
    /// Received messages sent on (the derived ones not included).
    pub messages: u64,
    /// Derived frames sent.
    pub frames: u64,
    /// Derived messages sent (frames, scene, poses, logs).
    pub derived: u64,
    /// Channels advertised.
    pub channels: u64,
    /// Dropped: payload over the size cap.
    pub oversize: u64,
    /// Dropped: key outside the protocol.
    pub unknown_key: u64,
    /// Dropped: payload that does not decode as its key's type.
    pub invalid: u64,
    /// Dropped: on a key beyond the channel limit.
    pub over_channel_limit: u64,
}

impl LiveCounts {
    /// Every dropped message.
    pub fn dropped(&self) -> u64 {
        self.oversize + self.unknown_key + self.invalid + self.over_channel_limit
    }

    fn count(&mut self, why: LiveDrop) {
        let c = match why {
            LiveDrop::Oversize => &mut self.oversize,
            LiveDrop::UnknownKey => &mut self.unknown_key,
            LiveDrop::Invalid => &mut self.invalid,
            LiveDrop::OverChannelLimit => &mut self.over_channel_limit,
        };
        *c += 1;
    }
}

/// The topic of the frames derived from `robot`'s states, as a recording names it.
pub fn frames_topic(robot: &str) -> String {
    Topic::Frames.key_of(robot)
}

/// A live view: which channels exist, and what each sample becomes.
#[derive(Debug)]
pub struct LiveView {
    deriver: Option<Deriver>,
    derived: Vec<Derived>,
    limits: LiveLimits,
    /// Topic -> the message type its payloads are checked as (`None`: derived messages).
    channels: HashMap<String, Option<&'static str>>,
    counts: LiveCounts,
}

impl LiveView {
    /// A view deriving what a recording derives (frames, scene, poses, logs: [`Deriver`])
    /// through `system` (`None`: nothing derived).
    pub fn new(system: Option<kinematics::Auvms>, limits: LiveLimits) -> Self {
        Self {
            deriver: system.map(Deriver::new),
            derived: Vec::new(),
            limits,
            channels: HashMap::new(),
            counts: LiveCounts::default(),
        }
    }

    /// What it has done so far.
    pub fn counts(&self) -> LiveCounts {
        self.counts
    }

    /// Its limits.
    pub fn limits(&self) -> LiveLimits {
        self.limits
    }

    /// The channel of `topic`, made if new and within the limit: `Ok(Some(spec))` the first
    /// time, `Ok(None)` after.
    fn channel(
        &mut self,
        topic: &str,
        make: impl FnOnce() -> ChannelSpec,
    ) -> Result<Option<ChannelSpec>, LiveDrop> {
        if self.channels.contains_key(topic) {
            return Ok(None);
        }
        if self.channels.len() >= self.limits.max_channels {
            return Err(LiveDrop::OverChannelLimit);
        }
        let spec = make();
        let kind = protocol::MESSAGE_TYPES
            .contains(&spec.schema_name)
            .then_some(spec.schema_name);
        self.channels.insert(topic.to_string(), kind);
        self.counts.channels += 1;
        Ok(Some(spec))
    }

    /// Handles one sample received on `key`: hands `emit` the message (and, for a state, its
    /// derived frames), or says why it was dropped (and counts it). A payload that decodes is
    /// sent with its exact bytes, logged at its header's stamp (what a recording has as its
    /// publish time); one that does not is dropped, so no receive time is needed.
    pub fn handle(
        &mut self,
        key: &str,
        payload: &[u8],
        mut emit: impl FnMut(LiveMessage<'_>),
    ) -> Result<(), LiveDrop> {
        let r = self.handle_inner(key, payload, &mut emit);
        if let Err(why) = r {
            self.counts.count(why);
        }
        r
    }

    fn handle_inner(
        &mut self,
        key: &str,
        payload: &[u8],
        emit: &mut impl FnMut(LiveMessage<'_>),
    ) -> Result<(), LiveDrop> {
        if payload.len() > self.limits.max_payload_bytes {
            return Err(LiveDrop::Oversize);
        }
        let Some((_, topic)) = Topic::parse(key) else {
            return Err(LiveDrop::UnknownKey);
        };
        let Some(type_name) = topic.type_name() else {
            return Err(LiveDrop::UnknownKey);
        };
        // Decoded (and checked) before a channel is made, so that junk makes no channel.
        let stamp_ns = protocol::check_payload(type_name, payload)
            .map_err(|_| LiveDrop::Invalid)?
            .stamp_ns;
        let new_channel = self.channel(key, || ChannelSpec::typed(key, type_name))?;
        emit(LiveMessage {
            topic: key,
            new_channel,
            log_time_ns: stamp_ns,
            payload,
        });
        self.counts.messages += 1;
        let Some(deriver) = self.deriver.as_mut() else {
            return Ok(());
        };
        let mut derived = std::mem::take(&mut self.derived);
        derived.clear();
        deriver.derive(key, payload, &mut derived);
        for d in &derived {
            // The sample was sent; derived messages beyond the channel limit are not (and
            // not counted as a dropped message: no received message was dropped).
            let Ok(new_channel) =
                self.channel(&d.topic, || ChannelSpec::derived(&d.topic, d.schema))
            else {
                continue;
            };
            emit(LiveMessage {
                topic: &d.topic,
                new_channel,
                log_time_ns: d.stamp_ns,
                payload: &d.json,
            });
            self.counts.derived += 1;
            if d.schema == FRAMES_SCHEMA {
                self.counts.frames += 1;
            }
        }
        self.derived = derived;
        Ok(())
    }
}
