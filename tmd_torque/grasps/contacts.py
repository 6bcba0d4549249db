"""Contacts of a grasp (paper Sec. IV-B): the potential contact points within 1 mm of the object.

For a grasp (T_object_hand = (R, t), q) every potential contact point i of the hand (Fig. 2,
``tmd_torque.hand.contact_points``) is placed by forward kinematics at p_i^hand(q)
(``HandKinematics.contact_points_hand``) and moved to the object frame,

    p_i^obj = R p_i^hand + t,

where its signed distance d_i to the object's collision surface and the object's outward normal
n_i^obj at the closest surface point are evaluated (``tmd_torque.objects.geometry``). Point i is a
contact when

    -max_penetration_m <= d_i < threshold_m        (default threshold 0.25 mm; paper: 1 mm).

Decision on the threshold (docs/GROUND_TRUTH.md section 5): the paper's 1 mm
(``PAPER_THRESHOLD_M``) plans force on 8-9 points per grasp where MuJoCo, after closing, loads
3-4; its optimal torques held at F_g on only 64-71 % of grasps in the simulation (rotation q90
10-17 deg). Measured on the bench set and on fresh YCB grasps, 0.25 mm held 90-96 % (F'_g - F_g
q10 -0.15 / -0.03 N, translation q90 1.4-2.7 mm) at the price of grasps whose planned contacts
lack force closure; the sampler's F_g^max check under the same threshold removes those, so
every sampled grasp can be labelled. Hence ``DEFAULT_THRESHOLD_M`` = 0.25 mm everywhere the
project plans contacts (sampler, labels, evaluation, the optimizer predictor); datasets record
the threshold they were made with (``LabelConfig.contact_threshold_m``).

Decision on penetration: points slightly *inside* the object count. After closing the fingers in
MuJoCo the soft contacts (silicone tips: solimp width 3 mm) penetrate by a few tenths of a
millimetre up to 2.5 mm (measured on test/data/grasps_*.json), and a real fingertip deforms the
same way; the paper's "closer than 1 mm
to the surface" is therefore read as signed distance below 1 mm. Points deeper than
``max_penetration_m`` (default 5 mm) are not contacts: they belong to geometry that passed
through the object, which the simulator would not produce.

Gap window (option ``gap_window_m``, off by default). With a window w instead of the threshold,
every point with -max_penetration_m <= d_i < w is a contact and carries its gap

    g_i = max(d_i, 0)                                                             (gap)

(points inside the object: g_i = 0, as with the threshold), an elastic unilateral contact that
engages only when the solution closes it (``optimizer.model``, Eq. 3a). A point crossing
d_i = 0.25 mm then changes the problem continuously (its gap moves by the perturbation) instead
of appearing or vanishing; only points crossing the window's edge switch, and with a gap of w
they rarely carry force. ``DEFAULT_GAP_WINDOW_M`` = 3 mm: it covers the penetrations of the
simulation's soft contacts after closing (up to 2.5 mm, above) and the 3 mm width of their
contact impedance (``sim.settings``: solimp), so every point the simulator could load is in the
problem, while the lattice's 8 mm spacing keeps the count small. The option is off by default:
measured in the simulation, the optimal torques of the windowed contacts hold far less often
than those of the threshold's (the plan engages gaps the simulated hand does not close;
docs/GROUND_TRUTH.md section 11).

Returned quantities (all in the hand frame, ARCHITECTURE.md):
    p_contact_hand_m = p_i^hand (the hand's point: the Jacobian below is the Jacobian of it),
    n_contact_hand   = R^T n_i^obj (outward object normal),
    J_hand           = d p^hand / d q_12 stacked (3N x 12), Eq. (2): tau = J^T f,
    com_hand_m       = R^T (c^obj - t),
    gravity_dir_hand = R^T [0, 0, -1] (gravity acts along -z of the object frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmd_torque.grasps.format import Grasp
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import ObjectModel, closest_point_and_normal, load_object

#: the paper's contact threshold (Sec. IV-B), kept for comparison
PAPER_THRESHOLD_M = 1e-3
#: the project's contact threshold (module docstring: chosen by measurement)
DEFAULT_THRESHOLD_M = 2.5e-4
DEFAULT_MAX_PENETRATION_M = 5e-3
#: the gap window of the continuous contact model (module docstring), when it is switched on
DEFAULT_GAP_WINDOW_M = 3e-3


@dataclass(frozen=True)
class GraspContacts:
    """The N contacts of a grasp, hand frame (see the module docstring).

    Attributes:
        point_indices: (N,) indices into the hand's potential contact points.
        link_names: (N,) name of the link carrying each point (``palm``, ``f1_l3``, ...).
        p_contact_hand_m: (N, 3) contact positions (m).
        n_contact_hand: (N, 3) unit outward object normals.
        distance_m: (N,) signed distance of each point to the object surface (m; < 0 inside).
        J_hand: (3N, 12) contact Jacobian w.r.t. the actuated joints (m/rad).
        com_hand_m: (3,) object centre of mass (m).
        gravity_dir_hand: (3,) unit direction of gravity.
        gap_m: (N,) gap of each contact (m; module docstring): max(distance_m, 0) with a gap
            window, zeros with the threshold (the touching contacts of the paper); None is
            read as zeros.
    """

    point_indices: np.ndarray
    link_names: tuple[str, ...]
    p_contact_hand_m: np.ndarray
    n_contact_hand: np.ndarray
    distance_m: np.ndarray
    J_hand: np.ndarray
    com_hand_m: np.ndarray
    gravity_dir_hand: np.ndarray
    gap_m: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.point_indices.shape[0])

    @property
    def fingers_in_contact(self) -> tuple[str, ...]:
        """Sorted finger names (``f1``..``f4``) with at least one contact (palm excluded)."""
        return tuple(sorted({n.split("_")[0] for n in self.link_names if n.startswith("f")}))

    @property
    def palm_in_contact(self) -> bool:
        return any(not n.startswith("f") for n in self.link_names)


def _check_threshold(threshold_m: float, max_penetration_m: float,
                     gap_window_m: float | None = None) -> None:
    checks = [("threshold_m", threshold_m), ("max_penetration_m", max_penetration_m)]
    if gap_window_m is not None:
        checks.append(("gap_window_m", gap_window_m))
    for name, v in checks:
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and np.isfinite(v)
                                       and 0.0 < v <= 0.05):
            raise ValueError(f"{name} must be a number in (0, 0.05] m, got {v!r}")


def contacts_at_pose(
    obj: ObjectModel,
    kin: HandKinematics,
    p_object_hand_m,
    R_object_hand,  # noqa: N803
    q_rad,
    *,
    threshold_m: float = DEFAULT_THRESHOLD_M,
    max_penetration_m: float = DEFAULT_MAX_PENETRATION_M,
    gap_window_m: float | None = None,
) -> GraspContacts:
    """``grasp_contacts`` for an explicit hand pose (p, R) in the object frame and q (12,)."""
    _check_threshold(threshold_m, max_penetration_m, gap_window_m)
    reach_m = threshold_m if gap_window_m is None else float(gap_window_m)
    t = np.asarray(p_object_hand_m, dtype=float)
    R = np.asarray(R_object_hand, dtype=float)
    if t.shape != (3,) or R.shape != (3, 3) or not (np.all(np.isfinite(t)) and
                                                     np.all(np.isfinite(R))):
        raise ValueError("p_object_hand_m must be (3,) and R_object_hand (3, 3), finite")
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError("R_object_hand is not a rotation matrix")
    p_hand_all, _ = kin.contact_points_hand(q_rad)
    p_obj_all = p_hand_all @ R.T + t
    # cheap pre-filter: points far outside the object's bounding box cannot be within threshold
    lo, hi = obj.bounds_object_m
    margin = reach_m + 1e-4
    near = np.all((p_obj_all >= lo - margin) & (p_obj_all <= hi + margin), axis=1)
    cand = np.flatnonzero(near)
    if cand.size:
        _, n_obj, d = closest_point_and_normal(obj, p_obj_all[cand])
        keep = (d < reach_m) & (d >= -max_penetration_m)
    else:
        n_obj, d, keep = np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=bool)
    idx = cand[keep]
    cps = kin.contact_points
    link_names = tuple(cps.link_names[i] for i in cps.link_index[idx])
    J = kin.contact_jacobian(q_rad, idx)
    return GraspContacts(
        point_indices=idx,
        link_names=link_names,
        p_contact_hand_m=p_hand_all[idx],
        n_contact_hand=n_obj[keep] @ R,  # rows: R^T n
        distance_m=d[keep],
        J_hand=J,
        com_hand_m=R.T @ (np.asarray(obj.com_object_m, dtype=float) - t),
        gravity_dir_hand=R.T @ np.array([0.0, 0.0, -1.0]),
        gap_m=(np.zeros(idx.size) if gap_window_m is None
               else np.maximum(d[keep], 0.0)),
    )


def grasp_contacts(
    grasp: Grasp,
    obj: ObjectModel | None = None,
    kin: HandKinematics | None = None,
    threshold_m: float = DEFAULT_THRESHOLD_M,
    *,
    max_penetration_m: float = DEFAULT_MAX_PENETRATION_M,
    gap_window_m: float | None = None,
) -> GraspContacts:
    """The contacts of ``grasp`` (Sec. IV-B; definition in the module docstring).

    Args:
        grasp: the grasp (pose T_object_hand and q).
        obj: its object; loaded from ``grasp.object_spec`` when None.
        kin: hand kinematics; a default ``HandKinematics()`` when None (build one and pass it
            when calling this in a loop).
        threshold_m: contact threshold on the signed distance (m); default 0.25 mm
            (module docstring), 1 mm in the paper.
        max_penetration_m: deepest penetration still counted as a contact (m).
        gap_window_m: None (default): the threshold; a window (m, e.g.
            ``DEFAULT_GAP_WINDOW_M``): every point closer than it, with its gap (module
            docstring); ``threshold_m`` is then not used.
    """
    if not isinstance(grasp, Grasp):
        raise ValueError(f"grasp must be a Grasp, got {type(grasp).__name__}")
    obj = load_object(grasp.object_spec) if obj is None else obj
    kin = HandKinematics() if kin is None else kin
    return contacts_at_pose(
        obj, kin, grasp.p_object_hand_m, grasp.R_object_hand, grasp.q_rad,
        threshold_m=threshold_m, max_penetration_m=max_penetration_m,
        gap_window_m=gap_window_m,
    )
