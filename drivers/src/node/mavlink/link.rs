//! The vehicle source's link to the autopilot: MAVLink itself (UDP, TCP, serial, read by a
//! thread of its own) or BlueOS's mavlink-server on Zenoh; its addresses, and what it sends
//! (heartbeats, message-interval requests).

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_LONG_DATA,
    HEARTBEAT_DATA,
};
use mavlink::{MavConnection, MavHeader};

use super::*;
use ros::{check_ros_router, ros_router, Counters, RosLink, ROS2_PREFIX};

/// The address prefixes `--vehicle mavlink:<address>` takes, as the `mavlink` crate spells
/// them.
pub const ADDRESS_PREFIXES: [&str; 5] = ["udpin:", "udpout:", "tcpout:", "tcpin:", "serial:"];

/// The address prefix of BlueOS's MAVLink over Zenoh: `blueos:<Zenoh endpoint of BlueOS's
/// router>`.
pub const BLUEOS_PREFIX: &str = "blueos:";

/// BlueOS's Zenoh router, on the vehicle's computer.
pub const BLUEOS_DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Checks a MAVLink address (`udpin:0.0.0.0:14770`, `serial:/dev/ttyACM0:115200`, ...), a
/// BlueOS one (`blueos:tcp/127.0.0.1:7447`) or a ROS 2 one (`ros2`, `ros2:tcp/HOST:PORT`).
pub fn check_address(address: &str) -> Result<(), String> {
    if let Some(endpoint) = address.strip_prefix(BLUEOS_PREFIX) {
        return check_blueos_endpoint(endpoint, false);
    }
    if let Some(rest) = address.strip_prefix(ROS2_PREFIX) {
        return match rest.strip_prefix(':') {
            _ if rest.is_empty() => Ok(()),
            Some(endpoint) => check_ros_router(endpoint, false),
            None => Err(format!(
                "'{address}': give ros2 (the router of [ros2]) or ros2:tcp/HOST:PORT"
            )),
        };
    }
    if ADDRESS_PREFIXES.iter().any(|p| address.starts_with(p)) && address.contains(':') {
        Ok(())
    } else {
        Err(format!(
            "'{address}' is not a MAVLink address: use udpin:HOST:PORT, udpout:HOST:PORT, \
             tcpout:HOST:PORT, tcpin:HOST:PORT or serial:PORT:BAUD (e.g. udpin:0.0.0.0:14770)"
        ))
    }
}

/// Checks the endpoint of BlueOS's router: `tcp/HOST:PORT` (its router is plain TCP). With
/// `secure`, only on this computer's loopback: the tether stays TLS, and BlueOS's
/// unauthenticated bus is reached on the vehicle's own computer only.
pub fn check_blueos_endpoint(endpoint: &str, secure: bool) -> Result<(), String> {
    check_plain_router(
        endpoint,
        secure,
        "BlueOS's router",
        "BlueOS's",
        BLUEOS_DEFAULT_ENDPOINT,
    )
}

/// Checks the endpoint of another system's plain router (`what`, whose bus is `bus`'s, by
/// default at `default`): `tcp/HOST:PORT`, and under `secure` on loopback only.
pub(super) fn check_plain_router(
    endpoint: &str,
    secure: bool,
    what: &str,
    bus: &str,
    default: &str,
) -> Result<(), String> {
    let Some(addr) = endpoint.strip_prefix("tcp/") else {
        return Err(format!(
            "'{endpoint}' is not {what}: give tcp/HOST:PORT (e.g. {default})"
        ));
    };
    let Some((host, port)) = addr.rsplit_once(':') else {
        return Err(format!("'{endpoint}': no port (e.g. {default})"));
    };
    port.parse::<u16>()
        .map_err(|_| format!("'{endpoint}': '{port}' is not a port"))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let loopback = host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    if secure && !loopback {
        return Err(format!(
            "{what} at '{endpoint}' under --secure: {bus} bus is plain and unauthenticated, so \
             it is reached on this computer's loopback only ({default}); run auvms on the \
             vehicle's computer, or without --secure"
        ));
    }
    Ok(())
}

/// Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
const OWN_COMPONENT_ID: u8 = 191;

/// A message from the vehicle (its sender and what it says), stamped when it arrived.
pub(super) type Arrival = (Sender, Reading, Instant);

/// How the source talks to the autopilot.
pub(super) enum Link {
    /// MAVLink itself (UDP, TCP, serial), read by a thread of its own.
    Mavlink(Arc<mavlink::Connection<MavMessage>>),
    /// BlueOS's mavlink-server over Zenoh: a second session on BlueOS's router; requests go
    /// to `mavlink/in` through a task of their own.
    Blueos {
        requests: tokio::sync::mpsc::Sender<String>,
        _session: zenoh::Session,
        _subscribers: Vec<Subscriber<()>>,
    },
    /// mavros over rmw_zenoh: its rates are set on the ROS side (no requests).
    Ros2 { _link: RosLink },
}

impl Link {
    /// Whether the source asks the vehicle for its rates over this link.
    pub(super) fn takes_requests(&self) -> bool {
        !matches!(self, Self::Ros2 { .. })
    }

    pub(super) fn heartbeat(&self, own_system_id: u8) {
        // mavlink-server has a heartbeat of its own on BlueOS's bus.
        if let Self::Mavlink(conn) = self {
            send_heartbeat(&**conn, own_system_id);
        }
    }

    pub(super) fn request_interval(
        &self,
        own_system_id: u8,
        (sys, comp): (u8, u8),
        message_id: u32,
        interval_us: f32,
        attempt: u8,
    ) {
        match self {
            Self::Mavlink(conn) => {
                let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    param1: message_id as f32,
                    param2: interval_us,
                    command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    target_system: sys,
                    target_component: comp,
                    confirmation: attempt,
                    ..Default::default()
                });
                if let Err(e) = conn.send(&own_header(own_system_id), &cmd) {
                    tracing::warn!("cannot send the message interval request: {e}");
                }
            }
            Self::Ros2 { .. } => {}
            Self::Blueos { requests, .. } => {
                let own = blueos::Sender {
                    system_id: own_system_id,
                    component_id: OWN_COMPONENT_ID,
                };
                let target = blueos::Sender {
                    system_id: sys,
                    component_id: comp,
                };
                let json = blueos::interval_request(own, target, message_id, interval_us, attempt);
                if requests.try_send(json).is_err() {
                    tracing::warn!("cannot queue the message interval request for mavlink/in");
                }
            }
        }
    }
}

/// Opens the link at `address` (MAVLink, or `blueos:<endpoint>`); its messages go to `tx`,
/// the ones that could not be read are counted in `malformed`, the ones a full queue dropped
/// in `dropped`.
pub(super) async fn open_link(
    opts: &MavlinkOptions,
    tx: tokio::sync::mpsc::Sender<Arrival>,
    counters: Counters,
) -> anyhow::Result<Link> {
    if let Some(endpoint) = ros_router(&opts.address, &opts.ros) {
        check_ros_router(endpoint, opts.secure).map_err(anyhow::Error::msg)?;
        let link = ros::open(endpoint, &opts.ros, tx, counters).await?;
        return Ok(Link::Ros2 { _link: link });
    }
    let Counters {
        dropped, malformed, ..
    } = counters;
    let Some(endpoint) = opts.address.strip_prefix(BLUEOS_PREFIX) else {
        let conn: Arc<mavlink::Connection<MavMessage>> = Arc::new(
            mavlink::connect::<MavMessage>(&opts.address)
                .map_err(|e| anyhow::anyhow!("cannot open MAVLink {}: {e}", opts.address))?,
        );
        let c = conn.clone();
        std::thread::Builder::new()
            .name("mavlink-rx".into())
            .spawn(move || read_loop(&c, &tx, &dropped, &malformed))?;
        return Ok(Link::Mavlink(conn));
    };
    check_blueos_endpoint(endpoint, opts.secure).map_err(anyhow::Error::msg)?;
    // A plain client of BlueOS's router, apart from the run's own (maybe TLS) session.
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("BlueOS session config {k}: {e}"))
    };
    set(&mut config, "mode", "\"client\"")?;
    set(
        &mut config,
        "connect/endpoints",
        &format!("[\"{endpoint}\"]"),
    )?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    let session = zenoh::open(config).await.map_err(|e| {
        anyhow::anyhow!(
            "cannot reach BlueOS's router at {endpoint}: {e} (is BlueOS running there? its \
             Zenoh router listens on {BLUEOS_DEFAULT_ENDPOINT})"
        )
    })?;
    let mut subscribers = Vec::new();
    for name in blueos::READ {
        let key = blueos::subscription(name);
        let (tx, dropped, malformed) = (tx.clone(), dropped.clone(), malformed.clone());
        let s = session
            .declare_subscriber(&key)
            .callback(move |sample: Sample| {
                let at = Instant::now();
                let key = sample.key_expr().as_str();
                let bytes = sample.payload().to_bytes();
                match blueos::parse(key, &bytes) {
                    Ok(Some((from, m))) => {
                        if tx.try_send((from, m, at)).is_err() {
                            dropped.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        let n = malformed.fetch_add(1, Ordering::Relaxed) + 1;
                        if n.is_power_of_two() {
                            tracing::warn!(key, malformed = n, "BlueOS message dropped: {e}");
                        }
                    }
                }
            })
            .await
            .map_err(|e| anyhow::anyhow!("subscribe {key} on BlueOS's router: {e}"))?;
        subscribers.push(s);
    }
    let (requests, mut queued) = tokio::sync::mpsc::channel::<String>(8);
    let publisher = session
        .declare_publisher(blueos::IN_KEY)
        .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
        .await
        .map_err(|e| anyhow::anyhow!("publisher {} on BlueOS's router: {e}", blueos::IN_KEY))?;
    tokio::spawn(async move {
        while let Some(json) = queued.recv().await {
            if let Err(e) = publisher.put(json).await {
                tracing::warn!("cannot put on {}: {e}", blueos::IN_KEY);
            }
        }
    });
    tracing::info!(endpoint, "joined BlueOS's router");
    Ok(Link::Blueos {
        requests,
        _session: session,
        _subscribers: subscribers,
    })
}

/// What the source reads of a MAVLink message ([`Reading::Other`] for one it does not read).
fn reading_of(m: &MavMessage) -> Reading {
    let f = |v: [f32; 3]| v.map(f64::from);
    match m {
        MavMessage::HEARTBEAT(hb) => Reading::Heartbeat {
            autopilot: hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID,
        },
        MavMessage::ATTITUDE(a) => Reading::Attitude {
            time_boot_ms: a.time_boot_ms,
            rpy_rad: f([a.roll, a.pitch, a.yaw]),
            pqr_rad_s: f([a.rollspeed, a.pitchspeed, a.yawspeed]),
        },
        MavMessage::LOCAL_POSITION_NED(p) => Reading::Position {
            time_boot_ms: p.time_boot_ms,
            ned_m: f([p.x, p.y, p.z]),
            v_ned_m_s: f([p.vx, p.vy, p.vz]),
        },
        MavMessage::COMMAND_ACK(ack) if ack.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            Reading::IntervalAck {
                accepted: ack.result == MavResult::MAV_RESULT_ACCEPTED,
            }
        }
        _ => Reading::Other,
    }
}

/// The reader thread: every message, stamped when it arrived, into the queue (a full queue
/// drops it, counted). A decode error is skipped (the crate resynchronises on the next frame).
fn read_loop(
    conn: &mavlink::Connection<MavMessage>,
    tx: &tokio::sync::mpsc::Sender<Arrival>,
    dropped: &AtomicU64,
    malformed: &AtomicU64,
) {
    let mut last_error: Option<Instant> = None;
    loop {
        match conn.recv() {
            Ok((h, m)) => {
                let reading = reading_of(&m);
                let from = Sender {
                    // MAVLink's system ids are 8 bits (the crate's header holds them wider).
                    system_id: h.system_id as u8,
                    component_id: h.component_id,
                };
                match tx.try_send((from, reading, Instant::now())) {
                    Ok(()) => {}
                    Err(tokio::sync::mpsc::error::TrySendError::Full(_)) => {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(tokio::sync::mpsc::error::TrySendError::Closed(_)) => return,
                }
            }
            Err(e) => {
                if last_error.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                    last_error = Some(Instant::now());
                    tracing::debug!("MAVLink read: {e}");
                }
                if tx.is_closed() {
                    return;
                }
                if matches!(e, mavlink::error::MessageReadError::Io(_)) {
                    std::thread::sleep(Duration::from_millis(20));
                } else {
                    malformed.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }
}

fn own_header(own_system_id: u8) -> MavHeader {
    MavHeader {
        system_id: own_system_id.into(),
        component_id: OWN_COMPONENT_ID,
        sequence: 0,
    }
}

fn send_heartbeat(conn: &dyn MavConnection<MavMessage>, own_system_id: u8) {
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let _ = conn.send(&own_header(own_system_id), &hb);
}
