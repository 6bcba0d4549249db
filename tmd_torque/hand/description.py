"""The one description of the DLR-Hand-II-class hand (paper Sec. III-A, Fig. 2).

Kinematic structure (all numbers from /work/shared/reference/hand-and-peers-facts.md)
------------------------------------------------------------------------------------
Four identical fingers ``f1``..``f4`` (``f4`` is the opposing thumb). Finger ``i`` is mounted
in the palm (= hand) frame at the base pose ``T_palm_base = (R(rpy), xyz)`` with the URDF
convention ``R(rpy) = Rz(yaw) Ry(pitch) Rx(roll)``. In the finger base frame

- the finger extends along local **+x** (at q = 0 all four fingers point out of the palm
  through its top face, palm +z; see ``test/test_hand_description.py``),
- ``j0`` (abduction) turns about local **+z**, which is the palm-normal direction of the
  finger, so the finger spreads sideways,
- ``j1`` (proximal flexion) turns about local **-y** at the same origin as ``j0``
  (the axes intersect), then ``j2`` (middle) and ``j3`` (distal) about the same local -y axis
  at x = 75 mm and x = 75 + 40 mm.

With the rotation formula R(a, q) x = x cos q + (a x x) sin q and a = -y, positive flexion
moves the finger axis from +x toward **+z** of the base frame. For fingers 1-3 the base +z
points to palm +x (toward the thumb, which sits at palm x = +52 mm), for the thumb it
points to palm -x (toward the fingers): positive flexion closes the hand, the fingers and
the thumb oppose each other above the palm's inner (top, +z) face, the Fig. 2 grasp space.
The sign of ``j0`` is a convention (positive = rotation about base +z).

Links (frame at the joint that moves them, link extends along local +x):
``l0`` (zero length, between j0 and j1), ``l1`` proximal 75 mm, ``l2`` middle 40 mm,
``l3`` distal 40 mm from the distal joint to the fingertip sphere centre (the ``tip`` frame).
The facts quote a fingertip hemisphere of radius about 14 mm reaching about 47 mm past the
distal joint; with the 40 mm distal length the sphere centre is the kinematic reference and
the hemisphere (r = 14 mm) reaches 54 mm: we keep 40 mm (kinematics) and 14 mm (silicone
tip) and accept the 7 mm difference to the 47 mm mesh estimate.

Collision geometry (chosen here, used by URDF, MJCF and the contact points alike):
capsules along the link axis from the joint to the next joint, radius 12 mm (proximal),
11 mm (middle); the distal link is the silicone fingertip, a capsule of radius 14 mm from
the distal joint to the fingertip sphere centre, whose end hemisphere is the fingertip.
``l0`` has no collision geometry (it sits inside the palm housing). The palm is the box
x -73..77 mm, y -90..74 mm, z -3..153 mm.

Masses: palm 1.0 kg; per finger l0/l1/l2/l3 = 0.1/0.1/0.075/0.025 kg (2.2 kg in total; the
facts quote both these numbers and "1.8 kg hand", we keep the per-part numbers). Inertias
are those of solid primitives: palm a box, l0 a sphere of radius 15 mm, l1..l3 solid
cylinders of the collision radius and the link length, centre of mass at mid-link.

Actuation and coupling (ARCHITECTURE.md)
----------------------------------------
16 kinematic joints ``f{i}_j{k}``, 12 actuated ``f{i}_j0 f{i}_j1 f{i}_j2``; ``j3 = j2``:

    q_16 = C q_12,   C in {0, 1}^{16 x 12},   C[f_j3, f_j2] = 1,
    qdot_16 = C qdot_12,  J_act = J_16 C,  tau_act = C^T tau_16 (so tau_j2_act = tau_j2 + tau_j3).

Torque limits (N m, symmetric): abduction 1.0, proximal flexion 2.0, coupled middle 1.2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

N_FINGERS = 4
N_JOINTS_PER_FINGER = 4
N_ACTUATED_PER_FINGER = 3
N_JOINTS = N_FINGERS * N_JOINTS_PER_FINGER  # 16
N_ACTUATED = N_FINGERS * N_ACTUATED_PER_FINGER  # 12

FINGER_NAMES: tuple[str, ...] = ("f1", "f2", "f3", "f4")
THUMB_NAME = "f4"
PALM_NAME = "palm"
#: kinematic joints in order j0..j3 of f1, then f2, ...
JOINT_NAMES: tuple[str, ...] = tuple(
    f"{f}_j{k}" for f in FINGER_NAMES for k in range(N_JOINTS_PER_FINGER)
)
#: actuated joints (ARCHITECTURE.md order); f{i}_j2 drives f{i}_j2 and f{i}_j3
ACTUATED_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{f}_j{k}" for f in FINGER_NAMES for k in range(N_ACTUATED_PER_FINGER)
)
#: links per finger, ``f{i}_l0`` .. ``f{i}_l3``, and the fingertip frame ``f{i}_tip``
LINK_NAMES: tuple[str, ...] = (PALM_NAME,) + tuple(
    f"{f}_l{k}" for f in FINGER_NAMES for k in range(N_JOINTS_PER_FINGER)
)
TIP_NAMES: tuple[str, ...] = tuple(f"{f}_tip" for f in FINGER_NAMES)

# --- joint ranges (rad), facts: Justin hands -------------------------------------------------
ABDUCTION_RANGE_RAD = (math.radians(-30.0), math.radians(30.0))
PROXIMAL_RANGE_RAD = (math.radians(-20.0), math.radians(86.0))
MIDDLE_RANGE_RAD = (math.radians(-10.0), math.radians(105.0))
DISTAL_RANGE_RAD = MIDDLE_RANGE_RAD

# --- torque limits (N m), ARCHITECTURE.md ---------------------------------------------------
TAU_ABDUCTION_MAX_NM = 1.0
TAU_PROXIMAL_MAX_NM = 2.0
TAU_COUPLED_MAX_NM = 1.2

_FINGER_RANGES_RAD = (ABDUCTION_RANGE_RAD, PROXIMAL_RANGE_RAD, MIDDLE_RANGE_RAD, DISTAL_RANGE_RAD)

#: (16,) lower / upper joint limits, rad
Q_MIN_FULL_RAD: np.ndarray = np.array([r[0] for _ in FINGER_NAMES for r in _FINGER_RANGES_RAD])
Q_MAX_FULL_RAD: np.ndarray = np.array([r[1] for _ in FINGER_NAMES for r in _FINGER_RANGES_RAD])
#: (12,) lower / upper actuated joint limits, rad
Q_MIN_RAD: np.ndarray = np.array([r[0] for _ in FINGER_NAMES for r in _FINGER_RANGES_RAD[:3]])
Q_MAX_RAD: np.ndarray = np.array([r[1] for _ in FINGER_NAMES for r in _FINGER_RANGES_RAD[:3]])
#: (12,) symmetric actuated torque limits, N m
TAU_MAX_NM: np.ndarray = np.tile(
    [TAU_ABDUCTION_MAX_NM, TAU_PROXIMAL_MAX_NM, TAU_COUPLED_MAX_NM], N_FINGERS
).astype(float)
TAU_MIN_NM: np.ndarray = -TAU_MAX_NM
for _a in (Q_MIN_FULL_RAD, Q_MAX_FULL_RAD, Q_MIN_RAD, Q_MAX_RAD, TAU_MAX_NM, TAU_MIN_NM):
    _a.setflags(write=False)

#: index of each actuated joint in JOINT_NAMES
ACTUATED_TO_FULL_INDEX: np.ndarray = np.array([JOINT_NAMES.index(n) for n in ACTUATED_JOINT_NAMES])
ACTUATED_TO_FULL_INDEX.setflags(write=False)

# --- finger base poses in the palm frame (facts table; xyz m, rpy rad) -----------------------
FINGER_BASE_XYZ_M: dict[str, tuple[float, float, float]] = {
    "f1": (-0.00579, -0.06115, 0.13262),
    "f2": (-0.04815, -0.01210, 0.13330),
    "f3": (-0.04598, 0.02769, 0.13884),
    "f4": (0.05226, 0.02699, 0.10262),
}
FINGER_BASE_RPY_RAD: dict[str, tuple[float, float, float]] = {
    "f1": (0.1446, -1.4855, -2.4465),
    "f2": (-0.3846, -1.3373, -2.7085),
    "f3": (-0.3846, -1.3373, -2.7085),
    "f4": (0.5470, -0.9824, -0.5784),
}

#: local axis (finger base / link frame) along which every finger link extends
LINK_AXIS_LOCAL = (1.0, 0.0, 0.0)
#: local axis of the abduction joint j0
ABDUCTION_AXIS_LOCAL = (0.0, 0.0, 1.0)
#: local axis of the flexion joints j1, j2, j3 (positive flexion curls +x toward +z)
FLEXION_AXIS_LOCAL = (0.0, -1.0, 0.0)
#: local direction toward which flexion curls the finger: the finger's inner side
FLEXION_SIDE_LOCAL = (0.0, 0.0, 1.0)


def rpy_to_matrix(rpy_rad) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (URDF/ROS convention), returns (3, 3)."""
    r, p, y = (float(v) for v in rpy_rad)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), \
        math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint: origin (m) and axis in the parent link frame, range (rad).

    ``tau_max_nm`` is the actuator limit for actuated joints and ``None`` for the coupled j3.
    """

    name: str
    parent: str
    child: str
    origin_xyz_m: tuple[float, float, float]
    origin_rpy_rad: tuple[float, float, float]
    axis: tuple[float, float, float]
    q_min_rad: float
    q_max_rad: float
    tau_max_nm: float | None
    mimic_of: str | None = None  # j3 mimics j2 with multiplier 1, offset 0


@dataclass(frozen=True)
class LinkSpec:
    """One rigid link: mass (kg), centre of mass (m, link frame), inertia about the com (kg m^2,
    link axes), collision capsule along +x from ``capsule_from_m`` to ``capsule_to_m`` (radius
    ``collision_radius_m``; radius 0 = no collision geometry); ``is_fingertip`` marks the
    silicone fingertip (own contact class)."""

    name: str
    mass_kg: float
    com_m: tuple[float, float, float]
    inertia_kgm2: tuple[float, float, float]  # principal, about com, link axes
    length_m: float
    collision_radius_m: float
    capsule_from_m: float = 0.0
    capsule_to_m: float = 0.0
    is_fingertip: bool = False


@dataclass(frozen=True)
class PalmSpec:
    """The palm: mass (kg), collision box (m, palm frame); inertia of a solid box (com = centre)."""

    name: str = PALM_NAME
    mass_kg: float = 1.0
    box_min_m: tuple[float, float, float] = (-0.073, -0.090, -0.003)
    box_max_m: tuple[float, float, float] = (0.077, 0.074, 0.153)
    #: outward normal of the palm's inner face (the face the fingers close over)
    inner_face_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    @property
    def box_centre_m(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.box_min_m) + np.asarray(self.box_max_m))

    @property
    def box_half_extents_m(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.box_max_m) - np.asarray(self.box_min_m))

    @property
    def inertia_kgm2(self) -> tuple[float, float, float]:
        sx, sy, sz = 2.0 * self.box_half_extents_m
        m = self.mass_kg
        return (m * (sy**2 + sz**2) / 12.0, m * (sx**2 + sz**2) / 12.0, m * (sx**2 + sy**2) / 12.0)


@dataclass(frozen=True)
class FingerSpec:
    """One finger: base pose in the palm frame, its 4 joints j0..j3 and 4 links l0..l3, and the
    fingertip frame ``tip`` (fingertip sphere centre, ``tip_offset_m`` along +x of l3)."""

    name: str
    base_xyz_m: tuple[float, float, float]
    base_rpy_rad: tuple[float, float, float]
    joints: tuple[JointSpec, ...]
    links: tuple[LinkSpec, ...]
    tip_name: str
    tip_offset_m: float
    fingertip_radius_m: float

    @property
    def R_palm_base(self) -> np.ndarray:  # noqa: N802 (rotation matrices are capital R)
        return rpy_to_matrix(self.base_rpy_rad)

    @property
    def p_palm_base_m(self) -> np.ndarray:
        return np.asarray(self.base_xyz_m, dtype=float)


@dataclass(frozen=True)
class HandDescription:
    """The whole hand: palm, 4 fingers, the actuated/full joint maps and limits."""

    palm: PalmSpec
    fingers: tuple[FingerSpec, ...]
    tip_friction: float = 0.9  # facts: silicone fingertips
    link_friction: float = 0.09  # facts: other links
    joint_friction_nm: float = 0.02  # facts: static joint friction
    joint_names: tuple[str, ...] = field(default=JOINT_NAMES)
    actuated_joint_names: tuple[str, ...] = field(default=ACTUATED_JOINT_NAMES)

    @property
    def joints(self) -> tuple[JointSpec, ...]:
        """All 16 joints in JOINT_NAMES order."""
        return tuple(j for f in self.fingers for j in f.joints)

    @property
    def links(self) -> tuple[LinkSpec, ...]:
        """All 16 finger links (palm excluded), f1_l0 .. f4_l3."""
        return tuple(lk for f in self.fingers for lk in f.links)

    def link(self, name: str) -> LinkSpec:
        for lk in self.links:
            if lk.name == name:
                return lk
        raise ValueError(f"unknown link {name!r}")

    def finger(self, name: str) -> FingerSpec:
        for f in self.fingers:
            if f.name == name:
                return f
        raise ValueError(f"unknown finger {name!r}")

    @property
    def q_min_full_rad(self) -> np.ndarray:
        return np.array([j.q_min_rad for j in self.joints])

    @property
    def q_max_full_rad(self) -> np.ndarray:
        return np.array([j.q_max_rad for j in self.joints])

    @property
    def q_min_rad(self) -> np.ndarray:
        return self.q_min_full_rad[ACTUATED_TO_FULL_INDEX]

    @property
    def q_max_rad(self) -> np.ndarray:
        return self.q_max_full_rad[ACTUATED_TO_FULL_INDEX]

    @property
    def tau_max_nm(self) -> np.ndarray:
        return np.array([self.joints[i].tau_max_nm for i in ACTUATED_TO_FULL_INDEX], dtype=float)

    @property
    def tau_min_nm(self) -> np.ndarray:
        return -self.tau_max_nm

    @property
    def total_mass_kg(self) -> float:
        return self.palm.mass_kg + sum(lk.mass_kg for lk in self.links)


def _cylinder_inertia(mass_kg: float, radius_m: float, length_m: float):
    """Solid cylinder along x: Ixx = m r^2 / 2, Iyy = Izz = m (3 r^2 + L^2) / 12."""
    ixx = 0.5 * mass_kg * radius_m**2
    iyy = mass_kg * (3.0 * radius_m**2 + length_m**2) / 12.0
    return (ixx, iyy, iyy)


def _make_finger(name: str) -> FingerSpec:
    lengths_m = (0.0, 0.075, 0.040, 0.040)
    masses_kg = (0.1, 0.1, 0.075, 0.025)
    radii_m = (0.0, 0.012, 0.011, 0.014)
    links = []
    for k in range(N_JOINTS_PER_FINGER):
        L, m, r = lengths_m[k], masses_kg[k], radii_m[k]
        if k == 0:
            inertia = (0.4 * m * 0.015**2,) * 3  # solid sphere r = 15 mm at the base
        else:
            inertia = _cylinder_inertia(m, r, L)
        links.append(
            LinkSpec(
                name=f"{name}_l{k}",
                mass_kg=m,
                com_m=(0.5 * L, 0.0, 0.0),
                inertia_kgm2=inertia,
                length_m=L,
                collision_radius_m=r,
                capsule_from_m=0.0,
                capsule_to_m=L,
                is_fingertip=(k == 3),
            )
        )
    axes = (ABDUCTION_AXIS_LOCAL, FLEXION_AXIS_LOCAL, FLEXION_AXIS_LOCAL, FLEXION_AXIS_LOCAL)
    origins = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (lengths_m[1], 0.0, 0.0), (lengths_m[2], 0.0, 0.0))
    tau = (TAU_ABDUCTION_MAX_NM, TAU_PROXIMAL_MAX_NM, TAU_COUPLED_MAX_NM, None)
    parents = (f"{name}_base", f"{name}_l0", f"{name}_l1", f"{name}_l2")
    joints = []
    for k in range(N_JOINTS_PER_FINGER):
        joints.append(
            JointSpec(
                name=f"{name}_j{k}",
                parent=parents[k],
                child=f"{name}_l{k}",
                origin_xyz_m=origins[k],
                origin_rpy_rad=(0.0, 0.0, 0.0),
                axis=axes[k],
                q_min_rad=_FINGER_RANGES_RAD[k][0],
                q_max_rad=_FINGER_RANGES_RAD[k][1],
                tau_max_nm=tau[k],
                mimic_of=f"{name}_j2" if k == 3 else None,
            )
        )
    return FingerSpec(
        name=name,
        base_xyz_m=FINGER_BASE_XYZ_M[name],
        base_rpy_rad=FINGER_BASE_RPY_RAD[name],
        joints=tuple(joints),
        links=tuple(links),
        tip_name=f"{name}_tip",
        tip_offset_m=lengths_m[3],
        fingertip_radius_m=radii_m[3],
    )


def default_hand() -> HandDescription:
    """The DLR-Hand-II-class hand of the facts file (see the module docstring)."""
    return HandDescription(palm=PalmSpec(), fingers=tuple(_make_finger(n) for n in FINGER_NAMES))


def coupling_matrix() -> np.ndarray:
    """C (16 x 12): q_16 = C q_12; each actuated joint maps to itself, ``f_j3`` copies ``f_j2``.

    J_act = J_16 C and tau_act = C^T tau_16 (tau_j2_act = tau_j2 + tau_j3)."""
    C = np.zeros((N_JOINTS, N_ACTUATED))
    for a, name in enumerate(ACTUATED_JOINT_NAMES):
        C[JOINT_NAMES.index(name), a] = 1.0
        if name.endswith("_j2"):
            C[JOINT_NAMES.index(name[:-1] + "3"), a] = 1.0
    return C


_C = coupling_matrix()
_C.setflags(write=False)


def _check_vec(q, n: int, what: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != n:
        raise ValueError(f"{what} must have shape (..., {n}), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{what} contains NaN or inf")
    return q


def actuated_to_full(q12) -> np.ndarray:
    """q_16 = C q_12 for q12 of shape (12,) or (..., 12); returns (..., 16)."""
    q12 = _check_vec(q12, N_ACTUATED, "q12")
    return q12 @ _C.T


def full_to_actuated(q16) -> np.ndarray:
    """q_12 from q_16 (..., 16): the j0, j1, j2 entries; j3 (= j2 by the coupling) is dropped.

    For velocities use the same map; for generalized forces use ``tau_12 = C^T tau_16``
    (``full_forces_to_actuated``), which adds the j3 share to j2."""
    q16 = _check_vec(q16, N_JOINTS, "q16")
    return q16[..., ACTUATED_TO_FULL_INDEX]


def full_forces_to_actuated(tau16_nm) -> np.ndarray:
    """tau_12 = C^T tau_16 (N m): the generalized force of each actuated joint (pair)."""
    tau16_nm = _check_vec(tau16_nm, N_JOINTS, "tau16_nm")
    return tau16_nm @ _C


def check_q12(q12, *, within_limits: bool = False, tol_rad: float = 1e-9) -> np.ndarray:
    """Validate a (12,) actuated configuration (finite; optionally within Q_MIN/Q_MAX)."""
    q12 = _check_vec(q12, N_ACTUATED, "q12")
    if q12.shape != (N_ACTUATED,):
        raise ValueError(f"q12 must have shape (12,), got {q12.shape}")
    if within_limits and (np.any(q12 < Q_MIN_RAD - tol_rad) or np.any(q12 > Q_MAX_RAD + tol_rad)):
        raise ValueError("q12 outside the joint range [Q_MIN_RAD, Q_MAX_RAD]")
    return q12
