#!/usr/bin/env bash
# The sensing table of the README ("Sensing"): every predictor under exact sensing and under
# the small ROV's (`--sensing rov-dvl`), N = 3, 60 s, `sweep --jobs 1`, on the built-in sea, the
# shared synthetic sea and the causal Morro Bay series; mean end-effector position error, mm,
# with the perfect forecast (oracle: the sea's true future) as the floor. About a second of
# computing after the build; then rov-dvl's linear group one part at a time (noise, rate,
# latency) on the built-in sea, to show where its error comes from. Run from the workspace root:
#
#   scripts/figures-sensing.sh            # builds with `cargo run --release`
#   AUVMS=target/release/auvms scripts/figures-sensing.sh
set -euo pipefail
cd "$(dirname "$0")/.."
AUVMS=${AUVMS:-"cargo run --release --quiet --"}
SHARED=${SHARED:-../shared/data}
PREDICTORS=${PREDICTORS:-none,last,ar2,ar3,rls16,mr6,oracle}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
i=0
for sea in built-in synthetic-sea-seed1.csv morro-bay-small-vehicle-causal.csv; do
  motion=()
  [ "$sea" = built-in ] || motion=(--motion "$SHARED/$sea")
  $AUVMS sweep --horizons 3 --predictors "$PREDICTORS" --sensing exact,rov-dvl --jobs 1 \
    "${motion[@]}" --json "$tmp/$i.json" > /dev/null
  echo "$sea" > "$tmp/$i.name"
  i=$((i + 1))
done
python3 - "$tmp" "$i" <<'PY'
import json, sys
tmp, n = sys.argv[1], int(sys.argv[2])
seas = [(open(f"{tmp}/{i}.name").read().strip(), json.load(open(f"{tmp}/{i}.json"))) for i in range(n)]
head = "| predictor | " + " | ".join(f"{s}: exact | {s}: rov-dvl" for s, _ in seas) + " |"
print(head)
print("|---" * (1 + 2 * len(seas)) + "|")
preds = [r["predictor"] for r in seas[0][1] if r["sensing"] == "exact"]
for p in preds:
    cells = []
    for _, rows in seas:
        for sensing in ("exact", "rov-dvl"):
            r = next(r for r in rows if r["predictor"] == p and r["sensing"] == sensing)
            cells.append(f"{r['pos_mean_mm']:.3f}")
    print(f"| {p} | " + " | ".join(cells) + " |")
print()
for s, rows in seas:
    dvl = {r["predictor"]: r["pos_mean_mm"] for r in rows if r["sensing"] == "rov-dvl"}
    best = min((v, k) for k, v in dvl.items() if k != "oracle")
    today = min(v for k, v in dvl.items() if k.startswith(("ar", "rls")))
    print(f"{s}, rov-dvl: best {best[1]} {best[0]:.3f} mm, {100 * (1 - best[0] / dvl['last']):.0f} % below last value, "
          f"{100 * (1 - best[0] / today):.0f} % below the best AR/RLS")
PY

# Where rov-dvl's error comes from: its parts one at a time (the built-in sea, last value, the
# best of today's predictor, mr6 and the floor).
part() { # name noise_m_s rate_hz latency_secs
  cat > "$tmp/part-$1.toml" <<TOML
[sensing]
seed = 1
[sensing.linear]
noise_std_m_s = [$2, $2, $2]
rate_hz = $3
latency_secs = $4
TOML
}
part noise 0.042 0 0
part hold 0 5.0 0
part latency 0 0 0.06
echo
echo "| rov-dvl's linear group, one part at a time (built-in sea) | last | rls16 | mr6 | oracle |"
echo "|---|---|---|---|---|"
for p in noise hold latency; do
  $AUVMS sweep --config "$tmp/part-$p.toml" --horizons 3 --predictors last,rls16,mr6,oracle \
    --jobs 1 --json "$tmp/part-$p.json" > /dev/null
  python3 - "$tmp/part-$p.json" "$p" <<'PY'
import json, sys
rows = {r["predictor"]: r["pos_mean_mm"] for r in json.load(open(sys.argv[1]))}
label = {"noise": "noise only (0.042 m/s at 20 Hz)", "hold": "rate only (5 Hz, held)",
         "latency": "latency only (0.06 s)"}[sys.argv[2]]
print(f"| {label} | " + " | ".join(f"{rows[k]:.3f}" for k in ("last", "rls16", "mr6", "oracle")) + " |")
PY
done
