"""The grasp file format (JSON, versioned) and the ``Grasp`` record (paper Sec. III-A, IV-B).

A grasp is a 6-D hand pose h and a joint configuration q in R^12 (Sec. III-A). The pose is
stored as T_object_hand (ARCHITECTURE.md): the palm frame expressed in the object frame,

    p_object = R_object_hand p_hand + p_object_hand_m,   R_object_hand = R(quat_xyzw_object_hand),

quaternion in ROS order (x, y, z, w). The file layout is documented in docs/GRASP_FORMAT.md::

    {"format": "tmd_torque/grasps", "version": 1, "grasps": [ {grasp}, ... ]}

``load_grasps`` validates every field and raises ValueError naming the grasp index and field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.atomic import atomic_write_text
from tmd_torque.bounds import GRASP_FILE_BYTES_MAX, JSON_DEPTH_MAX, json_depth
from tmd_torque.hand.description import ACTUATED_JOINT_NAMES, Q_MAX_RAD, Q_MIN_RAD

FORMAT_NAME = "tmd_torque/grasps"
FORMAT_VERSION = 1
N_GROUPS = 8
#: |  |q| - 1 | allowed for a stored quaternion (it is renormalised on load)
QUAT_NORM_TOL = 1e-4
#: |  |a| - 1 | allowed for the approach direction (renormalised on load)
DIR_NORM_TOL = 1e-4
#: joint angles may exceed the range by this much (rad; soft joint limits in simulation)
Q_RANGE_TOL_RAD = 1e-3

_FIELDS = (
    "object_spec",
    "p_hand_object_m",
    "quat_xyzw_object_hand",
    "joint_names",
    "q_rad",
    "approach_dir_object",
    "group",
    "score",
    "score_kind",
    "meta",
)


@dataclass
class Grasp:
    """One grasp of an object (see the module docstring for the frames).

    Attributes:
        object_spec: the object's spec string (``tmd_torque.objects.load_object``).
        p_object_hand_m: (3,) palm origin in the object frame (m); the file key is
            ``p_hand_object_m`` (docs/GRASP_FORMAT.md).
        quat_xyzw_object_hand: (4,) unit quaternion of R_object_hand, order x y z w.
        joint_names: the 12 actuated joints, ACTUATED_JOINT_NAMES order.
        q_rad: (12,) actuated joint angles (rad) at contact.
        approach_dir_object: (3,) unit direction (object frame) along which the hand moved in.
        group: approach-direction group 0..7 (Sec. IV-B).
        score: grasp score (higher is better), of kind ``score_kind``.
        score_kind: what ``score`` measures (e.g. ``epsilon_gws``, ``fg_max_n``).
        meta: free JSON-serialisable extras (sampler settings, seeds, ...).
    """

    object_spec: str
    p_object_hand_m: np.ndarray
    quat_xyzw_object_hand: np.ndarray
    q_rad: np.ndarray
    approach_dir_object: np.ndarray
    group: int = 0
    score: float = 0.0
    score_kind: str = "none"
    joint_names: tuple[str, ...] = ACTUATED_JOINT_NAMES
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.p_object_hand_m = np.asarray(self.p_object_hand_m, dtype=float)
        self.quat_xyzw_object_hand = np.asarray(self.quat_xyzw_object_hand, dtype=float)
        self.q_rad = np.asarray(self.q_rad, dtype=float)
        self.approach_dir_object = np.asarray(self.approach_dir_object, dtype=float)
        self.joint_names = tuple(self.joint_names)

    @property
    def R_object_hand(self) -> np.ndarray:  # noqa: N802 (rotation matrices are capital R)
        """(3, 3) rotation hand -> object."""
        return Rotation.from_quat(self.quat_xyzw_object_hand).as_matrix()

    @property
    def T_object_hand(self) -> np.ndarray:  # noqa: N802
        """(4, 4) homogeneous transform hand -> object (m)."""
        T = np.eye(4)
        T[:3, :3] = self.R_object_hand
        T[:3, 3] = self.p_object_hand_m
        return T

    def to_dict(self) -> dict:
        """The JSON object of this grasp (validated)."""
        d = {
            "object_spec": self.object_spec,
            "p_hand_object_m": [float(v) for v in self.p_object_hand_m],
            "quat_xyzw_object_hand": [float(v) for v in self.quat_xyzw_object_hand],
            "joint_names": list(self.joint_names),
            "q_rad": [float(v) for v in self.q_rad],
            "approach_dir_object": [float(v) for v in self.approach_dir_object],
            "group": int(self.group),
            "score": float(self.score),
            "score_kind": str(self.score_kind),
            "meta": self.meta,
        }
        grasp_from_dict(d)  # raises on anything invalid
        return d


def _vec(d: dict, key: str, n: int, where: str) -> np.ndarray:
    v = d[key]
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ValueError(f"{where}: {key} must be a list of {n} numbers, got {v!r}")
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise ValueError(f"{where}: {key} must hold numbers only, got {v!r}")
    a = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: {key} contains NaN or inf")
    return a


def grasp_from_dict(d: dict, index: int | None = None) -> Grasp:
    """Validate one grasp JSON object and build the ``Grasp`` (unit vectors renormalised)."""
    where = "grasp" if index is None else f"grasp {index}"
    if not isinstance(d, dict):
        raise ValueError(f"{where}: must be a JSON object, got {type(d).__name__}")
    missing = [k for k in _FIELDS if k not in d]
    if missing:
        raise ValueError(f"{where}: missing field(s) {missing}")
    extra = sorted(set(d) - set(_FIELDS))
    if extra:
        raise ValueError(f"{where}: unknown field(s) {extra}")
    spec = d["object_spec"]
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"{where}: object_spec must be a non-empty string")
    p = _vec(d, "p_hand_object_m", 3, where)
    if np.any(np.abs(p) > 10.0):
        raise ValueError(f"{where}: p_hand_object_m {p} is more than 10 m from the object")
    quat = _vec(d, "quat_xyzw_object_hand", 4, where)
    qn = np.linalg.norm(quat)
    if abs(qn - 1.0) > QUAT_NORM_TOL:
        raise ValueError(f"{where}: quat_xyzw_object_hand has norm {qn:.6g}, expected 1")
    names = d["joint_names"]
    if not isinstance(names, list) or tuple(names) != ACTUATED_JOINT_NAMES:
        raise ValueError(
            f"{where}: joint_names must be {list(ACTUATED_JOINT_NAMES)}, got {names!r}"
        )
    q = _vec(d, "q_rad", len(ACTUATED_JOINT_NAMES), where)
    bad = np.nonzero((q < Q_MIN_RAD - Q_RANGE_TOL_RAD) | (q > Q_MAX_RAD + Q_RANGE_TOL_RAD))[0]
    if len(bad):
        j = int(bad[0])
        raise ValueError(
            f"{where}: q_rad[{j}] ({ACTUATED_JOINT_NAMES[j]}) = {q[j]:.4f} rad outside "
            f"[{Q_MIN_RAD[j]:.4f}, {Q_MAX_RAD[j]:.4f}]"
        )
    a = _vec(d, "approach_dir_object", 3, where)
    an = np.linalg.norm(a)
    if abs(an - 1.0) > DIR_NORM_TOL:
        raise ValueError(f"{where}: approach_dir_object has norm {an:.6g}, expected 1")
    group = d["group"]
    if not isinstance(group, int) or isinstance(group, bool) or not (0 <= group < N_GROUPS):
        raise ValueError(f"{where}: group must be an integer in 0..{N_GROUPS - 1}, got {group!r}")
    score = d["score"]
    if not isinstance(score, (int, float)) or isinstance(score, bool) or not math.isfinite(score):
        raise ValueError(f"{where}: score must be a finite number, got {score!r}")
    kind = d["score_kind"]
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"{where}: score_kind must be a non-empty string")
    meta = d["meta"]
    if not isinstance(meta, dict):
        raise ValueError(f"{where}: meta must be a JSON object")
    depth = json_depth(meta)  # without recursion: any depth the parser accepted
    if depth > JSON_DEPTH_MAX:
        raise ValueError(f"{where}: meta nests {depth} levels deep (at most {JSON_DEPTH_MAX})")
    return Grasp(
        object_spec=spec,
        p_object_hand_m=p,
        quat_xyzw_object_hand=quat / qn,
        q_rad=q,
        approach_dir_object=a / an,
        group=group,
        score=float(score),
        score_kind=kind,
        joint_names=tuple(names),
        meta=meta,
    )


def grasps_to_json(grasps: list[Grasp]) -> str:
    """The file text for a list of grasps (validated)."""
    if not isinstance(grasps, (list, tuple)):
        raise ValueError("grasps must be a list of Grasp")
    items = []
    for i, g in enumerate(grasps):
        if not isinstance(g, Grasp):
            raise ValueError(f"grasp {i}: not a Grasp ({type(g).__name__})")
        try:
            items.append(g.to_dict())
        except ValueError as exc:
            raise ValueError(f"grasp {i}: {exc}") from exc
    doc = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "grasps": items}
    try:
        return json.dumps(doc, indent=1, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"grasps are not JSON-serialisable (check meta): {exc}") from exc


def save_grasps(path, grasps: list[Grasp]) -> Path:
    """Write grasps to ``path`` atomically (temporary file in the same folder, then os.replace)."""
    text = grasps_to_json(grasps)  # validate before touching the file system
    return atomic_write_text(path, text + "\n")


def grasps_from_json(text: str, source: str = "<string>") -> list[Grasp]:
    """Parse and validate the file text (see ``load_grasps``)."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except ValueError as exc:  # JSONDecodeError, or NaN/Infinity from _reject_constant
        raise ValueError(f"{source}: not valid JSON: {exc}") from exc
    except RecursionError as exc:  # nesting deeper than the parser's recursion limit
        raise ValueError(f"{source}: JSON nested too deeply (at most {JSON_DEPTH_MAX} levels "
                         "are accepted)") from exc
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: top level must be a JSON object")
    if doc.get("format") != FORMAT_NAME:
        raise ValueError(f"{source}: format must be {FORMAT_NAME!r}, got {doc.get('format')!r}")
    ver = doc.get("version")
    if ver != FORMAT_VERSION or isinstance(ver, bool):
        raise ValueError(f"{source}: unsupported version {ver!r} (this reader: {FORMAT_VERSION})")
    extra = sorted(set(doc) - {"format", "version", "grasps"})
    if extra:
        raise ValueError(f"{source}: unknown top-level field(s) {extra}")
    items = doc.get("grasps")
    if not isinstance(items, list):
        raise ValueError(f"{source}: 'grasps' must be a list")
    out = []
    for i, d in enumerate(items):
        try:
            out.append(grasp_from_dict(d, i))
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from exc
    return out


def _reject_constant(name: str):
    raise ValueError(f"non-finite number {name} in grasp file")


def load_grasps(path) -> list[Grasp]:
    """Read and validate a grasp file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not JSON, wrong format/version, or any invalid grasp field (non-finite
            numbers, quaternion not unit within 1e-4, joint names not ACTUATED_JOINT_NAMES,
            q outside the joint range by more than 1e-3 rad, group outside 0..7, ``meta``
            nested deeper than ``tmd_torque.bounds.JSON_DEPTH_MAX``, ...), a directory, or a
            file larger than ``tmd_torque.bounds.GRASP_FILE_BYTES_MAX``.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a grasp file")
    if not path.is_file():
        raise FileNotFoundError(f"grasp file not found: {path}")
    size = path.stat().st_size
    if size > GRASP_FILE_BYTES_MAX:
        raise ValueError(f"{path}: {size} bytes, larger than any grasp file "
                         f"({GRASP_FILE_BYTES_MAX} bytes)")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text") from exc
    return grasps_from_json(text, str(path))
