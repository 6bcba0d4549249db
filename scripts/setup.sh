#!/usr/bin/env bash
# Set up tmd_torque on a fresh clone (PyPI-wheel path, no system ROS needed):
#   1. a virtual environment in .venv with the pinned requirements (ROS 2 Jazzy wheels, torch CPU,
#      MuJoCo, Pinocchio, ...), whose bin/activate also makes it the ament and CMake prefix
#      (scripts/venv_hook.sh: activating it is then enough for `colcon build` in a workspace),
#   2. colcon build of the interface packages (msg_defs/: tmd_torque_msgs; third_party/tf2_msgs:
#      tf2_msgs, which has no wheel; rosidl C + Python typesupport) and of the ament_python
#      package tmd_torque (ros_package/) into install/ (the packages: colcon_defaults.yaml).
# Idempotent: each step is skipped when the hash of its inputs matches the last successful run.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${TMD_VENV:-$ROOT/.venv}"
PYTHON="${PYTHON:-python3}"
PIP_VERSION="26.3"
cd "$ROOT"

log() { printf '[setup %s] %s\n' "$(date +%H:%M:%S)" "$*"; }
hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

# -- 1. virtual environment ------------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
  log "creating virtual environment $VENV"
  "$PYTHON" -m venv "$VENV"
fi
req_hash="$(hash_of requirements/*.txt)"
if [ "$(cat "$VENV/.tmd_requirements.sha256" 2>/dev/null)" != "$req_hash" ]; then
  log "installing requirements (pinned in requirements/constraints.txt)"
  "$VENV/bin/python" -m pip install --quiet --upgrade "pip==$PIP_VERSION"
  "$VENV/bin/python" -m pip install --quiet --progress-bar off \
    -r requirements/requirements.txt -c requirements/constraints.txt
  echo "$req_hash" > "$VENV/.tmd_requirements.sha256"
else
  log "requirements up to date"
fi
# activating the venv sets AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH (a workspace build needs both)
bash "$ROOT/scripts/venv_hook.sh" "$VENV"

# -- 2. colcon build (interfaces + package) --------------------------------------------------
src_hash="$(cd "$ROOT" && { find msg_defs third_party ros_package colcon.pkg colcon_defaults.yaml setup.py setup.cfg \
  package.xml resource config launch grasps urdf \
  -type f -print0 | sort -z | xargs -0 sha256sum; } | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$ROOT/install/.tmd_build.sha256" 2>/dev/null)" != "$src_hash" ] \
    || [ ! -f "$ROOT/install/setup.bash" ]; then
  log "colcon build (tmd_torque_msgs, tf2_msgs, tmd_torque)"
  export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
  unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
  # --symlink-install: the Python package is installed in develop mode, so edits to tmd_torque/
  # take effect without a rebuild; console scripts land in install/tmd_torque/lib/tmd_torque/.
  "$VENV/bin/colcon" build --symlink-install \
    --event-handlers console_cohesion- summary+ \
    --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF
  echo "$src_hash" > "$ROOT/install/.tmd_build.sha256"
else
  log "build up to date"
fi
log "ready: run commands with scripts/tmd <command> (it sets up the environment)"
