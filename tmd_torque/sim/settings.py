"""Settings of the simulated evaluation protocol (paper Sec. V-A), with the reasons for each value.

Time
----
``timestep_s = 2 ms`` is the hand model's own step and the authors' 500 Hz control rate
(hand-and-peers-facts.md); the set-points are updated once per control period
``1 / control_hz``. With the hand's armature (2e-4 kg m^2) and k_p = 5 N m/rad the joint
oscillator has omega dt = sqrt(k_p / I) dt = 0.32 < 0.4 (see ``tmd_torque.hand.mjcf``), and the
contact time constants (fingertip 10 ms, links 5 ms, table/object 20 ms) are at least 2.5 steps,
MuJoCo's stability rule (timeconst >= 2 dt). A 1 ms step is a setting away (``timestep_s``);
on the example box grasp (``tmd_torque.sim.examples``, primitive and mesh) the baseline-scaled
F'_g for F_g = 1, 2, 4, 6, 8 N came out the same with 1 ms and 2 ms steps (one 0.5 N step apart
in one of ten cases), at 1.5x the cost.

Contacts
--------
The hand's collision geoms carry ``priority=1``, so every hand-object contact takes the hand's
friction, condim, solref and solimp (fingertips: mu = 0.9, condim 4, 10 ms / critical, solimp
0.6-0.95 over 3 mm for the yielding silicone; links: mu = 0.09, harder): the facts' 0.9 / 0.09.
The object's own friction below only acts against the table (MuJoCo takes the larger of the two).
Table and object use bit 2 of contype/conaffinity and the hand bit 1 only, so the table never
touches the hand: grasps are tested as the paper's grasp generator made them, with no table
collision of the approaching hand.

Friction without creep (``noslip_iterations = 10``)
--------------------------------------------------
MuJoCo's friction is a soft constraint: below the Coulomb limit a contact still slips slowly
(the friction rows are regularised like every soft constraint). On a 0.2 kg box resting on a
20 deg fingertip-like slope this is only 5e-3 mm/s, but between the light, impedance-controlled
fingers of a grasp the object crept down by millimetres per second and crossed the 6 mm break
line within the 1 s hold (``bench/diagnose_holding.py``, first 20 evaluated grasps: 13 of 15
optimizer runs broke, with joint motion below 0.05 rad, a drop growing over 0.07-0.95 s and, at
the break, contacts at f_t = 0.8-1.0 mu f_n; a 0.5 s weight ramp only delayed them). The
paper's model is Coulomb friction (Eq. 5), which sticks below the limit. MuJoCo's noslip
post-processing
(``mjOption.noslip_iterations``: a PGS pass on the friction rows after the main solver) removes
this drift. On the 100-grasp evaluation (``tmd-torque sim evaluate``) 10 iterations moved the
optimizer's median F'_g - F_g from -0.57 N to +0.03 N and its holds at F_g from 36 % to 67 %
(translation q90 5.9 -> 3.0 mm, rotation q90 12.9 -> 5.9 deg); 30 iterations gave the same
within noise (median -0.03 N, 62 %). It costs about 3x per step (23 -> 73 us on the example box
grasp). 0 restores MuJoCo's default soft friction. ``GraspSimulation`` sets it on the compiled
model.

Settling and guarded closing
----------------------------
The object settles for at least ``settle_on_table_s`` and on, in 50 ms steps up to
``settle_on_table_max_s``, until its centre of mass moves slower than ``settle_speed_m_s``; the
hand's start and grasp poses then follow the object's settling motion (translation and yaw,
``grasp_on_settled_object``; a tilt is only reported, ``ClosedGrasp.object_settle_tilt_deg``,
since following it would change gravity in the object frame). Each finger stops closing at its
first contact with the object, and (``stop_on_finger_contact``) also when it runs into a finger
that already stopped: fingers without an object surface in reach (e.g. those that rested on the
table in the sampler's scene, where the table collides with the hand) used to close on into the
overshoot and push the object through their neighbour. Measured with
``bench/bench_closing.py`` (object displacement during closing, mm):
bench set (first 40, round-robin) q50/q90/max 1.34/22.2/59.4 without the finger-contact stop,
0.22/0.58/1.79 with it (median fingers in contact 3 both); 54 freshly sampled candidates on YCB
mug, orange, sugar box and a cylinder (``sample_candidates``, seed 3) 1.07/22.3/58.2 ->
0.30/0.61/1.08. ``close_overshoot_rad`` 0.1 or 0.2 instead of 0.4 changed nothing measurable
with the stop (q90 0.56, 0.59 mm).

Support
-------
By default the object stands on the table, a 0.8 x 0.8 m box. With ``pedestal_rim_m`` = r > 0 it
stands on a pedestal instead: a box of the table's height under the object's centre of mass
c (object frame, resting pose) whose top, the plane z = 0 as the table's, has the half extents

    e_x = min(c_x - x_min, x_max - c_x),
    h_x = max(h_min, min(f e_x, e_x - r)),  h_y likewise,

(x_min .. y_max the object's bounding box, f = ``pedestal_max_frac``, h_min =
``pedestal_min_half_m``), so that at least max(r, (1 - f) e_x) of the object overhangs on
every side: a fingertip (radius 14 mm) can reach below the rim of a plate and the equator of
a pen lying on it. The resting pose must hold there: the pedestal grows by 1.5 x (up to the
table) until the centre of mass lies >= 1 mm inside the convex hull of the object's bottom
points (within 1 mm of its lowest point) over the pedestal's top, or, for a line contact (a
rod or a pen lying), on that line and inside its ends; a curved bottom that rests on a point
(a small blob) passes this test and may still roll off (not covered).

The protocol (paper Sec. V-A: the object placed on a table, the hand approaching and closing,
the table removed before the weight acts) is unchanged phase by phase: the table never collides
with the hand in this scene, so the support's size only changes what carries the object while it
settles and while the fingers close (Coulomb friction is independent of the contact area), and
the pedestal is removed like the table. What it changes is which grasps a sampler may plan
without a finger passing through the support: a pinch across the thickness of a plate, a book or
a pen lying flat, a fingertip under the overhanging rim (as a person takes a plate from a stand
or the edge of a table). Off by default.

Gravity and F_g
---------------
World gravity is on (-9.81 m/s^2 along world z, which is object -z in the resting pose) and the
finger links are gravity-compensated (``gravcomp``, as the hand's torque controllers do; the
optimizer ignores link weights). The object keeps the mass and inertia of its ``ObjectModel``
throughout; during a weight phase testing the force F the sim adds the constant force
``(m g - F) e_z`` at the centre of mass, so the object's net weight is exactly F (F = 0 is a
weightless object). One compiled model thus serves the whole F'_g sweep, the contact and solver
dynamics do not change with F (negative-mass or zero-mass bodies are never needed), and only the
load changes, which is what Sec. V-B varies.

Randomness
----------
``run_grasp(..., seed)`` draws from ``numpy.random.default_rng(seed)`` a tiny perturbation of the
object's initial pose on the table (x, y ~ N(0, ``object_xy_noise_m``), yaw ~
N(0, ``object_yaw_noise_rad``)); the grasp pose stays relative to the unperturbed object. With
the defaults (0.1 mm, 0.1 deg) a seed probes the sensitivity of a grasp; set both to 0 for no
randomness at all. MuJoCo itself is deterministic, so equal seeds give identical runs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from tmd_torque.control.impedance import DEFAULT_K_D_NMS_PER_RAD, DEFAULT_K_P_NM_PER_RAD

GRAVITY_M_S2 = 9.81
#: the settings of the pedestal support ("Support" above), recorded only when it is used
PEDESTAL_KEYS = ("pedestal_rim_m", "pedestal_max_frac", "pedestal_min_half_m")


def drop_unset_pedestal(d: dict) -> dict:
    """``d`` (a ``SimSettings`` as a dict) without ``PEDESTAL_KEYS`` when no pedestal is set."""
    if d.get("pedestal_rim_m", 0.0) == 0.0:
        for k in PEDESTAL_KEYS:
            d.pop(k, None)
    return d


@dataclass(frozen=True)
class SimSettings:
    """All knobs of scene and protocol (SI units; see the module docstring for the reasons)."""

    # --- physics
    timestep_s: float = 0.002
    control_hz: float = 500.0
    k_p_nm_per_rad: float = DEFAULT_K_P_NM_PER_RAD
    k_d_nms_per_rad: float = DEFAULT_K_D_NMS_PER_RAD
    gravity_m_s2: float = GRAVITY_M_S2
    #: MuJoCo noslip iterations (friction without creep, see the module docstring); 0 = off
    noslip_iterations: int = 10
    # --- scene
    table_half_extents_m: tuple[float, float, float] = (0.4, 0.4, 0.02)
    #: how far the table is moved down when it is "removed" (m)
    table_drop_m: float = 1.0
    table_friction: float = 0.8
    object_friction: float = 0.5
    #: initial gap between the object and the table top (m); it settles onto the table
    object_drop_gap_m: float = 0.0005
    # --- randomness (see module docstring)
    object_xy_noise_m: float = 1e-4
    object_yaw_noise_rad: float = math.radians(0.1)
    # --- protocol, Sec. V-A
    #: the object settles on the table before the hand starts (s): at least this long, and on
    #: (in 50 ms steps, up to ``settle_on_table_max_s``) until its speed is below
    #: ``settle_speed_m_s``
    settle_on_table_s: float = 0.2
    settle_on_table_max_s: float = 1.0
    settle_speed_m_s: float = 1e-3
    #: place the hand relative to the settled object (its translation and yaw while settling)
    grasp_on_settled_object: bool = True
    #: guarded closing: a closing finger also stops when it runs into a finger that stopped
    stop_on_finger_contact: bool = True
    #: the fingers close during the last ``closing_distance_m`` of the approach (paper: 2 cm)
    closing_distance_m: float = 0.02
    #: extra start distance before the closing segment (m): hand starts 2 cm + clearance back
    approach_clearance_m: float = 0.03
    approach_speed_m_s: float = 0.05
    #: flexion opening of the start pre-shape relative to the grasp's q (rad, j1 and j2)
    open_offset_rad: float = 0.35
    #: flexion closing target beyond the grasp's q, reached at the same joint speed (rad)
    close_overshoot_rad: float = 0.4
    #: torque with which a finger that touched the object keeps touching it (N m, flexion)
    touch_torque_nm: float = 0.05
    #: settle time after closing before q_closed is read (s)
    close_settle_s: float = 0.2
    #: torques act while the table still carries the object, before it is removed (s)
    torque_on_table_s: float = 0.1
    #: settle time after the table is removed; deviations are measured at its end (s)
    hold_time_s: float = 1.0
    #: the grasp breaks when the object moves more than this down along gravity (paper: 6 mm)
    break_drop_m: float = 0.006
    #: stop a weight phase as soon as the grasp broke (its deviations are then at that time)
    stop_at_break: bool = True

    # --- support (pedestal)
    #: the object's support: 0 = the table (``table_half_extents_m``); > 0 = a pedestal, a box
    #: under the object's centre of mass whose top leaves a rim of this width of the object's
    #: footprint free on every side (``sim.scene.support_box``; module docstring "Support")
    pedestal_rim_m: float = 0.0
    #: the pedestal's largest half extent as a share of the object's (from the centre of mass)
    pedestal_max_frac: float = 0.5
    #: the pedestal's smallest half extent (m)
    pedestal_min_half_m: float = 0.002

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool):
                continue
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if not isinstance(x, (int, float)) or not math.isfinite(float(x)):
                    raise ValueError(f"SimSettings.{f.name} must be finite numbers, got {v!r}")
        positive = ("timestep_s", "control_hz", "k_p_nm_per_rad", "approach_speed_m_s",
                    "closing_distance_m", "open_offset_rad", "break_drop_m", "table_drop_m",
                    "hold_time_s", "pedestal_min_half_m", "pedestal_max_frac")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"SimSettings.{name} must be > 0, got {getattr(self, name)!r}")
        non_negative = ("k_d_nms_per_rad", "gravity_m_s2", "table_friction", "object_friction",
                        "object_drop_gap_m", "object_xy_noise_m", "object_yaw_noise_rad",
                        "settle_on_table_s", "settle_on_table_max_s", "settle_speed_m_s",
                        "approach_clearance_m", "close_overshoot_rad",
                        "touch_torque_nm", "close_settle_s", "torque_on_table_s",
                        "pedestal_rim_m")
        for name in non_negative:
            if getattr(self, name) < 0.0:
                raise ValueError(f"SimSettings.{name} must be >= 0, got {getattr(self, name)!r}")
        if isinstance(self.noslip_iterations, bool) or not isinstance(
                self.noslip_iterations, int) or not 0 <= self.noslip_iterations <= 1000:
            raise ValueError("SimSettings.noslip_iterations must be an integer in [0, 1000], "
                             f"got {self.noslip_iterations!r}")
        if len(self.table_half_extents_m) != 3 or min(self.table_half_extents_m) <= 0.0:
            raise ValueError("SimSettings.table_half_extents_m must be 3 positive numbers")
        if self.control_steps < 1 or abs(self.control_steps * self.timestep_s * self.control_hz
                                           - 1.0) > 1e-6:
            raise ValueError(
                f"the control period 1/{self.control_hz} Hz must be a whole number of "
                f"{self.timestep_s} s steps"
            )

    @property
    def control_steps(self) -> int:
        """Physics steps per control period."""
        return int(round(1.0 / (self.control_hz * self.timestep_s)))

    def to_dict(self) -> dict:
        """The settings as a dict; without a pedestal (``pedestal_rim_m`` = 0) the pedestal's
        keys are left out (``PEDESTAL_KEYS``), so that documents of table runs made before the
        option still match and resume."""
        return drop_unset_pedestal(asdict(self))


def support_meta(settings: SimSettings) -> dict | None:
    """The support a grasp was planned on, for its ``meta["sim_support"]``: the pedestal's
    settings {``PEDESTAL_KEYS``: value} when ``settings.pedestal_rim_m`` > 0, else None (the
    table, which grasps do not record)."""
    if not isinstance(settings, SimSettings):
        raise ValueError(f"settings must be SimSettings, got {type(settings).__name__}")
    if settings.pedestal_rim_m <= 0.0:
        return None
    return {k: float(getattr(settings, k)) for k in PEDESTAL_KEYS}


def _recorded_support(meta: dict, where: str) -> tuple | None:
    s = meta.get("sim_support")
    if s is None:
        return None
    if not isinstance(s, dict) or set(s) != set(PEDESTAL_KEYS):
        raise ValueError(f"{where}: meta sim_support must map {list(PEDESTAL_KEYS)} to numbers, "
                         f"got {s!r}")
    vals = tuple(s[k] for k in PEDESTAL_KEYS)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
               for v in vals) or vals[0] <= 0.0:
        raise ValueError(f"{where}: meta sim_support needs finite numbers and pedestal_rim_m > "
                         f"0, got {s!r}")
    return tuple(float(v) for v in vals)


def support_settings(grasps, settings: SimSettings,
                     pedestal_rim_m: float | None = None) -> SimSettings:
    """``settings`` on the support the ``grasps`` were planned on: their common
    ``meta["sim_support"]`` (the table where none is recorded). ``pedestal_rim_m``: the
    pedestal of grasps that record none (files sampled before the key; 0 = the table); it must
    agree with a recorded one. Raises ValueError when the grasps record different supports
    (evaluate them separately) or ``pedestal_rim_m`` is not finite and >= 0."""
    from dataclasses import replace

    if pedestal_rim_m is not None and not (
            isinstance(pedestal_rim_m, (int, float)) and not isinstance(pedestal_rim_m, bool)
            and math.isfinite(pedestal_rim_m) and pedestal_rim_m >= 0.0):
        raise ValueError(f"pedestal_rim_m must be a finite number >= 0 (m), got {pedestal_rim_m!r}")
    found = {_recorded_support(g.meta, f"grasp {i} ({g.object_spec})")
             for i, g in enumerate(grasps)}
    if len(found) > 1:
        named = sorted("table" if f is None else f"pedestal rim {f[0]:g} m" for f in found)
        raise ValueError(f"the grasps were planned on different supports ({', '.join(named)}): "
                         "evaluate them separately")
    rec = next(iter(found), None)
    if rec is None:
        if pedestal_rim_m is None:
            return settings
        return replace(settings, pedestal_rim_m=float(pedestal_rim_m))
    if pedestal_rim_m is not None and float(pedestal_rim_m) != rec[0]:
        raise ValueError(f"pedestal_rim_m {pedestal_rim_m:g} m disagrees with the pedestal the "
                         f"grasps were planned on ({rec[0]:g} m)")
    return replace(settings, **dict(zip(PEDESTAL_KEYS, rec, strict=True)))
