"""Grasp types of the sampler: power, precision (pinch), tripod and lateral grasps.

The power grasp (palm toward the object, fingers spread and closing around it) suits objects
3.5-10 cm wide. Thin, flat and small objects need the hand's fingertips: this module gives each
further type a **pre-shape**, a **pinch geometry** computed from the hand's kinematics, an
**aim rule** (where the pinch point goes on the object and how the hand turns) and a **choice
rule** (which types an object of given extents gets). ``grasps.sampler.sample_candidates`` uses
them; the closing itself (all flexion set-points ramping from the pre-shape to closed) is the
sampler's.

Types (fingers f1..f3, thumb f4; the thumb is always one side of the pinch):

    power      the sampler's own pre-shape and palm-gap standoff (``SamplerConfig``)
    precision  thumb tip against the f1 tip; f2, f3 idle (they stop at the pinch, T7)
    tripod     thumb tip against the midpoint of the f1 and f2 tips; f3 idle
    lateral    f1-f3 pre-curled (a loose fist), idle; the thumb alone closes on, its tip
               against the side of f1's middle and distal links

Closing ramp and pinch (hand frame). The sampler closes every finger along the straight line in
joint space

    q(s) = q0 + s (q_c - q0),   s in [0, 1]                                          (T1)

(q_c: flexion j1, j2 at the closing targets, abduction j0 at q0; the coupled distal joint
j3 = j2). The pinch is computed on this ramp; in the closing itself the type's idle fingers
stop at

    q_idle = q(min(1, s_w + 0.1))                                                     (T7)

(they move along up to the pinch, then hold instead of curling on into the thumb's proximal
link: the thumb meets the f1 and f2 tips at nearly the same ramp fraction, s = 0.22 and 0.26
from a straight pre-shape, and f3 stands in its path if it does not move); the closing fingers
(precision: f1 and the thumb; tripod: f1, f2 and the thumb; lateral: the thumb) go on to q_c.
Up to 4 pre-shapes are drawn per candidate until one has a pinch (T2, T8).
With ``SamplerConfig.pinch_idle_curled`` the idle fingers are drawn curled toward the palm
(j1 ~ U(0.9, 1.2), j2 ~ U(0.9, 1.3) rad, j0 ~ U(+-0.1)) and hold there,

    q_idle = q0_idle                                                                  (T9)

so that in an approach from above they neither reach below the pinch (to the table) nor
stand in the thumb's path in front of the palm.

For a type, the thumb feature is the fingertip sphere centre t(s) (radius r_t) and the
opposing feature a point o(s) (the f1 tip; the mean of the f1 and f2 tips; or the closest point
of f1's middle-distal link axis to t(s)) with radius r_o. The pinch gap is

    g(s) = |o(s) - t(s)| - r_t - r_o                                                  (T2)

(the free space between the two surfaces along the pinch axis u(s) = (o - t)/|o - t|). For an
object of width w across the pinch axis, the first contact comes at the smallest s_w with
g(s_w) = w (linear interpolation on a grid of s), and the **pinch point** there is

    p_pinch = t(s_w) + (r_t + w / 2) u(s_w),                                          (T3)

the midpoint between the two surfaces. The thumb's way there must be free: at 5 points of
[s_o, s_w] no capsule of the thumb's middle and distal links may come within 1 mm of a capsule
of a finger that takes no part in the pinch, that finger taken at its start q(s_o) (by T7 it
has barely moved when the thumb arrives),

    |seg_thumb - seg_idle| >= r_thumb + r_idle + 1 mm                                 (T8)

(segment-to-segment distance of the capsules' axes), else the pre-shape has no pinch. The
pre-shape stored for the grasp starts the closing
``opening`` before that: q0' = q(s_o) with s_o the largest s < s_w where g(s) >= w + opening
(s_o = 0 if g(0) < w + opening), so the path to contact is the same and short.

Aim rule (object frame). Given the approach direction a (unit; for the pinch types drawn
uniformly on the cap a_z <= -0.5, from above: from the side the palm, 16 x 15 cm, would reach
below the table top for a pinch at fingertip height), an in-plane basis (x0, y0) of
the plane orthogonal to a (``sampler.hand_rotation``'s), and the object's surface points P
(the mesh subdivided to <= 6 mm edges):

1. An anchor A: a surface point drawn uniformly (index of P). For each direction
   d(theta) = cos theta x0 + sin theta y0, theta on a 10 deg grid of [0, pi), with |d_z| <= 0.5
   (within 30 deg of horizontal: a pinch across the vertical would need a fingertip under an
   object lying on the table), the slab of surface points |e.(P - A)| < 4 mm (e = a x d) and
   their coordinates t = d.(P - A) give the local run [t_lo, t_hi]: the contiguous range of t
   (no gap > 12 mm, twice the points' spacing) containing A, so that a T-shape's bar, a handle
   or a bowl's wall has its own width, not the whole object's. Its width W = t_hi - t_lo.
2. A direction is drawn among those with W <= the type's largest width (``max_width_m``) with
   probability proportional to exp(-(W - W_min) / 5 mm) (narrow directions first), plus a
   jitter of +-5 deg: the pinch axis d. The run's points give the near side
   a_near = min a.(P - A) and the far side a_far (the hand comes from -a).
3. The pinch line p0 + x d, p0 = A + (t_lo + t_hi)/2 d + (a_near + delta) a, with the depth
   delta = min((a_far - a_near)/2, u r_t), u ~ U(0.5, 1.2): at most a fingertip radius
   inside the near surface, so that the palm stays off the object. Two fingertip spheres
   moving along it toward p0 first touch the object (its points with t in
   [t_lo - r_t, t_hi + r_t]) at x_+ and -x_- (T6, ``line_contacts``): the aim point is
   p_aim = p0 + (x_+ - x_-)/2 d and the width w = x_+ + x_- - 2 r_t.
4. The hand turns so that the pinch axis lies along +-d (sign drawn) and the hand's effective
   approach axis a_h (the palm normal z made orthogonal to u) along a:

       a_h = (z - (z.u) u) / |z - (z.u) u|,   R = [a, d, a x d] [a_h, u, a_h x u]^T     (T5)

   (the thumb and f1 do not meet square to the palm: u has a palm-normal component of
   0.3-0.6, so the palm normal leans from a by that angle), and stands at
   p_hand = p_aim - R p_pinch (T3). Table: if a fingertip centre of the pinch at s_o,
   (s_o + s_w)/2 or s_w is below r_tip + clearance (object frame z; the table top is z = 0),
   the pinch line is raised by the deficit and steps 3-4 are repeated with its new width (T6)
   until the lift needed is <= 0.5 mm (at most 4 times, else the candidate has no aim): the
   pinch then meets the upper rim of a thin object, the raised tips close on a low rod from
   above its equator.

Pedestal (T10; ``sim.settings.SimSettings.pedestal_rim_m`` > 0: the object stands on a box
smaller than its footprint, ``sim.scene.support_box``). A fingertip may then pass below the
object's rim: the pinch axis may take any direction orthogonal to a (|d_z| <= 1, e.g. across
the thickness of a plate lying flat, a fingertip under its rim), the approach any direction
of the sampler's cap a_z <= ``max_approach_z`` (from the side too), and the table rule of step
4 counts only the fingertips above the pedestal's top (centre within r_tip + clearance of its
footprint), and the anchor of step 1 is drawn among the surface points that a fingertip can
touch without entering the pedestal (``reachable_points``: its centre P + r_tip n not low over
the pedestal's top); the approach's distances check the whole hand against the pedestal box.

Through the centre of mass (T11, ``SamplerConfig.pinch_through_com``). Two fingertips are
two point contacts: they cannot resist a moment about the line through them, so gravity m g at
the centre of mass c must have none, u.((c - p) x m g) = 0 for the pinch line p + x u, i.e. the
line must meet the vertical through c. With this option the anchor of step 1 is drawn among
the surface points within 1 cm (horizontally) of that vertical on its upper side
(``com_anchors``) and the depth of step 3 puts the line at c's depth along a,
delta = clip(a.(c - A) - a_near, 0, a_far - a_near).

The sampler then approaches along a from far away and stops at that pose or earlier, where a
finger comes within the clearance of the object or the table or the palm within its smallest gap
(sphere tracing, as for the power grasp, with D(s) = min(s, d_f - c, d_t - c, d_p - g_min), s
the distance still to go).

Choice rule (the object's bounding-box extents e_min <= e_mid <= e_max, m). With the ramp
r(x; lo, hi) = clip((x - lo) / (hi - lo), 0, 1), the weights

    w_power     = r(e_min; 0.025, 0.04) r(e_max; 0.05, 0.07)
    w_precision = 0.5 + 0.5 (1 - w_power)
    w_tripod    = 1 - r(e_max; 0.06, 0.10)
    w_lateral   = (1 - r(e_min / e_mid; 0.15, 0.35)) (1 - r(e_min; 0.015, 0.03))      (T4)

are normalised to shares p_k; the n candidates get n_k = the largest-remainder rounding of
n p_k of each type, in an order drawn from the sampler's generator (a permutation). The weights'
breakpoints were set on the training families only (box, cylinder, rod, pen, plate, book,
small, tshape); the held-out families (rock, tool, bowl) were only measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from tmd_torque.hand.description import (
    FINGER_NAMES,
    Q_MAX_RAD,
    Q_MIN_RAD,
    THUMB_NAME,
    HandDescription,
)
from tmd_torque.hand.kinematics import HandKinematics

POWER = "power"
PRECISION = "precision"
TRIPOD = "tripod"
LATERAL = "lateral"
#: every grasp type, in the order of the choice rule's shares
GRASP_TYPES: tuple[str, ...] = (POWER, PRECISION, TRIPOD, LATERAL)
#: the pinch types (this module's aim rule; power keeps the sampler's palm-gap rule)
PINCH_TYPES: tuple[str, ...] = (PRECISION, TRIPOD, LATERAL)

Range = tuple[float, float]
#: pinch types approach from above: a_z <= this (within 60 deg of straight down); from the side
#: the palm (16 x 15 cm) would reach below the table top for a pinch at fingertip height
PINCH_MAX_APPROACH_Z = -0.5
#: the table rule's iterations (raise, re-take the width, re-place) and the lift accepted (m)
LIFT_ITERATIONS = 4
LIFT_TOL_M = 0.0005
#: pre-shapes drawn per pinch candidate until one has a pinch (T2, T8)
PINCH_PRESHAPE_TRIES = 4
#: the largest |z| component of the pinch axis d (object frame): within 30 deg of horizontal
MAX_AXIS_Z = 0.5
#: half thickness of the slab of surface points around a pinch plane (m)
SLAB_HALF_M = 0.004
#: the largest gap between surface points of one run along the pinch axis (m)
RUN_GAP_M = 0.012
#: the width scale of the direction preference exp(-(W - W_min) / scale) (m)
WIDTH_SCALE_M = 0.005
#: pre-shape ranges (j0, j1, j2) of an active finger of a pinch: near straight, slightly spread
_ACTIVE: tuple[Range, Range, Range] = ((-0.15, 0.15), (-0.10, 0.25), (-0.10, 0.20))
#: a finger that takes no part: slightly behind the active ones; it stops at (T7)
_IDLE: tuple[Range, Range, Range] = ((-0.10, 0.10), (-0.20, 0.05), (-0.10, 0.15))
#: an idle finger curled toward the palm, out of the thumb's way and off the table (T9)
_IDLE_CURLED: tuple[Range, Range, Range] = ((-0.10, 0.10), (0.90, 1.20), (0.90, 1.30))
#: a pre-curled finger of the lateral grasp (the loose fist the thumb presses against)
_CURLED: tuple[Range, Range, Range] = ((-0.10, 0.10), (0.50, 0.75), (0.60, 0.90))
#: the thumb of the lateral grasp: open, it sweeps onto the side of f1
_LATERAL_THUMB: tuple[Range, Range, Range] = ((-0.30, 0.0), (-0.30, 0.0), (-0.17, 0.10))


@dataclass(frozen=True)
class PinchType:
    """A pinch type: per finger (f1, f2, f3, thumb) the pre-shape ranges of (j0, j1, j2) (rad),
    the opposing feature (``tip`` of f1, ``tips`` mean of f1 and f2, ``side`` f1's middle and
    distal link axis), the widest object it takes (m) and the fingers that close."""

    name: str
    preshape_rad: tuple[tuple[Range, Range, Range], ...]
    opposing: str
    max_width_m: float
    #: finger indices (0..3 = f1..f4) that close; the others hold their pre-shape
    closing: tuple[int, ...]


PINCH: dict[str, PinchType] = {
    PRECISION: PinchType(PRECISION, (_ACTIVE, _IDLE, _IDLE, _ACTIVE), "tip", 0.11, (0, 3)),
    TRIPOD: PinchType(TRIPOD, (_ACTIVE, _ACTIVE, _IDLE, _ACTIVE), "tips", 0.09, (0, 1, 3)),
    LATERAL: PinchType(LATERAL, (_CURLED, _CURLED, _CURLED, _LATERAL_THUMB), "side", 0.06,
                       (3,)),
}


def _ramp(x: float, lo: float, hi: float) -> float:
    return float(np.clip((x - lo) / (hi - lo), 0.0, 1.0))


def type_weights(extents_m) -> dict[str, float]:
    """Eq. (T4): the normalised share of each grasp type for an object of these extents (m)."""
    e = np.sort(np.asarray(extents_m, dtype=float).ravel())
    if e.shape != (3,) or not np.all(np.isfinite(e)) or e[0] <= 0:
        raise ValueError(f"extents_m must be 3 positive lengths, got {extents_m!r}")
    e_min, e_mid, e_max = e
    w_power = _ramp(e_min, 0.025, 0.04) * _ramp(e_max, 0.05, 0.07)
    w = {
        POWER: w_power,
        PRECISION: 0.5 + 0.5 * (1.0 - w_power),
        TRIPOD: 1.0 - _ramp(e_max, 0.06, 0.10),
        LATERAL: (1.0 - _ramp(e_min / e_mid, 0.15, 0.35)) * (1.0 - _ramp(e_min, 0.015, 0.03)),
    }
    total = sum(w.values())
    return {k: v / total for k, v in w.items()}


def assign_types(rng: np.random.Generator, n: int, shares: dict[str, float]) -> list[str]:
    """n type names: n_k = largest-remainder rounding of n p_k, in an order permuted by rng."""
    names = [k for k in GRASP_TYPES if shares.get(k, 0.0) > 0.0]
    unknown = set(shares) - set(GRASP_TYPES)
    if unknown or not names:
        raise ValueError(f"shares must name grasp types of {GRASP_TYPES}, got {shares!r}")
    p = np.array([shares[k] for k in names], dtype=float)
    p = p / p.sum()
    raw = n * p
    counts = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - counts), kind="stable")[: n - int(counts.sum())]:
        counts[i] += 1
    out = [k for k, c in zip(names, counts, strict=True) for _ in range(c)]
    return [out[i] for i in rng.permutation(n)]


def sample_preshape(rng: np.random.Generator, gtype: str, *,
                    idle_curled: bool = False) -> np.ndarray:
    """q0 (12,) of a pinch type: each (j0, j1, j2) uniform in its range, clipped to the limits.
    ``idle_curled``: the fingers that take no part are drawn curled (T9) instead."""
    t = PINCH[gtype]
    shape = list(t.preshape_rad)
    if idle_curled:
        for fi in idle_fingers(gtype):
            shape[fi] = _IDLE_CURLED
    lo = np.array([r[0] for f in shape for r in f])
    hi = np.array([r[1] for f in shape for r in f])
    return np.clip(rng.uniform(lo, hi), Q_MIN_RAD, Q_MAX_RAD)


def idle_fingers(gtype: str) -> tuple[int, ...]:
    """Finger indices (0..3) that take no part in a pinch type: neither closing nor the
    opposing feature's finger (the lateral grasp's pre-curled f1-f3 are its feature)."""
    if gtype == LATERAL:
        return ()
    return tuple(fi for fi in range(len(FINGER_NAMES)) if fi not in PINCH[gtype].closing)


def closing_target(q0: np.ndarray, close_j1_rad: float, close_j2_rad: float) -> np.ndarray:
    """q_c of eq. (T1): abduction at q0, flexion j1, j2 at the closing targets (clipped)."""
    qc = np.asarray(q0, dtype=float).copy()
    qc[1::3] = close_j1_rad
    qc[2::3] = close_j2_rad
    return np.clip(qc, Q_MIN_RAD, Q_MAX_RAD)


#: an idle finger follows the ramp (T1) up to s_w + this, then holds (T7)
IDLE_STOP_S = 0.1


def pinch_closing_target(q_ray, q_closed, gtype: str, s_contact: float, *,
                         idle_curled: bool = False) -> np.ndarray:
    """The closing target of a pinch, eq. (T7): the type's closing fingers at q_c, each idle
    finger at q(min(1, s_w + 0.1)) of the ramp (T1), so that it moves along up to the pinch and
    then stops instead of curling into the thumb's proximal link. ``idle_curled`` (T9): the
    idle fingers, drawn curled, hold their pre-shape q_ray."""
    q_ray = np.asarray(q_ray, dtype=float)
    q_closed = np.asarray(q_closed, dtype=float)
    s_idle = 0.0 if idle_curled else min(1.0, s_contact + IDLE_STOP_S)
    q_idle = q_ray + s_idle * (q_closed - q_ray)
    out = q_idle.copy()
    for fi in PINCH[gtype].closing:
        out[3 * fi: 3 * fi + 3] = q_closed[3 * fi: 3 * fi + 3]
    return out


@dataclass
class PinchGeometry:
    """A pinch of one pre-shape and width (hand frame, m; see the module docstring).

    s_contact: s_w of (T3); s_open: s_o; q_open_rad: q(s_o) (12, the stored pre-shape);
    q_contact_rad: q(s_w); p_pinch_hand_m: the pinch point (T3); u_hand: the pinch axis (from
    the thumb to the opposing feature); tip_path_hand_m: the pinch's fingertip centres at
    s_o, (s_o + s_w)/2 and s_w (k, 3), for the table rule."""

    s_contact: float
    s_open: float
    q_open_rad: np.ndarray
    q_contact_rad: np.ndarray
    p_pinch_hand_m: np.ndarray
    u_hand: np.ndarray
    tip_path_hand_m: np.ndarray


def segment_distance(p0, p1, q0, q1) -> float:
    """The smallest distance between the segments [p0, p1] and [q0, q1] (m), by clamped
    minimisation of |p0 + s (p1 - p0) - q0 - t (q1 - q0)| over s, t in [0, 1]."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    if a <= 1e-18 and e <= 1e-18:
        return float(np.linalg.norm(r))
    if a <= 1e-18:
        s, t = 0.0, float(np.clip(f / e, 0.0, 1.0))
    else:
        c = d1 @ r
        if e <= 1e-18:
            s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
        else:
            b = d1 @ d2
            den = a * e - b * b
            s = float(np.clip((b * f - c * e) / den, 0.0, 1.0)) if den > 1e-18 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
            elif t > 1.0:
                s, t = float(np.clip((b - c) / a, 0.0, 1.0)), 1.0
    return float(np.linalg.norm(p0 + s * d1 - q0 - t * d2))


def _closest_on_segment(p, a, b):
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-18), 0.0, 1.0))
    return a + t * ab


class PinchKinematics:
    """Features of eq. (T2) from the hand's forward kinematics (``HandKinematics``)."""

    def __init__(self, kin: HandKinematics, hand: HandDescription):
        self.kin = kin
        thumb = hand.finger(THUMB_NAME)
        f1 = hand.finger(FINGER_NAMES[0])
        self.r_tip = float(thumb.fingertip_radius_m)
        self.r_f1_tip = float(f1.fingertip_radius_m)
        self.r_f1_middle = float(f1.links[2].collision_radius_m)
        self._thumb_tip = thumb.tip_name
        self._f1 = f1
        self._f2_tip = hand.finger(FINGER_NAMES[1]).tip_name
        # per finger: capsule segments (frame names from, to) and radii of l1, l2, l3
        self._segments = []
        for f in hand.fingers:
            names = [lk.name for lk in f.links[1:]] + [f.tip_name]
            radii = [float(lk.collision_radius_m) for lk in f.links[1:]]
            self._segments.append(list(zip(names[:-1], names[1:], radii, strict=True)))

    def features(self, q12, opposing: str):
        """(t, o, r_o, tips) at q12: thumb tip centre, opposing point, its radius, and the
        fingertip centres of the pinch (hand frame, m)."""
        lp = self.kin.link_poses(q12)
        t = lp[self._thumb_tip][1]
        f1_tip = lp[self._f1.tip_name][1]
        if opposing == "tip":
            return t, f1_tip, self.r_f1_tip, np.stack([t, f1_tip])
        if opposing == "tips":
            f2_tip = lp[self._f2_tip][1]
            return t, 0.5 * (f1_tip + f2_tip), self.r_f1_tip, np.stack([t, f1_tip, f2_tip])
        if opposing == "side":
            p2 = lp[self._f1.links[2].name][1]
            p3 = lp[self._f1.links[3].name][1]
            cands = [_closest_on_segment(t, p2, p3), _closest_on_segment(t, p3, f1_tip)]
            dists = [np.linalg.norm(c - t) for c in cands]
            i = int(np.argmin(dists))
            r_o = self.r_f1_middle if i == 0 else self.r_f1_tip
            return t, cands[i], r_o, np.stack([t, cands[i]])
        raise ValueError(f"unknown opposing feature {opposing!r}")

    def thumb_blocked(self, gtype: str, q12, margin_m: float = 0.001) -> bool:
        """Eq. (T8): does the thumb's middle or distal capsule come within ``margin_m`` of a
        capsule (l1-l3) of a finger that is neither the thumb nor the pinch's opposing finger
        (the idle fingers in the thumb's path)?"""
        lp = self.kin.link_poses(q12)
        thumb = FINGER_NAMES.index(THUMB_NAME)
        partners = {PRECISION: (0,), TRIPOD: (0, 1), LATERAL: (0,)}[gtype]
        for a0, a1, ra in self._segments[thumb][1:]:
            for fi, segs in enumerate(self._segments):
                if fi == thumb or fi in partners:
                    continue
                for b0, b1, rb in segs:
                    if segment_distance(lp[a0][1], lp[a1][1], lp[b0][1], lp[b1][1]) \
                            < ra + rb + margin_m:
                        return True
        return False

    def pinch(self, gtype: str, q0, q_closed, width_m: float, opening_m: float,
              n_grid: int = 41) -> PinchGeometry | None:
        """Eqs. (T1)-(T3) for a pre-shape q0 and object width w; None if the gap never comes
        down to w along the ramp, starts below w + 5 mm, or an idle finger blocks the thumb's way
        between s_o and s_w (T8, 5 points)."""
        t_ = PINCH[gtype]
        q0 = np.asarray(q0, dtype=float)
        dq = np.asarray(q_closed, dtype=float) - q0
        s_grid = np.linspace(0.0, 1.0, n_grid)
        gaps = np.empty(n_grid)
        feats = []
        for i, s in enumerate(s_grid):
            t, o, r_o, tips = self.features(q0 + s * dq, t_.opposing)
            gaps[i] = np.linalg.norm(o - t) - self.r_tip - r_o
            feats.append((t, o, r_o, tips))
        if gaps[0] < width_m + 0.005:
            return None
        below = np.flatnonzero(gaps <= width_m)
        if len(below) == 0:
            return None
        i = int(below[0])  # gaps[i - 1] > w >= gaps[i]
        f = (gaps[i - 1] - width_m) / (gaps[i - 1] - gaps[i])
        s_w = float(s_grid[i - 1] + f * (s_grid[i] - s_grid[i - 1]))
        above = np.flatnonzero(gaps[:i] >= width_m + opening_m)
        if len(above):
            j = int(above[-1])
            if j + 1 < i:
                f = (gaps[j] - width_m - opening_m) / (gaps[j] - gaps[j + 1])
                s_o = float(s_grid[j] + f * (s_grid[j + 1] - s_grid[j]))
            else:
                s_o = float(s_grid[j])
        else:
            s_o = 0.0
        s_o = min(s_o, s_w)
        # the thumb's way from s_o to s_w must be free of the idle fingers (T8), which are
        # still near their start when the thumb arrives (T7 spreads their short way over the
        # whole closing)
        idle = np.ones(12, dtype=bool)
        for fi in t_.closing:
            idle[3 * fi: 3 * fi + 3] = False
        for s in np.linspace(s_o, s_w, 5):
            q = q0 + s * dq
            q[idle] = q0[idle] + s_o * dq[idle]
            if self.thumb_blocked(gtype, q):
                return None
        q_w = q0 + s_w * dq
        t, o, r_o, _ = self.features(q_w, t_.opposing)
        u = (o - t) / np.linalg.norm(o - t)
        p = t + (self.r_tip + 0.5 * width_m) * u
        path = [self.features(q0 + s * dq, t_.opposing)[3] for s in np.linspace(s_o, s_w, 3)]
        return PinchGeometry(s_w, s_o, q0 + s_o * dq, q_w, p, u, np.concatenate(path))


def surface_points(mesh: trimesh.Trimesh, max_edge_m: float = 0.006) -> np.ndarray:
    """The mesh's vertices after subdividing every edge to <= max_edge_m (object frame, m)."""
    v, _ = trimesh.remesh.subdivide_to_size(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                            max_edge=max_edge_m, max_iter=12)
    return np.asarray(v, dtype=float)


def surface_points_normals(mesh: trimesh.Trimesh, max_edge_m: float = 0.006,
                           ) -> tuple[np.ndarray, np.ndarray]:
    """``surface_points`` (the same points) and their outward unit vertex normals."""
    v, f = trimesh.remesh.subdivide_to_size(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                                            max_edge=max_edge_m, max_iter=12)
    m = trimesh.Trimesh(v, f, process=False)
    return np.asarray(v, dtype=float), np.asarray(m.vertex_normals, dtype=float)


def plane_basis(a) -> tuple[np.ndarray, np.ndarray]:
    """(x0, y0): the in-plane basis of ``sampler.hand_rotation`` for the direction a."""
    a = np.asarray(a, dtype=float)
    a = a / np.linalg.norm(a)
    e = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x0 = e - (e @ a) * a
    x0 /= np.linalg.norm(x0)
    return x0, np.cross(a, x0)


@dataclass
class Aim:
    """Aim rule result (object frame): the pinch axis direction d (unit, orthogonal to a), its
    angle theta_d in the (x0, y0) basis, the aim point (m), the width w (m) between the
    fingertips' first contacts (T6) and the 4 uniforms drawn."""

    d: np.ndarray
    theta_rad: float
    p_aim_m: np.ndarray
    width_m: float
    uniforms: np.ndarray


def line_contacts(points_m: np.ndarray, p0_m, d, r_tip_m: float) -> tuple[float, float] | None:
    """Where two fingertip spheres of radius r moving toward p0 along the line p0 + x d from
    both sides first touch the object: (x_plus, x_minus), eq. (T6); None if the line passes
    farther than r from every surface point.

        x_+ = max_P (d.(P - p0) + sqrt(r^2 - rho_P^2)),
        x_- = max_P (-d.(P - p0) + sqrt(r^2 - rho_P^2)),   over P with rho_P < r,       (T6)

    rho_P = the distance of P from the line."""
    v = points_m - np.asarray(p0_m, dtype=float)
    pd = v @ d
    rho2 = np.einsum("ij,ij->i", v, v) - pd * pd
    near = rho2 < r_tip_m * r_tip_m
    if not np.any(near):
        return None
    h = np.sqrt(r_tip_m * r_tip_m - rho2[near])
    return float(np.max(pd[near] + h)), float(np.max(-pd[near] + h))


def local_run(t_m: np.ndarray, gap_m: float = RUN_GAP_M) -> tuple[float, float]:
    """The contiguous run [t_lo, t_hi] of sorted coordinates t containing 0 (no gap > gap_m),
    or the run of the coordinate nearest 0."""
    t = np.sort(np.asarray(t_m, dtype=float))
    i0 = int(np.argmin(np.abs(t)))
    breaks = np.flatnonzero(np.diff(t) > gap_m)  # a break between t[b] and t[b + 1]
    lo_b = breaks[breaks < i0]
    hi_b = breaks[breaks >= i0]
    lo = t[lo_b[-1] + 1] if len(lo_b) else t[0]
    hi = t[hi_b[0]] if len(hi_b) else t[-1]
    return float(lo), float(hi)


def aim_point(points_m: np.ndarray, a, max_width_m: float, r_tip_m: float,
              rng: np.random.Generator, lift_m: float = 0.0,
              theta_rad: float | None = None, u: np.ndarray | None = None,
              max_axis_z: float = MAX_AXIS_Z, anchors_m: np.ndarray | None = None,
              com_m: np.ndarray | None = None) -> Aim | None:
    """Steps 1-3 of the aim rule (module docstring); None if no direction is narrow enough or
    the pinch line misses the object. ``lift_m`` raises the line (object z) before its width is
    taken; ``theta_rad`` and ``u`` (4 uniforms) repeat an earlier draw; ``max_axis_z``: the
    largest |d_z| of a pinch axis (1 on a pedestal, T10); ``anchors_m``: the points the anchor
    is drawn from (default: all surface points); ``com_m``: the pinch line's depth brings it
    to the centre of mass along a (T11) instead of the drawn depth."""
    a = np.asarray(a, dtype=float)
    a = a / np.linalg.norm(a)
    x0, y0 = plane_basis(a)
    if u is None:
        u = rng.uniform(size=4)
    u_dir, u_jit, u_anchor, u_d = u
    pool = points_m if anchors_m is None or not len(anchors_m) else anchors_m
    anchor = pool[min(int(u_anchor * len(pool)), len(pool) - 1)]
    v = points_m - anchor

    def run_of(theta):
        d = math.cos(theta) * x0 + math.sin(theta) * y0
        e = np.cross(a, d)
        slab = np.abs(v @ e) < SLAB_HALF_M
        t = v[slab] @ d
        lo, hi = local_run(t)
        return d, slab, t, lo, hi

    if theta_rad is None:
        thetas = np.deg2rad(np.arange(0.0, 180.0, 10.0))
        widths = np.full(len(thetas), np.inf)
        for i, th in enumerate(thetas):
            d = math.cos(th) * x0 + math.sin(th) * y0
            # near-horizontal pinch axes only: a pinch across the vertical needs a fingertip
            # under an object that lies on the table
            if abs(d[2]) <= max_axis_z:
                _, _, _, lo, hi = run_of(th)
                widths[i] = hi - lo
        ok = widths <= max_width_m
        if not np.any(ok):
            return None
        wt = np.where(ok, np.exp(-(widths - widths[ok].min()) / WIDTH_SCALE_M), 0.0)
        c = np.cumsum(wt / wt.sum())
        k = min(int(np.searchsorted(c, u_dir)), len(thetas) - 1)
        theta_rad = float(thetas[k] + np.deg2rad(10.0) * (u_jit - 0.5))
    d, slab, t, lo, hi = run_of(theta_rad)
    in_run = (t >= lo) & (t <= hi)
    pa = v[slab][in_run] @ a
    a_near, a_far = float(pa.min()), float(pa.max())
    if com_m is None:
        depth = min(0.5 * (a_far - a_near), (0.5 + 0.7 * u_d) * r_tip_m)
    else:  # T11: the line at the centre of mass's depth
        depth = float(np.clip(a @ (np.asarray(com_m, dtype=float) - anchor) - a_near, 0.0,
                              a_far - a_near))
    p0 = anchor + 0.5 * (lo + hi) * d + (a_near + depth) * a
    p0[2] += lift_m
    # the fingertips meet this run, not the far side of a cavity: points of the run's extent
    t_all = v @ d
    near_run = (t_all >= lo - r_tip_m) & (t_all <= hi + r_tip_m)
    hit = line_contacts(points_m[near_run], p0, d, r_tip_m)
    if hit is None:
        return None
    x_p, x_m = hit
    w = x_p + x_m - 2.0 * r_tip_m
    if w > max_width_m:
        return None
    return Aim(d, theta_rad, p0 + 0.5 * (x_p - x_m) * d, max(w, 0.0), np.asarray(u))


#: T11: anchors within this horizontal distance of the centre of mass's vertical (m)
COM_ANCHOR_RADIUS_M = 0.01


def com_anchors(points_m: np.ndarray, com_m, radius_m: float = COM_ANCHOR_RADIUS_M,
                ) -> np.ndarray:
    """T11: the points within ``radius_m`` (horizontal) of the vertical through the centre of
    mass c, on its upper side (z >= c_z), or the 8 nearest upper (else any) points if none."""
    c = np.asarray(com_m, dtype=float)
    r = np.linalg.norm(points_m[:, :2] - c[:2], axis=1)
    up = points_m[:, 2] >= c[2]
    near = (r <= radius_m) & up
    if np.any(near):
        return points_m[near]
    pool = np.flatnonzero(up) if np.any(up) else np.arange(len(points_m))
    return points_m[pool[np.argsort(r[pool], kind="stable")[:8]]]


def reachable_points(points_m: np.ndarray, normals: np.ndarray, support, r_tip_m: float,
                     clearance_m: float) -> np.ndarray:
    """The surface points a fingertip can touch without entering a pedestal (T10): those whose
    touching fingertip centre c = P + r_tip n (n the outward normal) is not both above the
    pedestal's top footprint (centre_xy, half_xy) expanded by r_tip + clearance and lower than
    r_tip + clearance (object frame, m)."""
    c, h = (np.asarray(v, dtype=float) for v in support)
    tip = points_m + r_tip_m * normals
    over = np.all(np.abs(tip[:, :2] - c) <= h + r_tip_m + clearance_m, axis=1)
    low = tip[:, 2] < r_tip_m + clearance_m
    return points_m[~(over & low)]


def pinch_rotation(a, d, u_hand) -> np.ndarray:
    """R_object_hand mapping the pinch axis u (hand frame) to d and the hand's effective
    approach axis a_h = (z - (z.u) u) / |...| (z = hand +z, the palm normal) to a:
    R = [a, d, a x d] [a_h, u, a_h x u]^T (a, d orthonormal, object frame)."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    d = np.asarray(d, dtype=float)
    d = d - (d @ a) * a
    d /= np.linalg.norm(d)
    u = np.asarray(u_hand, dtype=float) / np.linalg.norm(u_hand)
    z = np.array([0.0, 0.0, 1.0])
    a_h = z - (z @ u) * u
    a_h /= np.linalg.norm(a_h)
    B_obj = np.column_stack([a, d, np.cross(a, d)])  # noqa: N806
    B_hand = np.column_stack([a_h, u, np.cross(a_h, u)])  # noqa: N806
    return B_obj @ B_hand.T


def pinch_pose(aim: Aim, a, pinch: PinchGeometry, flip: bool, r_tip_m: float,
               clearance_m: float, support=None) -> tuple[np.ndarray, np.ndarray, float]:
    """Step 4 of the aim rule: (p_object_hand_m, R_object_hand, lift_m) placing the pinch point
    at the aim with the pinch axis along +-d (``pinch_rotation``), raised above the table by
    lift_m where a fingertip of the pinch would come below r_tip + clearance. ``support``
    (centre_xy, half_xy): a pedestal's top; only fingertips above it (their centre within
    r_tip + clearance of its footprint) count (T10)."""
    R = pinch_rotation(a, -aim.d if flip else aim.d, pinch.u_hand)
    p_hand = aim.p_aim_m - R @ pinch.p_pinch_hand_m
    tips = p_hand[None, :] + pinch.tip_path_hand_m @ R.T
    if support is not None:
        c, h = (np.asarray(v, dtype=float) for v in support)
        over = np.all(np.abs(tips[:, :2] - c) <= h + r_tip_m + clearance_m, axis=1)
        tips = tips[over]
    z_min = float(tips[:, 2].min()) if len(tips) else math.inf
    lift = max(0.0, r_tip_m + clearance_m - z_min)
    p_hand = p_hand + np.array([0.0, 0.0, lift])
    return p_hand, R, lift


@dataclass
class PinchPlacement:
    """A placed pinch candidate (object frame): its aim, pinch geometry, hand pose and the
    table rule's lift (m)."""

    aim: Aim
    pinch: PinchGeometry
    p_object_hand_m: np.ndarray
    R_object_hand: np.ndarray
    lift_m: float


def place_pinch(pk: PinchKinematics, points_m: np.ndarray, a, gtype: str, q_ray, q_closed,
                opening_m: float, flip: bool, clearance_m: float,
                rng: np.random.Generator, support=None,
                normals: np.ndarray | None = None,
                com_m: np.ndarray | None = None) -> PinchPlacement | str:
    """The aim rule's steps 1-4 for one candidate: a ``PinchPlacement``, or the reason it has
    none (``"no_aim"``: no direction narrow enough / the line misses; ``"no_pinch"``: the gap
    (T2) never comes down to the width along the ramp). ``support`` (centre_xy, half_xy): the
    object stands on a pedestal of this top (T10), None: on the table; ``normals``: the outward
    normals of ``points_m`` (the anchors are then the ``reachable_points``); ``com_m``: aim
    the pinch line through the vertical of the centre of mass (T11)."""
    t = PINCH[gtype]
    max_axis_z = MAX_AXIS_Z if support is None else 1.0
    anchors = None if support is None or normals is None else reachable_points(
        points_m, normals, support, pk.r_tip, clearance_m)
    if com_m is not None:
        anchors = com_anchors(points_m if anchors is None else anchors, com_m)
    aim = aim_point(points_m, a, t.max_width_m, pk.r_tip, rng, max_axis_z=max_axis_z,
                    anchors_m=anchors, com_m=com_m)
    lift_total = 0.0
    for _ in range(LIFT_ITERATIONS):
        if aim is None:
            return "no_aim"
        pinch = pk.pinch(gtype, q_ray, q_closed, aim.width_m, opening_m)
        if pinch is None:
            return "no_pinch"
        p_hand, R, lift = pinch_pose(aim, a, pinch, flip, pk.r_tip, clearance_m, support)
        if lift <= LIFT_TOL_M:
            return PinchPlacement(aim, pinch, p_hand, R, lift_total + lift)
        lift_total += lift
        aim = aim_point(points_m, a, t.max_width_m, pk.r_tip, rng, lift_m=lift_total,
                        theta_rad=aim.theta_rad, u=aim.uniforms, max_axis_z=max_axis_z,
                        anchors_m=anchors, com_m=com_m)
    return "no_aim"  # the raised line's pinch still needs raising: no stable placement
