#!/usr/bin/env bash
# Run the test suite in the project's venv.
#
#   scripts/test.sh [pytest args...]      e.g. scripts/test.sh -m "not slow"
#
# Runs on two pytest-xdist workers unless CONSENSUS_TEST_WORKERS=1 (or -n /
# -p no:xdist among the arguments).
# Bootstraps .venv (see scripts/bootstrap.sh), then runs pytest on test/ with
# ROS_PYTHON_CHECK_FIELDS=1 (message fields type-checked), a ROS_DOMAIN_ID of
# its own (random in 100..200 unless set), DDS discovery kept on this host
# (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set) and MPLBACKEND=Agg.
# Exits with pytest's status; "no tests collected" (pytest's 5) is a failure.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CONSENSUS_VENV:-$ROOT/.venv}"

bash "$ROOT/scripts/bootstrap.sh"
# The test-only interface packages (rosaria2's BumperState), cached; where a
# build tool is missing (cmake, a compiler) the test that needs them skips and
# says why, or fails under CONSENSUS_REQUIRE_INTERFACES=1 (as .ci/run sets).
bash "$ROOT/scripts/build_test_interfaces.sh" --install-tools \
    || echo "[test] warning: test/interfaces not built (exit $?); test_bumper_rosaria2 skips" >&2

if [ -n "${PYTHONPATH:-}" ]; then
    echo "[test] note: ignoring PYTHONPATH=$PYTHONPATH (the venv provides ROS 2)" >&2
fi
unset PYTHONPATH _ROS_WHEELS_BOOTSTRAP_COMPLETE
export AMENT_PREFIX_PATH="$VENV"
export ROS_PYTHON_CHECK_FIELDS=1
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((100 + RANDOM % 101))}"
if [ -z "${ROS_LOCALHOST_ONLY:-}" ]; then
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
fi
export MPLBACKEND=Agg
# Tests that need rclpy fail (rather than skip) when it does not import.
export CONSENSUS_REQUIRE_ROS=1
# The compiled-kernel tests fail (rather than skip) when numba does not import.
export CONSENSUS_REQUIRE_NUMBA=1

echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID" \
     "ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-unset}" \
     "ROS_LOCALHOST_ONLY=${ROS_LOCALHOST_ONLY:-unset}" \
     "ROS_PYTHON_CHECK_FIELDS=1 MPLBACKEND=Agg"
# pytest-xdist: CONSENSUS_TEST_WORKERS processes (default 2, this machine's
# cores; 1 runs the suite in one process), the tests of processes over DDS
# kept on one worker, one after the other (test/conftest.py).  Arguments that
# choose the workers themselves (-n N, -p no:xdist) win.
workers="${CONSENSUS_TEST_WORKERS:-2}"
case "$workers" in
    ''|*[!0-9]*) echo "[test] error: CONSENSUS_TEST_WORKERS=$workers is not a count" >&2; exit 2 ;;
esac
chosen=0
for arg in "$@"; do
    case "$arg" in -n|-n*|--numprocesses|--numprocesses=*|no:xdist) chosen=1 ;; esac
done
if [ "$workers" -gt 1 ] && [ "$chosen" -eq 0 ]; then
    set -- -n "$workers" --dist loadgroup "$@"
fi
args=""
if [ "$#" -gt 0 ]; then args="$(printf ' %q' "$@")"; fi
echo "[test] $VENV/bin/python -m pytest$args"

cd "$ROOT"
status=0
"$VENV/bin/python" -m pytest "$@" || status=$?
if [ "$status" -eq 5 ]; then
    echo "[test] error: pytest collected no tests (exit 5); check the test paths and -k/-m" >&2
fi
exit "$status"
