#!/usr/bin/env python3
"""A fake ArduSub for auvms's tests, built on pymavlink (not on auvms's code).

It plays a motion file (`t,u,v,w,p,q,r` at the control rate, as `auvms export-motion` writes
it) as a vehicle would: the pose integrated from the body velocity, the body velocity rotated
into NED for LOCAL_POSITION_NED. It streams HEARTBEAT at 1 Hz, ATTITUDE at 10 Hz and
LOCAL_POSITION_NED at 3 Hz (ArduSub's defaults), honours MAV_CMD_SET_MESSAGE_INTERVAL with a
COMMAND_ACK, and prints one JSON line per event on standard output.

Until both ATTITUDE and LOCAL_POSITION_NED are asked for at the control rate the vehicle is at
rest; then it plays the motion from its first row, both streams on one grid. Message i of the motion (sent at i * dt from the start of play)
carries the pose after i steps and the body velocity of step i - 1 (the velocity that brought
it there), so that a source that labels the velocity it measures at step k as the sample of
step k - 1 sees the motion's own sequence.

Faults for the tests: --compete-at SECS (after the start of play, another client sets ATTITUDE
to 5 Hz), --silent-at SECS (after the start of play, the vehicle stops sending anything).

With --blueos ENDPOINT it is a BlueOS vehicle instead: every message goes out as
mavlink-server's Zenoh driver writes it (JSON `{"header": {...}, "message": {"type": NAME,
...}}` on `mavlink/<system>/<component>/<NAME>`, and each field on `.../<NAME>/<field>`), and
requests are taken as that JSON on `mavlink/in`, through a Zenoh router at ENDPOINT (the
eclipse-zenoh Python package, not auvms's code). BlueOS's bus is not authenticated: with
--foreign-system ID another system publishes a wrong ATTITUDE and HEARTBEAT beside the
vehicle, and with --garbage-every N every Nth ATTITUDE of the vehicle's key is followed by a
payload that is not JSON.
"""

import argparse
import csv
import json
import math
import struct
import sys
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav


def say(**event):
    print(json.dumps(event), flush=True)


def rot(roll, pitch, yaw):
    """R_IB (body to NED), ZYX Euler angles."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def euler_rates(roll, pitch, p, q, r):
    cr, sr = math.cos(roll), math.sin(roll)
    cp, tp = math.cos(pitch), math.tan(pitch)
    return (
        p + sr * tp * q + cr * tp * r,
        cr * q - sr * r,
        (sr * q + cr * r) / cp,
    )


class Mavlink:
    """The vehicle on a MAVLink link (pymavlink)."""

    def __init__(self, address, system_id):
        self.m = mavutil.mavlink_connection(address, source_system=system_id, source_component=1)

    def heartbeat(self):
        self.m.mav.heartbeat_send(mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mav.MAV_STATE_ACTIVE)

    def attitude(self, boot_ms, rpy, pqr):
        self.m.mav.attitude_send(boot_ms, *rpy, *pqr)

    def local_position(self, boot_ms, ned, v):
        self.m.mav.local_position_ned_send(boot_ms, *ned, *v)

    def ack(self, accepted):
        self.m.mav.command_ack_send(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_RESULT_ACCEPTED if accepted else mav.MAV_RESULT_DENIED)

    def requests(self):
        """(message id, interval us, from system) of every SET_MESSAGE_INTERVAL received."""
        out = []
        msg = self.m.recv_match(blocking=False)
        while msg is not None:
            if msg.get_type() == "COMMAND_LONG" and msg.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                out.append((int(msg.param1), float(msg.param2), msg.get_srcSystem()))
            msg = self.m.recv_match(blocking=False)
        return out


def zenoh_client(endpoint):
    """A Zenoh session, a client of the router at `endpoint` (eclipse-zenoh)."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


class Blueos:
    """The vehicle behind BlueOS's mavlink-server: JSON on Zenoh."""

    def __init__(self, endpoint, system_id, foreign_system, garbage_every):
        self.z = zenoh_client(endpoint)
        self.sys = system_id
        self.foreign = foreign_system
        self.garbage_every = garbage_every
        self.seq = 0
        self.attitudes = 0
        self.inbox = []
        self.z.declare_subscriber("mavlink/in", lambda s: self.inbox.append(bytes(s.payload.to_bytes())))

    def _put(self, name, fields, system=None):
        system = self.sys if system is None else system
        self.seq = (self.seq + 1) % 256
        message = {"type": name, **fields}
        doc = {"header": {"system_id": system, "component_id": 1, "sequence": self.seq}, "message": message}
        key = f"mavlink/{system}/1/{name}"
        self.z.put(key, json.dumps(doc))
        for f, v in fields.items():
            self.z.put(f"{key}/{f}", json.dumps(v))

    def _heartbeat(self, system):
        self._put("HEARTBEAT", {
            "custom_mode": 0, "mavtype": {"type": "MAV_TYPE_SUBMARINE"},
            "autopilot": {"type": "MAV_AUTOPILOT_ARDUPILOTMEGA"}, "base_mode": {"bits": 81},
            "system_status": {"type": "MAV_STATE_ACTIVE"}, "mavlink_version": 3}, system)

    def heartbeat(self):
        self._heartbeat(self.sys)
        if self.foreign is not None:
            self._heartbeat(self.foreign)

    def attitude(self, boot_ms, rpy, pqr):
        names = ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")
        self._put("ATTITUDE", {"time_boot_ms": boot_ms, **dict(zip(names, list(rpy) + list(pqr)))})
        self.attitudes += 1
        if self.foreign is not None:
            self._put("ATTITUDE", {"time_boot_ms": boot_ms, **{n: 1.0 for n in names}}, self.foreign)
        if self.garbage_every and self.attitudes % self.garbage_every == 0:
            self.z.put(f"mavlink/{self.sys}/1/ATTITUDE", b"\x00not json{")
            say(event="garbage")

    def local_position(self, boot_ms, ned, v):
        names = ("x", "y", "z", "vx", "vy", "vz")
        self._put("LOCAL_POSITION_NED", {"time_boot_ms": boot_ms, **dict(zip(names, list(ned) + list(v)))})

    def ack(self, accepted):
        result = "MAV_RESULT_ACCEPTED" if accepted else "MAV_RESULT_DENIED"
        self._put("COMMAND_ACK", {"command": {"type": "MAV_CMD_SET_MESSAGE_INTERVAL"}, "result": {"type": result},
                                  "progress": 0, "result_param2": 0, "target_system": 0, "target_component": 0})

    def requests(self):
        out = []
        while self.inbox:
            raw = self.inbox.pop(0)
            try:
                doc = json.loads(raw)
                m = doc["message"]
                cmd = m["command"]
                cmd = cmd.get("type") if isinstance(cmd, dict) else cmd
                if m["type"] != "COMMAND_LONG" or cmd not in ("MAV_CMD_SET_MESSAGE_INTERVAL", 511):
                    continue
                if m["target_system"] != self.sys:
                    continue
                out.append((int(m["param1"]), float(m["param2"]), doc["header"]["system_id"]))
            except (ValueError, KeyError, TypeError) as e:
                say(event="bad_request", error=str(e))
        return out


def quaternion(R):
    """x, y, z, w of a rotation matrix (Shepperd's method)."""
    t = R[0][0] + R[1][1] + R[2][2]
    if t > 0:
        w = math.sqrt(1.0 + t) / 2
        return [(R[2][1] - R[1][2]) / (4 * w), (R[0][2] - R[2][0]) / (4 * w), (R[1][0] - R[0][1]) / (4 * w), w]
    i = max(range(3), key=lambda k: R[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    r = math.sqrt(1.0 + R[i][i] - R[j][j] - R[k][k])
    q = [0.0] * 4
    q[i] = r / 2
    q[j] = (R[j][i] + R[i][j]) / (2 * r)
    q[k] = (R[k][i] + R[i][k]) / (2 * r)
    q[3] = (R[k][j] - R[j][k]) / (2 * r)
    return q


class Mavros:
    """The vehicle behind mavros on a ROS 2 host: what mavros publishes of ArduSub's
    LOCAL_POSITION_NED (with the newest ATTITUDE) over rmw_zenoh, written from rmw_zenoh's
    rules with rosbags (CDR, type hashes) and xxhash (GIDs), not auvms's code:
    geometry_msgs/PoseStamped on /mavros/local_position/pose (`base_link` in `map`, ENU/FLU) and
    geometry_msgs/TwistStamped on /mavros/local_position/velocity_body (FLU). mavros's rates
    follow the autopilot's: when auvms's subscription to the velocity appears, the fake does
    what a user does with mavros's message-interval service (both messages at the control rate).
    With --foreign-system a second publisher (another node) sends a wrong velocity from the
    start of play; with --garbage-every N every Nth velocity is followed by one without an
    attachment."""

    POSE = "/mavros/local_position/pose"
    VELOCITY = "/mavros/local_position/velocity_body"

    def __init__(self, endpoint, domain, interval_us, foreign, garbage_every):
        import xxhash
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_JAZZY)
        self.xxhash = xxhash
        self.z = zenoh_client(endpoint)
        self.domain = domain
        self.interval_us = interval_us
        self.foreign = foreign
        self.garbage_every = garbage_every
        self.subscribed = False
        self.asked = False
        self.rpy = [0.0] * 3
        self.pqr = [0.0] * 3
        self.velocities = 0
        self.publishers = {}
        zid = str(self.z.zid())
        self.tokens = [self.z.liveliness().declare_token(f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%/mavros")]
        self.pose = self._publisher(zid, "mavros", 10, self.POSE, "geometry_msgs/msg/PoseStamped")
        self.velocity = self._publisher(zid, "mavros", 11, self.VELOCITY, "geometry_msgs/msg/TwistStamped")
        self.other = None
        self.watch = self.z.liveliness().declare_subscriber(f"@ros2_lv/{domain}/**", self._on_token, history=True)

    def _publisher(self, zid, node, eid, topic, ros_type):
        pkg, kind, name = ros_type.split("/")
        dds = f"{pkg}::{kind}::dds_::{name}_"
        h = self.ts.hash_rihs01(ros_type)
        mangled = topic.replace("/", "%")
        # mavros's sensor-data QoS: best effort, volatile, keep last 10.
        token = f"@ros2_lv/{self.domain}/{zid}/0/{eid}/MP/%/%/{node}/{mangled}/{dds}/{h}/2::,10:,:,:,,"
        self.tokens.append(self.z.liveliness().declare_token(token))
        gid = self.xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")
        return {"key": f"{self.domain}/{topic.strip('/')}/{dds}/{h}", "gid": gid, "seq": 0, "type": ros_type}

    def _on_token(self, sample):
        k = str(sample.key_expr)
        if "/MS/" in k and self.VELOCITY.replace("/", "%") in k:
            self.subscribed = True

    def _put(self, pub, msg, ns, attach=True):
        pub["seq"] += 1
        att = struct.pack("<qqB", pub["seq"], ns, 16) + pub["gid"]
        data = bytes(self.ts.serialize_cdr(msg, pub["type"]))
        if attach:
            self.z.put(pub["key"], data, attachment=att)
        else:
            self.z.put(pub["key"], data)

    def _header(self, ns):
        T = self.ts.types
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="map")

    def heartbeat(self):
        pass

    def attitude(self, boot_ms, rpy, pqr):
        self.rpy, self.pqr = list(rpy), list(pqr)

    def local_position(self, boot_ms, ned, v_ned):
        T = self.ts.types
        ns = time.time_ns()
        R = rot(*self.rpy)
        # base_link in map: A R F (A the NED/ENU swap, F the FRD/FLU flip).
        A = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]
        F = [1, -1, -1]
        AR = [[sum(A[i][k] * R[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        M = [[AR[i][j] * F[j] for j in range(3)] for i in range(3)]
        qx, qy, qz, qw = quaternion(M)
        pose = T["geometry_msgs/msg/PoseStamped"](
            header=self._header(ns),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=ned[1], y=ned[0], z=-ned[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))
        self._put(self.pose, pose, ns)
        # The body velocity: R^T v_ned, then FLU; the rates FLU.
        uvw = [sum(R[r][c] * v_ned[r] for r in range(3)) for c in range(3)]
        self._put(self.velocity, self._twist(ns, uvw, self.pqr), ns)
        self.velocities += 1
        if self.foreign and self.other is None:
            self.other = self._publisher(str(self.z.zid()), "mavros_other", 12, self.VELOCITY, "geometry_msgs/msg/TwistStamped")
        if self.other is not None:
            self._put(self.other, self._twist(ns, [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]), ns)
        if self.garbage_every and self.velocities % self.garbage_every == 0:
            self._put(self.velocity, self._twist(ns, [2.0] * 3, [2.0] * 3), ns, attach=False)
            say(event="garbage")

    def _twist(self, ns, uvw, pqr):
        T = self.ts.types
        V = T["geometry_msgs/msg/Vector3"]
        return T["geometry_msgs/msg/TwistStamped"](
            header=self._header(ns),
            twist=T["geometry_msgs/msg/Twist"](linear=V(x=uvw[0], y=-uvw[1], z=-uvw[2]),
                                               angular=V(x=pqr[0], y=-pqr[1], z=-pqr[2])))

    def ack(self, accepted):
        pass

    def requests(self):
        if self.subscribed and not self.asked:
            self.asked = True
            return [(mav.MAVLINK_MSG_ID_ATTITUDE, self.interval_us, 0),
                    (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.interval_us, 0)]
        return []


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--connect", help="pymavlink address, e.g. udpout:127.0.0.1:14770")
    ap.add_argument("--blueos", help="a BlueOS vehicle on the Zenoh router at this endpoint, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--mavros", help="the vehicle behind mavros on a ROS 2 host's Zenoh router at this endpoint")
    ap.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID (with --mavros)")
    ap.add_argument("--foreign-system", type=int, default=None)
    ap.add_argument("--garbage-every", type=int, default=0)
    ap.add_argument("--motion", required=True)
    ap.add_argument("--system-id", type=int, default=1)
    ap.add_argument("--compete-at", type=float, default=None)
    ap.add_argument("--silent-at", type=float, default=None)
    ap.add_argument("--seconds", type=float, default=120.0, help="stop after this long")
    a = ap.parse_args()

    rows = []
    with open(a.motion) as f:
        for r in csv.DictReader(f):
            rows.append([float(r[c]) for c in ("u", "v", "w", "p", "q", "r")])
    t0 = None
    with open(a.motion) as f:
        ts = [float(r["t"]) for r in csv.DictReader(f)]
    dt = ts[1] - ts[0]
    # Poses after i steps (Euler integration of the body velocity).
    poses = [[0.0] * 6]
    for nu in rows:
        x, y, z, ro, pi, ya = poses[-1]
        R = rot(ro, pi, ya)
        v = [sum(R[i][j] * nu[j] for j in range(3)) for i in range(3)]
        dr, dp, dy = euler_rates(ro, pi, nu[3], nu[4], nu[5])
        poses.append([x + v[0] * dt, y + v[1] * dt, z + v[2] * dt, ro + dr * dt, pi + dp * dt, ya + dy * dt])

    if a.mavros:
        link = Mavros(a.mavros, a.domain, dt * 1e6, a.foreign_system is not None, a.garbage_every)
    elif a.blueos:
        link = Blueos(a.blueos, a.system_id, a.foreign_system, a.garbage_every)
    else:
        link = Mavlink(a.connect, a.system_id)
    boot = time.monotonic()
    # LOCAL_POSITION_NED first in a cycle: the source steps on ATTITUDE with the newest position.
    intervals = {mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0 / 3.0, mav.MAVLINK_MSG_ID_ATTITUDE: 0.1}
    if a.mavros:
        # mavros publishes on LOCAL_POSITION_NED with the newest ATTITUDE: that one first.
        intervals = {mav.MAVLINK_MSG_ID_ATTITUDE: 0.1, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0 / 3.0}
    next_send = {k: boot for k in intervals}
    next_hb = boot
    play_start = None
    fast = set()
    competed = False
    say(event="start", dt=dt, rows=len(rows))

    def index(now):
        if play_start is None:
            return 0
        return min(int((now - play_start) / dt + 1e-6), len(rows))

    while time.monotonic() - boot < a.seconds:
        now = time.monotonic()
        boot_ms = int((now - boot) * 1000) & 0xFFFFFFFF
        since_play = None if play_start is None else now - play_start
        silent = a.silent_at is not None and since_play is not None and since_play >= a.silent_at
        if a.compete_at is not None and since_play is not None and since_play >= a.compete_at and not competed:
            competed = True
            intervals[mav.MAVLINK_MSG_ID_ATTITUDE] = 0.2
            say(event="competing", message_id=mav.MAVLINK_MSG_ID_ATTITUDE, hz=5.0)
        if not silent:
            if now >= next_hb:
                next_hb += 1.0
                link.heartbeat()
            i = index(now)
            pose = poses[i]
            nu = rows[i - 1] if (play_start is not None and i >= 1) else [0.0] * 6
            for mid, period in intervals.items():
                if now < next_send[mid]:
                    continue
                # On the play grid: message times are whole periods from the start of play.
                next_send[mid] += period
                if next_send[mid] < now:
                    next_send[mid] = now + period
                if mid == mav.MAVLINK_MSG_ID_ATTITUDE:
                    link.attitude(boot_ms, pose[3:6], nu[3:6])
                else:
                    R = rot(pose[3], pose[4], pose[5])
                    v = [sum(R[r][c] * nu[c] for c in range(3)) for r in range(3)]
                    link.local_position(boot_ms, pose[0:3], v)
        # Requests.
        for mid, us, from_system in link.requests():
            say(event="interval", message_id=mid, interval_us=us, from_system=from_system)
            ok = mid in intervals and us > 0
            if ok and not silent:
                intervals[mid] = us / 1e6
                now2 = time.monotonic()
                if abs(us / 1e6 - dt) < 1e-6:
                    fast.add(mid)
                if play_start is None and len(fast) == len(intervals):
                    # Both streams at the control rate: play from the next whole period,
                    # both streams on one grid (the position first in each cycle).
                    play_start = now2 + dt
                    say(event="play", at=play_start - boot)
                    for m2 in intervals:
                        next_send[m2] = play_start
                elif play_start is not None:
                    # Keep the stream on the play grid.
                    k = math.ceil((now2 - play_start) / intervals[mid])
                    next_send[mid] = play_start + max(k, 0) * intervals[mid]
                else:
                    next_send[mid] = now2
            if not silent:
                link.ack(ok)
        wake = min(list(next_send.values()) + [next_hb])
        time.sleep(max(0.0, min(wake - time.monotonic(), 0.002)))
    say(event="end")


if __name__ == "__main__":
    main()
