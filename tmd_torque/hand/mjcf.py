"""The MuJoCo model of the hand (paper Sec. III-A, simulation of Sec. V-A), from the description.

Joint impedance (paper Eq. 8) as MuJoCo position actuators
----------------------------------------------------------
Each of the 12 actuators is a ``<position>`` actuator with gain ``kp`` and ``kv``:

    tau = kp (q_d - q) - kd qdot,   ctrl = q_d,   tau clipped to [TAU_MIN_NM, TAU_MAX_NM],

with ``ctrlrange`` = the joint range and ``forcerange`` = the torque limits of ARCHITECTURE.md
(abduction 1.0, proximal 2.0, coupled 1.2 N m). ``kd`` enters through ``kv`` and is integrated
implicitly by the ``implicitfast`` integrator of the standalone model (use it in scenes too).

The coupled pair j2/j3: the actuator ``f{i}_j2`` acts on joint ``f{i}_j2`` only; the equality
``f{i}_j3 = f{i}_j2`` (``<joint polycoef="0 1 0 0 0">``) carries its share to j3. With the
equality force lambda acting as +lambda on j3 and -lambda on j2 and external (contact)
generalized forces tau_ext2, tau_ext3, static balance reads

    j2: tau_act - lambda + tau_ext2 = 0,     j3: lambda + tau_ext3 = 0
    =>  tau_act = -(tau_ext2 + tau_ext3) = tau_j2 + tau_j3,

i.e. the actuator torque is the generalized force of the pair, tau_act = (C^T tau_16)_j2, the
same as J_act = J_16 C in ``kinematics.py`` and in the optimizer; the split between j2 and j3
is set by the contacts, not by the actuator, as with the tendon of the real hand.
The equality is a stiff soft constraint (solref 4 ms = 2 dt at 500 Hz, solimp 0.99-0.999):
j3 - j2 stays below 2 mrad at rest under contact loads; finger-finger impacts make it lag by
up to some 10-20 mrad for a few milliseconds (``test/test_hand_models.py``).

Geometry, contacts, classes
---------------------------
Default classes (all below ``hand`` so they do not clash in a composed scene):
``hand`` (joints: armature 2e-4 kg m^2, an estimate of the rotor inertia reflected through
the 100:1 Harmonic Drive that keeps omega dt = sqrt(kp / I) dt < 0.4 at 500 Hz; frictionloss
0.02 N m = the facts' static joint friction; no passive damping, kd is in the actuator),
``hand_visual`` (group 2, no collisions), ``hand_collision`` (group 3, friction 0.09, condim
3, solref 5 ms / critical, solimp 0.95-0.99 over 1 mm: hard links), ``hand_fingertip``
(group 3, friction 0.9, condim 4 for torsional friction of the silicone, solref 10 ms /
critical, solimp 0.6-0.95 over 3 mm so the first millimetres of the silicone yield).
Hand collision geoms carry ``priority=1`` so that the hand's friction (facts: 0.9 / 0.09) is
used against an object of default priority instead of MuJoCo's max-of-both rule.
Contact excludes: palm - l1 of each finger (the proximal capsule starts inside the palm
housing), palm - l0, and l0-l1, l1-l2, l2-l3 of each finger (neighbours overlap at joints).

Names: bodies ``palm``, ``f{i}_l{k}``; joints ``f{i}_j{k}``; geoms ``f{i}_l{k}_col`` /
``f{i}_l{k}_vis``, ``palm_col`` / ``palm_vis``; site ``f{i}_tip`` at the fingertip sphere centre
and ``palm_site`` at the palm origin; actuators named as ACTUATED_JOINT_NAMES.

The parts need ``<compiler angle="radian" autolimits="true"/>`` (joint ranges are in rad):
``hand_mjcf_parts`` returns it under the key ``compiler``.
"""

from __future__ import annotations

import math

import numpy as np

from tmd_torque.hand.description import (
    ACTUATED_JOINT_NAMES,
    HandDescription,
    default_hand,
)

ARMATURE_KGM2 = 2e-4
TIMESTEP_S = 0.002  # 500 Hz, the facts' control rate
TIP_SOLREF = (0.01, 1.0)
TIP_SOLIMP = (0.6, 0.95, 0.003, 0.5, 2.0)
LINK_SOLREF = (0.005, 1.0)
LINK_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)


def _f(v: float) -> str:
    return repr(float(v))  # shortest text that round-trips the double exactly


def _v(vs) -> str:
    return " ".join(_f(v) for v in vs)


def rpy_to_quat_wxyz(rpy_rad) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll): q = qz * qy * qx."""
    r, p, y = (0.5 * float(v) for v in rpy_rad)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), \
        math.sin(y)
    q = np.array(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ]
    )
    return q / np.linalg.norm(q)


def _check_gains(kp: float, kd: float) -> None:
    for name, v in (("kp", kp), ("kd", kd)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if kp <= 0.0:
        raise ValueError(f"kp must be > 0, got {kp!r}")


def _default_xml(hand: HandDescription) -> str:
    return f"""<default class="hand">
  <joint type="hinge" armature="{_f(ARMATURE_KGM2)}" damping="0" frictionloss="{
        _f(hand.joint_friction_nm)}" limited="true"/>
  <site group="4" size="0.004" rgba="1 0 0 1"/>
  <default class="hand_visual">
    <geom contype="0" conaffinity="0" group="2" density="0" material="hand_link_mat"/>
  </default>
  <default class="hand_collision">
    <geom group="3" density="0" priority="1" condim="3" friction="{
        _f(hand.link_friction)} 0.005 0.0001" solref="{_v(LINK_SOLREF)}" solimp="{
        _v(LINK_SOLIMP)}" rgba="0.5 0.5 0.9 0.4"/>
  </default>
  <default class="hand_fingertip">
    <geom group="3" density="0" priority="1" condim="4" friction="{
        _f(hand.tip_friction)} 0.005 0.0001" solref="{_v(TIP_SOLREF)}" solimp="{
        _v(TIP_SOLIMP)}" rgba="0.9 0.5 0.3 0.4"/>
  </default>
</default>"""


def _asset_xml() -> str:
    return """<material name="hand_link_mat" rgba="0.75 0.75 0.78 1"/>
<material name="hand_tip_mat" rgba="0.2 0.2 0.22 1"/>
<material name="hand_palm_mat" rgba="0.6 0.6 0.65 1"/>"""


def _body_xml(hand: HandDescription, *, mocap_base: bool, gravcomp: bool) -> str:
    palm = hand.palm
    c, h = palm.box_centre_m, palm.box_half_extents_m
    gc = ' gravcomp="1"' if gravcomp else ""
    mocap = ' mocap="true"' if mocap_base else ""
    lines = [
        f'<body name="{palm.name}" childclass="hand"{mocap}>',
        f'  <inertial pos="{_v(c)}" mass="{_f(palm.mass_kg)}" '
        f'diaginertia="{_v(palm.inertia_kgm2)}"/>',
        f'  <geom name="palm_vis" class="hand_visual" type="box" pos="{_v(c)}" size="{_v(h)}" '
        'material="hand_palm_mat"/>',
        f'  <geom name="palm_col" class="hand_collision" type="box" pos="{_v(c)}" size="{_v(h)}"/>',
        '  <site name="palm_site" pos="0 0 0"/>',
    ]
    for finger in hand.fingers:
        indent = "  "
        closers = []
        for k, (joint, link) in enumerate(zip(finger.joints, finger.links, strict=True)):
            if k == 0:
                quat = rpy_to_quat_wxyz(finger.base_rpy_rad)
                pose = f'pos="{_v(finger.base_xyz_m)}" quat="{_v(quat)}"'
            else:
                pose = f'pos="{_v(joint.origin_xyz_m)}"'
            lines.append(f'{indent}<body name="{link.name}" {pose}{gc}>')
            inner = indent + "  "
            lines.append(
                f'{inner}<inertial pos="{_v(link.com_m)}" mass="{_f(link.mass_kg)}" '
                f'diaginertia="{_v(link.inertia_kgm2)}"/>'
            )
            lines.append(
                f'{inner}<joint name="{joint.name}" axis="{_v(joint.axis)}" '
                f'range="{_f(joint.q_min_rad)} {_f(joint.q_max_rad)}"/>'
            )
            if link.collision_radius_m > 0.0:
                fromto = _v((link.capsule_from_m, 0, 0, link.capsule_to_m, 0, 0))
                cls = "hand_fingertip" if link.is_fingertip else "hand_collision"
                mat = ' material="hand_tip_mat"' if link.is_fingertip else ""
                lines.append(
                    f'{inner}<geom name="{link.name}_vis" class="hand_visual" type="capsule" '
                    f'fromto="{fromto}" size="{_f(link.collision_radius_m)}"{mat}/>'
                )
                lines.append(
                    f'{inner}<geom name="{link.name}_col" class="{cls}" type="capsule" '
                    f'fromto="{fromto}" size="{_f(link.collision_radius_m)}"/>'
                )
            if k == len(finger.links) - 1:
                lines.append(
                    f'{inner}<site name="{finger.tip_name}" pos="{_f(finger.tip_offset_m)} 0 0"/>'
                )
            closers.append(f"{indent}</body>")
            indent = inner
        lines.extend(reversed(closers))
    lines.append("</body>")
    return "\n".join(lines)


def _equality_xml(hand: HandDescription) -> str:
    out = []
    for j in hand.joints:
        if j.mimic_of is not None:
            out.append(
                f'<joint name="{j.name}_eq" joint1="{j.name}" joint2="{j.mimic_of}" '
                'polycoef="0 1 0 0 0" solref="0.004 1" solimp="0.99 0.999 0.001 0.5 2"/>'
            )
    return "\n".join(out)


def _actuator_xml(hand: HandDescription, kp: float, kd: float) -> str:
    joints = {j.name: j for j in hand.joints}
    out = []
    for name in ACTUATED_JOINT_NAMES:
        j = joints[name]
        out.append(
            f'<position name="{name}" joint="{name}" kp="{_f(kp)}" kv="{_f(kd)}" '
            f'ctrlrange="{_f(j.q_min_rad)} {_f(j.q_max_rad)}" '
            f'forcerange="{_f(-j.tau_max_nm)} {_f(j.tau_max_nm)}"/>'
        )
    return "\n".join(out)


def _contact_xml(hand: HandDescription) -> str:
    out = []
    for f in hand.fingers:
        names = [lk.name for lk in f.links]
        out.append(f'<exclude body1="{hand.palm.name}" body2="{names[0]}"/>')
        out.append(f'<exclude body1="{hand.palm.name}" body2="{names[1]}"/>')
        for a, b in zip(names[:-1], names[1:], strict=True):
            out.append(f'<exclude body1="{a}" body2="{b}"/>')
    return "\n".join(out)


def _sensor_xml(hand: HandDescription) -> str:
    out = []
    for j in hand.joints:
        out.append(f'<jointpos name="{j.name}_pos" joint="{j.name}"/>')
    for j in hand.joints:
        out.append(f'<jointvel name="{j.name}_vel" joint="{j.name}"/>')
    for name in ACTUATED_JOINT_NAMES:
        out.append(f'<actuatorfrc name="{name}_tau" actuator="{name}"/>')
    return "\n".join(out)


def hand_mjcf_parts(
    hand: HandDescription | None = None,
    *,
    mocap_base: bool = True,
    kp: float = 5.0,
    kd: float = 0.3,
    gravcomp: bool = True,
) -> dict[str, str]:
    """The hand's MJCF as pieces for composing a scene (hand + table + object).

    Each value is the *inner* XML of the MJCF section of the same name; wrap it in the tag:
    ``compiler`` (a full ``<compiler .../>`` element the scene must use: radians, autolimits),
    ``option`` (a full ``<option .../>`` element: 500 Hz, implicitfast, elliptic cones),
    ``default`` (the ``hand`` class tree, goes inside ``<default>``), ``asset``,
    ``worldbody`` (the ``palm`` body tree; ``mocap="true"`` if ``mocap_base``, else fixed at
    the world origin), ``contact`` (excludes), ``equality`` (``f{i}_j3 = f{i}_j2``),
    ``actuator`` (12 impedance position actuators, see the module docstring), ``sensor``
    (joint positions/velocities and actuator forces).

    kp: joint stiffness (N m/rad), kd: joint damping (N m s/rad), Eq. 8; ``gravcomp`` cancels
    the weight of the finger links (the hand's torque controllers compensate it; the optimizer
    of Sec. III ignores link weights).
    """
    hand = default_hand() if hand is None else hand
    if not isinstance(hand, HandDescription):
        raise ValueError(f"hand must be a HandDescription, got {type(hand).__name__}")
    _check_gains(kp, kd)
    return {
        "compiler": '<compiler angle="radian" autolimits="true"/>',
        "option": f'<option timestep="{_f(TIMESTEP_S)}" integrator="implicitfast" '
        'cone="elliptic" impratio="10"/>',
        "default": _default_xml(hand),
        "asset": _asset_xml(),
        "worldbody": _body_xml(hand, mocap_base=mocap_base, gravcomp=gravcomp),
        "contact": _contact_xml(hand),
        "equality": _equality_xml(hand),
        "actuator": _actuator_xml(hand, kp, kd),
        "sensor": _sensor_xml(hand),
    }


def hand_mjcf(
    hand: HandDescription | None = None,
    *,
    mocap_base: bool = True,
    kp: float = 5.0,
    kd: float = 0.3,
    gravcomp: bool = True,
) -> str:
    """A complete standalone MJCF model of the hand (see ``hand_mjcf_parts``)."""
    p = hand_mjcf_parts(hand, mocap_base=mocap_base, kp=kp, kd=kd, gravcomp=gravcomp)
    return f"""<mujoco model="tmd_hand">
{p["compiler"]}
{p["option"]}
<default>
{p["default"]}
</default>
<asset>
{p["asset"]}
</asset>
<worldbody>
<light name="hand_light" pos="0 0 1.0" dir="0 0 -1"/>
{p["worldbody"]}
</worldbody>
<contact>
{p["contact"]}
</contact>
<equality>
{p["equality"]}
</equality>
<actuator>
{p["actuator"]}
</actuator>
<sensor>
{p["sensor"]}
</sensor>
</mujoco>
"""
