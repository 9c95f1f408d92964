#!/usr/bin/env bash
# Reproduce the paper's Table 1 and figures with the headless batch simulator.
#
#   scripts/demo.sh [OUT_DIR]      (default: out/table1 in the repo root)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CONSENSUS_VENV:-$ROOT/.venv}"
OUT="${1:-$ROOT/out/table1}"

bash "$ROOT/scripts/bootstrap.sh"

unset PYTHONPATH _ROS_WHEELS_BOOTSTRAP_COMPLETE
export AMENT_PREFIX_PATH="$VENV"
export MPLBACKEND=Agg

mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
echo "[demo] python -m consensus_sim reproduce --out $OUT"
"$VENV/bin/python" -m consensus_sim reproduce --out "$OUT"

echo "[demo] results in $OUT:"
find "$OUT" -maxdepth 2 -type f \( -name '*.png' -o -name '*.pdf' -o -name '*.svg' \
    -o -name '*.md' -o -name '*.csv' -o -name '*.json' -o -name '*.txt' \) | sort | sed 's/^/  /'
