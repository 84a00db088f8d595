//! The live view with real processes: `auvms up --foxglove` and `auvms view` serve the run
//! over the Foxglove WebSocket protocol to a real WebSocket client (tokio-tungstenite), which
//! receives `serverInfo`, an `advertise` for every channel, and binary `messageData` it
//! decodes; a client sending garbage and a client that never reads do not disturb the control
//! loop (no missed tick) nor the good client. One multi-process test at a time; a timeout
//! around every wait.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::bus::Proc;
use futures_util::{SinkExt, StreamExt};
use protocol::foxglove::FrameTransform;
use protocol::{decode, VehicleState};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// The subprotocol the foxglove crate's server speaks: the Foxglove WebSocket protocol v1
/// under its current name (the same messages as `foxglove.websocket.v1`).
const SUBPROTOCOL: &str = "foxglove.sdk.v1";

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

/// Reads a child's output to its end on a thread of its own (so that the child never waits
/// on a full pipe).
fn drain(r: impl std::io::Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = BufReader::new(r).read_to_string(&mut s);
        s
    })
}

/// Waits for a child for at most `timeout` (then fails; the child is killed when dropped).
fn wait(p: &mut Proc, timeout: Duration) -> std::process::ExitStatus {
    let until = Instant::now() + timeout;
    loop {
        if let Some(s) = p.0.try_wait().unwrap() {
            return s;
        }
        assert!(Instant::now() < until, "not done within {timeout:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Connects to the view on `port`, retrying until it listens (at most `timeout`).
async fn connect(port: u16, timeout: Duration) -> Ws {
    let until = Instant::now() + timeout;
    loop {
        let mut req = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        req.headers_mut()
            .insert("sec-websocket-protocol", SUBPROTOCOL.parse().unwrap());
        match tokio_tungstenite::connect_async(req).await {
            Ok((ws, resp)) => {
                assert_eq!(
                    resp.headers()
                        .get("sec-websocket-protocol")
                        .map(|v| v.to_str().unwrap()),
                    Some(SUBPROTOCOL)
                );
                return ws;
            }
            Err(e) if Instant::now() > until => panic!("no live view on port {port}: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// Connects a client that reads as little as it can: a receive buffer of a few KiB, so that
/// the server's socket and then its queue for this client fill once it stops reading.
async fn connect_stuck(port: u16) -> Ws {
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let addr: std::net::SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let stream = tokio::time::timeout(Duration::from_secs(5), socket.connect(addr))
        .await
        .expect("connected within 5 s")
        .unwrap();
    let mut req = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", SUBPROTOCOL.parse().unwrap());
    let (ws, _) = tokio::time::timeout(
        Duration::from_secs(5),
        tokio_tungstenite::client_async(req, tokio_tungstenite::MaybeTlsStream::Plain(stream)),
    )
    .await
    .expect("handshake within 5 s")
    .unwrap();
    ws
}

/// A channel as advertised.
#[derive(Debug, Clone)]
struct Advertised {
    id: u64,
    encoding: String,
    schema_name: String,
    schema_encoding: String,
    schema: String,
}

/// What a client has seen of the server.
#[derive(Default)]
struct Seen {
    server_info: Option<serde_json::Value>,
    channels: BTreeMap<String, Advertised>,
    /// Per subscription id: (log time, payload).
    data: BTreeMap<u32, Vec<(u64, Vec<u8>)>>,
}

impl Seen {
    fn take(&mut self, msg: Message) {
        match msg {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                match v["op"].as_str().unwrap() {
                    "serverInfo" => self.server_info = Some(v),
                    "advertise" => {
                        for c in v["channels"].as_array().unwrap() {
                            let s = |f: &str| c[f].as_str().unwrap_or_default().to_string();
                            self.channels.insert(
                                s("topic"),
                                Advertised {
                                    id: c["id"].as_u64().unwrap(),
                                    encoding: s("encoding"),
                                    schema_name: s("schemaName"),
                                    schema_encoding: s("schemaEncoding"),
                                    schema: s("schema"),
                                },
                            );
                        }
                    }
                    _ => {}
                }
            }
            // messageData: opcode 0x01, subscription id u32 LE, log time u64 LE, payload.
            Message::Binary(b) if b.first() == Some(&0x01) => {
                assert!(b.len() >= 13, "a messageData frame of {} bytes", b.len());
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
                self.data
                    .entry(sub)
                    .or_default()
                    .push((t, b[13..].to_vec()));
            }
            _ => {}
        }
    }

    fn count(&self, sub: u32) -> usize {
        self.data.get(&sub).map_or(0, Vec::len)
    }
}

/// Reads from `ws` into `seen` until `done` holds (true) or `timeout` passes (false).
async fn read_until(
    ws: &mut Ws,
    seen: &mut Seen,
    timeout: Duration,
    done: impl Fn(&Seen) -> bool,
) -> bool {
    let until = tokio::time::Instant::now() + timeout;
    while !done(seen) {
        match tokio::time::timeout_at(until, ws.next()).await {
            Ok(Some(Ok(m))) => seen.take(m),
            Ok(Some(Err(e))) => panic!("the live view's connection failed: {e}"),
            Ok(None) => panic!("the live view closed the connection"),
            Err(_) => return false,
        }
    }
    true
}

async fn subscribe(ws: &mut Ws, subs: &[(u32, u64)]) {
    let subscriptions: Vec<serde_json::Value> = subs
        .iter()
        .map(|(id, ch)| serde_json::json!({ "id": id, "channelId": ch }))
        .collect();
    let msg = serde_json::json!({ "op": "subscribe", "subscriptions": subscriptions });
    ws.send(Message::Text(msg.to_string().into()))
        .await
        .unwrap();
}

/// Checks the advertised channel of `topic`: the recording's schema name, encodings and
/// JSON Schema.
fn check_typed(seen: &Seen, topic: &str, type_name: &str) {
    let ch = seen
        .channels
        .get(topic)
        .unwrap_or_else(|| panic!("{topic} not advertised: {:?}", seen.channels.keys()));
    assert_eq!(ch.schema_name, type_name, "{topic}");
    assert_eq!(
        (ch.encoding.as_str(), ch.schema_encoding.as_str()),
        ("json", "jsonschema")
    );
    let schema: serde_json::Value = serde_json::from_str(&ch.schema).unwrap();
    assert_eq!(Some(schema), protocol::schema_of(type_name), "{topic}");
}

/// Subscribes to the state and the frames with subscription ids 1 and 2.
async fn subscribe_states_and_frames(ws: &mut Ws, seen: &Seen, robot: &str) -> (u32, u32) {
    let state = &seen.channels[&format!("auvms/{robot}/vehicle/state")];
    let frames = &seen.channels[&format!("auvms/{robot}/frames")];
    subscribe(ws, &[(1, state.id), (2, frames.id)]).await;
    (1, 2)
}

/// Checks that at least 20 states and 20 frames arrive on their subscriptions within 2 s,
/// decoded: states at their header stamp, frames of the body, end effector and map.
async fn states_and_frames_flow(ws: &mut Ws, seen: &mut Seen, (s_sub, f_sub): (u32, u32)) {
    let got = read_until(ws, seen, Duration::from_secs(2), |s| {
        s.count(s_sub) >= 20 && s.count(f_sub) >= 20
    })
    .await;
    assert!(
        got,
        "within 2 s: {} states, {} frames",
        seen.count(s_sub),
        seen.count(f_sub)
    );
    let mut ks = Vec::new();
    for (t, payload) in &seen.data[&s_sub] {
        let s: VehicleState = decode(payload).expect("a state, exactly as published");
        assert_eq!(*t, s.header.stamp_ns, "log time is the header stamp");
        ks.push(s.header.k);
    }
    assert!(
        ks.windows(2).all(|w| w[0] < w[1]),
        "states in order: {ks:?}"
    );
    let mut children = BTreeSet::new();
    for (t, payload) in &seen.data[&f_sub] {
        let f: FrameTransform = serde_json::from_slice(payload).unwrap();
        let stamp = u64::from(f.timestamp.sec) * 1_000_000_000 + u64::from(f.timestamp.nsec);
        assert_eq!(*t, stamp);
        children.insert(f.child_frame_id.to_string());
    }
    // The whole chain of frames a recording has: world, the body, the arm's base and links,
    // the end effector.
    let mut want: BTreeSet<String> = ["world", "body", "arm_base", "end_effector"]
        .map(String::from)
        .into();
    want.extend((1..=6).map(|i| format!("link{i}")));
    assert_eq!(children, want);
}

/// The channels of a run seen within its first seconds.
fn run_topics(robot: &str) -> Vec<(String, &'static str)> {
    [
        ("vehicle/state", "VehicleState"),
        ("disturbance", "Disturbance"),
        ("forecast/ar2", "Forecast"),
        ("arm/command", "ArmCommand"),
        ("target", "Target"),
        ("planner/status", "PlannerStatus"),
        ("sim/truth", "SimTruth"),
        ("forecast-score/ar2", "ForecastScore"),
        ("frames", "foxglove.FrameTransform"),
    ]
    .into_iter()
    .map(|(t, ty)| (format!("auvms/{robot}/{t}"), ty))
    .collect()
}

/// Garbage from a peer: text that is not JSON, unknown and malformed operations, binary junk,
/// subscriptions to channels that do not exist, a client trying to publish, and last a frame
/// over the WebSocket frame limit (the server drops that connection).
async fn send_garbage(ws: &mut Ws, rounds: usize) {
    let texts = [
        "{not json".to_string(),
        "null".into(),
        r#"{"op":"no-such-op"}"#.into(),
        r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":987654}]}"#.into(),
        r#"{"op":"subscribe","subscriptions":"everything"}"#.into(),
        r#"{"op":"unsubscribe","subscriptionIds":[4294967295]}"#.into(),
        r#"{"op":"advertise","channels":[{"id":1,"topic":"auvms/live/arm/command","encoding":"json","schemaName":"ArmCommand"}]}"#.into(),
        r#"{"op":"getParameters","parameterNames":["x"]}"#.into(),
        format!(r#"{{"op":"subscribe","subscriptions":[{}]}}"#, vec![r#"{"id":7,"channelId":1}"#; 2000].join(",")),
    ];
    for r in 0..rounds {
        for t in &texts {
            if ws.send(Message::Text(t.clone().into())).await.is_err() {
                return;
            }
        }
        let junk: Vec<u8> = (0..4096u32).map(|i| (i * 31 + r as u32) as u8).collect();
        for first in [0x01u8, 0x02, 0x03, 0xff] {
            let mut b = junk.clone();
            b[0] = first;
            if ws.send(Message::Binary(b.into())).await.is_err() {
                return;
            }
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let huge = vec![0x01u8; 20 << 20];
    let _ = ws.send(Message::Binary(huge.into())).await;
}

#[test]
fn up_foxglove_serves_every_channel_and_garbage_does_not_disturb_the_loop() {
    let _one = common::serial();
    let robot = "live";
    let port = common::free_port();
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("up.json");
    let addr = format!("127.0.0.1:{port}");
    let mut up = Proc(
        common::Up::new(robot)
            .args(&["--clock", "realtime"])
            .no_record()
            .duration(15)
            .args(&["--foxglove", &addr])
            .json(&json)
            .command()
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let stderr = drain(up.0.stderr.take().unwrap());
    let rt = runtime();
    rt.block_on(async {
        let mut good = connect(port, Duration::from_secs(20)).await;
        let mut seen = Seen::default();
        let topics = run_topics(robot);
        let all = read_until(&mut good, &mut seen, Duration::from_secs(10), |s| {
            s.server_info.is_some() && topics.iter().all(|(t, _)| s.channels.contains_key(t))
        })
        .await;
        assert!(all, "advertised within 10 s: {:?}", seen.channels.keys());
        let info = seen.server_info.as_ref().unwrap();
        assert_eq!(info["name"], format!("auvms {robot}"));
        let caps = info["capabilities"].as_array().map_or(0, Vec::len);
        assert_eq!(caps, 0, "subscribe-only: {info}");
        for (topic, ty) in &topics {
            if *ty == "foxglove.FrameTransform" {
                let ch = &seen.channels[topic];
                assert_eq!(ch.schema_name, *ty);
                let schema: serde_json::Value = serde_json::from_str(&ch.schema).unwrap();
                assert_eq!(schema, protocol::foxglove::frame_transform_schema());
            } else {
                check_typed(&seen, topic, ty);
            }
        }
        let subs = subscribe_states_and_frames(&mut good, &seen, robot).await;
        // A client that subscribes to everything and then never reads.
        let mut stuck = connect_stuck(port).await;
        let mut stuck_seen = Seen::default();
        let advertised = read_until(&mut stuck, &mut stuck_seen, Duration::from_secs(5), |s| {
            topics.iter().all(|(t, _)| s.channels.contains_key(t))
        })
        .await;
        assert!(advertised, "the second client saw every channel within 5 s");
        let all: Vec<(u32, u64)> = (stuck_seen.channels.values().enumerate())
            .map(|(i, c)| (i as u32 + 1, c.id))
            .collect();
        subscribe(&mut stuck, &all).await;

        states_and_frames_flow(&mut good, &mut seen, subs).await;

        // A client that sends garbage.
        let mut bad = connect(port, Duration::from_secs(5)).await;
        let garbage = tokio::spawn(async move {
            send_garbage(&mut bad, 100).await;
            bad
        });
        // The good client still receives, while the garbage flows and after it.
        let mut again = Seen {
            channels: seen.channels.clone(),
            ..Seen::default()
        };
        states_and_frames_flow(&mut good, &mut again, subs).await;
        let _bad = tokio::time::timeout(Duration::from_secs(20), garbage)
            .await
            .expect("the garbage was sent within 20 s")
            .unwrap();
        let mut after = Seen {
            channels: seen.channels.clone(),
            ..Seen::default()
        };
        states_and_frames_flow(&mut good, &mut after, subs).await;
        drop(stuck);
    });
    let status = wait(&mut up, Duration::from_secs(60));
    let stderr = stderr.join().unwrap();
    assert!(status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("live view: ws://{addr} (Foxglove")),
        "up prints where to connect: {stderr}"
    );
    let m = common::read_json(&json);
    assert_eq!(m["missed_ticks"], 0, "{m}");
    assert_eq!(m["dropped_messages"], 0, "{m}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn view_joins_a_running_system_and_delivers_its_state() {
    let _one = common::serial();
    let robot = "liveview";
    let up = common::Up::new(robot)
        .args(&["--clock", "realtime"])
        .no_record()
        .duration(60);
    let endpoint = up.endpoint().to_string();
    let _up = common::bus::spawn(&up.argv());
    // Port 0: the view takes a free port and prints it.
    let mut view = Proc(
        Command::new(env!("CARGO_BIN_EXE_auvms"))
            .args(["view", "--robot", robot, "--connect", &endpoint])
            .args(["--foxglove", "127.0.0.1:0"])
            .current_dir(common::workspace_root())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let err = drain(view.0.stderr.take().unwrap());
    let stdout = view.0.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let line = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("the view prints where to connect within 20 s");
    let port: u16 = line
        .strip_prefix("live view: ws://127.0.0.1:")
        .and_then(|r| r.split_once(' '))
        .map(|(p, rest)| {
            assert!(rest.contains("Foxglove WebSocket"), "{line}");
            p.parse().unwrap()
        })
        .unwrap_or_else(|| panic!("unexpected line: {line}"));
    assert_ne!(port, 0);
    let rt = runtime();
    rt.block_on(async {
        let mut ws = connect(port, Duration::from_secs(5)).await;
        let mut seen = Seen::default();
        let state_topic = format!("auvms/{robot}/vehicle/state");
        let frames_topic = format!("auvms/{robot}/frames");
        let ok = read_until(&mut ws, &mut seen, Duration::from_secs(20), |s| {
            s.channels.contains_key(&state_topic) && s.channels.contains_key(&frames_topic)
        })
        .await;
        assert!(
            ok,
            "state advertised within 20 s: {:?}",
            seen.channels.keys()
        );
        check_typed(&seen, &state_topic, "VehicleState");
        let subs = subscribe_states_and_frames(&mut ws, &seen, robot).await;
        states_and_frames_flow(&mut ws, &mut seen, subs).await;
    });
    // Stopped with SIGINT, it says what it sent and exits cleanly.
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(view.0.id() as i32, libc::SIGINT);
    }
    let status = wait(&mut view, Duration::from_secs(10));
    let err = err.join().unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("live view: sent "), "{err}");
}

#[test]
fn help_says_there_is_no_authentication_and_up_refuses_port_0() {
    let _any = common::parallel();
    // Help text as one line (clap wraps it to the terminal's width).
    let help_of = |cmd: &str| {
        let text = common::stdout(&common::auvms(&[cmd, "--help"]));
        text.split_whitespace().collect::<Vec<_>>().join(" ")
    };
    let help = help_of("view");
    assert!(help.contains("NO authentication"), "{help}");
    assert!(help.contains("127.0.0.1:8765"), "{help}");
    let help = help_of("up");
    assert!(help.contains("--foxglove [<ADDR>]"), "{help}");
    assert!(help.contains("NO authentication"), "{help}");
    let out = common::auvms(&["up", "--foxglove", "127.0.0.1:0", "--duration", "5"]);
    common::assert_fails_saying(&out, &["--foxglove 127.0.0.1:0: give the port"]);
    let out = common::auvms(&["view", "--foxglove", "not-an-address"]);
    common::assert_fails_saying(&out, &["--foxglove"]);
}
