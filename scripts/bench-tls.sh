#!/usr/bin/env bash
# What the secure tether costs: latency from the simulator's state publish to the command's
# arrival back at the simulator (p50/p99/max), N = 3, AR(2), through `auvms up --no-record` on
# loopback, plain TCP against TLS with mutual authentication and the key table's access
# control (`up --secure DIR`, certificates from `auvms certs` in a temporary directory).
# The cases take turns, ROUNDS times: realtime (RT_SECS of wall time) TCP, realtime TLS,
# lockstep (LOCKSTEP_SECS of sea) TCP, lockstep TLS.
# Usage: scripts/bench-tls.sh   (builds the release binary first)
# Environment: AUVMS_BIN=PATH runs that binary instead of building; RT_SECS=S (default 60);
# LOCKSTEP_SECS=S (default 500, 10,000 ticks); ROUNDS=R (default 2).
source "$(dirname "$0")/bench-common.sh"
rounds=${ROUNDS:-2}
trap 'rm -rf "$out"' EXIT
"$B" certs --out "$out/certs" --add predictor:ar2 >/dev/null

line() {
  python3 - "$1" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"ticks/s {s['ticks_per_sec']:.0f}  latency p50 {s['latency_p50_us']:.0f} us"
      f"  p99 {s['latency_p99_us']:.0f} us  max {s['latency_max_us']:.0f} us"
      f"  missed {s.get('missed_ticks', 0)}")
PY
}

# run NAME CLOCK SECS [up flags...]
n=0
run() {
  local name=$1 clock=$2 secs=$3
  shift 3
  n=$((n + 1))
  printf '%-26s load %s  ' "$name" "$(cut -d' ' -f1 /proc/loadavg)"
  "$B" up --clock "$clock" --duration "$secs" --quiet --no-record \
    --json "$out/$name.json" "$@" >/dev/null 2>"$out/$name.err" || {
    cat "$out/$name.err" >&2
    exit 1
  }
  line "$out/$name.json"
}

for r in $(seq 1 "$rounds"); do
  echo "== round $r"
  run "realtime tcp" realtime "$rt_secs" --listen "tcp/127.0.0.1:$((port + 4 * r))"
  run "realtime tls" realtime "$rt_secs" --listen "tls/127.0.0.1:$((port + 4 * r + 1))" \
    --secure "$out/certs"
  run "lockstep tcp" lockstep "$ls_secs" --listen "tcp/127.0.0.1:$((port + 4 * r + 2))"
  run "lockstep tls" lockstep "$ls_secs" --listen "tls/127.0.0.1:$((port + 4 * r + 3))" \
    --secure "$out/certs"
done
