#!/usr/bin/env bash
# The paper's hardware experiment (section 7) against driver-faithful bases.
#
#   scripts/run_hardware_demo.sh [--zones] [--behaviour B] [--out DIR] [--timeout S]
#                                [--start-timeout S]
#
#   --zones         hardware_three_robots_zones (two no-comm zones) instead of
#                   hardware_three_robots
#   --behaviour B   backtracking (default: the scenario's), history, ...
#   --out DIR       results (default out/hardware_demo_<scenario>_<behaviour>):
#                   DIR/summary.json and DIR/trajectory.csv in the batch
#                   format, from the ground truth; DIR/odometry.csv (where each
#                   robot's odometry put it); DIR/hardware_demo.png (the ideal
#                   batch simulation beside this run: paths and distance from
#                   the origin against time, with each robot's odometry drift);
#                   one log per process in DIR/logs/
#   --timeout S     stop everything after S seconds of wall time (default 300)
#   --start-timeout S
#                   give up when the agents have not all come up within S
#                   seconds (default 90); an agent that never wrote a line of
#                   its own is asked for its Python stack (shown, and in its log)
#
# Robot 1 is a PatrolBot behind the simulator's rosaria2 (cmd_vel, odom in
# robot1/odom, lms2xx_1_laserscan, motors_state, enable/disable_motors),
# robots 2 and 3 BeagleBone robots without a laser (odom in their own odom
# frame, drifting): the simulator node's base models (robots.base of the
# scenario). Each agent is a process of its own started by
# scripts/run_robot_agent.sh with the real-robot settings (free-running on the
# wall clock, use_sim_time false, odom, lms2xx_1_laserscan, no second flip,
# pose_source auto; robots 2 and 3 use_laser false from the scenario).
#
# The run ends at consensus (the simulator's settling rule), at the scenario's
# step limit or at the time limit. Exit status: 0 when the run ended and the
# robots reached consensus, 3 when they did not, 1 when a process failed, 2 on
# bad options, 124 on the time limit, 130/143 on Ctrl-C/SIGTERM. On every exit
# each process started here is stopped by PID: SIGINT (agents publish a zero
# cmd_vel, the simulator writes its results), then SIGKILL after a grace
# period. Environment: ROS_DOMAIN_ID (default: random in 100..200),
# ROS_AUTOMATIC_DISCOVERY_RANGE (default LOCALHOST), CONSENSUS_VENV.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CONSENSUS_VENV:-$ROOT/.venv}"
GRACE=5

usage() { sed -n '2,21p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
die_usage() { echo "run_hardware_demo: $*" >&2; echo "try: $0 --help" >&2; exit 2; }
log() { echo "[run_hardware_demo] $*"; }

SCENARIO=hardware_three_robots
BEHAVIOUR=""
OUT=""
TIMEOUT=300
START_TIMEOUT=90
need_value() { [ "$#" -ge 2 ] && [ -n "$2" ] && [ "${2#-}" = "$2" ] || die_usage "$1 needs a value"; }
while [ "$#" -gt 0 ]; do
    case "$1" in
        -h|--help) usage; exit 0 ;;
        --zones) SCENARIO=hardware_three_robots_zones; shift ;;
        -b|--behaviour) need_value "$@"; BEHAVIOUR="$2"; shift 2 ;;
        --behaviour=*) BEHAVIOUR="${1#*=}"; shift ;;
        --out) need_value "$@"; OUT="$2"; shift 2 ;;
        --out=*) OUT="${1#*=}"; shift ;;
        --timeout) need_value "$@"; TIMEOUT="$2"; shift 2 ;;
        --timeout=*) TIMEOUT="${1#*=}"; shift ;;
        --start-timeout) need_value "$@"; START_TIMEOUT="$2"; shift 2 ;;
        --start-timeout=*) START_TIMEOUT="${1#*=}"; shift ;;
        *) die_usage "unknown argument: $1" ;;
    esac
done
[[ "$TIMEOUT" =~ ^[0-9]+$ ]] && [ "$TIMEOUT" -gt 0 ] \
    || die_usage "--timeout: expected a whole number of seconds > 0, got $TIMEOUT"
[[ "$START_TIMEOUT" =~ ^[0-9]+$ ]] && [ "$START_TIMEOUT" -gt 0 ] \
    || die_usage "--start-timeout: expected a whole number of seconds > 0, got $START_TIMEOUT"

# --- environment --------------------------------------------------------------
if [ -z "${AMENT_PREFIX_PATH:-}" ] && [ -x "$VENV/bin/python" ]; then
    unset PYTHONPATH _ROS_WHEELS_BOOTSTRAP_COMPLETE
    export AMENT_PREFIX_PATH="$VENV"
fi
if [ -x "$VENV/bin/python" ]; then PY="$VENV/bin/python"; else PY="$(command -v python3)"; fi
if [ -z "${ROS_DOMAIN_ID:-}" ]; then export ROS_DOMAIN_ID=$((100 + RANDOM % 101)); fi
if [ -z "${ROS_LOCALHOST_ONLY:-}" ]; then
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
fi
export PYTHONUNBUFFERED=1 MPLBACKEND="${MPLBACKEND:-Agg}"

if ! info="$("$PY" -c 'import sys
from consensus_agent.behaviours import BEHAVIOURS
from consensus_agent.scenario_loader import load_scenario
if sys.argv[2] and sys.argv[2] not in BEHAVIOURS:
    sys.exit("--behaviour: expected one of %s, got %s" % (", ".join(BEHAVIOURS), sys.argv[2]))
s = load_scenario(sys.argv[1])
print(" ".join(str(r.id) for r in s.robots)); print(s.behaviour)' "$SCENARIO" "$BEHAVIOUR")"; then
    echo "run_hardware_demo: bad behaviour or scenario (see above)" >&2
    exit 2
fi
IDS=( $(sed -n 1p <<<"$info") )
BEHAVIOUR="${BEHAVIOUR:-$(sed -n 2p <<<"$info")}"
OUT="${OUT:-out/hardware_demo_${SCENARIO}_${BEHAVIOUR}}"
mkdir -p "$OUT/logs"
OUT="$(cd "$OUT" && pwd)"
LOGS="$OUT/logs"
rm -f "$OUT/summary.json" "$OUT/trajectory.csv" "$OUT/odometry.csv" "$OUT/hardware_demo.png"

if prefix="$("$PY" -c 'from ament_index_python.packages import get_package_prefix
print(get_package_prefix("consensus_agent"))' 2>/dev/null)" \
        && [ -x "$prefix/lib/consensus_agent/sim" ]; then
    SIM_EXE="$prefix/lib/consensus_agent/sim"
elif [ -x "$VENV/bin/sim" ]; then
    SIM_EXE="$VENV/bin/sim"
else
    echo "run_hardware_demo: cannot find the sim executable (run scripts/bootstrap.sh)" >&2
    exit 1
fi
log "ROS_DOMAIN_ID=$ROS_DOMAIN_ID, scenario $SCENARIO, behaviour $BEHAVIOUR, results in $OUT"

# --- processes ---------------------------------------------------------------
PIDS=()
NAMES=()
cleanup() {
    local status=$?
    trap - EXIT INT TERM
    local pid alive=()
    for pid in "${PIDS[@]}"; do
        if kill -0 "$pid" 2>/dev/null; then alive+=("$pid"); kill -INT "$pid" 2>/dev/null || true; fi
    done
    if [ "${#alive[@]}" -gt 0 ]; then
        local waited=0
        while [ "$waited" -lt $((GRACE * 10)) ]; do
            local left=0
            for pid in "${alive[@]}"; do kill -0 "$pid" 2>/dev/null && left=1; done
            [ "$left" = 0 ] && break
            sleep 0.1
            waited=$((waited + 1))
        done
        for pid in "${alive[@]}"; do
            if kill -0 "$pid" 2>/dev/null; then
                log "process $pid did not stop within ${GRACE} s: SIGKILL"
                kill -KILL "$pid" 2>/dev/null || true
            fi
        done
        for pid in "${alive[@]}"; do wait "$pid" 2>/dev/null || true; done
    fi
    exit "$status"
}
trap cleanup EXIT
trap 'log "interrupted"; exit 130' INT
trap 'log "terminated"; exit 143' TERM

start() {
    # start NAME COMMAND...: run COMMAND in the background, log to LOGS/NAME.log.
    local name="$1"
    shift
    "$@" >"$LOGS/$name.log" 2>&1 &
    PIDS+=("$!")
    NAMES+=("$name")
}

report_silent_agents() {
    # An agent that wrote nothing of its own since it started (only its wrapper's
    # line) is stuck on its way up: SIGABRT makes Python's faulthandler write
    # every thread's stack into its log, which is shown here.
    local k pid name
    for k in "${!PIDS[@]}"; do
        pid="${PIDS[$k]}"
        name="${NAMES[$k]}"
        case "$name" in agent*) ;; *) continue ;; esac
        kill -0 "$pid" 2>/dev/null || continue
        if ! grep -qv '^\[run_robot_agent\]' "$LOGS/$name.log" 2>/dev/null; then
            log "$name (pid $pid) wrote nothing since it started: its stack (SIGABRT):"
            kill -ABRT "$pid" 2>/dev/null || true
            sleep 1
            tail -n 40 "$LOGS/$name.log" >&2 || true
        fi
    done
}

"$SIM_EXE" --ros-args -p "scenario:=$SCENARIO" -p "behaviour:=$BEHAVIOUR" -p lockstep:=false \
    -p base_models:=patrolbot,beaglebone,beaglebone -p "out_dir:=$OUT" \
    -p wait_for_fleet_start:=true \
    >"$LOGS/sim.out" 2>"$LOGS/sim.log" &
SIM_PID=$!
PIDS+=("$SIM_PID")
NAMES+=(sim)
for i in "${IDS[@]}"; do
    # The real-robot settings: run_robot_agent.sh's defaults (current rosaria2).
    # PYTHONFAULTHANDLER: an agent stuck on its way up can be asked for its stack.
    start "agent$i" env "SCENARIO=$SCENARIO" PYTHONFAULTHANDLER=1 \
        bash "$ROOT/scripts/run_robot_agent.sh" "$i" -p "behaviour:=$BEHAVIOUR"
done
log "sim (pid $SIM_PID), agents ${IDS[*]} (pids ${PIDS[*]:1}); logs in $LOGS"
# The operator's start: every agent waits for it (run_robot_agent.sh), and the
# simulator's t = 0 is its stamp. fleet_command waits until they all matched.
ids_csv="$(IFS=,; echo "${IDS[*]}")"
start fleet_start "$PY" -m consensus_agent.ros.fleet_command start --delay 2 \
    --ids "$ids_csv" --timeout "$START_TIMEOUT"
FLEET_PID="${PIDS[-1]}"
FLEET_DONE=0

# --- wait ----------------------------------------------------------------------
deadline=$((SECONDS + TIMEOUT))
status=0
while kill -0 "$SIM_PID" 2>/dev/null; do
    if [ "$SECONDS" -ge "$deadline" ]; then
        log "time limit of $TIMEOUT s reached: stopping (the simulator writes what it has)"
        kill -INT "$SIM_PID" 2>/dev/null || true
        wait "$SIM_PID" 2>/dev/null || true
        status=124
        break
    fi
    for k in "${!PIDS[@]}"; do
        pid="${PIDS[$k]}"
        if [ "$pid" = "$FLEET_PID" ]; then
            if [ "$FLEET_DONE" = 0 ] && ! kill -0 "$pid" 2>/dev/null; then
                rc=0
                wait "$pid" 2>/dev/null || rc=$?
                FLEET_DONE=1
                if [ "$rc" != 0 ]; then
                    log "error: the fleet start was not obeyed (status $rc); its log:"
                    tail -n 20 "$LOGS/fleet_start.log" >&2 || true
                    report_silent_agents
                    exit 1
                fi
                log "fleet started: $(tail -n 1 "$LOGS/fleet_start.log")"
            fi
            continue
        fi
        if [ "$pid" != "$SIM_PID" ] && ! kill -0 "$pid" 2>/dev/null; then
            rc=0
            wait "$pid" 2>/dev/null || rc=$?
            log "error: ${NAMES[$k]} (pid $pid) exited with status $rc; its log:"
            tail -n 20 "$LOGS/${NAMES[$k]}.log" >&2 || true
            exit 1
        fi
    done
    sleep 0.2
done
if [ "$status" = 0 ]; then
    wait "$SIM_PID" || status=$?
fi
cat "$LOGS/sim.out"
if [ "$status" != 0 ] && [ "$status" != 124 ]; then
    log "error: the simulator exited with status $status; its log:"
    tail -n 20 "$LOGS/sim.log" >&2 || true
    exit 1
fi
if [ -s "$OUT/summary.json" ]; then
    "$PY" -m consensus_sim.hardware_figure "$OUT" --out "$OUT/hardware_demo.png" \
        | sed 's/^/[run_hardware_demo] /'
    reached="$("$PY" -c 'import json, sys
print(json.load(open(sys.argv[1]))["outcome"]["reached"])' "$OUT/summary.json")"
    if [ "$status" = 0 ] && [ "$reached" != True ]; then status=3; fi
fi
log "done: $OUT/summary.json, $OUT/trajectory.csv, $OUT/odometry.csv, $OUT/hardware_demo.png"
exit "$status"
