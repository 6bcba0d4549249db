#!/usr/bin/env bash
# Make activating the virtual environment enough to build a ROS 2 workspace on the PyPI-wheel path:
# the venv is the ament and CMake prefix of the ROS 2 wheels (as /opt/ros/jazzy is with apt), so
# `colcon build` needs AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH to name it. Appends a block to
# <venv>/bin/activate (bash/zsh) that adds the venv to both when it is not on them already.
# Idempotent: the block is written once (scripts/setup.sh runs this on every setup).
#   scripts/venv_hook.sh <venv>
set -euo pipefail
venv="${1:?usage: venv_hook.sh <venv>}"
activate="$venv/bin/activate"
[ -f "$activate" ] || { echo "venv_hook: no $activate" >&2; exit 1; }
begin="# >>> tmd_torque: the venv is the ament and CMake prefix (scripts/venv_hook.sh) >>>"
grep -qxF "$begin" "$activate" && exit 0
cat >> "$activate" <<'BLOCK'
# >>> tmd_torque: the venv is the ament and CMake prefix (scripts/venv_hook.sh) >>>
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
case ":${CMAKE_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;;
esac
# <<< tmd_torque <<<
BLOCK
