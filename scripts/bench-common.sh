# Sourced by the runtime benchmarks (bench-runtime.sh, bench-tls.sh): the binary they run
# ($B: AUVMS_BIN, or the release build, built first), the lengths of their runs (rt_secs from
# RT_SECS, default 60; ls_secs from LOCKSTEP_SECS, default 500 s of sea, 10,000 ticks), a free
# port range (port) and a temporary directory (out).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
if [ -n "${AUVMS_BIN:-}" ]; then
  B=$AUVMS_BIN
else
  cargo build --release --quiet
  B=${CARGO_TARGET_DIR:-./target}/release/auvms
fi
rt_secs=${RT_SECS:-60}
ls_secs=${LOCKSTEP_SECS:-500}
port=$((20000 + RANDOM % 20000))
out=$(mktemp -d)
