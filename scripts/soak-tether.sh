#!/usr/bin/env bash
# The tether's tests in a row: the secure, router, hostile and topside modules of the system
# test binary, ROUNDS times (default 20), each round a fresh run of those tests with CI=true
# (no test may skip). Prints one line per round (result, seconds, the load average at its
# start) and a summary; the output of a failed round is kept in the temporary directory it
# names. LOAD=N starts N busy loops beside the tests for the loaded case (default 0).
# Usage: scripts/soak-tether.sh [ROUNDS]   (builds the test binary first)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-20}
load=${LOAD:-0}
export CI=true
cargo test --test system --no-run --quiet
out=$(mktemp -d)
busy=()
cleanup() {
  for p in "${busy[@]}"; do kill "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
for _ in $(seq 1 "$load"); do
  (while :; do :; done) &
  busy+=($!)
done
failed=0
for r in $(seq 1 "$rounds"); do
  la=$(cut -d' ' -f1 /proc/loadavg)
  t0=$(date +%s)
  if cargo test --test system --quiet -- secure:: router:: hostile:: topside:: \
    >"$out/round-$r.log" 2>&1; then
    res=pass
    rm -f "$out/round-$r.log"
  else
    res=FAIL
    failed=$((failed + 1))
  fi
  printf 'round %2d  %s  %4d s  load %s\n' "$r" "$res" $(($(date +%s) - t0)) "$la"
done
echo "$((rounds - failed)) of $rounds rounds passed (LOAD=$load); failed rounds' output: $out"
[ "$failed" -eq 0 ]
