#!/usr/bin/env bash
# The main job on the built-in default: generate the gtm-like model set, build the reduced
# aligned grid, write the report.  Everything goes to out/ (override with OUT=...).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash scripts/setup.sh
out="${OUT:-$here/out}"
mkdir -p "$out"
lpv="$here/.venv/bin/lpv-grid"
"$lpv" generate --preset gtm-like -o "$out/models.npz"
"$lpv" build "$out/models.npz" --norm h2 --criterion interpolation --energy 0.9 \
  -o "$out/grid.npz" --json "$out/summary.json"
"$lpv" report "$out/models.npz" "$out/grid.npz" -o "$out/report"
echo "[demo] done: $out/report/index.html" >&2
