"""Grasp sampler: a stand-in for the paper's grasp network (Sec. IV-B, grasps of [20]).

Per candidate k (all randomness from the injected generator):

1. Approach direction a_k (object frame, unit; the direction the hand moves in), uniform on the
   sphere cap a_z <= ``max_approach_z`` (no approaches from below the table).
2. Palm orientation: the hand's approach axis (palm inner-face normal, hand +z) along a_k,
   rotated about it by psi_k ~ U(0, 2 pi):  R_object_hand = [x, a x x, a] with
   x = cos psi x0 + sin psi (a x x0), x0 any unit vector orthogonal to a.
3. Pre-shape q0: abduction ~ U(+-``abduction_max_rad``), flexion j1 ~ U(``preshape_j1_rad``),
   j2 ~ U(``preshape_j2_rad``): the fingers open (negative flexion spreads them) for the approach.
4. Approach: the hand's grasp centre (on the palm axis between fingers and thumb) is aimed at
   the object's centre of mass plus a lateral offset (uniform in a disc of radius
   ``lateral_offset_m``) plus a lift u (z_max - c_z) ``aim_lift_frac``, u ~ U(0, 1), that
   keeps the large palm of side grasps above the table; the hand moves along a_k until the
   palm is ``palm_gap`` ~ U(``palm_gap_range_m``) from the object or any other hand geom is
   2 mm from the object or the table top. The standoff s solves D(s) = 0 for
   D(s) = min(d_palm(s) - gap, d_fingers(s) - 2 mm, d_table(s) - 2 mm), d from MuJoCo's
   ``mj_geomDistance``, by sphere tracing s <- s - D(s) (|dD/ds| <= 1, so it never passes the
   root). Candidates whose hand starts inside the table (low side approaches) are rejected.
5. Proposal closing: in a small MuJoCo scene (hand on a mocap base, object fixed, table plane
   at z = 0, no gravity; ``ClosingScene``, which also serves the approach of step 4) the
   position targets of j1 and j2 of all fingers ramp simultaneously from q0 to fully closed
   within ``close_time_s``; a finger's targets freeze at its measured angles plus
   ``hold_torque_nm / kp`` as soon as its contact normal force on the object (or the table)
   exceeds ``stop_force_n``. After ``settle_time_s`` the measured q is the grasp's q, the
   nominal closed hand that the evaluation protocol closes towards (``sim.protocol``, step 3:
   from q opened by ``open_offset_rad``). This closing only proposes; whether the grasp holds
   is decided by the protocol's own closing (holding check below).
6. Contacts: ``grasp_contacts`` (hand potential points within ``contact_threshold_m``, the
   contacts module's 0.25 mm by default). A candidate is kept when
   the thumb and at least one other finger touch the object (fingers resting on the table are
   listed in ``meta["fingers_on_table"]``).

Grasp types (``grasp_types``, module ``tmd_torque.grasps.grasp_types``). Steps 2-4 above are
the power grasp. With ``grasp_types = "auto"`` (the choice rule by the object's extents) or a
tuple of names, each candidate k gets a type (counts by the shares, order permuted by the
generator, drawn after the power grasp's draws so that ``("power",)``, the default, gives the
candidates of the power grasp alone bit for bit). A pinch type (precision, tripod, lateral) draws
its own approach from above (a_z <= -0.5), pre-shape, aim and hand pose from a generator seeded
by (one draw of the sampler's generator, k): the pinch point of the thumb and the opposing
finger(s), computed from the kinematics along the closing ramp, goes to an aim point on the
object's local narrow run at most a fingertip radius deep, with the pinch axis near horizontal;
the hand moves along a until that pose or until a finger comes within ``finger_clearance_m`` of
the object or the table or the palm within ``pinch_palm_gap_m`` of the object (so the palm need
not touch); in the closing only the type's closing fingers go on to closed, the idle ones stop
just past the pinch. ``meta["grasp_type"]`` records the type of every candidate.

Options for thin, flat and small objects (all off by default):
``pinch_roll_search`` turns a placed pinch about its own pinch axis until the whole hand clears
the table and the object (``roll_pinch``; otherwise the approach may stop short where the palm
or an idle finger meets the table, and the pinch closes above the object);
``pinch_through_com`` aims the pinch line through the vertical of the centre of mass
(``grasp_types``, T11: two point contacts resist no moment about their line);
``power_rim`` takes a flat object lying on a pedestal by its rim with the power grasp
(``rim_power_pose``: the approach levelled, the thumb-finger axis vertical within 15 deg with
the thumb on top, the aim
at mid-thickness through the centre of mass's vertical, so that the palm stops at the rim and
the thumb and fingers close above and below the overhang; with ``"auto"`` such an object's power
share is raised to ``RIM_POWER_SHARE``; a two-fingertip pinch across the rim resists no moment
of the weight on its 5-10 cm lever arm, the fingers' links along the rim do);
``pinch_idle_curled`` curls the idle fingers toward the palm (T9); ``opposition_from_sim`` keeps
a candidate whose proposal closing has the thumb and another finger on the object in MuJoCo's
contacts even where no potential point lies within the threshold. A pedestal instead of the
table (``sim.settings.SimSettings.pedestal_rim_m``, through ``sim_settings``) is seen by the
closing scene as the same box and lets a pinch pass below the object's rim (T10).

Where the candidates end: ``sample_grasp_set``'s ``SamplingReport`` counts per grasp type the
candidates drawn, rejected before the holding check (``no_aim``, ``no_pinch``,
``no_clear_roll``, ``no_standoff``, ``no_opposition``) and kept, and of the kept ones those never
checked (their group filled first) and each holding-check outcome (``CHECK_OUTCOMES``,
``check_outcome``).

Score (default, ``score_kind = "epsilon_gws"``): the Ferrari-Canny epsilon quality, the radius of
the largest origin-centred ball in the convex hull of the contact wrenches

    w_ij = [f_ij ; (p_i - c) x f_ij / L],  f_ij = -n_i + mu (cos phi_j t1_i + sin phi_j t2_i),

8 friction-cone edges per contact, mu_i the hand's friction of the contact's link (0.9 on the
silicone fingertips, 0.09 elsewhere; the simulator's values), L = the largest distance of an object
vertex from the centre of mass c; epsilon = 0 without force closure. Ties are broken by the
number of fingers in contact, then contacts. ``score_fn(obj, contacts, grasp) -> float``
replaces it (e.g. by the optimizer's F_g^max) with ``score_kind`` naming it.

Selection (Sec. IV-B): the kept candidates are split into eight approach-direction groups by
spherical k-means (k-means++ seeding from the generator, cosine similarity), groups numbered by
decreasing downward component -a_z of their mean direction (group 0 ~ top grasps); the best
``per_group`` (3) of each group are returned: 24 grasps per object when every group has enough.

Holding check: a grasp is returned only if it can hold weight after the closing that the label
generator and the evaluation will run. Going down each group in score order, a candidate is
accepted when ``protocol_check`` passes: the grasp is closed by the evaluation protocol itself
(``sim.protocol.close_and_bound``: ``GraspSimulation.close`` in ``sim.scene.build_scene``'s
scene, table, object pose noise and settling of ``sim_settings``, the defaults of
``sim.settings.SimSettings`` unless given), and the verified F_g^max (``optimizer.fg_max``, the
elastic model with the torque limits, the planned friction of ``hand.friction`` (0.8 x the
simulated friction of each link), gravity along the object's -z) of the CLOSED grasp (measured
q, actual hand pose, contacts within ``contact_threshold_m``) is >= ``min_fg_max_n`` (0.5 N).
The pose-noise seed of that closing is the index the grasp takes in the returned list, the seed
with which ``data.labels`` closes grasp j (the groups are filled in order, so the index is known
when the candidate is checked): the label generator's closing of a returned grasp is the checked
one, bit for bit (the evaluation closes grasp i with its own seed, whose pose noise of
0.1 mm / 0.1 deg can change a closing: the check does not cover that); ``sample_grasp_set``'s
``closings`` hands these checked closings to the label step, which then need not run them
again. The stored grasp is the
one that was checked (the proposal's pose and q, the
protocol's nominal input), not the closed result. The F_g^max search is capped by
``fg_max_solves`` and ``fg_max_time_s``; its generator is seeded from the sampler's generator
and the candidate index; it stops as soon as a load >= the threshold is verified. Checked
grasps carry ``meta["protocol_seed"]``, ``meta["fg_verified_n"]`` (that verified load: a lower
bound of F_g^max, >= the threshold for accepted grasps), ``meta["fg_max_rigid_bound_n"]`` (the
rigid F_g^max, an upper bound) and the closed grasp's ``meta["protocol_n_contacts"]`` and
``meta["protocol_fingers_in_contact"]``. On a pedestal (``sim_settings.pedestal_rim_m`` > 0)
every returned grasp carries ``meta["sim_support"]``, the pedestal's settings
(``sim.settings.support_meta``), so that an evaluation closes it on the support it was planned
on (``sim.settings.support_settings``). Groups with fewer than ``per_group`` accepted grasps
are reported (``sample_grasp_set``'s ``SamplingReport``, and a log line); ``min_fg_max_n = 0``
switches the check off (the grasp network's plain top 3).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from tmd_torque.grasps.contacts import DEFAULT_THRESHOLD_M, GraspContacts, contacts_at_pose
from tmd_torque.grasps.format import N_GROUPS, Grasp
from tmd_torque.grasps.grasp_types import (
    GRASP_TYPES,
    PINCH_MAX_APPROACH_Z,
    PINCH_PRESHAPE_TRIES,
    POWER,
    PinchKinematics,
    assign_types,
    closing_target,
    pinch_closing_target,
    place_pinch,
    sample_preshape,
    surface_points,
    surface_points_normals,
    type_weights,
)
from tmd_torque.hand.description import (
    ACTUATED_JOINT_NAMES,
    FINGER_NAMES,
    JOINT_NAMES,
    Q_MAX_RAD,
    Q_MIN_RAD,
    THUMB_NAME,
    HandDescription,
    default_hand,
)
from tmd_torque.hand.friction import contact_friction
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.hand.mjcf import hand_mjcf_parts
from tmd_torque.objects import ObjectModel
from tmd_torque.objects.mjcf import object_mjcf_parts
from tmd_torque.sim.settings import SimSettings, support_meta

log = logging.getLogger(__name__)

ScoreFn = Callable[[ObjectModel, GraspContacts, Grasp], float]
#: finger index (0..3) of each of the 12 actuated joints (3 per finger, ACTUATED_JOINT_NAMES)
_JOINT_FINGER = np.repeat(np.arange(len(FINGER_NAMES)), 3)


@dataclass(frozen=True)
class SamplerConfig:
    """Settings of ``sample_grasps`` (units in the names; see the module docstring)."""

    n_candidates: int = 512
    n_groups: int = N_GROUPS
    per_group: int = 3
    max_approach_z: float = 0.1
    abduction_max_rad: float = 0.25
    preshape_j1_rad: tuple[float, float] = (-0.35, -0.1)
    preshape_j2_rad: tuple[float, float] = (-0.17, 0.0)
    aim_lift_frac: float = 0.6
    palm_gap_range_m: tuple[float, float] = (0.003, 0.04)
    lateral_offset_m: float = 0.012
    finger_clearance_m: float = 0.002
    close_j1_rad: float = 1.45
    close_j2_rad: float = 1.7
    close_time_s: float = 0.5
    settle_time_s: float = 0.15
    kp_nm_per_rad: float = 10.0
    kd_nms_per_rad: float = 0.3
    stop_force_n: float = 0.3
    hold_torque_nm: float = 0.05
    min_fg_max_n: float = 0.5
    fg_max_solves: int = 8
    fg_max_time_s: float | None = None
    #: ``optimizer.solver.SolverOptions`` of the F_g^max check (None: the defaults)
    solver_options: object = None
    contact_threshold_m: float = DEFAULT_THRESHOLD_M
    #: ``sim.settings.SimSettings`` of the protocol closing of the F_g^max check (None: the
    #: defaults, those of the label generator and the evaluation)
    sim_settings: object = None
    #: grasp types of the candidates (``grasps.grasp_types``): "auto" = the choice rule (T4) by
    #: the object's extents; a tuple of type names = equal shares of those; ("power",) = the
    #: power grasp alone (the candidates of the sampler before the other types, bit for bit)
    grasp_types: str | tuple[str, ...] = ("power",)
    #: pinch types: the fingers start this much wider than the object's width (m, range)
    pinch_opening_m: tuple[float, float] = (0.005, 0.015)
    #: pinch types: the palm's smallest distance from the object during the approach (m)
    pinch_palm_gap_m: float = 0.003
    #: keep a candidate also when MuJoCo's contacts of the proposal closing (not only the
    #: planned contacts within ``contact_threshold_m``) have the thumb and another finger on
    #: the object; the holding check decides either way
    opposition_from_sim: bool = False
    #: pinch types: turn the hand about the pinch axis until the whole hand clears the table
    #: (``roll_pinch``); off: the drawn approach, which may stop short at the table
    pinch_roll_search: bool = False
    #: pinch types: aim the pinch line through the vertical of the centre of mass
    #: (``grasp_types``, T11) instead of at a uniform anchor with a drawn depth
    pinch_through_com: bool = False
    #: pinch types: the idle fingers start curled toward the palm and hold there
    #: (``grasp_types``, T9) instead of following the ramp near straight (T7)
    pinch_idle_curled: bool = False
    #: on a pedestal (``sim_settings.pedestal_rim_m`` > 0), a flat object (e_min / e_mid <
    #: ``RIM_FLAT_RATIO``) gets power grasps from its rim (``rim_power_pose``): the approach
    #: horizontal, the thumb-finger axis vertical (thumb up), the aim at mid-thickness; with
    #: ``"auto"`` the power share of such an object is at least ``RIM_POWER_SHARE``
    power_rim: bool = False

    def __post_init__(self) -> None:
        def pos(name, v):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"SamplerConfig.{name} must be a positive number, got {v!r}")

        if not isinstance(self.n_candidates, int) or self.n_candidates < 1:
            raise ValueError(f"n_candidates must be a positive integer, got {self.n_candidates}")
        if not (1 <= self.n_groups <= N_GROUPS) or self.per_group < 1:
            raise ValueError(f"n_groups must be in 1..{N_GROUPS} and per_group >= 1")
        if not (-1.0 < self.max_approach_z <= 1.0):
            raise ValueError("max_approach_z must lie in (-1, 1]")
        for name in ("close_time_s", "settle_time_s", "kp_nm_per_rad", "stop_force_n",
                     "lateral_offset_m", "finger_clearance_m", "contact_threshold_m"):
            pos(name, getattr(self, name))
        if not (isinstance(self.min_fg_max_n, (int, float)) and math.isfinite(self.min_fg_max_n)
                and self.min_fg_max_n >= 0):
            raise ValueError(f"min_fg_max_n must be a number >= 0 N, got {self.min_fg_max_n!r}")
        if not isinstance(self.fg_max_solves, int) or self.fg_max_solves < 1:
            raise ValueError(f"fg_max_solves must be an integer >= 1, got {self.fg_max_solves!r}")
        if self.fg_max_time_s is not None:
            pos("fg_max_time_s", self.fg_max_time_s)
        if self.sim_settings is not None and not isinstance(self.sim_settings, SimSettings):
            raise ValueError("SamplerConfig.sim_settings must be SimSettings or None, got "
                             f"{type(self.sim_settings).__name__}")
        lo, hi = self.palm_gap_range_m
        if not (0 < lo <= hi < 0.2):
            raise ValueError(f"palm_gap_range_m must satisfy 0 < lo <= hi < 0.2, got {lo, hi}")
        gt = self.grasp_types
        if gt != "auto" and not (isinstance(gt, tuple) and gt
                                 and all(t in GRASP_TYPES for t in gt) and len(set(gt)) == len(gt)):
            raise ValueError(f"grasp_types must be 'auto' or a tuple of distinct names of "
                             f"{GRASP_TYPES}, got {gt!r}")
        lo, hi = self.pinch_opening_m
        if not (0 < lo <= hi < 0.1):
            raise ValueError(f"pinch_opening_m must satisfy 0 < lo <= hi < 0.1, got {lo, hi}")
        pos("pinch_palm_gap_m", self.pinch_palm_gap_m)

    def type_shares(self, extents_m, rim: bool = False) -> dict[str, float]:
        """The share of each grasp type for an object of these extents (m); ``rim``: the
        object takes rim power grasps (``power_rim``), its power share is raised to at least
        ``RIM_POWER_SHARE`` (the others scaled to the rest)."""
        if self.grasp_types == "auto":
            w = type_weights(extents_m)
            if rim and w[POWER] < RIM_POWER_SHARE:
                rest = 1.0 - w[POWER]
                w = {k: (RIM_POWER_SHARE if k == POWER
                         else v * (1.0 - RIM_POWER_SHARE) / rest) for k, v in w.items()}
            return w
        return {t: 1.0 / len(self.grasp_types) for t in self.grasp_types}


#: ``power_rim``: an object is flat when e_min / e_mid is below this (plates, thin books)
RIM_FLAT_RATIO = 0.35
#: ``power_rim`` with ``"auto"``: the smallest power share of a flat object on a pedestal
RIM_POWER_SHARE = 0.75
#: ``power_rim``: the largest tilt of the thumb-finger axis from the vertical (rad)
RIM_PSI_SPREAD_RAD = math.radians(15.0)


def is_flat(extents_m) -> bool:
    """e_min / e_mid < ``RIM_FLAT_RATIO`` (the sorted extents, m)."""
    e = np.sort(np.asarray(extents_m, dtype=float).ravel())
    if e.shape != (3,) or not np.all(np.isfinite(e)) or e[0] <= 0.0:
        raise ValueError(f"extents_m must be 3 positive lengths, got {extents_m!r}")
    return bool(e[0] / e[1] < RIM_FLAT_RATIO)


def rim_power_pose(a_drawn, u_psi: float, com_m, z_mid_m: float):
    """(a, psi, aim) of a rim power grasp of a flat object lying on a pedestal: the drawn
    approach a_drawn levelled, a = (a_x, a_y, 0) / |.| (toward the rim, then the centre of mass
    c); the hand's thumb-finger axis (hand x, ``hand_rotation``: x = x0 = e_z for psi = 0 on a
    horizontal a) vertical with the thumb up, psi = (2 u_psi - 1) ``RIM_PSI_SPREAD_RAD``
    (u_psi in [0, 1]): the fingers reach under the overhang and carry the weight on their
    links, the thumb presses on top (the thumb below and the fingers on top closed no grasp
    that held: 0 of the first 10 accepted rim grasps); the aim at c's horizontal position and
    the rim's mid-thickness z_mid (object frame)."""
    a = np.asarray(a_drawn, dtype=float).copy()
    a[2] = 0.0
    n = float(np.linalg.norm(a))
    if not n > 1e-9:
        a = np.array([1.0, 0.0, 0.0])
    else:
        a /= n
    psi = (2.0 * u_psi - 1.0) * RIM_PSI_SPREAD_RAD
    aim = np.array([com_m[0], com_m[1], z_mid_m], dtype=float)
    return a, psi, aim


# --- geometry helpers ---------------------------------------------------------------------------
def sample_approach_dirs(rng: np.random.Generator, n: int, max_z: float) -> np.ndarray:
    """n unit vectors uniform on the sphere cap z <= max_z (Archimedes: z uniform)."""
    z = rng.uniform(-1.0, max_z, size=n)
    phi = rng.uniform(0.0, 2.0 * math.pi, size=n)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def hand_rotation(approach_dir, psi_rad: float) -> np.ndarray:
    """R_object_hand whose z column is the approach direction, rotated by psi about it."""
    a = np.asarray(approach_dir, dtype=float)
    a = a / np.linalg.norm(a)
    e = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x0 = e - (e @ a) * a
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(a, x0)
    x = math.cos(psi_rad) * x0 + math.sin(psi_rad) * y0
    return np.column_stack([x, np.cross(a, x), a])


def _mat_to_quat_wxyz(R: np.ndarray) -> np.ndarray:  # noqa: N803
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def grasp_centre_hand_m(hand: HandDescription) -> np.ndarray:
    """Aim point on the palm's inner face: midway between the mean base of fingers 1-3 and the
    thumb base (x, y), on the inner face z = box_max z (hand frame, m)."""
    others = [np.asarray(f.base_xyz_m) for f in hand.fingers if f.name != THUMB_NAME]
    thumb = np.asarray(hand.finger(THUMB_NAME).base_xyz_m)
    xy = 0.5 * (np.mean(others, axis=0)[:2] + thumb[:2])
    return np.array([xy[0], xy[1], hand.palm.box_max_m[2]])


# --- score --------------------------------------------------------------------------------------
def epsilon_quality(
    p_hand_m: np.ndarray, n_hand: np.ndarray, com_hand_m: np.ndarray, length_m: float,
    mu=0.5, n_edges: int = 8,
) -> float:
    """Ferrari-Canny epsilon (see the module docstring); 0 without force closure.

    ``mu``: one friction coefficient, or one per contact (N,)."""
    p = np.asarray(p_hand_m, dtype=float)
    n = np.asarray(n_hand, dtype=float)
    mu = np.broadcast_to(np.asarray(mu, dtype=float), (len(p),))[:, None, None]
    if len(p) < 2:
        return 0.0
    helper = np.where(np.abs(n[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    phi = 2.0 * math.pi * np.arange(n_edges) / n_edges
    f = (-n[:, None, :] + mu * (np.cos(phi)[None, :, None] * t1[:, None, :]
                                + np.sin(phi)[None, :, None] * t2[:, None, :]))
    r = (p - com_hand_m)[:, None, :]
    tau = np.cross(np.broadcast_to(r, f.shape), f) / length_m
    w = np.concatenate([f, tau], axis=2).reshape(-1, 6)
    try:
        hull = ConvexHull(w)
    except (QhullError, ValueError):
        return 0.0  # wrenches span less than 6 dimensions: no force closure
    offsets = hull.equations[:, -1]  # n . x + offset <= 0 inside
    if np.any(offsets >= 0.0):
        return 0.0
    return float(np.min(-offsets))


def _default_score(obj: ObjectModel, contacts: GraspContacts, hand: HandDescription,
                   length_m: float) -> float:
    mu = contact_friction(hand, contacts.link_names)
    return epsilon_quality(contacts.p_contact_hand_m, contacts.n_contact_hand,
                           contacts.com_hand_m, length_m, mu=mu)


# --- the closing scene --------------------------------------------------------------------------
class ClosingScene:
    """Hand (mocap base) + fixed object + table plane, no gravity: the approach's distances
    (step 4) and the proposal closing to contact (step 5); never the holding check."""

    def __init__(self, obj: ObjectModel, cfg: SamplerConfig, hand: HandDescription):
        self.obj, self.cfg, self.hand = obj, cfg, hand
        hp = hand_mjcf_parts(hand, mocap_base=True, kp=cfg.kp_nm_per_rad, kd=cfg.kd_nms_per_rad)
        op = object_mjcf_parts(obj, "object", free=False)
        settings = cfg.sim_settings or SimSettings()
        #: the protocol's support top (``sim.scene.support_box``): None for the table (here a
        #: plane), else (centre_xy, half_xy) of the pedestal, a box as in the protocol's scene
        self.support = None
        table = '<geom name="table" type="plane" size="1 1 0.01" pos="0 0 0" rgba="0.5 0.5 0.5 1"/>'
        if settings.pedestal_rim_m > 0.0:
            from tmd_torque.sim.scene import support_box

            c, h = support_box(obj, settings)
            hz = settings.table_half_extents_m[2]
            self.support = (c, h)
            table = (f'<geom name="table" type="box" size="{h[0]:.9g} {h[1]:.9g} {hz:.9g}" '
                     f'pos="{c[0]:.9g} {c[1]:.9g} {-hz:.9g}" rgba="0.5 0.5 0.5 1"/>')
        xml = f"""<mujoco model="grasp_sampler">
{hp["compiler"]}
{hp["option"]}
<option gravity="0 0 0"/>
<default>
{hp["default"]}
</default>
<asset>
{hp["asset"]}
{op["asset"]}
</asset>
<worldbody>
{table}
{op["body"]}
{hp["worldbody"]}
</worldbody>
<contact>
{hp["contact"]}
</contact>
<equality>
{hp["equality"]}
</equality>
<actuator>
{hp["actuator"]}
</actuator>
</mujoco>"""
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.mocap_id = int(m.body("palm").mocapid[0])
        self.obj_body = m.body("object").id
        self.table_geom = m.geom("table").id
        self.obj_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == self.obj_body]
        self.qadr = np.array([m.joint(n).qposadr[0] for n in JOINT_NAMES])
        self.act_qadr = np.array([m.joint(n).qposadr[0] for n in ACTUATED_JOINT_NAMES])
        self.act_id = np.array([m.actuator(n).id for n in ACTUATED_JOINT_NAMES])
        # collision geoms of the hand, and which finger (0..3) or the palm (-1) each belongs to
        hand_bodies = {m.body("palm").id: -1}
        for fi, f in enumerate(hand.fingers):
            for lk in f.links:
                hand_bodies[m.body(lk.name).id] = fi
        self.hand_geoms, self.geom_finger = [], {}
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            if b in hand_bodies and m.geom_contype[g] != 0:
                self.hand_geoms.append(g)
                self.geom_finger[g] = hand_bodies[b]
        self.palm_geoms = [g for g in self.hand_geoms if self.geom_finger[g] == -1]
        self.finger_geoms = [g for g in self.hand_geoms if self.geom_finger[g] >= 0]
        self._force = np.zeros(6)
        # per geom: its finger (0..3), the palm (-1) or not the hand (-2); object geom or not
        self._finger_of_geom = np.full(m.ngeom, -2, dtype=int)
        for g, fi in self.geom_finger.items():
            self._finger_of_geom[g] = fi
        self._is_object_geom = np.zeros(m.ngeom, dtype=bool)
        self._is_object_geom[self.obj_geoms] = True

    def set_state(self, p_hand_m, R_hand, q16) -> None:  # noqa: N803
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.mocap_pos[self.mocap_id] = p_hand_m
        d.mocap_quat[self.mocap_id] = _mat_to_quat_wxyz(R_hand)
        d.qpos[self.qadr] = q16
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)

    def min_distance(self, geoms, targets, distmax: float = 0.5) -> float:
        m, d = self.model, self.data
        best = distmax
        for g in geoms:
            for t in targets:
                best = min(best, mujoco.mj_geomDistance(m, d, g, t, distmax, None))
        return best

    def finger_forces_n(self, active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per finger total contact normal force (N) on the object and on the table.

        A contact counts for the finger of its hand geom (the first geom if both are the
        hand's) when the other geom is the table or the object; the contacts are selected with
        array lookups and summed in MuJoCo's contact order. ``active`` (4,) bool: only these
        fingers' sums are computed (the others are 0).

        With the elliptic cone (the hand model's) ``mj_contactForce`` copies the contact's
        first constraint force, ``efc_force[efc_address]`` (0 for an inactive contact,
        ``efc_address`` < 0): read here for all contacts at once and added per finger in
        contact order (``np.add.at`` is unbuffered), the same sums bit for bit
        (test/test_grasps_sampler.py checks them against ``mj_contactForce``); other cones
        call ``mj_contactForce`` per contact."""
        m, d = self.model, self.data
        f_obj = np.zeros(len(self.hand.fingers))
        f_table = np.zeros(len(self.hand.fingers))
        n = d.ncon
        if n == 0:
            return f_obj, f_table
        con = d.contact
        g = con.geom[:n]
        fo = self._finger_of_geom[g]                   # (n, 2)
        first = fo[:, 0] != -2                         # the hand geom is geom1
        finger = np.where(first, fo[:, 0], fo[:, 1])
        other = np.where(first, g[:, 1], g[:, 0])
        table = other == self.table_geom
        use = (finger >= 0) & (table | self._is_object_geom[other])
        if active is not None:
            use &= active[np.maximum(finger, 0)]
        idx = np.flatnonzero(use)
        if len(idx) == 0:
            return f_obj, f_table
        if m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
            adr = con.efc_address[:n][idx]
            f = np.zeros(len(idx))
            on = adr >= 0
            f[on] = np.abs(d.efc_force[adr[on]])
            on_t, fi = table[idx], finger[idx]
            np.add.at(f_table, fi[on_t], f[on_t])
            np.add.at(f_obj, fi[~on_t], f[~on_t])
            return f_obj, f_table
        for i in idx:
            mujoco.mj_contactForce(m, d, int(i), self._force)
            (f_table if table[i] else f_obj)[finger[i]] += abs(self._force[0])
        return f_obj, f_table

    def close(self, q0_12: np.ndarray, closed_12: np.ndarray | None = None,
              ) -> tuple[np.ndarray, np.ndarray]:
        """Ramp the flexion targets to closed (``closed_12``, default: every finger at the
        config's closing targets); a finger stops when it presses on the object or the table.
        Returns (q12, fingers that stopped on the table (4,) bool)."""
        cfg, m, d = self.cfg, self.model, self.data
        dt = m.opt.timestep
        n_close = max(1, int(round(cfg.close_time_s / dt)))
        n_settle = max(1, int(round(cfg.settle_time_s / dt)))
        target = q0_12.copy()
        if closed_12 is None:
            closed = q0_12.copy()
            for fi in range(len(FINGER_NAMES)):
                closed[3 * fi + 1] = cfg.close_j1_rad
                closed[3 * fi + 2] = cfg.close_j2_rad
            closed = np.clip(closed, Q_MIN_RAD, Q_MAX_RAD)
        else:
            closed = np.asarray(closed_12, dtype=float)
        stopped = np.zeros(len(FINGER_NAMES), dtype=bool)
        d.ctrl[self.act_id] = q0_12
        on_table = np.zeros(len(FINGER_NAMES), dtype=bool)
        n_steps = n_close + n_settle
        for k in range(n_steps):
            if stopped.all():
                # every target is frozen: the remaining steps only integrate, and the forces
                # (which only stop fingers) decide nothing more; one call, the same steps
                d.ctrl[self.act_id] = target
                mujoco.mj_step(m, d, nstep=n_steps - k)
                break
            s = min(1.0, (k + 1) / n_close)
            ramp = q0_12 + s * (closed - q0_12)
            free = ~stopped[_JOINT_FINGER]
            target[free] = ramp[free]
            d.ctrl[self.act_id] = target
            mujoco.mj_step(m, d)
            f_obj, f_table = self.finger_forces_n(~stopped)
            for fi in np.flatnonzero(~stopped & ((f_obj > cfg.stop_force_n)
                                                 | (f_table > cfg.stop_force_n))):
                stopped[fi] = True
                on_table[fi] = f_table[fi] > cfg.stop_force_n
                sl = slice(3 * fi + 1, 3 * fi + 3)
                target[sl] = d.qpos[self.act_qadr[sl]] + cfg.hold_torque_nm / cfg.kp_nm_per_rad
        q12 = np.clip(d.qpos[self.act_qadr].copy(), Q_MIN_RAD, Q_MAX_RAD)
        return q12, on_table


# --- k-means on the sphere ----------------------------------------------------------------------
def spherical_kmeans(dirs: np.ndarray, k: int, rng: np.random.Generator, iters: int = 30):
    """Labels (n,) and unit centres (k, 3): k-means++ seeding, cosine assignment."""
    n = len(dirs)
    k = min(k, n)
    centres = [dirs[int(rng.integers(n))]]
    for _ in range(1, k):
        d2 = np.min(1.0 - dirs @ np.array(centres).T, axis=1).clip(0.0)
        p = d2 / d2.sum() if d2.sum() > 0 else np.full(n, 1.0 / n)
        centres.append(dirs[int(rng.choice(n, p=p))])
    C = np.array(centres)
    labels = np.zeros(n, dtype=int)
    for _ in range(iters):
        labels = np.argmax(dirs @ C.T, axis=1)
        newC = C.copy()
        for j in range(k):
            sel = dirs[labels == j]
            if len(sel):
                v = sel.sum(axis=0)
                if np.linalg.norm(v) > 1e-12:
                    newC[j] = v / np.linalg.norm(v)
        if np.allclose(newC, C):
            break
        C = newC
    return labels, C


# --- the sampler --------------------------------------------------------------------------------
@dataclass
class Candidate:
    grasp: Grasp
    contacts: GraspContacts
    n_fingers: int


def _q16(q12: np.ndarray) -> np.ndarray:
    """The 16 joint angles of 12 actuated ones (the distal joint coupled 1:1 to the middle)."""
    q16 = np.zeros(len(JOINT_NAMES))
    for fi in range(4):
        q16[4 * fi: 4 * fi + 4] = (q12[3 * fi], q12[3 * fi + 1], q12[3 * fi + 2],
                                   q12[3 * fi + 2])
    return q16


#: roll angles about the pinch axis tried by ``roll_pinch``, in this order (rad)
ROLL_ANGLES_RAD = tuple(np.deg2rad(b) for b in (0, 15, -15, 30, -30, 45, -45, 60, -60, 75, -75,
                                                90, -90))
#: ``roll_pinch`` takes a roll whose clearance margin is at least this (m): the approach then
#: stops at most about this much short of the pinch pose
ROLL_TOL_M = 0.003


def roll_pinch(scene: ClosingScene, cfg: SamplerConfig, p_hand_m, R_hand, a, p_pinch_hand_m,
               d_object, q16) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """The pinch pose turned about its own pinch axis until the whole hand clears the table.

    A pinch fixes the pinch point p* = p_hand + R p_pinch and the pinch axis d (object frame);
    turning the hand about the line p* + x d by beta keeps both (the two fingertips lie on that
    line at contact):

        R' = Rot(d, beta) R,  p_hand' = p* + Rot(d, beta) (p_hand - p*),  a' = Rot(d, beta) a.

    The clearance margin of a roll, at the pose in the pre-shape q16, is

        m(beta) = min(d_table - c, d_fingers,object - c, d_palm,object - g)

    (``mj_geomDistance``; c = ``finger_clearance_m``, g = ``pinch_palm_gap_m``): the terms of
    the approach's stopping rule (step 4) at s = 0, so m >= 0 means the approach reaches the
    pose. Among the angles of ``ROLL_ANGLES_RAD`` with a'_z <= ``max_approach_z`` the first
    with m >= 0 is taken (the drawn pose first), else the one of the largest m if
    m >= -``ROLL_TOL_M``. Returns (p_hand', R', a', beta) or None."""
    from scipy.spatial.transform import Rotation

    p = np.asarray(p_hand_m, dtype=float)
    R = np.asarray(R_hand, dtype=float)
    pin = p + R @ np.asarray(p_pinch_hand_m, dtype=float)
    d = np.asarray(d_object, dtype=float) / np.linalg.norm(d_object)
    best, best_m = None, -math.inf
    for beta in ROLL_ANGLES_RAD:
        Q = Rotation.from_rotvec(d * beta).as_matrix()  # noqa: N806
        a2 = Q @ np.asarray(a, dtype=float)
        if a2[2] > cfg.max_approach_z:
            continue
        p2, R2 = pin + Q @ (p - pin), Q @ R
        scene.set_state(p2, R2, q16)
        m = min(scene.min_distance(scene.hand_geoms, [scene.table_geom]) - cfg.finger_clearance_m,
                scene.min_distance(scene.finger_geoms, scene.obj_geoms) - cfg.finger_clearance_m,
                scene.min_distance(scene.palm_geoms, scene.obj_geoms) - cfg.pinch_palm_gap_m)
        if m >= 0.0:
            return p2, R2, a2, float(beta)
        if m > best_m:
            best, best_m = (p2, R2, a2, float(beta)), m
    return best if best_m >= -ROLL_TOL_M else None


def _object_length_m(obj: ObjectModel) -> float:
    v = np.asarray(obj.mesh.vertices) - obj.com_object_m
    return float(np.max(np.linalg.norm(v, axis=1)))


def sample_candidates(
    obj: ObjectModel,
    rng: np.random.Generator,
    cfg: SamplerConfig,
    *,
    kin: HandKinematics | None = None,
    score_fn: ScoreFn | None = None,
    score_kind: str = "epsilon_gws",
    log_every_s: float = 10.0,
    progress: Callable[[int, int], None] | None = None,
    stats: dict | None = None,
) -> list[Candidate]:
    """All kept candidates (steps 1-6 of the module docstring), before grouping.
    ``progress(done, total)``, if given, is called as candidates finish (e.g. a progress bar).
    ``stats``, if given, receives per grasp type the candidates drawn, kept and rejected by
    reason (``{type: {"drawn": n, "kept": n, "no_standoff": n, ...}}``)."""
    hand = default_hand() if kin is None else kin.hand
    kin = HandKinematics(hand) if kin is None else kin
    scene = ClosingScene(obj, cfg, hand)
    centre_hand = grasp_centre_hand_m(hand)
    length_m = _object_length_m(obj)
    n = cfg.n_candidates
    dirs = sample_approach_dirs(rng, n, cfg.max_approach_z)
    psis = rng.uniform(0.0, 2.0 * math.pi, size=n)
    gaps = rng.uniform(*cfg.palm_gap_range_m, size=n)
    lat = rng.uniform(size=(n, 3))
    lift_m = cfg.aim_lift_frac * max(0.0, float(obj.bounds_object_m[1, 2] - obj.com_object_m[2]))
    abd = rng.uniform(-cfg.abduction_max_rad, cfg.abduction_max_rad, size=(n, 4))
    flex = np.stack([rng.uniform(*cfg.preshape_j1_rad, size=(n, 4)),
                     rng.uniform(*cfg.preshape_j2_rad, size=(n, 4))], axis=2)
    reach0 = length_m + 0.35
    # grasp types: drawn after the power grasp's draws, so that ("power",) keeps them as they were
    power_only = cfg.grasp_types == (POWER,)
    # rim power grasps: only with the option, on a pedestal, for a flat object
    rim = bool(cfg.power_rim and scene.support is not None and is_flat(obj.extents_m))
    if power_only:
        types = [POWER] * n
    else:
        shares = cfg.type_shares(obj.extents_m, rim=rim)
        types = assign_types(rng, n, shares)
        type_seed = int(rng.integers(2**63))
        pinch_kin = PinchKinematics(kin, hand)
        points = normals = None
        if any(t != POWER for t in types):
            if scene.support is None:
                points = surface_points(obj.mesh)
            else:  # a pedestal (T10): the anchors a fingertip reaches need the normals
                points, normals = surface_points_normals(obj.mesh)
    kept: list[Candidate] = []
    rejected = {"no_standoff": 0, "no_opposition": 0}
    if not power_only:
        rejected.update(no_aim=0, no_pinch=0)
        if cfg.pinch_roll_search:
            rejected["no_clear_roll"] = 0
    by_type = {t: {"drawn": 0, "kept": 0, **dict.fromkeys(rejected, 0)}
               for t in dict.fromkeys(types)}

    def reject(reason: str, gtype: str) -> None:
        rejected[reason] += 1
        by_type[gtype][reason] += 1
    t0 = t_log = time.monotonic()
    for k in range(n):
        if progress is not None and k:
            progress(k, n)
        a = dirs[k]
        gtype = types[k]
        by_type[gtype]["drawn"] += 1
        extra: dict = {}
        if gtype == POWER and rim:
            # from the rim (power_rim): level approach, thumb-finger axis vertical, the aim at
            # mid-thickness with a lateral offset along the rim
            a, psi_k, aim = rim_power_pose(a, psis[k] / (2.0 * math.pi), obj.com_object_m,
                                           0.5 * float(obj.bounds_object_m[1, 2]))
            R = hand_rotation(a, psi_k)
            aim = aim + cfg.lateral_offset_m * (2.0 * lat[k, 0] - 1.0) * R[:, 1]
        elif gtype == POWER:
            R = hand_rotation(a, psis[k])
            rr, th = cfg.lateral_offset_m * math.sqrt(lat[k, 0]), 2.0 * math.pi * lat[k, 1]
            aim = obj.com_object_m + rr * (math.cos(th) * R[:, 0] + math.sin(th) * R[:, 1])
            aim[2] += lat[k, 2] * lift_m
        if gtype == POWER:
            q0 = np.zeros(12)
            for fi in range(4):
                q0[3 * fi: 3 * fi + 3] = (abd[k, fi], flex[k, fi, 0], flex[k, fi, 1])
            q0 = np.clip(q0, Q_MIN_RAD, Q_MAX_RAD)
            base = aim - R @ centre_hand  # step 4: p_hand(s) = aim - R centre_hand - s a
            palm_gap, s_goal, q_closed = gaps[k], None, None
            extra = {"psi_rad": float(psis[k]), "palm_gap_m": float(gaps[k])}
            if rim:
                extra.update(psi_rad=float(psi_k), power_rim=True)
        else:
            # a pinch type (grasp_types module docstring): pre-shape, aim, pinch pose
            krng = np.random.default_rng([type_seed, k])
            # from above only: from the side, the 16 x 15 cm palm reaches below the table top
            # for a pinch at fingertip height
            # (on a pedestal, T10, from any direction of the cap: no table below the rim)
            a = sample_approach_dirs(krng, 1, min(cfg.max_approach_z, PINCH_MAX_APPROACH_Z)
                                     if scene.support is None else cfg.max_approach_z)[0]
            opening = float(krng.uniform(*cfg.pinch_opening_m))
            flip = bool(krng.integers(2))
            for _ in range(PINCH_PRESHAPE_TRIES):  # a pre-shape whose pinch exists (T2, T8)
                q_ray = sample_preshape(krng, gtype, idle_curled=cfg.pinch_idle_curled)
                q_closed = closing_target(q_ray, cfg.close_j1_rad, cfg.close_j2_rad)
                placed = place_pinch(pinch_kin, points, a, gtype, q_ray, q_closed, opening,
                                     flip, cfg.finger_clearance_m, krng, scene.support,
                                     normals, obj.com_object_m if cfg.pinch_through_com
                                     else None)
                if placed != "no_pinch":
                    break
            if isinstance(placed, str):
                reject(placed, gtype)
                log.debug("candidate %d (%s): %s, a %s", k, gtype, placed, np.round(a, 2))
                continue
            pinch, base, R = placed.pinch, placed.p_object_hand_m, placed.R_object_hand
            q_closed = pinch_closing_target(q_ray, q_closed, gtype, pinch.s_contact,
                                            idle_curled=cfg.pinch_idle_curled)
            q0 = np.clip(pinch.q_open_rad, Q_MIN_RAD, Q_MAX_RAD)
            palm_gap, s_goal = cfg.pinch_palm_gap_m, 0.0
            extra = {"pinch_width_m": float(placed.aim.width_m), "pinch_opening_m": opening,
                     "aim_object_m": [float(v) for v in placed.aim.p_aim_m],
                     "aim_lift_m": float(placed.lift_m)}
            if cfg.pinch_roll_search:
                rolled = roll_pinch(scene, cfg, base, R, a, pinch.p_pinch_hand_m,
                                    placed.aim.d, _q16(q0))
                if rolled is None:
                    reject("no_clear_roll", gtype)
                    log.debug("candidate %d (%s): no roll clears the table, a %s", k, gtype,
                              np.round(a, 2))
                    continue
                base, R, a, beta = rolled
                extra["pinch_roll_rad"] = beta
        q16 = _q16(q0)
        # shrink s by sphere tracing; a pinch type also stops at its pose (s = 0)
        s = reach0
        ok = False
        for _ in range(60):
            scene.set_state(base - s * a, R, q16)
            dp = scene.min_distance(scene.palm_geoms, scene.obj_geoms) - palm_gap
            df = scene.min_distance(scene.finger_geoms, scene.obj_geoms) - cfg.finger_clearance_m
            dt = scene.min_distance(scene.hand_geoms, [scene.table_geom]) - cfg.finger_clearance_m
            D = min(dp, df, dt) if s_goal is None else min(dp, df, dt, s - s_goal)
            if abs(D) < 3e-4:
                ok = True
                break
            if D < 0.0 and s >= reach0:
                break  # too close at the start: the hand starts below the table top
            s -= D
            if s < -length_m:
                break  # passed the object without touching it
        if not ok:
            reject("no_standoff", gtype)
            log.debug("candidate %d (%s): no approach stop (dp %.3f df %.3f dt %.3f), a %s", k,
                      gtype, dp, df, dt, np.round(a, 2))
            continue
        p_hand = base - s * a
        scene.set_state(p_hand, R, q16)
        q12, on_table = scene.close(q0, q_closed)
        contacts = contacts_at_pose(obj, kin, p_hand, R, q12,
                                    threshold_m=cfg.contact_threshold_m)
        fingers = contacts.fingers_in_contact
        opposed = THUMB_NAME in fingers and len(fingers) >= 2
        if not opposed and cfg.opposition_from_sim:
            # MuJoCo's contacts of the closing (a fingertip between two potential points of
            # the 8 mm lattice touches without a planned contact within the threshold)
            f_obj, _ = scene.finger_forces_n()
            touching = [FINGER_NAMES[i] for i in np.flatnonzero(f_obj > 0.0)]
            opposed = THUMB_NAME in touching and len(touching) >= 2
        if not opposed:
            reject("no_opposition", gtype)
            log.debug("candidate %d (%s): no opposition, fingers %s (on the table %s), "
                      "s %.3f dp %.3f df %.3f dt %.3f, a %s", k, gtype, fingers,
                      np.flatnonzero(on_table), s, dp, df, dt, np.round(a, 2))
            continue
        quat_wxyz = _mat_to_quat_wxyz(R)
        g = Grasp(
            object_spec=obj.spec,
            p_object_hand_m=p_hand,
            quat_xyzw_object_hand=np.array([*quat_wxyz[1:], quat_wxyz[0]]),
            q_rad=q12,
            approach_dir_object=a,
            group=0,
            score=0.0,
            score_kind=score_kind,
            meta={
                "sampler": "tmd_torque.grasps.sampler",
                "candidate": k,
                "grasp_type": gtype,
                **extra,
                "preshape_q_rad": [float(v) for v in q0],
                "n_contacts": len(contacts),
                "fingers_in_contact": list(fingers),
                "fingers_on_table": [FINGER_NAMES[i] for i in np.flatnonzero(on_table)],
            },
        )
        if score_fn is None:
            g.score = _default_score(obj, contacts, hand, length_m)
        else:
            g.score = float(score_fn(obj, contacts, g))
            if not math.isfinite(g.score):
                raise ValueError(f"score_fn returned a non-finite score {g.score}")
        kept.append(Candidate(g, contacts, len(fingers)))
        by_type[gtype]["kept"] += 1
        now = time.monotonic()
        if now - t_log > log_every_s:
            t_log = now
            log.info("%s: candidate %d/%d, %d kept, %.1f s", obj.spec, k + 1, n, len(kept),
                     now - t0)
    if progress is not None:
        progress(n, n)
    log.info("%s: %d/%d candidates kept (rejected %s) in %.1f s", obj.spec, len(kept), n,
             rejected, time.monotonic() - t0)
    if stats is not None:
        stats.update(by_type)
    return kept


#: outcomes of a holding check, in the order ``check_outcome`` tests them: the check raised;
#: the protocol's closing left no MuJoCo contact on the object; no thumb + other finger in
#: contact; the object's centre of mass moved more than ``MOVED_LIMIT_M`` while the hand closed
#: (pushed, slid or tipped); no planned contact within the threshold although MuJoCo reports
#: some; F_g^max below the threshold; accepted
CHECK_OUTCOMES = ("check_error", "closed_no_contact", "closed_no_opposition", "closed_moved",
                  "closed_no_planned_contact", "closed_weak", "accepted")
MOVED_LIMIT_M = 0.005


def check_outcome(bounded, min_fg_max_n: float) -> str:
    """The outcome (``CHECK_OUTCOMES``) of a holding check's ``BoundedGrasp`` (None: error)."""
    if bounded is None:
        return "check_error"
    closed = bounded.closed
    if bounded.f_g_max_n >= min_fg_max_n:
        return "accepted"
    if not closed.contacts:
        return "closed_no_contact"
    fingers = closed.fingers_in_contact
    if THUMB_NAME not in fingers or len([f for f in fingers if f != "palm"]) < 2:
        return "closed_no_opposition"
    if closed.object_shift_closing_m > MOVED_LIMIT_M:
        return "closed_moved"
    if bounded.problem.n_contacts == 0:
        return "closed_no_planned_contact"
    return "closed_weak"


def protocol_check(obj: ObjectModel, grasp: Grasp, seed: int, cfg: SamplerConfig,
                   fg_max_rng: np.random.Generator, *, scene=None, kin=None):
    """The holding check of a candidate through the evaluation protocol's own step
    (``sim.protocol.close_and_bound``, the one the label generator and the evaluation run):
    ``grasp`` closed by ``GraspSimulation(grasp, obj, seed).close()`` in the protocol's scene
    (``sim.scene.build_scene``; table, pose noise ``seed``, settling; ``cfg.sim_settings``),
    then ``optimizer.fg_max`` of the CLOSED grasp (contacts within ``cfg.contact_threshold_m``,
    the planned per-link friction, gravity along the object's -z), stopping once a load >=
    ``cfg.min_fg_max_n`` is verified. Returns the ``BoundedGrasp``; errors of the closing or the
    optimizer (ValueError, RuntimeError, LinAlgError) propagate."""
    from tmd_torque.sim.protocol import close_and_bound

    settings = cfg.sim_settings or SimSettings()
    return close_and_bound(
        grasp, obj, seed=seed, settings=settings, scene=scene, kin=kin,
        threshold_m=cfg.contact_threshold_m, fg_max_rng=fg_max_rng, f_g_rng=None,
        f_g_min_n=cfg.min_fg_max_n, f_g_cap_n=math.inf, fg_max_solves=cfg.fg_max_solves,
        fg_max_time_s=cfg.fg_max_time_s, solver_options=cfg.solver_options,
        fg_max_stop_at_n=cfg.min_fg_max_n)


@dataclass
class SamplingReport:
    """What ``sample_grasp_set`` did. groups: one dict per approach group (``group``,
    ``n_candidates`` in it, ``n_checked`` by F_g^max, ``n_accepted``, ``filled``);
    unfilled_groups: groups with fewer than per_group accepted grasps (empty ones included);
    candidates_by_type / checks_by_type: where the candidates of each grasp type ended
    (``sample_candidates``'s rejections; the holding checks' ``CHECK_OUTCOMES``)."""

    n_candidates: int
    n_kept_candidates: int
    per_group: int
    min_fg_max_n: float
    groups: list[dict]
    unfilled_groups: list[int]
    wall_time_s: float = 0.0
    #: per grasp type: candidates drawn, kept and rejected by reason (``sample_candidates``)
    candidates_by_type: dict = field(default_factory=dict)
    #: per grasp type: the holding checks' outcomes (``CHECK_OUTCOMES``) and the kept
    #: candidates never checked (their group was full first)
    checks_by_type: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def select_grasps(
    cands: list[Candidate], rng: np.random.Generator, n_groups: int = N_GROUPS, per_group: int = 3,
    accept: Callable[[Candidate, int], bool] | None = None, groups_out: list | None = None,
) -> list[Grasp]:
    """Group by approach direction (spherical k-means) and keep the best ``per_group`` each.

    ``accept(candidate, index) -> bool``: a candidate is kept only if accepted (checked in
    score order, until the group has per_group); ``index`` is the position the candidate's
    grasp takes in the returned list if accepted (the groups are filled in order).
    ``groups_out``: a list that receives one dict per group (``SamplingReport.groups``)."""
    if not cands:
        if groups_out is not None:
            groups_out.extend({"group": j, "n_candidates": 0, "n_checked": 0,
                               "n_accepted": 0, "filled": False} for j in range(n_groups))
        return []
    dirs = np.array([c.grasp.approach_dir_object for c in cands])
    labels, centres = spherical_kmeans(dirs, n_groups, rng)
    order = np.argsort(centres[:, 2], kind="stable")  # most downward (top grasps) first
    rank = {int(j): r for r, j in enumerate(order)}
    out = []
    for j in order:
        members = [c for c, lab in zip(cands, labels, strict=True) if lab == j]
        members.sort(key=lambda c: (c.grasp.score, c.n_fingers, len(c.contacts)), reverse=True)
        n_checked = n_acc = 0
        for c in members:
            if n_acc >= per_group:
                break
            n_checked += 1
            if accept is not None and not accept(c, len(out)):
                continue
            n_acc += 1
            c.grasp.group = rank[int(j)]
            out.append(c.grasp)
        if groups_out is not None:
            groups_out.append({"group": rank[int(j)], "n_candidates": len(members),
                               "n_checked": n_checked, "n_accepted": n_acc,
                               "filled": n_acc >= per_group})
    if groups_out is not None:  # k-means may return fewer centres than groups (few candidates)
        groups_out.extend({"group": j, "n_candidates": 0, "n_checked": 0, "n_accepted": 0,
                           "filled": False} for j in range(len(order), n_groups))
    return out


def sample_grasp_set(
    obj: ObjectModel,
    rng: np.random.Generator,
    n_candidates: int | None = None,
    *,
    config: SamplerConfig | None = None,
    kin: HandKinematics | None = None,
    score_fn: ScoreFn | None = None,
    score_kind: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    closings: dict | None = None,
) -> tuple[list[Grasp], SamplingReport]:
    """``sample_grasps`` with its ``SamplingReport`` (groups checked, accepted, unfilled).
    ``progress(done, total)``: called as the candidates finish (``sample_candidates``).
    ``closings``: a dict that receives, for the index i of every returned grasp, the
    ``sim.protocol.BoundedGrasp`` of its holding check (the protocol's closing with seed i, in
    the closed state): ``close_and_bound(..., closed_by=closings[i])`` takes that closing
    instead of running it again (``data.labels``). Nothing is added without the check
    (``min_fg_max_n = 0``)."""
    if not isinstance(obj, ObjectModel):
        raise ValueError(f"obj must be an ObjectModel, got {type(obj).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    t0 = time.monotonic()
    cfg = config or SamplerConfig()
    if n_candidates is not None:
        cfg = SamplerConfig(**{**cfg.__dict__, "n_candidates": int(n_candidates)})
    if score_fn is not None and not callable(score_fn):
        raise ValueError("score_fn must be callable")
    kind = score_kind or ("epsilon_gws" if score_fn is None else "custom")
    hand = default_hand() if kin is None else kin.hand
    kin = HandKinematics(hand) if kin is None else kin
    cand_stats: dict = {}
    cands = sample_candidates(obj, rng, cfg, kin=kin, score_fn=score_fn, score_kind=kind,
                              progress=progress, stats=cand_stats)
    checks = {t: {**dict.fromkeys(CHECK_OUTCOMES, 0), "not_checked": v["kept"]}
              for t, v in cand_stats.items()}
    accept = None
    if cfg.min_fg_max_n > 0:
        from tmd_torque.sim.scene import build_scene

        fg_seed = int(rng.integers(2**63))
        scene = build_scene(obj, cfg.sim_settings or SimSettings(), hand) if cands else None

        def accept(c: Candidate, index: int) -> bool:
            # pose-noise seed = the grasp's index in the set: the label generator's seed
            # (data.labels closes grasp j with seed j), so its closing is this one
            meta = c.grasp.meta
            meta["protocol_seed"] = index
            meta["fg_max_threshold_n"] = cfg.min_fg_max_n
            tally = checks[meta.get("grasp_type", POWER)]
            tally["not_checked"] -= 1
            try:
                b = protocol_check(obj, c.grasp, index, cfg, np.random.default_rng(
                    [fg_seed, int(meta["candidate"])]), scene=scene, kin=kin)
            except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
                log.debug("candidate %d: protocol check failed: %s", meta["candidate"], exc)
                meta.update(fg_verified_n=None, fg_verified_unbounded=False,
                            fg_max_rigid_bound_n=None)
                tally["check_error"] += 1
                return False
            tally[check_outcome(b, cfg.min_fg_max_n)] += 1
            res = b.fg_max
            f = float(res.f_g_max_n)
            # a verified holdable load of the protocol-closed grasp: F_g^max itself, or (the
            # search stopped once it passed the threshold) a lower bound of it
            meta["fg_verified_n"] = f if math.isfinite(f) else None
            meta["fg_verified_unbounded"] = bool(math.isinf(f))
            meta["fg_max_rigid_bound_n"] = (float(res.rigid_bound_n)
                                            if math.isfinite(res.rigid_bound_n) else None)
            meta["protocol_n_contacts"] = int(b.problem.n_contacts)
            meta["protocol_fingers_in_contact"] = list(b.closed.fingers_in_contact)
            ok = f >= cfg.min_fg_max_n
            if ok and closings is not None:
                closings[index] = b
            return ok

    groups: list[dict] = []
    grasps = select_grasps(cands, rng, cfg.n_groups, cfg.per_group, accept=accept,
                           groups_out=groups)
    groups.sort(key=lambda d: d["group"])
    support = support_meta(cfg.sim_settings or SimSettings())
    if support is not None:  # the scene the grasps were planned and checked in (a pedestal)
        for g in grasps:
            g.meta["sim_support"] = dict(support)
    report = SamplingReport(cfg.n_candidates, len(cands), cfg.per_group, cfg.min_fg_max_n,
                            groups, [d["group"] for d in groups if not d["filled"]],
                            time.monotonic() - t0, cand_stats,
                            checks if accept is not None else {})
    if report.unfilled_groups:
        log.warning("%s: %d grasps; groups with fewer than %d grasps of F_g^max >= %g N: %s "
                    "(accepted %s of checked %s)", obj.spec, len(grasps), cfg.per_group,
                    cfg.min_fg_max_n, report.unfilled_groups,
                    [groups[j]["n_accepted"] for j in report.unfilled_groups],
                    [groups[j]["n_checked"] for j in report.unfilled_groups])
    return grasps, report


def sample_grasps(
    obj: ObjectModel,
    rng: np.random.Generator,
    n_candidates: int | None = None,
    *,
    config: SamplerConfig | None = None,
    kin: HandKinematics | None = None,
    score_fn: ScoreFn | None = None,
    score_kind: str | None = None,
    closings: dict | None = None,
) -> list[Grasp]:
    """Sample grasps of ``obj`` (module docstring): up to n_groups x per_group (24) grasps, each
    with a verified F_g^max >= ``config.min_fg_max_n``; unfilled groups are logged
    (``sample_grasp_set`` returns them).

    Args:
        obj: the object (``tmd_torque.objects.load_object``).
        rng: the seeded generator all randomness comes from (same seed -> same grasps).
        n_candidates: candidates to try (overrides ``config.n_candidates``).
        config: sampler settings.
        kin: hand kinematics to reuse.
        score_fn: ``(obj, contacts, grasp) -> float`` replacing the epsilon score (higher is
            better), e.g. F_g^max from the optimizer; ``score_kind`` names it.
        closings: receives the holding checks' closings by grasp index (``sample_grasp_set``).
    """
    return sample_grasp_set(obj, rng, n_candidates, config=config, kin=kin, score_fn=score_fn,
                            score_kind=score_kind, closings=closings)[0]
