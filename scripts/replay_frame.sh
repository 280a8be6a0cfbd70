#!/usr/bin/env bash
# Draws docs/images/replay_frame.png: the last top-down frame of a short warehouse episode
# (semantic mode, 4 robots, ideal perception, seed 0). Usage: bash scripts/replay_frame.sh [STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-120}"
run_dir="$(mktemp -d)/warehouse"
testbed run warehouse --mode semantic --robots 4 --seed 0 --perception ideal --steps "$steps" \
  --no-plot --out "$run_dir" >/dev/null
testbed replay "$run_dir" --frame-png docs/images/replay_frame.png
rm -rf "$(dirname "$run_dir")"
