#!/usr/bin/env bash
# The main job: six simulated robots reach consensus over real DDS.
#
#   scripts/demo.sh [OUT_DIR] [run_six_agents.sh options...]
#
# Sets everything up (scripts/bootstrap.sh), then starts the simulator node and
# six agent nodes as separate processes talking over Fast DDS, in lock-step
# (deterministic, faster than real time), on the paper's case B with 5 % of
# the arena without radio and back-tracking agents.  It prints the outcome and
# writes into OUT_DIR (default out/six_agents): trajectories.png,
# distance.png, summary.json, trajectory.csv, timing.json and logs/.
#
# The paper's whole Table 1 (batch simulator, no ROS) is one command away:
#   .venv/bin/consensus-batch reproduce --out out/table1
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${1:-$ROOT/out/six_agents}"
shift || true

bash "$ROOT/scripts/bootstrap.sh"
bash "$ROOT/scripts/run_six_agents.sh" case_b_5pct --behaviour backtracking --lockstep \
    --out "$OUT" "$@"

echo
echo "[demo] open $OUT/trajectories.png and $OUT/distance.png to see the run."
echo "[demo] Table 1 of the paper: $ROOT/.venv/bin/consensus-batch reproduce --out $ROOT/out/table1"
