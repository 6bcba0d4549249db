"""The hand's transform tree read from its URDF, computed the way robot_state_publisher does.

Maths
-----
Every URDF joint j connects a parent link to a child link. With the joint's fixed origin
T_o = (R_o = Rz(yaw) Ry(pitch) Rx(roll), p_o) and its unit axis a (in the joint frame), the pose
of the child in the parent at joint position q is

    revolute / continuous:  T_parent_child = T_o * (Rot(a, q), 0)                        (1)
    prismatic:              T_parent_child = T_o * (I, q a)                              (2)
    fixed:                  T_parent_child = T_o                                         (3)

    Rot(a, q) = I + sin(q) [a]_x + (1 - cos(q)) [a]_x^2       (Rodrigues)

A mimic joint takes q = multiplier * q_source + offset from the joint it mimics (the hand's
distal joints mimic the middle ones 1:1). Composing (1)-(3) from the root link down gives each
link's pose in the root (= palm = hand) frame: the forward kinematics, which the tests check
against Pinocchio's (``tmd_torque.hand.kinematics``).

This module parses the URDF text itself (the one published on ``robot_description``), so that
what tf carries is derived from exactly that description.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.hand.description import rpy_to_matrix

MOVING_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint: ``parent`` -> ``child`` through the origin (``R_origin``, ``p_origin_m``)
    and, unless fixed, a motion along/about the unit ``axis``."""

    name: str
    type: str
    parent: str
    child: str
    R_origin: np.ndarray  # noqa: N815 (rotation matrices are capital R)
    p_origin_m: np.ndarray
    axis: np.ndarray
    mimic: tuple[str, float, float] | None = None  # (source joint, multiplier, offset)

    @property
    def moving(self) -> bool:
        return self.type in MOVING_TYPES


def _floats(text: str | None, n: int, default: Sequence[float], what: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    values = np.array([float(v) for v in text.split()], dtype=float)
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{what}: expected {n} finite numbers, got {text!r}")
    return values


def parse_urdf_joints(urdf: str) -> tuple[UrdfJoint, ...]:
    """The joints of a URDF document, in document order. Raises ValueError for joints of an
    unsupported type (floating, planar), zero axes, mimics of unknown joints or links with two
    parents."""
    root = ET.fromstring(urdf)
    joints = []
    for el in root.findall("joint"):
        name, jtype = el.get("name"), el.get("type")
        parent, child = el.find("parent"), el.find("child")
        if not name or parent is None or child is None:
            raise ValueError("URDF joint without name, parent or child")
        if jtype not in (*MOVING_TYPES, "fixed"):
            raise ValueError(f"joint {name!r}: unsupported type {jtype!r}")
        origin = el.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, 3, (0, 0, 0),
                      f"joint {name!r} origin xyz")
        rpy = _floats(origin.get("rpy") if origin is not None else None, 3, (0, 0, 0),
                      f"joint {name!r} origin rpy")
        axis_el = el.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, (1, 0, 0),
                       f"joint {name!r} axis")
        norm = float(np.linalg.norm(axis))
        if jtype != "fixed" and norm < 1e-12:
            raise ValueError(f"joint {name!r}: zero axis")
        mimic_el = el.find("mimic")
        mimic = None
        if mimic_el is not None:
            mimic = (mimic_el.get("joint"), float(mimic_el.get("multiplier", "1")),
                     float(mimic_el.get("offset", "0")))
        joints.append(UrdfJoint(name=name, type=jtype, parent=parent.get("link"),
                                child=child.get("link"), R_origin=rpy_to_matrix(rpy),
                                p_origin_m=xyz, axis=axis / norm if norm > 0 else axis,
                                mimic=mimic))
    names = {j.name for j in joints}
    for j in joints:
        if j.mimic is not None and j.mimic[0] not in names:
            raise ValueError(f"joint {j.name!r} mimics unknown joint {j.mimic[0]!r}")
    children = [j.child for j in joints]
    if len(set(children)) != len(children):
        raise ValueError("a link has more than one parent joint")
    return tuple(joints)


def root_link(joints: Sequence[UrdfJoint]) -> str:
    """The one link that is no joint's child."""
    roots = {j.parent for j in joints} - {j.child for j in joints}
    if len(roots) != 1:
        raise ValueError(f"the URDF tree must have exactly one root link, got {sorted(roots)}")
    return roots.pop()


def independent_joints(joints: Sequence[UrdfJoint]) -> tuple[str, ...]:
    """Names of the moving joints whose position must be given (the non-mimic ones)."""
    return tuple(j.name for j in joints if j.moving and j.mimic is None)


def axis_rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rot(a, q) of Rodrigues' formula, (3, 3)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1.0 - math.cos(angle_rad)) * (K @ K)


def joint_transform(joint: UrdfJoint, q: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """T_parent_child of Eqs. (1)-(3) as (R (3, 3), p (3,) m); ``q`` in rad or m."""
    if joint.type in ("revolute", "continuous"):
        return joint.R_origin @ axis_rotation(joint.axis, q), joint.p_origin_m.copy()
    if joint.type == "prismatic":
        return joint.R_origin.copy(), joint.p_origin_m + joint.R_origin @ (q * joint.axis)
    return joint.R_origin.copy(), joint.p_origin_m.copy()


def joint_positions(joints: Sequence[UrdfJoint], given: Mapping[str, float]) -> dict[str, float]:
    """Position of every moving joint: the given ones, mimic joints from their source.
    Raises ValueError if an independent joint is missing or a value is not finite."""
    by_name = {j.name: j for j in joints}
    missing = [n for n in independent_joints(joints) if n not in given]
    if missing:
        raise ValueError(f"missing joint positions: {missing}")
    out: dict[str, float] = {}

    def position(name: str, depth: int = 0) -> float:
        if depth > len(by_name):
            raise ValueError(f"mimic cycle at joint {name!r}")
        joint = by_name[name]
        if joint.mimic is None:
            value = float(given[name])
        else:
            source, multiplier, offset = joint.mimic
            value = multiplier * position(source, depth + 1) + offset
        if not math.isfinite(value):
            raise ValueError(f"joint {name!r}: position {value} is not finite")
        return value

    for joint in joints:
        if joint.moving:
            out[joint.name] = position(joint.name)
    return out


def moving_transforms(joints: Sequence[UrdfJoint], given: Mapping[str, float]):
    """[(joint, R_parent_child, p_parent_child_m)] for every moving joint (what
    robot_state_publisher puts on /tf)."""
    q = joint_positions(joints, given)
    return [(j, *joint_transform(j, q[j.name])) for j in joints if j.moving]


def fixed_transforms(joints: Sequence[UrdfJoint]):
    """[(joint, R, p)] for every fixed joint (what robot_state_publisher puts on /tf_static)."""
    return [(j, *joint_transform(j)) for j in joints if not j.moving]


def link_poses(joints: Sequence[UrdfJoint], given: Mapping[str, float]):
    """Forward kinematics: link -> (R_root_link, p_root_link_m), composing the tree from the
    root link."""
    q = joint_positions(joints, given)
    local = {j.child: (j.parent, *joint_transform(j, q.get(j.name, 0.0))) for j in joints}
    poses = {root_link(joints): (np.eye(3), np.zeros(3))}

    def pose(link: str):
        if link not in poses:
            parent, R, p = local[link]
            R_parent, p_parent = pose(parent)
            poses[link] = (R_parent @ R, R_parent @ p + p_parent)
        return poses[link]

    for link in local:
        pose(link)
    return poses


def quat_xyzw(R: np.ndarray) -> np.ndarray:  # noqa: N803
    """Unit quaternion (x, y, z, w) of a rotation matrix, w >= 0."""
    quat = Rotation.from_matrix(R).as_quat()
    return -quat if quat[3] < 0 else quat
