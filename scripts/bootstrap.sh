#!/usr/bin/env bash
# Create or refresh the project's Python environment: .venv in the repo root.
#
#   scripts/bootstrap.sh [--force]
#
# Idempotent: a stamp file in the venv records a hash of requirements.txt,
# setup.py, setup.cfg, package.xml and this script (plus the interpreter and
# the repo path); when nothing changed, it returns at once. --force reinstalls.
#
# Steps: pick python3.11 (else python3.12 or python3, >= 3.10; or $PYTHON),
# create the venv, `pip install -r requirements.txt` (ROS 2 Jazzy rclpy with
# Fast DDS and the message packages come as wheels), then an editable install
# of this package (`pip install --no-build-isolation -e .`, PEP 660: source
# edits take effect at once; console scripts land in .venv/bin). Editable
# installs skip data_files, so the ament index entry, share/consensus_agent
# (symlinks to package.xml, config/ and scripts/) and lib/consensus_agent/<exe>
# are laid into the venv by hand, as `colcon build --symlink-install` would:
# with AMENT_PREFIX_PATH=.venv, get_package_share_directory('consensus_agent')
# and get_package_prefix() + lib/consensus_agent/<exe> resolve as under ROS.
#
# Environment: PYTHON (interpreter to build the venv with), CONSENSUS_VENV
# (venv location, default <repo>/.venv).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CONSENSUS_VENV:-$ROOT/.venv}"
STAMP="$VENV/.bootstrap-stamp"
FORCE=0

for arg in "$@"; do
    case "$arg" in
        --force) FORCE=1 ;;
        -h|--help) sed -n '2,22p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "bootstrap: unknown argument: $arg" >&2; exit 2 ;;
    esac
done

log() { echo "[bootstrap] $*"; }
die() { echo "[bootstrap] error: $*" >&2; exit 1; }

# A variable from another venv's ROS wheels would stop this venv's python from
# setting up its library path.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE PYTHONHOME || true

python_ok() {
    # True when "$1" is a Python >= 3.10 with a working venv module.
    "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)' 2>/dev/null
}

pick_python() {
    local candidate
    if [ -n "${PYTHON:-}" ]; then
        python_ok "$PYTHON" || die "PYTHON=$PYTHON is not a Python >= 3.10"
        echo "$PYTHON"
        return
    fi
    for candidate in python3.11 python3.12 python3; do
        if command -v "$candidate" >/dev/null 2>&1 && python_ok "$candidate"; then
            command -v "$candidate"
            return
        fi
    done
    die "no Python >= 3.10 found (tried python3.11, python3.12, python3);" \
        "install one (Debian: apt-get install python3 python3-venv) or set PYTHON"
}

# One bootstrap at a time (test runs started in parallel share the venv).
mkdir -p "$(dirname "$VENV")"
if command -v flock >/dev/null 2>&1; then
    exec 9>"$VENV.lock"
    flock 9
fi

# 1. The venv.
# A venv copied or moved from elsewhere has scripts that point at the old place:
# make it anew.
if [ -x "$VENV/bin/python" ] && python_ok "$VENV/bin/python" \
        && { [ ! -f "$VENV/.bootstrap-path" ] || [ "$(cat "$VENV/.bootstrap-path")" = "$VENV" ]; }; then
    :
else
    BASE_PY="$(pick_python)"
    "$BASE_PY" -c 'import ensurepip, venv' 2>/dev/null \
        || die "$BASE_PY has no venv/ensurepip module" \
               "(Debian: apt-get install python3-venv, or python3.11-venv)"
    log "creating $VENV with $BASE_PY ($("$BASE_PY" --version 2>&1))"
    rm -f "$STAMP"
    "$BASE_PY" -m venv --clear "$VENV"
    echo "$VENV" > "$VENV/.bootstrap-path"
fi
VPY="$VENV/bin/python"

# 2. Up to date?
want="$("$VPY" - "$ROOT" "$VENV" <<'PY'
import hashlib
import os
import sys

root, venv = sys.argv[1], sys.argv[2]
digest = hashlib.sha256()
digest.update(('%s\n%s\n%s\n' % (sys.version, root, venv)).encode())
for name in ('requirements.txt', 'setup.py', 'setup.cfg', 'package.xml',
             os.path.join('scripts', 'bootstrap.sh')):
    digest.update(name.encode() + b'\0')
    with open(os.path.join(root, name), 'rb') as f:
        digest.update(f.read())
print(digest.hexdigest())
PY
)"
if [ "$FORCE" = 0 ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
    log "$VENV is up to date (requirements and packaging unchanged)"
    exit 0
fi

start=$SECONDS
export PIP_DISABLE_PIP_VERSION_CHECK=1
pip_install() { "$VPY" -m pip install --quiet --progress-bar off "$@"; }

# 3. Dependencies.
log "installing requirements.txt into $VENV ($("$VPY" --version 2>&1))"
pip_install -r "$ROOT/requirements.txt"

# 4. This package, editable, built with the venv's own setuptools (no download).
log "installing consensus_agent (editable) from $ROOT"
pip_install --no-build-isolation -e "$ROOT"

# 5. ament index entry, share/ and lib/consensus_agent/ in the venv prefix.
log "laying out share/consensus_agent and lib/consensus_agent in $VENV"
index="$VENV/share/ament_index/resource_index/packages"
share="$VENV/share/consensus_agent"
libexec="$VENV/lib/consensus_agent"
mkdir -p "$index" "$share" "$libexec"
cp "$ROOT/resource/consensus_agent" "$index/consensus_agent"
for item in package.xml config scripts; do
    rm -rf "${share:?}/$item"
    if [ -e "$ROOT/$item" ]; then
        ln -s "$ROOT/$item" "$share/$item"
    fi
done
rm -f "$libexec"/*
for exe in $("$VPY" - <<'PY'
from importlib.metadata import distribution

for entry in distribution('consensus_agent').entry_points:
    if entry.group == 'console_scripts':
        print(entry.name)
PY
); do
    ln -s "../../bin/$exe" "$libexec/$exe"
done
# Keep colcon's package crawl and ament_flake8's directory walk out of the venv.
touch "$VENV/COLCON_IGNORE" "$VENV/AMENT_IGNORE"

# 6. Check that what the project needs imports.
log "checking imports"
"$VPY" -m pip check >/dev/null || log "warning: 'pip check' reports conflicts (see: $VPY -m pip check)"
"$VPY" -c 'import rclpy, geometry_msgs.msg, nav_msgs.msg, sensor_msgs.msg, visualization_msgs.msg
import rosgraph_msgs.msg, numpy, yaml, matplotlib, pytest, ament_flake8.main, ament_pep257.main
import colcon_core, consensus_agent' \
    || die "the environment in $VENV is incomplete (imports failed); run again with --force"

echo "$VENV" > "$VENV/.bootstrap-path"
echo "$want" > "$STAMP"
log "done in $((SECONDS - start)) s: $VENV"
