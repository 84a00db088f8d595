#!/usr/bin/env bash
# Runtime benchmark: latency from the simulator's state publish to the command's arrival back
# at the simulator (p50/p99/max) and lockstep ticks per second, N = 3, AR(2), on loopback.
#   1. 10,000 lockstep ticks, the three components started directly (no monitor);
#   2. the same through `auvms up` (which also monitors every status and truth message);
#   3. 60 s in real time through `auvms up`.
# Usage: scripts/bench-runtime.sh   (builds the release binary first)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
B=./target/release/auvms
port=$((20000 + RANDOM % 20000))
ep="tcp/127.0.0.1:$port"
out=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$out"' EXIT

echo "== 1. lockstep, components started directly, 10,000 ticks"
$B planner --listen "$ep" --clock lockstep --robot bench 2>/dev/null &
$B predictor --connect "$ep" --clock lockstep --robot bench 2>/dev/null &
sleep 0.5
$B vehicle-sim --connect "$ep" --clock lockstep --robot bench --duration 500 \
  --summary-json "$out/direct.json" 2>/dev/null
kill $(jobs -p) 2>/dev/null || true
wait 2>/dev/null || true
python3 - "$out/direct.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"ticks {s['ticks']}  ticks/s {s['ticks'] / s['wall_secs']:.0f}  latency p50 {s['latency_p50_us']:.0f} us"
      f"  p99 {s['latency_p99_us']:.0f} us  max {s['latency_max_us']:.0f} us  missed {s['missed_ticks']}")
PY

echo "== 2. lockstep through auvms up, 10,000 ticks"
$B up --clock lockstep --duration 500 --quiet --listen "tcp/127.0.0.1:$((port + 1))" | tail -1

echo "== 3. realtime through auvms up, 60 s"
$B up --duration 60 --quiet --listen "tcp/127.0.0.1:$((port + 2))" | tail -1
