#!/usr/bin/env bash
# Runtime benchmark: latency from the simulator's state publish to the command's arrival back
# at the simulator (p50/p99/max) and ticks per second, N = 3, AR(2), on loopback.
#   1. 10,000 lockstep ticks, the three components started directly (no monitor);
#   2. the same through `auvms up --no-record` (which also monitors status and truth);
#   3. the same through `auvms up`, recording into an MCAP file in a temporary directory;
#   4. 60 s in real time through `auvms up --no-record`;
#   5. 60 s in real time through `auvms up`, recording.
# Usage: scripts/bench-runtime.sh   (builds the release binary first)
# Environment: AUVMS_BIN=PATH runs that binary instead of building; RT_SECS=S sets the length
# of the realtime runs (default 60); LOCKSTEP_SECS=S that of the lockstep runs (default 500,
# 10,000 ticks).
source "$(dirname "$0")/bench-common.sh"
ep="tcp/127.0.0.1:$port"
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$out"' EXIT

# One line per run: the summary (vehicle-sim --summary-json) or up's metrics (--json).
line() {
  python3 - "$1" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
tps = s["ticks_per_sec"] if "ticks_per_sec" in s else s["ticks"] / s["wall_secs"]
missed = s.get("missed_ticks", 0)
print(f"ticks/s {tps:.0f}  latency p50 {s['latency_p50_us']:.0f} us  p99 {s['latency_p99_us']:.0f} us"
      f"  max {s['latency_max_us']:.0f} us  missed {missed}")
PY
}

# up CASE CLOCK SECS PORT_OFFSET [up flags...]
up() {
  local name=$1 clock=$2 secs=$3 off=$4
  shift 4
  "$B" up --clock "$clock" --duration "$secs" --quiet \
    --listen "tcp/127.0.0.1:$((port + off))" --json "$out/$name.json" "$@" >/dev/null 2>"$out/$name.err"
  line "$out/$name.json"
}

echo "== 1. lockstep, components started directly, ${ls_secs} s of sea"
"$B" planner --listen "$ep" --clock lockstep --robot bench 2>/dev/null &
"$B" predictor --connect "$ep" --clock lockstep --robot bench 2>/dev/null &
sleep 0.5
"$B" vehicle-sim --connect "$ep" --clock lockstep --robot bench --duration "$ls_secs" \
  --summary-json "$out/direct.json" 2>/dev/null
kill $(jobs -p) 2>/dev/null || true
wait 2>/dev/null || true
line "$out/direct.json"

echo "== 2. lockstep through auvms up --no-record, ${ls_secs} s of sea"
up ls-norec lockstep "$ls_secs" 1 --no-record
echo "== 3. lockstep through auvms up, recording, ${ls_secs} s of sea"
up ls-rec lockstep "$ls_secs" 2 --record "$out/ls.mcap"
echo "   recording: $(du -h "$out/ls.mcap" | cut -f1)"
echo "== 4. realtime through auvms up --no-record, ${rt_secs} s"
up rt-norec realtime "$rt_secs" 3 --no-record
echo "== 5. realtime through auvms up, recording, ${rt_secs} s"
up rt-rec realtime "$rt_secs" 4 --record "$out/rt.mcap"
echo "   recording: $(du -h "$out/rt.mcap" | cut -f1)"
