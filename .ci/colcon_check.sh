#!/usr/bin/env bash
# colcon check: the package builds with `colcon build` (ament_python) from a copy of the working
# tree, installs what a ROS 2 user expects, and a built entry point runs and publishes.
#   .ci/colcon_check.sh [REPO_ROOT]      (default: the repo this script is in)
# Uses REPO_ROOT/.venv (its python and its colcon, from requirements-test.txt) and a temporary
# workspace; touches nothing in the repo. One PASS/FAIL line per check; exits non-zero if any fails.
# FJM_CHECK_DOMAIN_ID sets the ROS domain of the run test; FJM_KEEP_WS=1 keeps the workspace.
set -euo pipefail

ROOT=$(cd "${1:-$(dirname "$0")/..}" && pwd)
PY=$ROOT/.venv/bin/python
PKG=fjm_control

failures=0
pass() { echo "PASS: $*"; }
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
check() {  # check DESCRIPTION COMMAND...
    local what=$1
    shift
    if "$@"; then pass "$what"; else fail "$what"; fi
}

if [ ! -x "$PY" ] || [ ! -x "$ROOT/.venv/bin/colcon" ]; then
    echo "FAIL: $ROOT/.venv/bin/python and colcon (./dev test installs requirements-test.txt)"
    exit 1
fi

# The executables, from the one node table, and the paper's schemes, from their records.
GRAPH="$ROOT/fjm_control/core/graph.py"
EXE_NAMES=$("$PY" -c 'import runpy, sys; print(*runpy.run_path(sys.argv[1])["EXECUTABLES"])' "$GRAPH")
SCHEME_NAMES=$(PYTHONPATH="$ROOT" "$PY" -c 'from fjm_control.core.schemes import PAPER; print(*PAPER)')
if [ -z "$EXE_NAMES" ] || [ -z "$SCHEME_NAMES" ]; then
    echo "FAIL: no executables or no schemes read from $ROOT/fjm_control/core"
    exit 1
fi
read -r -a EXES <<< "fjm $EXE_NAMES"
read -r -a SCHEMES <<< "$SCHEME_NAMES"

WS=$(mktemp -d "${TMPDIR:-/tmp}/fjm_colcon_ws.XXXXXX")
SIM_PID=
cleanup() {
    if [ -n "$SIM_PID" ] && kill -0 "$SIM_PID" 2>/dev/null; then
        kill -KILL "$SIM_PID" 2>/dev/null || true
    fi
    if [ -z "${FJM_KEEP_WS:-}" ]; then rm -rf "$WS"; else echo "workspace kept: $WS"; fi
}
trap cleanup EXIT
start=$(date +%s.%N)

# 1. A copy of the working tree (uncommitted changes included), less what .gitignore lists.
mkdir -p "$WS/src/$PKG"
tar -C "$ROOT" -c \
    --exclude=./.git --exclude=./.venv --exclude=./build --exclude=./install --exclude=./log \
    --exclude=./out --exclude='*.egg-info' --exclude=__pycache__ --exclude='*.pyc' \
    --exclude=./.pytest_cache --exclude=./.hypothesis . | tar -C "$WS/src/$PKG" -x

# 2. colcon build with the venv's python and colcon.
build_ok=0
(
    cd "$WS"
    export PATH="$ROOT/.venv/bin:$PATH"
    unset AMENT_PREFIX_PATH COLCON_PREFIX_PATH PYTHONPATH
    colcon --log-base log build --base-paths src --build-base build --install-base install \
        > "$WS/build.log" 2>&1
) && build_ok=1
if [ "$build_ok" = 1 ]; then
    versions=$("$PY" -c 'import importlib.metadata as m
print(", ".join(f"{d} {m.version(d)}" for d in ("colcon-core", "colcon-ros", "setuptools")))')
    pass "colcon build ($versions)"
else
    fail "colcon build (last lines of its output follow)"
    tail -30 "$WS/build.log" | sed 's/^/    /'
    exit 1
fi

# 3. The installed layout.
P=$WS/install/$PKG
for exe in "${EXES[@]}"; do
    check "installed executable lib/$PKG/$exe" test -x "$P/lib/$PKG/$exe"
done
check "ament index marker share/ament_index/resource_index/packages/$PKG" \
    test -f "$P/share/ament_index/resource_index/packages/$PKG"
check "share/$PKG/package.xml" test -f "$P/share/$PKG/package.xml"
for s in "${SCHEMES[@]}"; do
    check "share/$PKG/config/$s.yaml" test -f "$P/share/$PKG/config/$s.yaml"
    check "share/$PKG/launch/$s.launch.py" test -f "$P/share/$PKG/launch/$s.launch.py"
done
listed() { (cd "$1" && ls config/*.yaml launch/*.launch.py 2>/dev/null | sort); }
check "every config/*.yaml and launch/*.launch.py of the source is installed" \
    test "$(listed "$WS/src/$PKG")" = "$(listed "$P/share/$PKG")"

# 4. The built plant_sim (from the install space, not the venv's editable copy) publishes.
cd "$WS"  # not the repo: `python -c` puts the current directory first on sys.path
set +u
export COLCON_CURRENT_PREFIX=$WS/install
# shellcheck disable=SC1091
. "$WS/install/local_setup.sh"
unset COLCON_CURRENT_PREFIX
set -u
export ROS_DOMAIN_ID=${FJM_CHECK_DOMAIN_ID:-$((1 + $$ % 101))} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    ROS_LOG_DIR=$WS/ros_log PYTHONUNBUFFERED=1
# A node name of its own: samples of any other plant on this domain don't count.
export FJM_CHECK_NODE=plant_sim_colcon_check_$$
site=$P/lib/$("$PY" -c 'import sys; print("python%d.%d" % sys.version_info[:2])')/site-packages
check "the installed copy is the one imported (fjm_plant_sim from install/, not the repo)" \
    test "$("$PY" -c 'import fjm_plant_sim.nodes.plant_sim as m; print(m.__file__)')" = "$site/fjm_plant_sim/nodes/plant_sim.py"

"$P/lib/$PKG/plant_sim" --ros-args -r "__node:=$FJM_CHECK_NODE" > "$WS/plant_sim.log" 2>&1 &
SIM_PID=$!
if timeout -s INT 25 "$PY" - > "$WS/listener.log" 2>&1 <<'PYEOF'
# Counts only the samples whose publisher is the started plant_sim (matched by endpoint gid).
import os
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

TOPIC, WANT, N = "/fjm/joint_states", os.environ["FJM_CHECK_NODE"], 50
rclpy.init()
node = rclpy.create_node("fjm_colcon_check")
got = []  # (message, publisher gid)
node.create_subscription(JointState, TOPIC, lambda m, info: got.append((m, bytes(info["publisher_gid"]["data"]))),
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
ours, mine = set(), []
deadline = time.monotonic() + 20.0
try:
    while time.monotonic() < deadline and len(mine) < N:
        rclpy.spin_once(node, timeout_sec=0.1)
        ours |= {bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic(TOPIC) if i.node_name == WANT}
        mine = [m for m, gid in got if gid in ours]
finally:
    node.destroy_node()
    rclpy.try_shutdown()
if len(mine) < N:
    print(f"{len(mine)} JointState messages from {WANT} in 20 s ({len(got)} from any publisher)")
    sys.exit(1)
m = mine[-1]
if list(m.name) != ["hub", "deflection"] or len(m.position) != 2 or len(m.velocity) != 2:
    print(f"unexpected JointState: names {list(m.name)}, {len(m.position)} positions, {len(m.velocity)} velocities")
    sys.exit(1)
print(f"{len(mine)} JointState messages from {WANT}, names {list(m.name)}")
PYEOF
then
    pass "plant_sim publishes sensor_msgs/JointState on /fjm/joint_states ($(tail -1 "$WS/listener.log"))"
else
    fail "plant_sim publishes sensor_msgs/JointState on /fjm/joint_states"
    tail -15 "$WS/listener.log" | sed 's/^/    listener: /'
    tail -15 "$WS/plant_sim.log" | sed 's/^/    plant_sim: /'
fi

if kill -0 "$SIM_PID" 2>/dev/null; then
    kill -INT "$SIM_PID"
    for _ in $(seq 100); do
        kill -0 "$SIM_PID" 2>/dev/null || break
        sleep 0.1
    done
    if kill -0 "$SIM_PID" 2>/dev/null; then
        fail "plant_sim exits within 10 s of SIGINT (killed)"
        kill -KILL "$SIM_PID" 2>/dev/null || true
        wait "$SIM_PID" 2>/dev/null || true
    else
        rc=0
        wait "$SIM_PID" || rc=$?
        check "plant_sim exits cleanly on SIGINT (exit code $rc)" test "$rc" -eq 0
    fi
else
    rc=0
    wait "$SIM_PID" || rc=$?
    fail "plant_sim still running when stopped (it had already exited, code $rc)"
    tail -15 "$WS/plant_sim.log" | sed 's/^/    plant_sim: /'
fi
SIM_PID=

elapsed=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
if [ "$failures" -eq 0 ]; then
    echo "colcon check: all checks passed in ${elapsed} s"
else
    echo "colcon check: $failures check(s) failed in ${elapsed} s"
    exit 1
fi
