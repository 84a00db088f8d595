use super::*;
use crate::mavlink_link::Reading;

/// ATTITUDE as mavlink-server's Zenoh driver writes it.
const ATTITUDE: &str = r#"{"header":{"system_id":1,"component_id":1,"sequence":17,"message_id":30},
  "message":{"type":"ATTITUDE","time_boot_ms":123456,"roll":0.01,"pitch":-0.02,"yaw":1.5,
  "rollspeed":0.1,"pitchspeed":0.2,"yawspeed":-0.3}}"#;

#[test]
fn attitude_is_read_with_its_sender() {
    let (s, m) = parse("mavlink/1/1/ATTITUDE", ATTITUDE.as_bytes())
        .unwrap()
        .unwrap();
    assert_eq!(
        s,
        Sender {
            system_id: 1,
            component_id: 1
        }
    );
    assert_eq!(
        m,
        Reading::Attitude {
            time_boot_ms: 123_456,
            rpy_rad: [0.01f32, -0.02, 1.5].map(f64::from),
            pqr_rad_s: [0.1f32, 0.2, -0.3].map(f64::from),
        }
    );
}

#[test]
fn local_position_heartbeat_and_ack_are_read() {
    let lp = r#"{"header":{"system_id":1,"component_id":1,"sequence":0},"message":{"type":
      "LOCAL_POSITION_NED","time_boot_ms":5,"x":1.0,"y":2.0,"z":-3.0,"vx":0.5,"vy":0.0,"vz":null}}"#;
    let (_, m) = parse("mavlink/1/1/LOCAL_POSITION_NED", lp.as_bytes())
        .unwrap()
        .unwrap();
    let Reading::Position {
        ned_m, v_ned_m_s, ..
    } = m
    else {
        panic!("{m:?}")
    };
    assert_eq!(ned_m, [1.0, 2.0, -3.0]);
    assert!(
        v_ned_m_s[2].is_nan(),
        "null is NaN, for the caller to reject"
    );

    let hb = |autopilot: &str| {
        format!(
            r#"{{"header":{{"system_id":1,"component_id":1,"sequence":0}},"message":{{"type":
            "HEARTBEAT","custom_mode":0,"mavtype":{{"type":"MAV_TYPE_SUBMARINE"}},"autopilot":
            {autopilot},"base_mode":{{"bits":81}},"system_status":{{"type":"MAV_STATE_ACTIVE"}},
            "mavlink_version":3}}}}"#
        )
    };
    for (a, want) in [
        (r#"{"type":"MAV_AUTOPILOT_ARDUPILOTMEGA"}"#, true),
        (r#"{"type":"MAV_AUTOPILOT_INVALID"}"#, false),
        ("\"MAV_AUTOPILOT_INVALID\"", false),
        ("3", true),
        ("8", false),
    ] {
        let (_, m) = parse("mavlink/1/1/HEARTBEAT", hb(a).as_bytes())
            .unwrap()
            .unwrap();
        assert_eq!(m, Reading::Heartbeat { autopilot: want }, "{a}");
    }

    let ack = |cmd: &str, result: &str| {
        format!(
            r#"{{"header":{{"system_id":1,"component_id":1,"sequence":0}},"message":{{"type":
            "COMMAND_ACK","command":{cmd},"result":{result}}}}}"#
        )
    };
    let read = |s: String| parse("mavlink/1/1/COMMAND_ACK", s.as_bytes()).unwrap();
    let m = read(ack(
        r#"{"type":"MAV_CMD_SET_MESSAGE_INTERVAL"}"#,
        r#"{"type":"MAV_RESULT_ACCEPTED"}"#,
    ));
    assert!(matches!(
        m,
        Some((_, Reading::IntervalAck { accepted: true }))
    ));
    let m = read(ack("511", r#"{"type":"MAV_RESULT_DENIED"}"#));
    assert!(matches!(
        m,
        Some((_, Reading::IntervalAck { accepted: false }))
    ));
    assert_eq!(
        read(ack(
            r#"{"type":"MAV_CMD_COMPONENT_ARM_DISARM"}"#,
            r#"{"type":"MAV_RESULT_ACCEPTED"}"#
        )),
        None,
        "another command's acknowledgement is not ours"
    );
}

#[test]
fn other_messages_are_not_read() {
    let m = r#"{"header":{"system_id":1,"component_id":1,"sequence":0},"message":{"type":
      "SYS_STATUS","load":10}}"#;
    assert_eq!(parse("mavlink/1/1/SYS_STATUS", m.as_bytes()), Ok(None));
}

#[test]
fn bad_payloads_are_errors_never_panics() {
    assert!(matches!(
        parse("mavlink/1/1/ATTITUDE", &[b' '; MAX_MESSAGE_BYTES + 1]),
        Err(JsonError::Oversize(_))
    ));
    for bad in [
        "",
        "garbage",
        "{}",
        "[1,2]",
        r#"{"header":{"system_id":1,"component_id":1},"message":{}}"#,
        r#"{"header":{"system_id":300,"component_id":1},"message":{"type":"ATTITUDE"}}"#,
        r#"{"header":{"system_id":1,"component_id":1},"message":{"type":"ATTITUDE","time_boot_ms":1}}"#,
        r#"{"header":{"system_id":1,"component_id":1},"message":{"type":"ATTITUDE","time_boot_ms":-1,"roll":0,"pitch":0,"yaw":0,"rollspeed":0,"pitchspeed":0,"yawspeed":0}}"#,
        r#"{"header":{"system_id":1,"component_id":1},"message":{"type":"ATTITUDE","time_boot_ms":1,"roll":"x","pitch":0,"yaw":0,"rollspeed":0,"pitchspeed":0,"yawspeed":0}}"#,
    ] {
        assert!(
            matches!(
                parse("mavlink/1/1/ATTITUDE", bad.as_bytes()),
                Err(JsonError::Malformed(_))
            ),
            "{bad}"
        );
    }
}

#[test]
fn the_key_must_name_the_sender_and_the_message() {
    // Another system's message on system 1's key, or another message under ATTITUDE's key.
    for key in [
        "mavlink/2/1/ATTITUDE",
        "mavlink/1/2/ATTITUDE",
        "mavlink/1/1/LOCAL_POSITION_NED",
        "mavlink/out",
    ] {
        assert!(
            matches!(
                parse(key, ATTITUDE.as_bytes()),
                Err(JsonError::KeyMismatch { .. })
            ),
            "{key}"
        );
    }
}

#[test]
fn the_interval_request_is_a_command_long_of_the_layout() {
    let own = Sender {
        system_id: 255,
        component_id: 191,
    };
    let target = Sender {
        system_id: 1,
        component_id: 1,
    };
    let s = interval_request(own, target, 30, 50_000.0, 2);
    let v: Value = serde_json::from_str(&s).unwrap();
    assert_eq!(v["header"]["system_id"], 255);
    assert_eq!(v["header"]["component_id"], 191);
    let m = &v["message"];
    assert_eq!(m["type"], "COMMAND_LONG");
    assert_eq!(m["command"]["type"], "MAV_CMD_SET_MESSAGE_INTERVAL");
    assert_eq!(
        (m["target_system"].clone(), m["target_component"].clone()),
        (1.into(), 1.into())
    );
    assert_eq!(m["param1"], 30.0);
    assert_eq!(m["param2"], 50_000.0);
    assert_eq!(m["confirmation"], 2);
    assert_eq!(subscription("ATTITUDE"), "mavlink/*/*/ATTITUDE");
}
