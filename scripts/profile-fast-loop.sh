#!/usr/bin/env bash
# Where the composed loop's time goes: `auvms onboard` (predictor ar2, planner, simulator) in
# lockstep alone (no `up`, no remote subscriber), its simulator thread sampled by
# `perf record --call-graph dwarf` for SECS (default 1) once the loop runs, each sample charged
# to the innermost frame of one of: JSON (serde_json, the protocol's encode/decode), the MPC,
# the predictor, Zenoh (and tokio), kernel/libc, the simulator. Also prints the loop's own
# ticks per second and latency (its --summary-json). Needs perf.
# Usage: [AUVMS_BIN=PATH] [SECS=1] scripts/profile-fast-loop.sh
source "$(dirname "$0")/bench-common.sh"
secs=${SECS:-1}
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$out"' EXIT
"$B" onboard --listen "tcp/127.0.0.1:$port" --duration 6000 \
  --component "predictor --model ar2 --clock lockstep" \
  --component "planner --predictor ar2 --clock lockstep" \
  --component "vehicle-sim --clock lockstep --summary-json $out/summary.json" 2>/dev/null &
pid=$!
sleep 8 # the sea is made, the loop runs
perf record -q -e cpu-clock --call-graph dwarf,32768 -p "$pid" -o "$out/perf.data" -- sleep "$secs"
perf script -i "$out/perf.data" -F comm,tid,ip,sym 2>/dev/null >"$out/stacks.txt"
wait "$pid" || true
python3 - "$out/stacks.txt" "$out/summary.json" <<'PY'
import collections, json, re, sys
cats = [("json", r"serde_json|zmij|serde_core|protocol::encode|protocol::decode|protocol::messages"),
        ("mpc", r"planner::(active_set|qp|mpc|controller|recovery)|nalgebra"),
        ("predictor", r"predictor::(ar|lstsq|rls|guard|score)"),
        ("zenoh", r"zenoh|flume|tokio|event_listener"),
        ("kernel/libc", r"\[k\]|libc|_raw_spin|syscall|entry_SYSCALL|futex"),
        ("simulator", r"vehicle_sim::(sim|metrics|sensing|sea)|kinematics::")]
cats = [(n, re.compile(r)) for n, r in cats]
count, total = collections.Counter(), 0
for s in open(sys.argv[1]).read().split("\n\n"):
    lines = s.strip().split("\n")
    if not lines[0].startswith("vehicle-sim"):
        continue
    total += 1
    cat = next((n for f in lines[1:] for n, rx in cats if rx.search(f)), "other")
    count[cat] += 1
for name, n in count.most_common():
    print(f"{name:12s} {100 * n / max(total, 1):5.1f} %")
print(f"({total} samples of the simulator's thread)")
s = json.load(open(sys.argv[2]))
print(f"ticks/s {s['ticks'] / s['wall_secs']:.0f}, latency p50 {s['latency_p50_us']:.0f} us, p99 {s['latency_p99_us']:.0f} us")
PY
