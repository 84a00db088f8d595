#!/usr/bin/env python3
"""A ROS 2 graph and data checker for auvms's tests, written from rmw_zenoh's documented rules
(docs/design.md of ros2/rmw_zenoh and the code it names), on code that is not auvms's own:
eclipse-zenoh for the session, rosbags for CDR and the type hashes (REP 2016), xxhash for the
GIDs.

It joins a Zenoh router as rmw_zenoh's router would be joined (a client), or with --listen is
that router itself (on whichever Zenoh this Python has: the tests run it on 1.6.2, the version
ROS 2 Jazzy and Kilted ship in rmw_zenoh), watches every
liveliness token under `@ros2_lv/<domain>/**` and every sample under `<domain>/**`, and prints
one JSON line per event on standard output:

- `token`: a node (NN) or publisher/subscription (MP/MS) token, parsed by rmw_zenoh's rules
  (names demangled, the QoS string read with rmw_zenoh's defaults for empty fields);
- `msg`: a sample, decoded by rosbags, with its attachment's sequence and source timestamp;
  for TFMessage, the transforms and the end effector's position composed through the chain
  from `map`;
- `error`: anything that breaks a rule (a token that does not parse, a type hash that is not
  rosbags', a sample on a key no publisher token announces, an attachment of another length or
  GID, a sequence that does not go up by one, a payload that does not decode);
- `summary` at the end.

With --play-arm it also plays a ROS arm behind ros2_control's forward command controller, as
a ROS node of its own (`fake_arm`) with rmw_zenoh's tokens and attachments: it takes
std_msgs/Float64MultiArray on the command topic (`command` events: the values and their
sequence), holds the last input as the controller does, integrates it at 100 Hz from --q0,
and publishes sensor_msgs/JointState at 50 Hz. When the commands turn to zeros after moving,
it says `stopped` with the time since the last change of command (`after_last_motion`).
"""

import argparse
import importlib.metadata
import json
import struct
import sys
import threading
import time

import numpy as np
import xxhash
import zenoh
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
# rmw_zenoh's defaults (rmw_zenoh_cpp/src/detail/qos.cpp): reliable, volatile, keep last,
# depth 42, infinite durations, automatic liveliness.
DEFAULT_QOS = {"reliability": 1, "durability": 2, "history": 1, "depth": 42}

lock = threading.Lock()
tokens = {}  # token key -> parsed
last_seq = {}  # gid hex -> sequence
counts = {}
errors = 0
# Samples that arrived before the token announcing their key (the graph is eventually
# consistent, as rmw_zenoh's graph cache is): key -> [(arrival, sample)], checked when the
# token comes, an error after PENDING_SECS.
pending = {}
PENDING_SECS = 2.0
# The latched transforms of /tf_static (child -> transform), merged into /tf's chain as tf2's
# buffer merges them; and when they were first seen live.
statics = {}
static_seen = None


def say(**event):
    with lock:
        print(json.dumps(event), flush=True)


def error(what, **detail):
    global errors
    errors += 1
    say(event="error", what=what, **detail)


def demangle(name):
    return name.replace("%", "/")


def ros_type_of(dds):
    # pkg::msg::dds_::Name_ -> pkg/msg/Name
    parts = dds.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise ValueError(f"not a DDS type name: {dds}")
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def parse_qos(s):
    parts = s.split(":")
    if len(parts) != 6:
        raise ValueError(f"QoS {s!r}: {len(parts)} parts, not 6")
    hist = parts[2].split(",")
    if len(hist) != 2 or len(parts[3].split(",")) != 2 or len(parts[4].split(",")) != 2 or len(parts[5].split(",")) != 3:
        raise ValueError(f"QoS {s!r}: bad components")
    q = dict(DEFAULT_QOS)
    if parts[0]:
        q["reliability"] = int(parts[0])
    if parts[1]:
        q["durability"] = int(parts[1])
    if hist[0]:
        q["history"] = int(hist[0])
    if hist[1]:
        q["depth"] = int(hist[1])
    return q


def parse_token(key):
    parts = key.split("/")
    if parts[0] != "@ros2_lv" or len(parts) < 9 or any(p == "" for p in parts):
        raise ValueError("not an rmw_zenoh token")
    kind = parts[5]
    t = {
        "key": key, "domain": int(parts[1]), "zid": parts[2], "nid": parts[3], "eid": parts[4],
        "kind": kind, "enclave": demangle(parts[6]), "namespace": demangle(parts[7]),
        "node": demangle(parts[8]),
    }
    if kind == "NN":
        if len(parts) != 9:
            raise ValueError(f"a node token of {len(parts)} parts")
        if parts[3] != parts[4]:
            raise ValueError("a node token whose entity id is not its node id")
        return t
    if kind not in ("MP", "MS", "SS", "SC") or len(parts) != 13:
        raise ValueError(f"kind {kind} with {len(parts)} parts")
    t["topic"] = demangle(parts[9])
    t["dds_type"] = parts[10]
    t["type"] = ros_type_of(parts[10])
    t["hash"] = parts[11]
    t["qos"] = parse_qos(parts[12])
    want = TS.hash_rihs01(t["type"])
    if t["hash"] != want:
        raise ValueError(f"type hash {t['hash']} of {t['type']}, rosbags says {want}")
    t["gid"] = xxhash.xxh3_128_intdigest(key.encode()).to_bytes(16, "little").hex()
    t["data_key"] = f"{t['domain']}/{t['topic'].strip('/')}/{t['dds_type']}/{t['hash']}"
    return t


def on_token(sample):
    key = str(sample.key_expr)
    if sample.kind == zenoh.SampleKind.DELETE:
        with lock:
            tokens.pop(key, None)
        say(event="token_gone", key=key)
        return
    try:
        t = parse_token(key)
    except (ValueError, KeyError) as e:
        error("token", key=key, why=str(e))
        return
    with lock:
        tokens[key] = t
        waiting = pending.pop(t.get("data_key"), []) if t["kind"] == "MP" else []
    say(event="token", **{k: v for k, v in t.items()})
    for _, s in waiting:
        on_sample(s)


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def qrot(q, v):
    x, y, z, w = q
    p = qmul(qmul(q, (v[0], v[1], v[2], 0.0)), (-x, -y, -z, w))
    return (p[0], p[1], p[2])


def chain_to(transforms, root, leaf):
    """The origin of `leaf` in `root`, composing the parent links."""
    by_child = {t["child"]: t for t in transforms}
    path = []
    f = leaf
    while f != root:
        if f not in by_child:
            return None
        path.append(by_child[f])
        f = by_child[f]["parent"]
    p = (0.0, 0.0, 0.0)
    for t in path:  # leaf upwards
        r = qrot(t["q"], p)
        p = (r[0] + t["t"][0], r[1] + t["t"][1], r[2] + t["t"][2])
    return p


def transforms_of(m):
    return [{"parent": t.header.frame_id, "child": t.child_frame_id, "stamp_ns": stamp_ns(t.header),
             "t": [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z],
             "q": [t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w]}
            for t in m.transforms]


def stamp_ns(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def on_sample(sample):
    key = str(sample.key_expr)
    with lock:
        pubs = [t for t in tokens.values() if t["kind"] == "MP" and t["data_key"] == key]
    if not pubs:
        with lock:
            pending.setdefault(key, []).append((time.monotonic(), sample))
        return
    att = sample.attachment
    if att is None:
        error("sample", key=key, why="no attachment")
        return
    att = bytes(att.to_bytes())
    if len(att) != 33:
        error("sample", key=key, why=f"attachment of {len(att)} bytes")
        return
    seq, ts_ns, gid_len = struct.unpack("<qqB", att[:17])
    gid = att[17:].hex()
    if gid_len != 16 or gid not in [p["gid"] for p in pubs]:
        error("sample", key=key, why=f"GID {gid} (length {gid_len}) is no announced publisher's")
        return
    with lock:
        prev = last_seq.get(gid)
        last_seq[gid] = seq
    if (prev is None and seq < 1) or (prev is not None and seq != prev + 1):
        error("sample", key=key, why=f"sequence {seq} after {prev}")
    pub = pubs[0]
    try:
        m = TS.deserialize_cdr(bytes(sample.payload.to_bytes()), pub["type"])
    except Exception as e:  # noqa: BLE001 - any decode failure is the finding
        error("sample", key=key, why=f"does not decode as {pub['type']}: {e}")
        return
    ev = {"event": "msg", "topic": pub["topic"], "type": pub["type"], "seq": seq, "source_ns": ts_ns}
    if pub["type"] == "sensor_msgs/msg/JointState":
        ev.update(stamp_ns=stamp_ns(m.header), name=list(m.name), position=[float(x) for x in m.position])
    elif pub["type"] == "tf2_msgs/msg/TFMessage":
        tfs = transforms_of(m)
        global static_seen
        if pub["qos"]["durability"] == 1:
            with lock:
                statics.update({t["child"]: t for t in tfs})
                static_seen = static_seen or time.monotonic()
            ev.update(stamp_ns=None, transforms=tfs)
        else:
            with lock:
                known = list(statics.values())
            ev.update(stamp_ns=tfs[0]["stamp_ns"] if tfs else None, transforms=tfs,
                      ee_in_map=chain_to(tfs + known, "map", "end_effector"))
    elif pub["type"] == "nav_msgs/msg/Odometry":
        p = m.pose.pose
        ev.update(stamp_ns=stamp_ns(m.header), frame=m.header.frame_id, child=m.child_frame_id,
                  position=[p.position.x, p.position.y, p.position.z],
                  orientation=[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w],
                  linear=[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z],
                  angular=[m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z])
    with lock:
        counts[pub["topic"]] = counts.get(pub["topic"], 0) + 1
    say(**ev)


class FakeArm:
    """A forward command controller and an arm driver, written from rmw_zenoh's rules."""

    def __init__(self, z, domain, q0, command_topic, joints_topic):
        self.z = z
        zid = str(z.zid())
        self.q = list(q0)
        self.v = [0.0] * 6
        self.lock = threading.Lock()
        self.last_change = None
        self.last_change_prev = None
        self.last_cmd = None
        self.moving = False
        self.seq = 0
        js_type = "sensor_msgs/msg/JointState"
        cmd_type = "std_msgs/msg/Float64MultiArray"

        def dds(t):
            pkg, kind, name = t.split("/")
            return f"{pkg}::{kind}::dds_::{name}_"

        def mangle(n):
            return n.replace("/", "%")

        node = f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%/fake_arm"
        base = f"@ros2_lv/{domain}/{zid}/0"
        js_hash = TS.hash_rihs01(js_type)
        cmd_hash = TS.hash_rihs01(cmd_type)
        self.pub_token = f"{base}/10/MP/%/%/fake_arm/{mangle(joints_topic)}/{dds(js_type)}/{js_hash}/::,10:,:,:,,"
        sub_token = f"{base}/11/MS/%/%/fake_arm/{mangle(command_topic)}/{dds(cmd_type)}/{cmd_hash}/::,10:,:,:,,"
        self.gid = xxhash.xxh3_128_intdigest(self.pub_token.encode()).to_bytes(16, "little")
        self.tokens = [z.liveliness().declare_token(t) for t in (node, self.pub_token, sub_token)]
        self.js_key = f"{domain}/{joints_topic.strip('/')}/{dds(js_type)}/{js_hash}"
        cmd_key = f"{domain}/{command_topic.strip('/')}/{dds(cmd_type)}/{cmd_hash}"
        self.sub = z.declare_subscriber(cmd_key, self.on_command)
        self.js_type = TS.types[js_type]
        self.header = TS.types["std_msgs/msg/Header"]
        self.time = TS.types["builtin_interfaces/msg/Time"]

    def on_command(self, sample):
        now = time.monotonic()
        att = sample.attachment
        if att is None or len(bytes(att.to_bytes())) != 33:
            error("command", why="no attachment of 33 bytes")
            return
        seq = struct.unpack("<q", bytes(att.to_bytes())[:8])[0]
        try:
            m = TS.deserialize_cdr(bytes(sample.payload.to_bytes()), "std_msgs/msg/Float64MultiArray")
        except Exception as e:  # noqa: BLE001
            error("command", why=f"does not decode: {e}")
            return
        data = [float(x) for x in m.data]
        if len(data) != 6:
            error("command", why=f"{len(data)} values, not 6")
            return
        with self.lock:
            if data != self.last_cmd:
                self.last_change_prev = self.last_change
                self.last_change = now
            zero = all(x == 0.0 for x in data)
            if zero and self.moving:
                self.moving = False
                since = now - (self.last_change_prev or now)
                say(event="stopped", after_last_motion=since)
            if not zero:
                self.moving = True
            self.last_cmd = data
            self.v = data
        say(event="command", seq=seq, data=data)

    def run(self, end):
        step = 0.01
        next_t = time.monotonic()
        n = 0
        while time.monotonic() < end:
            next_t += step
            with self.lock:
                self.q = [q + v * step for q, v in zip(self.q, self.v)]
                q, v = list(self.q), list(self.v)
            n += 1
            if n % 20 == 0:
                expire()
            if n % 2 == 0:
                ns = time.time_ns()
                js = self.js_type(
                    header=self.header(stamp=self.time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=""),
                    name=[f"joint{i + 1}" for i in range(6)],
                    position=np.array(q, dtype=np.float64), velocity=np.array(v, dtype=np.float64),
                    effort=np.array([], dtype=np.float64))
                self.seq += 1
                att = struct.pack("<qqB", self.seq, ns, 16) + self.gid
                self.z.put(self.js_key, bytes(TS.serialize_cdr(js, "sensor_msgs/msg/JointState")), attachment=att)
            time.sleep(max(0.0, next_t - time.monotonic()))


def expire():
    now = time.monotonic()
    with lock:
        late = [k for k, v in pending.items() if v and now - v[0][0] > PENDING_SECS]
        gone = {k: pending.pop(k) for k in late}
    for k, v in gone.items():
        error("sample", key=k, why=f"no publisher token announces this key ({len(v)} samples)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--router", help="the Zenoh router to join as a client, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--listen", help="be the ROS host's router instead (as rmw_zenohd is, on this "
                                     "Python's Zenoh), listening here, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--play-arm", action="store_true")
    ap.add_argument("--q0", default="0,0,0,0,0,0")
    ap.add_argument("--command-topic", default="/forward_velocity_controller/commands")
    ap.add_argument("--joints-topic", default="/joint_states")
    a = ap.parse_args()
    conf = zenoh.Config()
    if a.listen:
        conf.insert_json5("mode", '"router"')
        conf.insert_json5("listen/endpoints", json.dumps([a.listen]))
    elif a.router:
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([a.router]))
    else:
        ap.error("give --router or --listen")
    conf.insert_json5("scouting/multicast/enabled", "false")
    z = zenoh.open(conf)
    _tok = z.liveliness().declare_subscriber(f"@ros2_lv/{a.domain}/**", on_token, history=True)
    _data = z.declare_subscriber(f"{a.domain}/**", on_sample)
    end = time.monotonic() + a.seconds
    arm = None
    if a.play_arm:
        arm = FakeArm(z, a.domain, [float(x) for x in a.q0.split(",")], a.command_topic, a.joints_topic)
    say(event="ready", zenoh=importlib.metadata.version("eclipse-zenoh"))
    try:
        if arm is not None:
            arm.run(end)
        while time.monotonic() < end:
            time.sleep(0.05)
            expire()
    except KeyboardInterrupt:
        pass
    say(event="summary", counts=counts, errors=errors)
    z.close()


if __name__ == "__main__":
    main()
