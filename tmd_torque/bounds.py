"""The one declared table of physical bounds: what every entry point of the suite accepts.

A value can be finite and still absurd (q = 1e11 rad, a 1e300 kg object, a 400 MB grid). Every
place where a physical quantity enters (a topic, a service, a parameter, a file) checks it against
the bound declared here, so that one table says what the suite accepts and what it does with a
value outside it:

- measured joint angle q: joint range +- ``JOINT_RANGE_MARGIN_RAD``; outside: rejected.
- set-point q_d: clamped into range +- tau_max / k_p; more than ``SETPOINT_REJECT_MARGIN_RAD``
  outside the range: the command is rejected and the last valid one held.
- torque tau: |tau| <= ``TORQUE_REJECT_FACTOR`` x tau_max (a parameter) is clamped to the
  limits as before; above: rejected (only a bug upstream produces it).
- forces (F_g estimate, lifting force, every CLI force argument): ``FORCE_N``; outside:
  rejected (a CLI refuses with one line: ``force_arg``).
- position of a pose (the hand in the object frame or in the world, the object in the world):
  |p| <= ``WORKSPACE_RADIUS_M`` (an arm's reach around the world origin or the object, with
  room); beyond: rejected.
- object mass ``OBJECT_MASS_KG``, largest extent ``OBJECT_EXTENT_M``, mesh faces
  ``MESH_FACES_MAX``, mesh file ``MESH_FILE_BYTES_MAX``: outside, the scenario is not loaded
  (file sizes are checked before anything is parsed). The dataset and the grasp sets keep
  only objects the hand can grasp, largest extent <= ``GRASPABLE_EXTENT_M`` (0.30 m).
- grasp file ``GRASP_FILE_BYTES_MAX``, JSON nesting ``JSON_DEPTH_MAX``: the file is rejected.
- SDF grid: 1..``GRID_SIZE_MAX`` voxels per axis, at most ``GRID_VOXELS_MAX``, resolution
  ``GRID_RESOLUTION_M``, truncation ``GRID_TRUNCATION_M``, |origin_i| <= ``GRID_ORIGIN_MAX_M``:
  else rejected, before any array is built; every value within the truncation,
  |d| <= truncation (1 + ``SDF_TRUNCATION_SLACK``) (a truncated SDF holds nothing beyond it).
- point cloud: at most ``POINT_CLOUD_POINTS_MAX`` points; else rejected.
- serialised message ``MESSAGE_BYTES_MAX``: larger messages are not recorded or replayed.

Joint range + margin: the hand description's limits (``tmd_torque.hand.description``) plus 0.35
rad (20 deg), room for sensor offsets, compliance and the simulated joints' soft limits; a
reading outside is a broken sensor or a corrupt message. Set-points: Eq. 8 gives
q_d = tau / k_p + q_m with |tau| <= tau_max, so a sound q_d lies within range +- (margin +
tau_max / k_p); the bridge clamps q_d into range +- tau_max / k_p (a joint at its limit then sees
at most tau_max towards beyond it, and MuJoCo never sees a huge control) and rejects a command
more than ``SETPOINT_REJECT_MARGIN_RAD`` outside the range (a bug, not a control).
Torques: the impedance node clamps torques up to 10 x the limits (a predictor's overshoot), and
rejects anything larger (``torque_reject_factor`` parameter; 1e30 N m is a bug, not a request).

All functions raise ``BoundsError`` (a ``ValueError``) with the quantity, the value and the bound.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from tmd_torque.hand import description as hand


class BoundsError(ValueError):
    """A finite value outside its declared physical bound."""


@dataclass(frozen=True)
class Bound:
    """One row of the table: closed interval [lo, hi] in ``unit``; ``outside`` says what an
    entry point does with a value beyond it."""

    name: str
    lo: float
    hi: float
    unit: str
    outside: str


#: margin around the joint range for measured joint angles (rad)
JOINT_RANGE_MARGIN_RAD = 0.35
#: a set-point farther than this outside the joint range is rejected (rad)
SETPOINT_REJECT_MARGIN_RAD = 1.0
#: torques above this multiple of the limits are rejected rather than clamped (default)
TORQUE_REJECT_FACTOR = 10.0

OBJECT_MASS_KG = Bound("object mass", 1e-3, 20.0, "kg", "scenario not loaded")
OBJECT_EXTENT_M = Bound("object extent", 0.005, 0.5, "m", "scenario not loaded")
#: largest extent (m) of an object the hand can grasp: the dataset's labels
#: (``data.labels.label_object`` rejects a larger object) and the test-split grasp set
#: (``data.grasp_sets.sample_object_grasps`` skips it). Tighter than ``OBJECT_EXTENT_M``,
#: which bounds what a scenario may load (the nodes accept an object up to 0.5 m that the hand
#: cannot grasp; the dataset never contains one).
GRASPABLE_EXTENT_M = 0.30
FORCE_N = Bound("force (F_g estimate, lifting force)", 0.0, 1000.0, "N", "rejected")
#: an external torque about the object's centre of mass (the optimizer CLI's ``--wrench``):
#: 1000 N at the largest object radius (``OBJECT_EXTENT_M`` / 2)
WRENCH_TORQUE_NM = Bound("external torque about the com", 0.0, 250.0, "N m", "rejected")
MESH_FACES_MAX = 100_000
MESH_FILE_BYTES_MAX = 50 * 2**20
GRASP_FILE_BYTES_MAX = 20 * 2**20
#: deepest nesting of lists/objects in a JSON file (grasp file ``meta``) that is accepted
JSON_DEPTH_MAX = 64
GRID_SIZE_MAX = 128
GRID_VOXELS_MAX = 128**3
GRID_RESOLUTION_M = Bound("grid resolution", 1e-4, 0.05, "m", "grid rejected")
GRID_TRUNCATION_M = Bound("grid truncation", 1e-4, 1.0, "m", "grid rejected")
GRID_ORIGIN_MAX_M = 2.0
#: relative slack of the SDF values' bound |d| <= truncation (float32 rounding)
SDF_TRUNCATION_SLACK = 1e-3
#: largest |p| of a pose the suite takes (m)
WORKSPACE_RADIUS_M = 2.0
#: points in one point cloud (a 1280 x 800 depth image is 1 024 000)
POINT_CLOUD_POINTS_MAX = 2**20
#: largest serialised message the recorder and the replay accept (bytes): a 128^3 grid + headers
MESSAGE_BYTES_MAX = 4 * GRID_VOXELS_MAX + 2**20

# -- node parameters: the ranges the parameter schemas (tmd_torque/ros/params/) name --------
#: joint stiffness k_p of the hand's impedance controller (the authors' simulation of this hand
#: used 3.69-5 N m/rad; below 0.1 a set-point q_d = tau / k_p + q_m leaves the joint range)
K_P_NM_PER_RAD = Bound("joint stiffness k_p", 0.1, 100.0, "N m/rad", "parameter refused")
#: joint damping k_d of the impedance controller
K_D_NMS_PER_RAD = Bound("joint damping k_d", 0.0, 10.0, "N m s/rad", "parameter refused")
#: a torque limit parameter (the hand's own limits are at most 2 N m; a parameter only tightens)
TORQUE_LIMIT_NM = Bound("torque limit", -10.0, 10.0, "N m", "parameter refused")
#: the reject factor of torques (``TORQUE_REJECT_FACTOR``): 1 (reject all beyond the limit)..100
TORQUE_REJECT_FACTOR_RANGE = Bound("torque reject factor", 1.0, 100.0, "x the limit",
                                   "parameter refused")
#: gravity-ramp forces (first estimate, maximum): within ``FORCE_N`` and above zero
RAMP_FORCE_N = Bound("gravity ramp force", 0.01, FORCE_N.hi, "N", "parameter refused")
RAMP_RATE_N_PER_S = Bound("gravity ramp rate", 0.01, 100.0, "N/s", "parameter refused")
#: a rise or displacement threshold (lift detection, grid rebuild, cloud change, table tolerance)
THRESHOLD_M = Bound("distance threshold", 1e-4, 0.1, "m", "parameter refused")
#: the age limit of an input (a message older than this is not used)
INPUT_AGE_S = Bound("input age limit", 1e-3, 10.0, "s", "parameter refused")
#: rates of timers and publications (Hz); ``OPTIONAL_RATE_HZ``: 0 switches the output off
RATE_HZ = Bound("rate", 0.1, 1000.0, "Hz", "parameter refused")
OPTIONAL_RATE_HZ = Bound("rate (0: off)", 0.0, 1000.0, "Hz", "parameter refused")
#: the simulated hand's control rate (its period is a whole number of physics steps <= 2 ms)
CONTROL_RATE_HZ = Bound("control rate", 50.0, 5000.0, "Hz", "parameter refused")
#: sim seconds per wall second (0: as fast as possible)
REAL_TIME_FACTOR = Bound("real time factor", 0.0, 100.0, "", "parameter refused")
#: a position in the world or hand frame (camera, look-at point, grid centre, table height)
POSITION_M = Bound("position coordinate", -GRID_ORIGIN_MAX_M, GRID_ORIGIN_MAX_M, "m",
                   "parameter refused")
#: the arm's lift: speed and travel
LIFT_SPEED_M_S = Bound("lift speed", 1e-3, 1.0, "m/s", "parameter refused")
LIFT_HEIGHT_M = Bound("lift height", 1e-3, 1.0, "m", "parameter refused")
#: the depth camera: image side, vertical field of view, range
CAMERA_PIXELS = Bound("camera image side", 1, 4096, "pixels", "parameter refused")
CAMERA_FOV_DEG = Bound("camera field of view", 1.0, 170.0, "deg", "parameter refused")
CAMERA_RANGE_M = Bound("camera range", 0.01, 20.0, "m", "parameter refused")
#: contact-marker arrow length per newton
MARKER_SCALE_M_PER_N = Bound("marker scale", 1e-4, 1.0, "m/N", "parameter refused")
#: what a recording crash can lose
FLUSH_PERIOD_S = Bound("flush period", 0.05, 60.0, "s", "parameter refused")
#: SCHED_FIFO priority (0: normal scheduling)
REALTIME_PRIORITY = Bound("realtime priority", 0, 99, "", "parameter refused")
#: warm-up rounds of the torque network at configure (0: none)
WARM_UP_ROUNDS = Bound("warm-up rounds", 0, 1000, "", "parameter refused")
#: a random seed, an index into a grasp file (int32 range of a ROS integer that is safe)
SEED = Bound("seed", 0, 2**31 - 1, "", "parameter refused")
GRASP_INDEX = Bound("grasp index", 0, 1_000_000, "", "parameter refused")
#: points of an object cloud that make a usable observation
OBJECT_POINTS = Bound("object points", 4, POINT_CLOUD_POINTS_MAX, "points", "parameter refused")
#: the margin around the grid cube within which cloud points are used
CROP_MARGIN_M = Bound("crop margin", 0.0, 1.0, "m", "parameter refused")
#: a parameter given as a force the predictor uses (F_g when f_g_source is parameter)
PARAMETER_FORCE_N = FORCE_N
#: the share of wall time the predictor's service may compute (its busy budget)
SERVICE_TIME_SHARE = Bound("service time share", 0.01, 1.0, "", "parameter refused")
#: a seconds-long timeout (the simulated hand's watchdog, the sim's backlog limit)
TIMEOUT_S = Bound("timeout", 1e-3, 10.0, "s", "parameter refused")

#: the table, for documentation and ``describe()``
TABLE: tuple[Bound, ...] = (
    Bound("joint angle q (measured)", -JOINT_RANGE_MARGIN_RAD, JOINT_RANGE_MARGIN_RAD,
          "rad beyond the joint range", "message rejected"),
    Bound("set-point q_d", -SETPOINT_REJECT_MARGIN_RAD, SETPOINT_REJECT_MARGIN_RAD,
          "rad beyond the joint range", "clamped to range +- tau_max/k_p, rejected beyond"),
    Bound("torque |tau|", 0.0, TORQUE_REJECT_FACTOR, "x the torque limit",
          "clamped up to the limit below, rejected above"),
    FORCE_N, OBJECT_MASS_KG, OBJECT_EXTENT_M,
    Bound("mesh faces", 1, MESH_FACES_MAX, "faces", "scenario not loaded"),
    Bound("mesh file", 1, MESH_FILE_BYTES_MAX, "bytes", "scenario not loaded"),
    Bound("grasp file", 1, GRASP_FILE_BYTES_MAX, "bytes", "file rejected"),
    Bound("JSON nesting depth", 1, JSON_DEPTH_MAX, "levels", "file rejected"),
    Bound("grid size per axis", 1, GRID_SIZE_MAX, "voxels", "grid rejected"),
    Bound("grid voxels", 1, GRID_VOXELS_MAX, "voxels", "grid rejected"),
    GRID_RESOLUTION_M, GRID_TRUNCATION_M,
    Bound("grid origin |o_i|", 0.0, GRID_ORIGIN_MAX_M, "m", "grid rejected"),
    Bound("SDF value |d|", 0.0, 1.0 + SDF_TRUNCATION_SLACK, "x the grid's truncation",
          "grid rejected"),
    Bound("pose position |p|", 0.0, WORKSPACE_RADIUS_M, "m", "pose rejected"),
    Bound("point cloud", 1, POINT_CLOUD_POINTS_MAX, "points", "cloud rejected"),
    Bound("message size", 0, MESSAGE_BYTES_MAX, "bytes", "message not recorded / replayed"),
)


def describe() -> str:
    """The table as text (one line per bound)."""
    return "\n".join(f"{b.name}: [{b.lo:g}, {b.hi:g}] {b.unit}; outside: {b.outside}"
                     for b in TABLE)


def check_scalar(value: float, bound: Bound, what: str | None = None) -> float:
    """``value`` as a float if finite and within ``bound``, else BoundsError."""
    v = float(value)
    name = what or bound.name
    if not math.isfinite(v):
        raise BoundsError(f"{name} must be finite, got {value!r}")
    if not bound.lo <= v <= bound.hi:
        raise BoundsError(f"{name} {v:g} {bound.unit} outside [{bound.lo:g}, {bound.hi:g}] "
                          f"{bound.unit}")
    return v


def _range_for(joint_names, full: bool) -> tuple[np.ndarray, np.ndarray]:
    names = hand.JOINT_NAMES if full else hand.ACTUATED_JOINT_NAMES
    lo_all = hand.Q_MIN_FULL_RAD if full else hand.Q_MIN_RAD
    hi_all = hand.Q_MAX_FULL_RAD if full else hand.Q_MAX_RAD
    lo = np.full(len(joint_names), -np.inf)
    hi = np.full(len(joint_names), np.inf)
    for i, n in enumerate(joint_names):
        if n in names:
            j = names.index(n)
            lo[i], hi[i] = lo_all[j], hi_all[j]
    return lo, hi


def joint_range(joint_names) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) joint range (rad) of each named joint (any of the 16 JOINT_NAMES); a joint the
    hand description does not know gets (-inf, inf) (its range is not ours to judge)."""
    return _range_for(joint_names, full=True)


def check_joint_positions(q_rad, joint_names, what: str = "joint_states",
                          margin_rad: float = JOINT_RANGE_MARGIN_RAD) -> np.ndarray:
    """Measured positions within the joint range +- ``margin_rad``; else BoundsError naming the
    first offending joint."""
    q = np.asarray(q_rad, dtype=float)
    lo, hi = joint_range(joint_names)
    bad = ~((q >= lo - margin_rad) & (q <= hi + margin_rad))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise BoundsError(f"{what}: {joint_names[i]} = {q[i]:.6g} rad outside its range "
                          f"[{lo[i]:.3f}, {hi[i]:.3f}] rad +- {margin_rad} rad")
    return q


def setpoint_clamp_range(k_p_nm_per_rad) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (12,) of the set-points the bridge applies: the actuated joints' range widened
    by tau_max / k_p (capped at ``SETPOINT_REJECT_MARGIN_RAD``)."""
    k_p = np.broadcast_to(np.asarray(k_p_nm_per_rad, dtype=float), (hand.N_ACTUATED,))
    widen = np.minimum(hand.TAU_MAX_NM / k_p, SETPOINT_REJECT_MARGIN_RAD)
    return hand.Q_MIN_RAD - widen, hand.Q_MAX_RAD + widen


def limit_setpoints(q_d_rad, k_p_nm_per_rad) -> tuple[np.ndarray, bool]:
    """The 12 set-points (ACTUATED_JOINT_NAMES order) as the bridge applies them: BoundsError if
    any lies more than ``SETPOINT_REJECT_MARGIN_RAD`` outside the joint range; else clamped into
    ``setpoint_clamp_range``. Returns (q_d, clamped)."""
    q = np.asarray(q_d_rad, dtype=float)
    if q.shape != (hand.N_ACTUATED,) or not np.all(np.isfinite(q)):
        raise BoundsError(f"set-points must be {hand.N_ACTUATED} finite values")
    far = (q < hand.Q_MIN_RAD - SETPOINT_REJECT_MARGIN_RAD) \
        | (q > hand.Q_MAX_RAD + SETPOINT_REJECT_MARGIN_RAD)
    if np.any(far):
        i = int(np.argmax(far))
        raise BoundsError(
            f"set-point {hand.ACTUATED_JOINT_NAMES[i]} = {q[i]:.6g} rad is more than "
            f"{SETPOINT_REJECT_MARGIN_RAD} rad outside the joint range [{hand.Q_MIN_RAD[i]:.3f}, "
            f"{hand.Q_MAX_RAD[i]:.3f}] rad")
    lo, hi = setpoint_clamp_range(k_p_nm_per_rad)
    q_c = np.clip(q, lo, hi)
    return q_c, bool(np.any(q_c != q))


def check_torque_magnitude(tau_nm, tau_min_nm, tau_max_nm, factor: float = TORQUE_REJECT_FACTOR,
                           joint_names=None, what: str = "torques") -> np.ndarray:
    """BoundsError if any |tau_i| exceeds ``factor`` x max(|tau_min_i|, |tau_max_i|) (a
    magnitude only a bug upstream produces); values below are returned for clamping."""
    tau = np.asarray(tau_nm, dtype=float)
    limit = factor * np.maximum(np.abs(np.asarray(tau_min_nm, dtype=float)),
                                np.abs(np.asarray(tau_max_nm, dtype=float)))
    bad = ~(np.abs(tau) <= limit)
    if np.any(bad):
        i = int(np.argmax(bad))
        name = joint_names[i] if joint_names is not None else f"[{i}]"
        raise BoundsError(f"{what}: {name} = {tau[i]:.6g} N m exceeds {factor:g} x its limit "
                          f"({limit[i]:.3g} N m): rejected, not clamped")
    return tau


def check_force(f_n: float, what: str) -> float:
    """A force (F_g estimate, lifting force; N) within ``FORCE_N``."""
    return check_scalar(f_n, FORCE_N, what)


def check_grid_header(shape, resolution_m: float, truncation_m: float, origin_m,
                      n_values: int | None = None, what: str = "sdf_grid") -> None:
    """SDF grid sizes, resolution, truncation, origin (and the data length, if given) within the
    table; BoundsError otherwise. Checked before any array is built from the data."""
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3 or any(n < 1 or n > GRID_SIZE_MAX for n in shape):
        raise BoundsError(f"{what}: sizes {shape} outside 1..{GRID_SIZE_MAX} per axis")
    n_vox = shape[0] * shape[1] * shape[2]
    if n_vox > GRID_VOXELS_MAX:
        raise BoundsError(f"{what}: {n_vox} voxels > {GRID_VOXELS_MAX}")
    if n_values is not None and n_values != n_vox:
        raise BoundsError(f"{what}: {n_values} values, sizes {shape} need {n_vox}")
    check_scalar(resolution_m, GRID_RESOLUTION_M, f"{what}: resolution_m")
    check_scalar(truncation_m, GRID_TRUNCATION_M, f"{what}: truncation_m")
    o = np.asarray(origin_m, dtype=float)
    if o.shape != (3,) or not np.all(np.isfinite(o)) or np.any(np.abs(o) > GRID_ORIGIN_MAX_M):
        raise BoundsError(f"{what}: origin {o.tolist()} must be finite within "
                          f"+-{GRID_ORIGIN_MAX_M} m")


def check_sdf_values(values, truncation_m: float, what: str = "sdf_grid") -> None:
    """Every SDF value within |d| <= truncation (1 + SDF_TRUNCATION_SLACK) (finite values
    assumed, checked by the caller); BoundsError naming the largest."""
    v = np.asarray(values)
    if v.size == 0:
        return
    worst = float(np.max(np.abs(v)))
    limit = float(truncation_m) * (1.0 + SDF_TRUNCATION_SLACK)
    if not worst <= limit:
        raise BoundsError(f"{what}: value |d| = {worst:.6g} m beyond the truncation "
                          f"{float(truncation_m):g} m (a truncated SDF holds none)")


def check_position(p_m, what: str = "pose") -> np.ndarray:
    """A finite (3,) position (m) with |p| <= WORKSPACE_RADIUS_M; BoundsError otherwise."""
    p = np.asarray(p_m, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise BoundsError(f"{what}: position must be 3 finite numbers (m), got {p.tolist()}")
    norm = float(np.linalg.norm(p))
    if norm > WORKSPACE_RADIUS_M:
        raise BoundsError(f"{what}: position |p| = {norm:.6g} m beyond the workspace "
                          f"({WORKSPACE_RADIUS_M:g} m)")
    return p


def force_arg(text: str) -> float:
    """argparse ``type=`` for a force argument (N): a number within ``FORCE_N``, else
    ``argparse.ArgumentTypeError`` (argparse prints one line and exits 2)."""
    import argparse
    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    try:
        return check_force(v, "force")
    except BoundsError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def wrench_component_arg(text: str) -> float:
    """argparse ``type=`` for one component of an external wrench [fx fy fz tx ty tz]: a finite
    number whose magnitude is within ``FORCE_N`` (the force components; a torque component is
    checked against ``WRENCH_TORQUE_NM`` by ``check_wrench`` once all six are read)."""
    import argparse
    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    try:
        check_scalar(abs(v), FORCE_N, "wrench component")
    except BoundsError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    return v


def check_wrench(wrench) -> np.ndarray:
    """A 6-vector [fx fy fz tx ty tz] (N, N m) whose force norm is within ``FORCE_N`` and
    torque norm within ``WRENCH_TORQUE_NM``; ``BoundsError`` otherwise."""
    w = np.asarray(wrench, dtype=float)
    if w.shape != (6,) or not np.all(np.isfinite(w)):
        raise BoundsError(f"wrench must be a finite 6-vector [f; tau], got {wrench}")
    check_scalar(float(np.linalg.norm(w[:3])), FORCE_N, "wrench force |f|")
    check_scalar(float(np.linalg.norm(w[3:])), WRENCH_TORQUE_NM, "wrench torque |tau|")
    return w.copy()


def check_object(mass_kg: float, extents_m, n_faces: int, what: str = "object") -> None:
    """An object's mass, largest extent and mesh face count within the table."""
    check_scalar(mass_kg, OBJECT_MASS_KG, f"{what} mass")
    ext = float(np.max(np.asarray(extents_m, dtype=float)))
    check_scalar(ext, OBJECT_EXTENT_M, f"{what} largest extent")
    if not 1 <= int(n_faces) <= MESH_FACES_MAX:
        raise BoundsError(f"{what}: mesh has {int(n_faces)} faces, budget {MESH_FACES_MAX}")


def check_file_size(path, max_bytes: int, what: str) -> int:
    """Size of an existing file (bytes) if within ``max_bytes``; BoundsError otherwise (checked
    before the file is read). A missing file is not checked here (the reader reports it)."""
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        return 0
    if size > max_bytes:
        raise BoundsError(f"{what} {path} is {size} bytes > {max_bytes} bytes")
    return size


def check_mesh_file(path) -> None:
    """A mesh file within ``MESH_FILE_BYTES_MAX``, and a binary STL within ``MESH_FACES_MAX``
    faces by its header (read before the mesh is parsed: an over-budget mesh costs nothing);
    other formats are counted after parsing (``check_object``)."""
    size = check_file_size(path, MESH_FILE_BYTES_MAX, "mesh file")
    if size < 84 or not str(path).lower().endswith(".stl"):
        return
    with open(path, "rb") as f:
        head = f.read(84)
    n_faces = int.from_bytes(head[80:84], "little")
    if size == 84 + 50 * n_faces and n_faces > MESH_FACES_MAX:  # a binary STL
        raise BoundsError(f"mesh file {path}: {n_faces} faces, budget {MESH_FACES_MAX}")


def json_depth(value) -> int:
    """Nesting depth of a parsed JSON value (lists/dicts; a scalar is 0), computed without
    recursion so that any depth the parser accepted can be measured."""
    deepest = 0
    stack = [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            children = v.values()
        elif isinstance(v, list):
            children = v
        else:
            continue
        deepest = max(deepest, d)
        stack.extend((c, d + 1) for c in children)
    return deepest


__all__ = [name for name in dir() if name.isupper() or name in (
    "Bound", "BoundsError", "check_scalar", "joint_range", "check_joint_positions",
    "setpoint_clamp_range", "limit_setpoints", "check_torque_magnitude", "check_force",
    "check_grid_header", "check_sdf_values", "check_position", "force_arg", "check_object",
    "check_file_size", "check_mesh_file", "json_depth",
    "describe")]


def finite_vector(value, n: int, what: str, unit: str = "") -> np.ndarray:
    """``value`` as an (n,) array of finite floats, else ValueError naming ``what``."""
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be {n} numbers{unit}: {exc}") from exc
    if v.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what} contains NaN or inf: {v.tolist()}")
    return v
