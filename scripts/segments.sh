#!/usr/bin/env bash
# One-minute segments of a motion file (default: the Morro Bay series beside the workspace):
# the sweep at N = 3 on each, then per segment and as medians the gain of rls16 over the best
# of AR(2), AR(3), AR(4) and the perfect forecast's gain over the same, in mean position error.
#   scripts/segments.sh [MOTION.csv] [SEGMENTS]
set -euo pipefail
cd "$(dirname "$0")/.."
file=${1:-../shared/data/morro-bay-small-vehicle.csv}
segments=${2:-29}
cargo build --release -q
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for i in $(seq 0 $((segments - 1))); do
  target/release/auvms sweep --motion "$file" --start $((i * 60)) --duration 60 --horizons 3 \
    --predictors none,ar2,ar3,ar4,rls16,oracle --json "$tmp/$i.json" > /dev/null 2>&1
done
python3 - "$tmp" "$segments" <<'EOF'
import json, statistics, sys
d, n = sys.argv[1], int(sys.argv[2])
print("| segment | best AR | best AR mm | rls16 mm | oracle mm | rls16 gain % | oracle gain % |")
print("|---|---|---|---|---|---|---|")
rls, ora = [], []
for i in range(n):
    rows = {r["predictor"]: r["pos_mean_mm"] for r in json.load(open(f"{d}/{i}.json"))}
    best = min(("ar2", "ar3", "ar4"), key=lambda p: rows[p])
    g_r = 100 * (rows[best] - rows["rls16"]) / rows[best]
    g_o = 100 * (rows[best] - rows["oracle"]) / rows[best]
    rls.append(g_r); ora.append(g_o)
    print(f"| {i * 60}-{i * 60 + 60} s | {best} | {rows[best]:.3f} | {rows['rls16']:.3f} | {rows['oracle']:.3f} | {g_r:.1f} | {g_o:.1f} |")
print(f"\nmedian over {n} segments: rls16 gain over the best AR {statistics.median(rls):.1f} %, "
      f"perfect forecast {statistics.median(ora):.1f} %")
EOF
