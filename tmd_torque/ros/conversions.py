"""All message <-> numpy conversion of tmd_torque, in one place (the nav2 PyCostmap2D pattern).

Every function validates its input and raises ``ConversionError`` (a ``ValueError``) with a clear
message; a caller that catches it has changed nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from tmd_torque_msgs.msg import GraspState, GravityRamp, JointTorques


class ConversionError(ValueError):
    """A message that cannot be turned into valid arrays."""


def stamp_to_s(stamp: TimeMsg) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def s_to_stamp(t_s: float) -> TimeMsg:
    """seconds -> builtin_interfaces/Time."""
    if not math.isfinite(t_s) or t_s < 0.0:
        raise ConversionError(f"time must be finite and >= 0, got {t_s}")
    sec = int(math.floor(t_s))
    nanosec = int(round((t_s - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return TimeMsg(sec=sec, nanosec=nanosec)


def check_age(stamp: TimeMsg, now_s: float, max_age_s: float, what: str) -> float:
    """Age (s) of a stamped message; raises if unstamped, older than max_age_s or from the future
    by more than max_age_s (a clock mismatch)."""
    if stamp.sec == 0 and stamp.nanosec == 0:
        raise ConversionError(f"{what}: header.stamp is zero (unstamped message)")
    age = now_s - stamp_to_s(stamp)
    if age > max_age_s:
        raise ConversionError(f"{what}: stale, {age * 1e3:.1f} ms old > {max_age_s * 1e3:.1f} ms")
    if age < -max_age_s:
        raise ConversionError(
            f"{what}: stamped {-age * 1e3:.1f} ms in the future (clock mismatch?)")
    return age


def _index_by_name(names: Sequence[str], wanted: Sequence[str], what: str,
                   allow_extra: bool) -> np.ndarray:
    names = list(names)
    if len(set(names)) != len(names):
        raise ConversionError(f"{what}: duplicate joint names {names}")
    position = {n: i for i, n in enumerate(names)}
    missing = [n for n in wanted if n not in position]
    if missing:
        raise ConversionError(f"{what}: missing joints {missing}")
    if not allow_extra:
        unknown = [n for n in names if n not in set(wanted)]
        if unknown:
            raise ConversionError(f"{what}: unknown joints {unknown}")
    return np.array([position[n] for n in wanted], dtype=int)


def _finite_array(values, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ConversionError(f"{what}: expected {n} values, got {arr.shape[0] if arr.ndim else 0}")
    if not np.all(np.isfinite(arr)):
        raise ConversionError(f"{what}: contains NaN or inf")
    return arr


def joint_state_positions(msg: JointState, joint_names: Sequence[str]) -> np.ndarray:
    """sensor_msgs/JointState -> positions (rad) of ``joint_names``, in that order.

    Extra joints in the message (e.g. the coupled distal joints) are ignored; missing joints,
    duplicates, a position array whose length differs from ``name`` or non-finite values raise.
    """
    if len(msg.position) != len(msg.name):
        raise ConversionError(
            f"joint_states: {len(msg.name)} names but {len(msg.position)} positions")
    idx = _index_by_name(msg.name, joint_names, "joint_states", allow_extra=True)
    q = np.asarray(msg.position, dtype=float)[idx]
    if not np.all(np.isfinite(q)):
        raise ConversionError("joint_states: position contains NaN or inf")
    return q


def joint_torques_array(msg: JointTorques, joint_names: Sequence[str]) -> np.ndarray:
    """tmd_torque_msgs/JointTorques -> torques (N m) of ``joint_names``, in that order.

    Unknown, missing or duplicate joint names, a length mismatch or non-finite values raise.
    """
    tau = _finite_array(msg.effort_nm, len(msg.joint_names), "torques.effort_nm")
    idx = _index_by_name(msg.joint_names, joint_names, "torques", allow_extra=False)
    if not math.isfinite(msg.f_g_n) or msg.f_g_n < 0.0:
        raise ConversionError(f"torques.f_g_n must be finite and >= 0, got {msg.f_g_n}")
    return tau[idx]


def make_joint_torques(joint_names: Sequence[str], tau_nm, *, stamp: TimeMsg, f_g_n: float,
                       predictor: str, compute_time_s: float, clamped: bool) -> JointTorques:
    """numpy torques -> tmd_torque_msgs/JointTorques."""
    tau = _finite_array(tau_nm, len(joint_names), "tau_nm")
    msg = JointTorques()
    msg.header.stamp = stamp
    msg.joint_names = list(joint_names)
    msg.effort_nm = tau.tolist()
    msg.f_g_n = float(f_g_n)
    msg.predictor = predictor
    msg.compute_time_s = float(compute_time_s)
    msg.clamped = bool(clamped)
    return msg


def position_commands(q_d_rad, joint_names: Sequence[str]) -> Float64MultiArray:
    """Desired positions -> std_msgs/Float64MultiArray as a ros2_control forward position
    controller takes them (one value per joint, in the controller's joint order; the layout's
    single dimension is labelled ``joints``)."""
    q_d = _finite_array(q_d_rad, len(joint_names), "q_d_rad")
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="joints", size=len(joint_names),
                                          stride=len(joint_names))]
    msg.data = q_d.tolist()
    return msg


def commands_array(msg: Float64MultiArray, n: int) -> np.ndarray:
    """std_msgs/Float64MultiArray from a position controller topic -> (n,) array, validated."""
    return _finite_array(msg.data, n, "commands.data")


def pose_to_arrays(pose) -> tuple[np.ndarray, np.ndarray]:
    """geometry_msgs/Pose -> (position (3,) m, quaternion (4,) x y z w), validated: finite values
    and a unit quaternion (|q| within 1e-3 of 1; normalised on return)."""
    p = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
    quat = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z,
                     pose.orientation.w], dtype=float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(quat))):
        raise ConversionError("pose contains NaN or inf")
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise ConversionError(f"pose orientation is not a unit quaternion (|q| = {norm:.4f})")
    return p, quat / norm


def grasp_state_arrays(msg: GraspState, joint_names: Sequence[str]):
    """tmd_torque_msgs/GraspState -> (q (n,) rad, f_g (N), p_hand (3,) m, quat_xyzw (4,)).

    Joint names must match ``joint_names`` as a set (any order; no unknown, missing or duplicate
    names); all values finite; F_g >= 0; the orientation a unit quaternion.
    """
    q = _finite_array(msg.position_rad, len(msg.joint_names), "grasp_state.position_rad")
    idx = _index_by_name(msg.joint_names, joint_names, "grasp_state", allow_extra=False)
    if not math.isfinite(msg.f_g_n) or msg.f_g_n < 0.0:
        raise ConversionError(f"grasp_state.f_g_n must be finite and >= 0, got {msg.f_g_n}")
    p, quat = pose_to_arrays(msg.hand_pose)
    return q[idx], float(msg.f_g_n), p, quat


def make_gravity_ramp(ramp, stamp: TimeMsg) -> GravityRamp:
    """tmd_torque.control.gravity_ramp.GravityRamp -> tmd_torque_msgs/GravityRamp."""
    msg = GravityRamp()
    msg.header.stamp = stamp
    msg.state = int(ramp.state)
    msg.f_g_estimate_n = float(ramp.f_g_estimate_n)
    msg.f_g_start_n = float(ramp.config.f_g_start_n)
    msg.f_g_max_n = float(ramp.config.f_g_max_n)
    msg.rate_n_per_s = float(ramp.config.rate_n_per_s)
    msg.lift_height_m = float(ramp.lift_height_m)
    msg.reason = ramp.reason
    return msg
