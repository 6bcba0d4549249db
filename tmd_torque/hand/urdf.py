"""URDF of the hand (paper Sec. III-A), built from ``description.py``; Pinocchio's model.

Tree: ``palm`` (root, = hand frame) -> ``f{i}_j0`` (origin = finger base pose, axis +z) ->
``f{i}_l0`` -> ``f{i}_j1`` (axis -y, same origin) -> ``f{i}_l1`` -> ``f{i}_j2`` (x = 75 mm) ->
``f{i}_l2`` -> ``f{i}_j3`` (x = 40 mm, ``<mimic joint="f{i}_j2"/>``) -> ``f{i}_l3`` -> fixed
``f{i}_tip_joint`` (x = 40 mm) -> ``f{i}_tip`` (massless, the fingertip sphere centre).

All 16 joints are revolute; loaders that ignore ``<mimic>`` (Pinocchio's default) see 16
independent joints, and ``kinematics.py`` folds the coupling in: q_16 = C q_12, J_act = J_16 C.

Collision (= visual) geometry: URDF has no capsule in its core spec, so each capsule of the
description is written as a cylinder (axis turned onto the link's +x by rpy = (0, pi/2, 0))
plus a sphere at each end; the palm is a box. The ``effort`` of ``f{i}_j3`` repeats the pair
limit of ``f{i}_j2`` (the pair has one actuator; see description.py). ``velocity`` is
``JOINT_VELOCITY_LIMIT_RAD_S``, an estimate (not used by this package).
"""

from __future__ import annotations

import math
import re
from xml.sax.saxutils import quoteattr

from tmd_torque.hand.description import HandDescription, LinkSpec, default_hand

JOINT_VELOCITY_LIMIT_RAD_S = 3.0  # estimate of the DLR Hand II joint speed, not used here


def _f(v: float) -> str:
    return repr(float(v))  # shortest text that round-trips the double exactly


def _v(vs) -> str:
    return " ".join(_f(v) for v in vs)


def _inertial(mass_kg, com_m, inertia_kgm2) -> str:
    ixx, iyy, izz = inertia_kgm2
    return (
        f'    <inertial><origin xyz="{_v(com_m)}" rpy="0 0 0"/><mass value="{_f(mass_kg)}"/>'
        f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>'
        "</inertial>"
    )


def _capsule_geoms(link: LinkSpec) -> list[str]:
    r, a, b = link.collision_radius_m, link.capsule_from_m, link.capsule_to_m
    out = []
    shapes = [
        (f'<origin xyz="{_f(0.5 * (a + b))} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>',
         f'<cylinder radius="{_f(r)}" length="{_f(b - a)}"/>'),
        (f'<origin xyz="{_f(a)} 0 0" rpy="0 0 0"/>', f'<sphere radius="{_f(r)}"/>'),
        (f'<origin xyz="{_f(b)} 0 0" rpy="0 0 0"/>', f'<sphere radius="{_f(r)}"/>'),
    ]
    for tag in ("visual", "collision"):
        for origin, geom in shapes:
            out.append(f"    <{tag}>{origin}<geometry>{geom}</geometry></{tag}>")
    return out


_FRAME_PREFIX_RE = re.compile(r"^(?:[A-Za-z][A-Za-z0-9_]*/)*$")


def check_frame_prefix(frame_prefix: str) -> str:
    """``frame_prefix`` if it is empty or tf name segments each ending in ``/`` (``left/``,
    ``hands/left/``); ValueError otherwise (tf2 frame ids have no leading ``/``)."""
    if not isinstance(frame_prefix, str) or not _FRAME_PREFIX_RE.match(frame_prefix):
        raise ValueError(f"frame_prefix must be empty or name segments ending in '/' (e.g. "
                         f"'left/'), got {frame_prefix!r}")
    return frame_prefix


def hand_urdf(hand: HandDescription | None = None, *, frame_prefix: str = "") -> str:
    """The URDF text of ``hand`` (default: ``default_hand()``); loadable by Pinocchio.

    ``frame_prefix`` is put before every link name (the tf frames: ``left/palm``, REP 105 style
    for several hands in one tf tree); joint names stay as they are (the names in
    ``joint_states``), as robot_state_publisher's ``frame_prefix`` leaves them."""
    hand = default_hand() if hand is None else hand
    if not isinstance(hand, HandDescription):
        raise ValueError(f"hand must be a HandDescription, got {type(hand).__name__}")
    check_frame_prefix(frame_prefix)
    palm = hand.palm
    fp = frame_prefix
    lines = ['<?xml version="1.0"?>', '<robot name="tmd_hand">']
    lines.append(f"  <link name={quoteattr(fp + palm.name)}>")
    lines.append(_inertial(palm.mass_kg, palm.box_centre_m, palm.inertia_kgm2))
    box = (
        f'<origin xyz="{_v(palm.box_centre_m)}" rpy="0 0 0"/>'
        f'<geometry><box size="{_v(2.0 * palm.box_half_extents_m)}"/></geometry>'
    )
    lines.append(f"    <visual>{box}</visual>")
    lines.append(f"    <collision>{box}</collision>")
    lines.append("  </link>")
    for finger in hand.fingers:
        for k, (joint, link) in enumerate(zip(finger.joints, finger.links, strict=True)):
            parent = fp + (palm.name if k == 0 else finger.links[k - 1].name)
            xyz = finger.base_xyz_m if k == 0 else joint.origin_xyz_m
            rpy = finger.base_rpy_rad if k == 0 else joint.origin_rpy_rad
            effort = joint.tau_max_nm
            if effort is None:  # the coupled j3 repeats the pair limit of j2
                effort = finger.joints[2].tau_max_nm
            lines.append(f'  <joint name="{joint.name}" type="revolute">')
            lines.append(f'    <parent link="{parent}"/><child link="{fp}{link.name}"/>')
            lines.append(f'    <origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>')
            lines.append(f'    <axis xyz="{_v(joint.axis)}"/>')
            lines.append(
                f'    <limit lower="{_f(joint.q_min_rad)}" upper="{_f(joint.q_max_rad)}" '
                f'effort="{_f(effort)}" velocity="{_f(JOINT_VELOCITY_LIMIT_RAD_S)}"/>'
            )
            if joint.mimic_of is not None:
                lines.append(f'    <mimic joint="{joint.mimic_of}" multiplier="1" offset="0"/>')
            lines.append("  </joint>")
            lines.append(f'  <link name="{fp}{link.name}">')
            lines.append(_inertial(link.mass_kg, link.com_m, link.inertia_kgm2))
            if link.collision_radius_m > 0.0:
                lines.extend(_capsule_geoms(link))
            lines.append("  </link>")
        lines.append(f'  <joint name="{finger.tip_name}_joint" type="fixed">')
        lines.append(f'    <parent link="{fp}{finger.links[-1].name}"/>')
        lines.append(f'    <child link="{fp}{finger.tip_name}"/>')
        lines.append(f'    <origin xyz="{_f(finger.tip_offset_m)} 0 0" rpy="0 0 0"/>')
        lines.append("  </joint>")
        lines.append(f'  <link name="{fp}{finger.tip_name}"/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
