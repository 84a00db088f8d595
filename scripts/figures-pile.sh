#!/usr/bin/env bash
# The pile-cleaning figures of the README ("Cleaning a pile"): N = 3, 60 s, the raster over the
# default patch, on the built-in sea, the shared synthetic sea and the causal Morro Bay series,
# in calm water, and with and without the free tool rotation. About a second of computing
# after the build. Run from the workspace root:
#
#   scripts/figures-pile.sh            # builds with `cargo run --release`
#   AUVMS=target/release/auvms scripts/figures-pile.sh
set -euo pipefail
cd "$(dirname "$0")/.."
AUVMS=${AUVMS:-"cargo run --release --quiet --"}
SHARED=${SHARED:-../shared/data}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '[disturbance]\namplitude_scale = 0.0\n' > "$tmp/calm.toml"
printf '[task]\nfree_rotation = false\n' > "$tmp/fixed.toml"
printf '[task]\nmanipulability_weight = 0.0\n' > "$tmp/adrift.toml"
printf '[task]\nmanipulability_weight = 0.0\njoint_centring_weight = 100.0\n' > "$tmp/centring.toml"
sweep() { $AUVMS sweep --task pile-raster --horizons 3 "$@" | grep '^|'; }
echo "## Calm water (amplitude_scale = 0)"
sweep --config "$tmp/calm.toml" --predictors none
echo
echo "## The built-in sea"
sweep
for f in synthetic-sea-seed1.csv morro-bay-small-vehicle-causal.csv; do
  echo
  echo "## $f"
  sweep --motion "$SHARED/$f"
done
echo
echo "## The free tool rotation, built-in sea (rows: free with the manipulability reward, fixed"
echo "## rotation, free with nothing spending it, free with joint centring instead)"
for c in default fixed adrift centring; do
  if [ "$c" = default ]; then sweep --predictors rls16,oracle; else sweep --config "$tmp/$c.toml" --predictors rls16,oracle; fi
done
