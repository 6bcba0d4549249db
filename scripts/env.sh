# Source this file (bash) to use the tmd_torque workspace: the venv (ROS 2 wheels, torch, MuJoCo,
# Pinocchio) is the underlay ament prefix, install/ the overlay with tmd_torque_msgs and tmd_torque.
_tmd_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_tmd_venv="${TMD_VENV:-$_tmd_root/.venv}"
# shellcheck disable=SC1091
source "$_tmd_venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in  # bin/activate may have added it (scripts/venv_hook.sh)
  *":$_tmd_venv:"*) ;;
  *) export AMENT_PREFIX_PATH="$_tmd_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
# shellcheck disable=SC1091
source "$_tmd_root/install/setup.bash"
# The package's executables (what `ros2 run tmd_torque <exe>` runs) on PATH for convenience.
export PATH="$_tmd_root/install/tmd_torque/lib/tmd_torque:$PATH"
# Never export _ROS_WHEELS_BOOTSTRAP_COMPLETE: rclpy's re-exec sets LD_LIBRARY_PATH itself.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
# Latency-critical processes: one BLAS/OpenMP thread (see shared/ENVIRONMENT.md).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
export MKL_NUM_THREADS="${MKL_NUM_THREADS:-1}"
export PYTHONDONTWRITEBYTECODE=1
unset _tmd_root _tmd_venv
