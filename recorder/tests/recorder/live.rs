//! The live view's core against a real recording of the same samples: the same channels
//! (topics, schema names and data, encodings, metadata), the exact payloads, the same derived
//! frames; and its bounds (size cap, channel limit, junk counted and dropped, never a panic).

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::io::Cursor;

use protocol::{encode, ArmCommand, Header, Keys, VehicleState, SCHEMA_VERSION};
use recorder::live::{ChannelSpec, LiveDrop, LiveLimits, LiveView};
use recorder::{Recorder, RecorderOptions};

fn header(k: u64) -> Header {
    crate::common::header_at(k, 1_700_000_000_000_000_000, "test", 1)
}

fn state(k: u64) -> VehicleState {
    VehicleState {
        header: header(k),
        t_secs: k as f64 * 0.05,
        q_rad: [0.1, -0.4, 0.8, 0.2, 0.3, -0.1],
        vehicle_position_m: [0.0, 0.1, k as f64 * 1e-3],
        vehicle_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        vehicle_eta: [0.0, 0.1, k as f64 * 1e-3, 0.0, 0.0, 0.0],
        arm_stopped: false,
    }
}

fn command(k: u64) -> ArmCommand {
    ArmCommand {
        header: header(k),
        qdot_rad_s: [k as f64 * 0.01, 0.0, -0.2, 0.0, 0.0, 1.0 / 3.0],
    }
}

/// What a viewer got: channels in the order advertised, and (topic, log time, payload).
#[derive(Default)]
struct Viewer {
    channels: Vec<ChannelSpec>,
    messages: Vec<(String, u64, Vec<u8>)>,
}

impl Viewer {
    fn feed(&mut self, view: &mut LiveView, key: &str, payload: &[u8]) -> Result<(), LiveDrop> {
        view.handle(key, payload, |m| {
            if let Some(spec) = m.new_channel {
                assert_eq!(spec.topic, m.topic, "a channel is advertised on its topic");
                self.channels.push(spec);
            }
            assert!(
                self.channels.iter().any(|c| c.topic == m.topic),
                "{} sent before its channel was advertised",
                m.topic
            );
            self.messages
                .push((m.topic.to_string(), m.log_time_ns, m.payload.to_vec()));
        })
    }
}

#[test]
fn the_live_view_has_the_channels_payloads_and_frames_of_a_recording() {
    let keys = Keys::new("spir").unwrap();
    let mut view = LiveView::new(
        Some(kinematics::fixtures::reference_system()),
        LiveLimits::default(),
    );
    let mut viewer = Viewer::default();
    let mut rec = Recorder::new(Cursor::new(Vec::new()), RecorderOptions::default()).unwrap();
    let mut deriver = recorder::Deriver::new(kinematics::fixtures::reference_system());
    let mut derived = Vec::new();
    for k in 0..5 {
        let s = encode(&state(k));
        let c = encode(&command(k));
        viewer.feed(&mut view, &keys.vehicle_state(), &s).unwrap();
        viewer.feed(&mut view, &keys.arm_command(), &c).unwrap();
        let stamp = header(k).stamp_ns;
        // As the recorder's writer does: the sample, then what is derived from it.
        for (key, payload) in [(keys.vehicle_state(), &s), (keys.arm_command(), &c)] {
            rec.record(&key, payload, stamp).unwrap();
            derived.clear();
            deriver.derive(&key, payload, &mut derived);
            for d in &derived {
                rec.record_derived(d, stamp).unwrap();
            }
        }
    }
    let c = view.counts();
    let per_state = recorder::frames::FRAMES_PER_STATE as u64;
    assert_eq!((c.messages, c.frames, c.dropped()), (10, 5 * per_state, 0));

    // The same channels as the file's, by the mcap crate's reader.
    let (_, out) = rec.finish().unwrap();
    let bytes = out.into_inner();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert_eq!(summary.channels.len(), viewer.channels.len());
    for spec in &viewer.channels {
        let ch = summary
            .channels
            .values()
            .find(|ch| ch.topic == spec.topic)
            .unwrap_or_else(|| panic!("{} is not in the recording", spec.topic));
        let schema = ch.schema.as_ref().expect("a typed channel");
        assert_eq!(schema.name, spec.schema_name, "{}", spec.topic);
        assert_eq!(schema.encoding, spec.schema_encoding, "{}", spec.topic);
        assert_eq!(&schema.data[..], &spec.schema[..], "{}", spec.topic);
        assert_eq!(ch.message_encoding, spec.message_encoding, "{}", spec.topic);
        assert_eq!(ch.metadata, spec.metadata, "{}", spec.topic);
    }
    // The same messages: payload bytes exactly, the header stamp as log time (the file's
    // publish time), in order on every topic.
    let mut file: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let entry = file.entry(m.channel.topic.clone()).or_default();
        entry.push((m.publish_time, m.data.to_vec()));
    }
    let mut live: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for (topic, t, p) in &viewer.messages {
        live.entry(topic.clone()).or_default().push((*t, p.clone()));
    }
    assert_eq!(live, file);
    assert_eq!(live[&keys.vehicle_state()][2].1, encode(&state(2)));
}

#[test]
fn junk_is_counted_and_dropped_and_makes_no_channel() {
    let keys = Keys::new("spir").unwrap();
    let limits = LiveLimits {
        max_channels: 4,
        max_payload_bytes: 4096,
    };
    let mut view = LiveView::new(Some(kinematics::fixtures::reference_system()), limits);
    let mut viewer = Viewer::default();
    let state_key = keys.vehicle_state();
    // Not JSON, JSON of another type, a non-finite number, another schema version.
    let mut bad_version = serde_json::to_value(state(0)).unwrap();
    bad_version["header"]["schema"] = serde_json::json!(SCHEMA_VERSION + 1);
    let junk: Vec<Vec<u8>> = vec![
        b"{not json".to_vec(),
        encode(&command(0)),
        encode(&state(0)).replace_bytes("0.1", "1e999"),
        serde_json::to_vec(&bad_version).unwrap(),
        vec![0xff; 100],
        Vec::new(),
    ];
    for j in &junk {
        assert_eq!(
            viewer.feed(&mut view, &state_key, j),
            Err(LiveDrop::Invalid)
        );
    }
    assert!(viewer.channels.is_empty(), "junk made a channel");
    for key in [
        "auvms/spir/no-such-topic",
        "elsewhere/spir/vehicle/state",
        "",
    ] {
        assert_eq!(
            viewer.feed(&mut view, key, &encode(&state(0))),
            Err(LiveDrop::UnknownKey)
        );
    }
    let huge = vec![b' '; 4097];
    assert_eq!(
        viewer.feed(&mut view, &state_key, &huge),
        Err(LiveDrop::Oversize)
    );
    // Within the limit: the state, its frames and the arm's scene (3 channels), a command
    // (4); then a second robot's state is beyond the limit.
    viewer
        .feed(&mut view, &state_key, &encode(&state(1)))
        .unwrap();
    viewer
        .feed(&mut view, &keys.arm_command(), &encode(&command(1)))
        .unwrap();
    let other = Keys::new("other").unwrap();
    assert_eq!(
        viewer.feed(&mut view, &other.vehicle_state(), &encode(&state(1))),
        Err(LiveDrop::OverChannelLimit)
    );
    // Known channels still flow.
    viewer
        .feed(&mut view, &state_key, &encode(&state(2)))
        .unwrap();
    let c = view.counts();
    assert_eq!(
        (c.invalid, c.unknown_key, c.oversize, c.over_channel_limit),
        (6, 3, 1, 1)
    );
    let per_state = recorder::frames::FRAMES_PER_STATE as u64;
    assert_eq!((c.messages, c.frames, c.channels), (3, 2 * per_state, 4));
    assert_eq!(viewer.channels.len(), 4);
}

/// Byte-string replacement for building junk from valid JSON.
trait ReplaceBytes {
    fn replace_bytes(self, from: &str, to: &str) -> Vec<u8>;
}

impl ReplaceBytes for Vec<u8> {
    fn replace_bytes(self, from: &str, to: &str) -> Vec<u8> {
        let s = String::from_utf8(self).unwrap();
        assert!(s.contains(from));
        s.replacen(from, to, 1).into_bytes()
    }
}
