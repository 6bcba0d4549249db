"""All message <-> numpy conversion of tmd_torque, in one place (the nav2 PyCostmap2D pattern).

Every function validates its input and raises ``ConversionError`` (a ``ValueError``) with a clear
message; a caller that catches it has changed nothing. Physical quantities are also checked
against the declared bounds of ``tmd_torque.bounds`` (joint angles within the joint range plus a
margin, forces, grid sizes and resolutions): a finite but absurd value is rejected the same way.
"""

from __future__ import annotations

import array
import functools
import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, Pose, PoseStamped
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from tmd_torque import bounds
from tmd_torque.perception.sdf_grid import GridSpec, pose_matrix
from tmd_torque_msgs.msg import GraspState, GravityRamp, HandEpoch, JointTorques, SdfGrid


class ConversionError(ValueError):
    """A message that cannot be turned into valid arrays."""


def _bounded(fn, *args, **kwargs):
    """Call a ``tmd_torque.bounds`` check; its BoundsError becomes a ConversionError."""
    try:
        return fn(*args, **kwargs)
    except bounds.BoundsError as err:
        raise ConversionError(str(err)) from err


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


@functools.lru_cache(maxsize=16)
def _joint_state_index(names: tuple[str, ...], wanted: tuple[str, ...]) -> np.ndarray:
    """``_index_by_name`` of a joint_states name list, kept per (names, wanted): a driver sends
    the same names in every message (an error is raised again, not kept)."""
    idx = _index_by_name(names, wanted, "joint_states", allow_extra=True)
    idx.setflags(write=False)
    return idx


def joint_state_positions(msg: JointState, joint_names: Sequence[str]) -> np.ndarray:
    """sensor_msgs/JointState -> positions (rad) of ``joint_names``, in that order.

    Extra joints in the message (e.g. the coupled distal joints) are ignored; missing joints,
    duplicates, a position array whose length differs from ``name``, non-finite values or a
    position outside the joint range + margin (``tmd_torque.bounds``) raise.
    """
    if len(msg.position) != len(msg.name):
        raise ConversionError(
            f"joint_states: {len(msg.name)} names but {len(msg.position)} positions")
    idx = _joint_state_index(tuple(msg.name), tuple(joint_names))
    q = np.asarray(msg.position, dtype=float)[idx]
    if not np.all(np.isfinite(q)):
        raise ConversionError("joint_states: position contains NaN or inf")
    return _bounded(bounds.check_joint_positions, q, list(joint_names), "joint_states")


def joint_torques_array(msg: JointTorques, joint_names: Sequence[str]) -> np.ndarray:
    """tmd_torque_msgs/JointTorques -> torques (N m) of ``joint_names``, in that order.

    Unknown, missing or duplicate joint names, a length mismatch or non-finite values raise.
    """
    tau = _finite_array(msg.effort_nm, len(msg.joint_names), "torques.effort_nm")
    idx = _index_by_name(msg.joint_names, joint_names, "torques", allow_extra=False)
    if not math.isfinite(msg.f_g_n) or msg.f_g_n < 0.0:
        raise ConversionError(f"torques.f_g_n must be finite and >= 0, got {msg.f_g_n}")
    _bounded(bounds.check_force, msg.f_g_n, "torques.f_g_n")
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


def _unit_quaternion(quat: np.ndarray, what: str) -> np.ndarray:
    """A finite quaternion within 1e-3 of unit length, normalised; else ConversionError."""
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise ConversionError(f"{what} is not a unit quaternion (|q| = {norm:.4f})")
    return quat / norm


def pose_to_arrays(pose) -> tuple[np.ndarray, np.ndarray]:
    """geometry_msgs/Pose -> (position (3,) m, quaternion (4,) x y z w), validated: finite values,
    |p| within the workspace (``bounds.WORKSPACE_RADIUS_M``) and a unit quaternion (|q| within
    1e-3 of 1; normalised on return)."""
    p = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
    quat = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z,
                     pose.orientation.w], dtype=float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(quat))):
        raise ConversionError("pose contains NaN or inf")
    _bounded(bounds.check_position, p, "pose")
    return p, _unit_quaternion(quat, "pose orientation")


def grasp_state_arrays(msg: GraspState, joint_names: Sequence[str]):
    """tmd_torque_msgs/GraspState -> (q (n,) rad, f_g (N), p_hand (3,) m, quat_xyzw (4,)).

    Joint names must match ``joint_names`` as a set (any order; no unknown, missing or duplicate
    names); all values finite; q within the joint range + margin and F_g within the force bound
    (``tmd_torque.bounds``); the orientation a unit quaternion.
    """
    q = _finite_array(msg.position_rad, len(msg.joint_names), "grasp_state.position_rad")
    idx = _index_by_name(msg.joint_names, joint_names, "grasp_state", allow_extra=False)
    if not math.isfinite(msg.f_g_n) or msg.f_g_n < 0.0:
        raise ConversionError(f"grasp_state.f_g_n must be finite and >= 0, got {msg.f_g_n}")
    _bounded(bounds.check_force, msg.f_g_n, "grasp_state.f_g_n")
    _bounded(bounds.check_joint_positions, q[idx], list(joint_names), "grasp_state")
    p, quat = pose_to_arrays(msg.hand_pose)
    return q[idx], float(msg.f_g_n), p, quat


# -- sim bridge --
# Messages of the sim_bridge node (tmd_torque.ros.sim_bridge_node); its point cloud uses
# ``make_point_cloud2`` below.

def make_joint_state(joint_names: Sequence[str], q_rad, qdot_rad_s, effort_nm, *,
                     stamp: TimeMsg) -> JointState:
    """Positions (rad), velocities (rad/s), efforts (N m) -> sensor_msgs/JointState (no
    ``header.frame_id``: joint states name no tf frame; the hand's restart id has its own
    topic, ``make_hand_epoch``)."""
    n = len(joint_names)
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(joint_names)
    msg.position = _finite_array(q_rad, n, "q_rad").tolist()
    msg.velocity = _finite_array(qdot_rad_s, n, "qdot_rad_s").tolist()
    msg.effort = _finite_array(effort_nm, n, "effort_nm").tolist()
    return msg


#: longest epoch text a HandEpoch may carry (``<8 hex>.<load count>`` is about 20)
EPOCH_MAX_CHARS = 64


def make_hand_epoch(epoch: str, *, stamp: TimeMsg) -> HandEpoch:
    """The hand's restart id -> tmd_torque_msgs/HandEpoch (``hand_epoch_text`` reads it)."""
    msg = HandEpoch()
    msg.header.stamp = stamp
    msg.epoch = hand_epoch_text(epoch)
    return msg


def hand_epoch_text(msg_or_text) -> str:
    """The epoch of a HandEpoch (or a text): non-empty, printable ASCII, at most
    EPOCH_MAX_CHARS characters; ConversionError otherwise."""
    text = msg_or_text.epoch if isinstance(msg_or_text, HandEpoch) else msg_or_text
    if not isinstance(text, str) or not text or len(text) > EPOCH_MAX_CHARS \
            or not all(" " < c <= "~" for c in text):
        raise ConversionError(f"hand_epoch: epoch must be 1-{EPOCH_MAX_CHARS} printable ASCII "
                              f"characters, got {str(text)[:80]!r}")
    return text


def make_pose_stamped(p_m, quat_xyzw, *, frame_id: str, stamp: TimeMsg):
    """Position (3,) m and unit quaternion (4,) x y z w -> geometry_msgs/PoseStamped."""
    p = _finite_array(p_m, 3, "p_m")
    q = _unit_quaternion(_finite_array(quat_xyzw, 4, "quat_xyzw"), "quat_xyzw")
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
    (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
     msg.pose.orientation.w) = (float(v) for v in q)
    return msg


def make_contact_markers(names: Sequence[str], f_world_n, p_world_m, *, frame_id: str,
                         stamp: TimeMsg, scale_m_per_n: float = 0.02, ns: str = "contact_force"):
    """Per body (finger or palm) an ARROW from its mean contact point p to p + s F (F the summed
    contact force on the object, N; s = ``scale_m_per_n``), marker id = row index; rows without
    contact (NaN point) get a DELETE marker of the same id -> visualization_msgs/MarkerArray."""
    f = np.asarray(f_world_n, dtype=float)
    p = np.asarray(p_world_m, dtype=float)
    n = len(names)
    if f.shape != (n, 3) or p.shape != (n, 3):
        raise ConversionError(f"forces and points must have shape ({n}, 3)")
    if not np.all(np.isfinite(f)):
        raise ConversionError("contact forces contain NaN or inf")
    if not math.isfinite(scale_m_per_n) or scale_m_per_n <= 0.0:
        raise ConversionError(f"scale_m_per_n must be finite and > 0, got {scale_m_per_n}")
    out = MarkerArray()
    for i, name in enumerate(names):
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.ns, m.id = ns, i
        if not np.all(np.isfinite(p[i])):
            m.action = Marker.DELETE
            out.markers.append(m)
            continue
        m.type, m.action = Marker.ARROW, Marker.ADD
        tip = p[i] + scale_m_per_n * f[i]
        m.points = [Point(x=float(a[0]), y=float(a[1]), z=float(a[2])) for a in (p[i], tip)]
        m.scale.x, m.scale.y, m.scale.z = 0.004, 0.008, 0.01  # shaft, head diameter, head length
        m.color.r, m.color.g, m.color.b, m.color.a = (1.0, 0.3, 0.0, 1.0) if name != "palm" \
            else (0.2, 0.4, 1.0, 1.0)
        m.text = name
        m.pose.orientation.w = 1.0
        out.markers.append(m)
    return out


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


# -- SDF grids and point clouds --
# (numpy buffers, never Python lists: a 48^3 grid is 110 592 floats)

_XYZ = ("x", "y", "z")


def point_cloud2_xyz(msg: PointCloud2, drop_invalid: bool = False) -> np.ndarray:
    """sensor_msgs/PointCloud2 with float32 fields x, y, z (any offsets, any extra fields,
    either endianness) -> (N, 3) float64, read through a numpy structured view of the buffer.

    Raises for more than ``bounds.POINT_CLOUD_POINTS_MAX`` points, missing or non-float32
    x/y/z fields, a buffer whose size does not match
    height * row_step, row_step < width * point_step, a field beyond point_step, an empty cloud,
    and for NaN/inf points unless ``drop_invalid`` (then they are removed, as an organised cloud
    with is_dense = false marks pixels without a return).
    """
    fields = {f.name: f for f in msg.fields}
    for name in _XYZ:
        f = fields.get(name)
        if f is None:
            raise ConversionError(f"points: no field {name!r} (fields {sorted(fields)})")
        if f.datatype != PointField.FLOAT32 or f.count != 1:
            raise ConversionError(f"points: field {name!r} must be one FLOAT32 "
                                  f"(datatype {f.datatype}, count {f.count})")
        if f.offset + 4 > msg.point_step:
            raise ConversionError(f"points: field {name!r} at offset {f.offset} exceeds "
                                  f"point_step {msg.point_step}")
    n = int(msg.width) * int(msg.height)
    if n == 0:
        raise ConversionError("points: empty cloud (width * height = 0)")
    if n > bounds.POINT_CLOUD_POINTS_MAX:
        raise ConversionError(f"points: {n} points > {bounds.POINT_CLOUD_POINTS_MAX} "
                              "(tmd_torque.bounds)")
    if msg.row_step < msg.width * msg.point_step:
        raise ConversionError(f"points: row_step {msg.row_step} < width {msg.width} * "
                              f"point_step {msg.point_step}")
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size != msg.row_step * msg.height:
        raise ConversionError(f"points: {buf.size} data bytes, expected row_step * height = "
                              f"{msg.row_step * msg.height}")
    endian = ">" if msg.is_bigendian else "<"
    dtype = np.dtype({"names": list(_XYZ), "formats": [endian + "f4"] * 3,
                      "offsets": [fields[k].offset for k in _XYZ], "itemsize": msg.point_step})
    rows = buf.reshape(msg.height, msg.row_step)[:, : msg.width * msg.point_step]
    rec = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    xyz = np.stack([rec[k].astype(np.float64) for k in _XYZ], axis=1)
    finite = np.all(np.isfinite(xyz), axis=1)
    if not np.all(finite):
        if not drop_invalid:
            raise ConversionError(f"points: {int(np.count_nonzero(~finite))} of {n} points are "
                                  "NaN or inf")
        xyz = xyz[finite]
        if len(xyz) == 0:
            raise ConversionError("points: no finite point in the cloud")
    return xyz


def make_point_cloud2(points_m, *, frame_id: str, stamp: TimeMsg) -> PointCloud2:
    """(N, 3) points -> unorganised sensor_msgs/PointCloud2 (float32 x y z, little endian)."""
    p = np.asarray(points_m, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ConversionError(f"points must have shape (N, 3), got {p.shape}")
    msg = PointCloud2()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, int(len(p))
    msg.fields = [PointField(name=k, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, k in enumerate(_XYZ)]
    msg.is_bigendian = False
    msg.point_step = 12
    msg.row_step = 12 * len(p)
    msg.is_dense = bool(np.all(np.isfinite(p)))
    msg.data = array.array("B", p.astype("<f4").tobytes())
    return msg


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """geometry_msgs/Pose -> 4x4 transform, validated by ``pose_to_arrays`` (finite values, a
    unit quaternion within 1e-3)."""
    p, quat = pose_to_arrays(pose)
    return pose_matrix(p, quat)


def make_sdf_grid(sdf_m, spec, *, stamp: TimeMsg, frame_id: str, object_id: str = "",
                  source: str = "") -> SdfGrid:
    """(nx, ny, nz) signed distances + its GridSpec -> tmd_torque_msgs/SdfGrid, data in C order
    over (x, y, z), z fastest (the message's documented order)."""
    g = np.asarray(sdf_m)
    if g.shape != tuple(spec.shape):
        raise ConversionError(f"sdf grid has shape {g.shape}, spec says {tuple(spec.shape)}")
    if not np.all(np.isfinite(g)):
        raise ConversionError("sdf grid contains NaN or inf")
    msg = SdfGrid()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.size_x, msg.size_y, msg.size_z = (int(n) for n in g.shape)
    msg.resolution_m = float(spec.resolution_m)
    o = spec.origin_m
    msg.origin_m.x, msg.origin_m.y, msg.origin_m.z = (float(v) for v in o)
    msg.truncation_m = float(spec.truncation_m)
    msg.object_id = object_id
    msg.source = source
    msg.data = array.array("f", np.ascontiguousarray(g, dtype="=f4").tobytes())
    return msg


def sdf_grid_array(msg: SdfGrid):
    """tmd_torque_msgs/SdfGrid -> ((nx, ny, nz) float32 array, GridSpec).

    Raises for sizes, resolution, truncation or origin outside the bounds of
    ``tmd_torque.bounds`` (checked first, before the data is touched), a data length other than
    size_x * size_y * size_z, or non-finite values.
    """
    shape = (int(msg.size_x), int(msg.size_y), int(msg.size_z))
    _bounded(bounds.check_grid_header, shape, msg.resolution_m, msg.truncation_m,
             (msg.origin_m.x, msg.origin_m.y, msg.origin_m.z), len(msg.data), "sdf_grid")
    data = np.frombuffer(msg.data, dtype=np.float32) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.float32)
    if data.size != shape[0] * shape[1] * shape[2]:
        raise ConversionError(f"sdf_grid: {data.size} values, expected {shape}")
    if not np.all(np.isfinite(data)):
        raise ConversionError("sdf_grid: data contains NaN or inf")
    _bounded(bounds.check_sdf_values, data, msg.truncation_m, "sdf_grid")
    origin = np.array([msg.origin_m.x, msg.origin_m.y, msg.origin_m.z], dtype=float)
    res, trunc = float(msg.resolution_m), float(msg.truncation_m)
    if not (np.all(np.isfinite(origin)) and math.isfinite(res) and res > 0
            and math.isfinite(trunc) and trunc > 0):
        raise ConversionError("sdf_grid: origin, resolution and truncation must be finite, "
                              "resolution and truncation > 0")
    centre = origin + res * 0.5 * (np.asarray(shape, dtype=float) - 1.0)
    try:
        spec = GridSpec(shape=shape, resolution_m=res, centre_hand_m=tuple(centre),
                        truncation_m=trunc)
    except ValueError as err:
        raise ConversionError(f"sdf_grid: {err}") from err
    return data.reshape(shape).copy(), spec


def validate_sdf_grid(msg: SdfGrid) -> None:
    """Raise ConversionError unless ``msg`` is a grid ``sdf_grid_array`` accepts: what a node
    checks of every grid it receives, whether or not it uses it (a grid of the wrong size, NaN
    values, zero size or a negative resolution is an error of the sender either way)."""
    sdf_grid_array(msg)
