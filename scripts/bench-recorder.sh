#!/usr/bin/env bash
# Recorder and recording benchmarks (not timed tests):
#   1. recorder throughput over loopback: small messages (an ArmCommand, ~170 B of JSON) into
#      a real `auvms record` process, paced at 100k, 200k and 300k messages/s for 10 s each,
#      then as fast as Zenoh takes them; every message is counted back from the file;
#   2. a 30-minute lockstep session recorded by `auvms up`, then `report`, `report --plots`
#      and `evaluate` (15 runs) on it, wall time each.
# Usage: scripts/bench-recorder.sh   (builds the release binary and example first)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
cargo build --release --quiet --example bench_recorder
B=./target/release/auvms
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

echo "== 1. recorder throughput"
first=1
for rate in 100000 200000 300000 0; do
  count=$(( rate > 0 ? rate * 10 : 2000000 ))
  if [ $first = 1 ]; then
    ./target/release/examples/bench_recorder "$count" "$rate" 2>/dev/null
    first=0
  else
    ./target/release/examples/bench_recorder "$count" "$rate" 2>/dev/null | tail -1
  fi
done

echo "== 2. a 30-minute session: record, then report, plots, evaluate"
port=$((20000 + RANDOM % 20000))
$B up --clock lockstep --duration 1800 --quiet --listen "tcp/127.0.0.1:$port" \
  --record "$out/30min.mcap" 2>/dev/null | tail -1
echo "recording: $(du -h "$out/30min.mcap" | cut -f1)"
TIMEFORMAT='%R s'
echo -n "report:            "; { time $B report "$out/30min.mcap" >/dev/null; } 2>&1
echo -n "report --plots:    "; { time $B report "$out/30min.mcap" --plots "$out/plots" >/dev/null; } 2>&1
echo -n "evaluate (5 x 3):  "; { time $B evaluate "$out/30min.mcap" >/dev/null 2>&1; } 2>&1
