#!/usr/bin/env bash
# The fast loop, side by side with today's loop, in one run on one machine: state-to-command
# latency (p50/p99/max, from the moment the simulator's step messages start to leave to the
# command's arrival back) and ticks per second, N = 3, AR(2), on loopback, through `auvms up`:
#   lockstep, LOCKSTEP_SECS of sea (default 500: 10,000 ticks), without and with recording;
#   realtime, RT_SECS (default 20), without and with recording;
# for each mode: "today" (BASE_BIN, a build of the commit the fast loop started from, in its
# default mode: separate processes), separate processes, separate with --rt, --compose, and
# --compose --rt; each figure also as a ratio to today's. Then 100 Hz (configs/100hz.toml):
# HZ100_SECS (default 60) in realtime, recording, composed with --rt and separate.
# Usage: BASE_BIN=PATH [AUVMS_BIN=PATH] scripts/bench-fast-loop.sh
#   BASE_BIN: e.g. `git worktree add /tmp/base <commit> && cargo build --release` there; without
#   it the "today" rows are left out. AUVMS_BIN as in bench-runtime.sh (default: the release
#   build). --rt needs the privilege (root or CAP_SYS_NICE); without it up warns and the --rt
#   rows are the normal scheduling's.
source "$(dirname "$0")/bench-common.sh"
rt_secs=${RT_SECS:-20}
hz_secs=${HZ100_SECS:-60}
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$out"' EXIT
off=0

# run BIN NAME CLOCK SECS [up flags...]: one `up`, its --json into $out/NAME.json.
run() {
  local bin=$1 name=$2 clock=$3 secs=$4
  shift 4
  off=$((off + 1))
  "$bin" up --clock "$clock" --duration "$secs" --quiet \
    --listen "tcp/127.0.0.1:$((port + off))" --json "$out/$name.json" "$@" \
    >/dev/null 2>"$out/$name.err" || { echo "   $name FAILED: $(tail -3 "$out/$name.err")"; return 0; }
}

modes=("separate|" "separate --rt|--rt" "compose|--compose" "compose --rt|--compose --rt")
cases=("lockstep|lockstep|$ls_secs|--no-record" "lockstep, recording|lockstep|$ls_secs|--record {out}/REC.mcap"
       "realtime|realtime|$rt_secs|--no-record" "realtime, recording|realtime|$rt_secs|--record {out}/REC.mcap")
i=0
for c in "${cases[@]}"; do
  IFS='|' read -r title clock secs rec <<<"$c"
  i=$((i + 1))
  echo "== $title ($secs s of sea)"
  if [ -n "${BASE_BIN:-}" ]; then
    r=${rec//\{out\}/$out}
    # shellcheck disable=SC2086
    run "$BASE_BIN" "c$i-today" "$clock" "$secs" ${r//REC/c$i-today}
  fi
  j=0
  for m in "${modes[@]}"; do
    IFS='|' read -r mname mflags <<<"$m"
    j=$((j + 1))
    r=${rec//\{out\}/$out}
    # shellcheck disable=SC2086
    run "$B" "c$i-m$j" "$clock" "$secs" ${r//REC/c$i-m$j} $mflags
  done
  python3 - "$out" "$i" "${#modes[@]}" "${modes[@]}" <<'PY'
import json, os, sys
out, i, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
names = ["today"] + [m.split("|")[0] for m in sys.argv[4:4 + n]]
files = [f"c{i}-today"] + [f"c{i}-m{j}" for j in range(1, n + 1)]
rows = []
for name, f in zip(names, files):
    p = os.path.join(out, f + ".json")
    if os.path.exists(p):
        rows.append((name, json.load(open(p))))
base = rows[0][1] if rows and rows[0][0] == "today" else None
print("| mode | ticks/s | p50 us | p99 us | max us | missed | pos mean mm |")
print("|---|---|---|---|---|---|---|")
for name, s in rows:
    def cell(key, fmt="{:.0f}"):
        v = s[key]
        r = f" ({v / base[key]:.2f}x)" if base and base[key] else ""
        return fmt.format(v) + r
    print(f"| {name} | {cell('ticks_per_sec')} | {cell('latency_p50_us')} | {cell('latency_p99_us')} | "
          f"{s['latency_max_us']:.0f} | {s['missed_ticks']} | {s['pos_mean_mm']:.3f} |")
PY
done

echo "== 100 Hz (configs/100hz.toml), realtime, recording, $hz_secs s"
run "$B" hz-compose realtime "$hz_secs" --config configs/100hz.toml --record "$out/hz1.mcap" --compose --rt
run "$B" hz-separate realtime "$hz_secs" --config configs/100hz.toml --record "$out/hz2.mcap"
python3 - "$out" "$hz_secs" <<'PY'
import json, os, sys
ticks = round(float(sys.argv[2]) / 0.01)
print("| mode | ticks | missed | missed % | p50 us | p99 us | max us | pos mean mm |")
print("|---|---|---|---|---|---|---|---|")
for name, f in [("compose --rt", "hz-compose"), ("separate", "hz-separate")]:
    p = os.path.join(sys.argv[1], f + ".json")
    if not os.path.exists(p):
        continue
    s = json.load(open(p))
    print(f"| {name} | {ticks} | {s['missed_ticks']} | {100 * s['missed_ticks'] / ticks:.2f} | "
          f"{s['latency_p50_us']:.0f} | {s['latency_p99_us']:.0f} | {s['latency_max_us']:.0f} | {s['pos_mean_mm']:.3f} |")
PY
