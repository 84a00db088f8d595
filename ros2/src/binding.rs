//! One ROS publisher per input: a topic is taken from the first publisher whose liveliness
//! token announces it (with the expected type and hash), until that token goes; another
//! publisher's samples (by the GID of their attachment) are refused, as are samples without an
//! attachment. The next publisher heard is bound when the bound one goes.

use crate::graph::{self, Attachment, AttachmentError};
use crate::types::{self, TypeError};

/// Publishers of one topic kept at most (the first is bound; the others wait for its token
/// to go): any peer may declare tokens, and more are ignored.
pub const MAX_PUBLISHERS: usize = 16;

/// The publishers of one topic heard so far, in order; the first is the bound one.
#[derive(Debug, Clone)]
pub struct Binding {
    topic: String,
    dds_type: String,
    type_hash: String,
    own_zid: String,
    publishers: Vec<(String, [u8; 16])>,
}

/// What a token changed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Change {
    /// A publisher is bound now (none was): its node's name.
    Bound(String),
    /// The bound publisher's token went; the next one heard, if any, is bound now.
    Lost {
        /// The node of the publisher bound now.
        next: Option<String>,
    },
    /// Nothing for this topic's binding.
    None,
}

/// Why a sample is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// No publisher's token announces the topic.
    #[error("no publisher's liveliness token announces it")]
    NoPublisher,
    /// The sample has no attachment.
    #[error("no attachment")]
    NoAttachment,
    /// The attachment does not read.
    #[error("{0}")]
    Attachment(AttachmentError),
    /// Another publisher's sample (not the bound one's GID).
    #[error("another publisher's")]
    Another,
}

impl Binding {
    /// The binding of `topic` of `ros_type`; the publishers of the session `own_zid` (our own)
    /// are never bound.
    pub fn new(topic: &str, ros_type: &str, own_zid: &str) -> Result<Self, TypeError> {
        Ok(Self {
            topic: topic.to_string(),
            dds_type: types::dds_type_name(ros_type),
            type_hash: types::type_hash(ros_type)?,
            own_zid: own_zid.to_string(),
            publishers: Vec::new(),
        })
    }

    /// A liveliness token came (`alive`) or went.
    pub fn token(&mut self, key: &str, alive: bool) -> Change {
        if !alive {
            let was_bound = self.publishers.first().is_some_and(|p| p.0 == key);
            self.publishers.retain(|p| p.0 != key);
            return match was_bound {
                true => Change::Lost {
                    next: self
                        .publishers
                        .first()
                        .and_then(|p| graph::parse_token(&p.0))
                        .map(|t| t.node),
                },
                false => Change::None,
            };
        }
        let Some(t) = graph::parse_token(key) else {
            return Change::None;
        };
        let announces = t.kind == "MP"
            && t.topic.as_deref() == Some(self.topic.as_str())
            && t.dds_type.as_deref() == Some(self.dds_type.as_str())
            && t.type_hash.as_deref() == Some(self.type_hash.as_str())
            && t.zid != self.own_zid;
        let full = self.publishers.len() >= MAX_PUBLISHERS;
        if !announces || full || self.publishers.iter().any(|p| p.0 == key) {
            return Change::None;
        }
        self.publishers.push((key.to_string(), graph::gid_of(key)));
        match self.publishers.len() {
            1 => Change::Bound(t.node),
            _ => Change::None,
        }
    }

    /// Whether a sample with this attachment is the bound publisher's.
    pub fn check(&self, attachment: Option<&[u8]>) -> Result<Attachment, Refusal> {
        let Some(bound) = self.publishers.first().map(|p| p.1) else {
            return Err(Refusal::NoPublisher);
        };
        let bytes = attachment.ok_or(Refusal::NoAttachment)?;
        let a = Attachment::decode(bytes).map_err(Refusal::Attachment)?;
        match a.gid == bound {
            true => Ok(a),
            false => Err(Refusal::Another),
        }
    }

    /// The topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{Entity, Kind, Node, Qos};

    fn publisher(zid: &str, node: &str, topic: &str, ros_type: &'static str) -> String {
        let n = Node {
            domain: 0,
            zid: zid.into(),
            nid: 0,
            enclave: "/".into(),
            namespace: "/".into(),
            name: node.into(),
        };
        let e = Entity {
            node: n,
            id: 10,
            kind: Kind::Publisher,
            topic: topic.into(),
            ros_type,
            qos: Qos::SENSOR_DATA,
        };
        e.token().unwrap()
    }

    fn attachment(token: &str) -> Vec<u8> {
        Attachment {
            sequence: 1,
            source_timestamp_ns: 0,
            gid: graph::gid_of(token),
        }
        .encode()
        .to_vec()
    }

    #[test]
    fn the_first_publisher_is_bound_until_its_token_goes() {
        let topic = "/mavros/local_position/velocity_body";
        let mut b = Binding::new(topic, types::TWIST_STAMPED, "ours").unwrap();
        let first = publisher("aa", "mavros", topic, types::TWIST_STAMPED);
        let second = publisher("bb", "other", topic, types::TWIST_STAMPED);
        assert_eq!(
            b.check(Some(&attachment(&first))),
            Err(Refusal::NoPublisher)
        );
        assert_eq!(b.token(&first, true), Change::Bound("mavros".into()));
        assert_eq!(b.token(&second, true), Change::None);
        // The same token again changes nothing.
        assert_eq!(b.token(&first, true), Change::None);
        assert!(b.check(Some(&attachment(&first))).is_ok());
        assert_eq!(b.check(Some(&attachment(&second))), Err(Refusal::Another));
        assert_eq!(b.check(None), Err(Refusal::NoAttachment));
        assert!(matches!(
            b.check(Some(&[0u8; 5])),
            Err(Refusal::Attachment(_))
        ));
        // The first going binds the second.
        assert_eq!(
            b.token(&first, false),
            Change::Lost {
                next: Some("other".into())
            }
        );
        assert!(b.check(Some(&attachment(&second))).is_ok());
        assert_eq!(b.token(&second, false), Change::Lost { next: None });
    }

    #[test]
    fn other_topics_types_and_our_own_publishers_are_never_bound() {
        let topic = "/mavros/local_position/pose";
        let mut b = Binding::new(topic, types::POSE_STAMPED, "ours").unwrap();
        for token in [
            publisher("aa", "mavros", "/other", types::POSE_STAMPED),
            publisher("aa", "mavros", topic, types::TWIST_STAMPED),
            publisher("ours", "auvms", topic, types::POSE_STAMPED),
            "@ros2_lv/0/not/a/token".to_string(),
        ] {
            assert_eq!(b.token(&token, true), Change::None, "{token}");
        }
        assert_eq!(b.check(None), Err(Refusal::NoPublisher));
    }

    #[test]
    fn a_flood_of_tokens_is_bounded() {
        let topic = "/mavros/local_position/pose";
        let mut b = Binding::new(topic, types::POSE_STAMPED, "ours").unwrap();
        let tokens: Vec<String> = (0..100)
            .map(|i| publisher(&format!("z{i}"), "n", topic, types::POSE_STAMPED))
            .collect();
        for t in &tokens {
            b.token(t, true);
        }
        assert_eq!(b.publishers.len(), MAX_PUBLISHERS);
        assert!(b.check(Some(&attachment(&tokens[0]))).is_ok());
        assert_eq!(
            b.check(Some(&attachment(&tokens[50]))),
            Err(Refusal::Another)
        );
    }
}
