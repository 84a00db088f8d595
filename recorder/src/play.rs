//! Playback plans: which recorded messages to send again, on which key, and when. Pure: the
//! caller selects keys (a key-expression match it owns) and does the sending and sleeping.

use crate::Recording;

/// One message to send again.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlayItem {
    /// Send time from the start of playback at speed 1, ns (publish time minus the first
    /// selected message's).
    pub offset_ns: u64,
    /// The key to send on (the recorded topic, remapped).
    pub key: String,
    /// The message's index in [`Recording::messages`].
    pub index: usize,
}

/// A key prefix rewrite, `FROM=TO`: a topic equal to `from` or starting with `from/` gets `to`
/// in place of `from`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// The prefix to replace (whole key-expression chunks).
    pub from: String,
    /// What replaces it.
    pub to: String,
}

impl std::str::FromStr for Remap {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (from, to) = s
            .split_once('=')
            .ok_or_else(|| format!("'{s}' is not FROM=TO (e.g. auvms/spir=auvms/replay)"))?;
        let (from, to) = (from.trim_end_matches('/'), to.trim_end_matches('/'));
        if from.is_empty() || to.is_empty() {
            return Err(format!("'{s}': FROM and TO must not be empty"));
        }
        Ok(Self {
            from: from.to_string(),
            to: to.to_string(),
        })
    }
}

impl Remap {
    /// The topic rewritten, if this rule applies.
    pub fn apply(&self, topic: &str) -> Option<String> {
        let rest = topic.strip_prefix(self.from.as_str())?;
        (rest.is_empty() || rest.starts_with('/')).then(|| format!("{}{rest}", self.to))
    }
}

/// Which part of a recording to play.
#[derive(Debug, Clone, Default)]
pub struct PlayWindow {
    /// Skip messages published less than this long after the first message, s.
    pub start_secs: Option<f64>,
    /// Stop before messages published this long after the first message, s.
    pub end_secs: Option<f64>,
}

/// The playback plan of `rec`: every message whose topic `select` accepts (the recorder's
/// derived `foxglove.FrameTransform` channel excepted: it is not a key anyone publishes),
/// inside `window` (publish time relative to the recording's first message), ordered by
/// publish time (file order for equal times), with the first matching rule of `remap`
/// applied to its key.
pub fn plan(
    rec: &Recording,
    window: &PlayWindow,
    select: impl Fn(&str) -> bool,
    remap: &[Remap],
) -> Vec<PlayItem> {
    // The run's clock starts at its first message. Log lines and the recorder's status are
    // stamped on wall time (in lockstep another clock, and the recorder's first status comes
    // before the run's first step by however long the start took), so they do not move it.
    let on_run_clock = |m: &&crate::RecordedMessage| {
        !m.schema.as_deref().is_some_and(|s| {
            protocol::foxglove::is_foxglove_schema(s)
                || s == <protocol::LogLine as protocol::Message>::NAME
                || s == <protocol::RecorderStatus as protocol::Message>::NAME
        })
    };
    let Some(t0) = rec
        .messages
        .iter()
        .filter(on_run_clock)
        .map(|m| m.publish_time_ns)
        .min()
        .or_else(|| rec.messages.iter().map(|m| m.publish_time_ns).min())
    else {
        return Vec::new();
    };
    let secs_ns = |s: f64| (s.max(0.0) * 1e9).round() as u64;
    let lo = t0.saturating_add(window.start_secs.map_or(0, secs_ns));
    let hi = window
        .end_secs
        .map_or(u64::MAX, |e| t0.saturating_add(secs_ns(e)));
    let mut items: Vec<(u64, usize)> = rec
        .messages
        .iter()
        .enumerate()
        .filter(|(_, m)| {
            !m.schema
                .as_deref()
                .is_some_and(protocol::foxglove::is_foxglove_schema)
                && m.publish_time_ns >= lo
                && m.publish_time_ns < hi
                && select(&m.topic)
        })
        .map(|(i, m)| (m.publish_time_ns, i))
        .collect();
    items.sort_unstable();
    let first = items.first().map_or(lo, |x| x.0);
    items
        .into_iter()
        .map(|(t, index)| {
            let topic = &rec.messages[index].topic;
            let key = remap
                .iter()
                .find_map(|r| r.apply(topic))
                .unwrap_or_else(|| topic.clone());
            PlayItem {
                offset_ns: t - first,
                key,
                index,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RecordedMessage;

    fn msg(topic: &str, schema: Option<&str>, publish_time_ns: u64) -> RecordedMessage {
        RecordedMessage {
            topic: topic.into(),
            schema: schema.map(str::to_string),
            log_time_ns: publish_time_ns + 7,
            publish_time_ns,
            data: topic.as_bytes().to_vec(),
        }
    }

    fn recording() -> Recording {
        Recording {
            messages: vec![
                msg("auvms/spir/b", Some("B"), 2_000_000_000),
                msg("auvms/spir/a", Some("A"), 1_000_000_000),
                msg(
                    "auvms/spir/frames",
                    Some(crate::FRAMES_SCHEMA),
                    1_000_000_000,
                ),
                msg("auvms/spirit/a", None, 1_500_000_000),
                msg("auvms/spir/a", Some("A"), 3_000_000_000),
            ],
            metadata: Default::default(),
            complete: true,
        }
    }

    #[test]
    fn remap_replaces_whole_chunks_only() {
        let r: Remap = "auvms/spir/=auvms/replay".parse().unwrap();
        assert_eq!(r.apply("auvms/spir/a").as_deref(), Some("auvms/replay/a"));
        assert_eq!(r.apply("auvms/spir").as_deref(), Some("auvms/replay"));
        assert_eq!(r.apply("auvms/spirit/a"), None);
        assert!("auvms".parse::<Remap>().is_err());
        assert!("=x".parse::<Remap>().is_err());
    }

    #[test]
    fn a_plan_is_in_publish_order_without_frames_windowed_and_remapped() {
        let rec = recording();
        let remap = ["auvms/spir=auvms/r".parse().unwrap()];
        let all = plan(&rec, &PlayWindow::default(), |_| true, &remap);
        let keys: Vec<&str> = all.iter().map(|i| i.key.as_str()).collect();
        assert_eq!(
            keys,
            ["auvms/r/a", "auvms/spirit/a", "auvms/r/b", "auvms/r/a"]
        );
        let offsets: Vec<u64> = all.iter().map(|i| i.offset_ns).collect();
        assert_eq!(offsets, [0, 500_000_000, 1_000_000_000, 2_000_000_000]);
        // From 0.5 s to 2 s after the first message (1.5 s to 3.0 s, the end excluded);
        // offsets count from the first message played.
        let window = PlayWindow {
            start_secs: Some(0.5),
            end_secs: Some(2.0),
        };
        let part = plan(&rec, &window, |_| true, &[]);
        assert_eq!(part.iter().map(|i| i.index).collect::<Vec<_>>(), [3, 0]);
        assert_eq!(part[0].offset_ns, 0);
        assert_eq!(part[1].offset_ns, 500_000_000);
        // Messages stamped on wall time, before the run's first: the window is the same.
        let mut early = rec.clone();
        for schema in [
            <protocol::RecorderStatus as protocol::Message>::NAME,
            <protocol::LogLine as protocol::Message>::NAME,
        ] {
            early
                .messages
                .push(msg("auvms/spir/early", Some(schema), 100_000_000));
        }
        let same = plan(&early, &window, |t| !t.ends_with("/early"), &[]);
        assert_eq!(same.iter().map(|i| i.index).collect::<Vec<_>>(), [3, 0]);
        let only_a = plan(&rec, &PlayWindow::default(), |t| t.ends_with("/a"), &[]);
        assert_eq!(
            only_a.iter().map(|i| i.index).collect::<Vec<_>>(),
            [1, 3, 4]
        );
    }
}
