#!/usr/bin/env bash
# The ROS 2 bridge's cost to the control loop (BENCHMARKS.md, "The ROS 2 bridge"): a realtime
# `up --ros2` of 60 s (missed ticks), then five rounds of three realtime runs of 20 s: without
# the bridge, with it, and with an observer that subscribes to the same state and samples and
# does nothing with them (scripts/observer.py, Python), for the state-to-command latency p50
# and p99 of each. A zenohd stands for the ROS host's rmw_zenohd; nothing reads the bridge's
# messages. Needs zenohd on PATH and the eclipse-zenoh Python package. Takes about 6 minutes.
# SECS and RUNS shorten it.
set -euo pipefail
cd "$(dirname "$0")/.."
# AUVMS=path/to/auvms uses that binary; otherwise a release build.
if [ -z "${AUVMS:-}" ]; then cargo build --release --quiet; fi
bin=${AUVMS:-target/release/auvms}
tmp=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
port=${PORT:-17450}
secs=${SECS:-20}
runs=${RUNS:-5}
zenohd --listen "tcp/127.0.0.1:$port" --no-multicast-scouting > "$tmp/zenohd.log" 2>&1 &
sleep 2
printf '[ros2]\nrouter = "tcp/127.0.0.1:%s"\n' "$port" > "$tmp/ros.toml"
"$bin" up --quiet --no-record --duration "${LONG_SECS:-60}" --config "$tmp/ros.toml" --ros2 \
    --json "$tmp/long.json" > /dev/null
for i in $(seq 1 "$runs"); do
    "$bin" up --quiet --no-record --duration "$secs" --json "$tmp/without-$i.json" > /dev/null
    "$bin" up --quiet --no-record --duration "$secs" --config "$tmp/ros.toml" --ros2 \
        --json "$tmp/with-$i.json" > /dev/null
    python3 scripts/observer.py tcp/127.0.0.1:7447 "$((secs + 10))" 2> "$tmp/observer-$i.log" &
    observer=$!
    "$bin" up --quiet --no-record --duration "$secs" --json "$tmp/observed-$i.json" > /dev/null
    kill "$observer" 2>/dev/null || true
    wait "$observer" 2>/dev/null || true
done
python3 - "$tmp" "$runs" <<'PY'
import json, statistics, sys
tmp, runs = sys.argv[1], int(sys.argv[2])
long = json.load(open(f"{tmp}/long.json"))
print(f"up --ros2 for {long['steps']} scored steps: {long['missed_ticks']} missed ticks, "
      f"latency p50 {long['latency_p50_us']:.0f} us, p99 {long['latency_p99_us']:.0f} us")
print()
print("| run | without: p50 us | p99 us | with --ros2: p50 us | p99 us | with an idle observer: p50 us | p99 us |")
print("|---|---|---|---|---|---|---|")
w, b, o = [], [], []
for i in range(1, runs + 1):
    a = json.load(open(f"{tmp}/without-{i}.json"))
    c = json.load(open(f"{tmp}/with-{i}.json"))
    d = json.load(open(f"{tmp}/observed-{i}.json"))
    w.append(a["latency_p50_us"]); b.append(c["latency_p50_us"]); o.append(d["latency_p50_us"])
    cells = [f"{x['latency_p50_us']:.0f} | {x['latency_p99_us']:.0f}" for x in (a, c, d)]
    print(f"| {i} | " + " | ".join(cells) + " |")
print()
print(f"median p50 with the bridge {statistics.median(b):.0f} us; highest p50 without it {max(w):.0f} us: "
      + ("no higher" if statistics.median(b) <= max(w) else "HIGHER"))
print(f"median p50 with the idle observer {statistics.median(o):.0f} us; without {statistics.median(w):.0f} us")
seen = [open(f"{tmp}/observer-{i}.log").read().strip() for i in range(1, runs + 1)]
print("the observer, run by run: " + "; ".join(seen))
PY
