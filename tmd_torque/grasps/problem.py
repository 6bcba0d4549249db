"""The optimizer's ``GraspProblem`` of a grasp (Sec. IV-B: contacts within the threshold, or
within a gap window with their gaps).

The contacts, their outward normals, the 3N x 12 contact Jacobian, the object's centre of mass and
the gravity direction, all in the hand frame, come from ``tmd_torque.grasps.contacts``; the torque
limits from ``tmd_torque.hand.description``; the planned friction of each contact from
``tmd_torque.hand.friction`` (``FRICTION_SAFETY_FACTOR`` = 0.8 x the simulated friction of its
link). A scalar ``mu`` overrides the per-link values (one value for all contacts, as the paper's
footnote).

- ``problem_from_contacts``: the problem of contacts already found (``GraspContacts``).
- ``problem_from_grasp``: the problem of a ``Grasp`` (its contacts found first).
- ``fg_max_score_fn``: a sampler score, the verified F_g^max of the grasp.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.grasps.contacts import GraspContacts, grasp_contacts
from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM
from tmd_torque.hand.friction import FRICTION_SAFETY_FACTOR, contact_mu
from tmd_torque.optimizer.model import DEFAULT_K_N_PER_M, GraspProblem


def problem_from_contacts(c: GraspContacts, hand=None, k_n_per_m: float = DEFAULT_K_N_PER_M,
                          mu: float | None = None,
                          friction_factor: float = FRICTION_SAFETY_FACTOR,
                          joint_stiffness_nm_per_rad=None,
                          displacement_bounds=None) -> GraspProblem:
    """The problem of the contacts ``c`` (hand frame): its positions, normals, Jacobian and
    centre of mass, the hand's torque limits, stiffness ``k_n_per_m`` (N/m) and friction ``mu``
    (None: per contact, ``friction_factor`` x the simulated friction of its link of ``hand``,
    the default hand when None) and joint stiffness ``joint_stiffness_nm_per_rad`` (N m/rad,
    Eq. 2a of ``optimizer.model``; None: the paper's tau = J^T f) and the box
    ``displacement_bounds`` (``optimizer.model.DisplacementBounds``, Eq. 3b; None: free)."""
    mu_c = contact_mu(c.link_names, hand, friction_factor) if mu is None else float(mu)
    gap = c.gap_m if c.gap_m is not None and np.any(c.gap_m > 0.0) else None
    return GraspProblem(c.p_contact_hand_m, c.n_contact_hand, c.J_hand, c.com_hand_m,
                        TAU_MIN_NM, TAU_MAX_NM, k_n_per_m, mu_c, gap,
                        joint_stiffness_nm_per_rad, displacement_bounds)


def problem_from_grasp(grasp, obj=None, kin=None, k_n_per_m: float = DEFAULT_K_N_PER_M,
                       mu: float | None = None, threshold_m: float | None = None,
                       friction_factor: float = FRICTION_SAFETY_FACTOR,
                       gap_window_m: float | None = None,
                       joint_stiffness_nm_per_rad=None, displacement_bounds=None
                       ) -> tuple[GraspProblem, np.ndarray]:
    """(problem, gravity_dir_hand) of a ``tmd_torque.grasps.format.Grasp``.

    Args:
        grasp: the grasp.
        obj: its ``ObjectModel`` (loaded from the grasp's object spec when None).
        kin: a ``HandKinematics`` (built when None; pass one in loops).
        k_n_per_m: contact stiffness (N/m).
        mu: one friction coefficient for all contacts; None (default): per contact,
            ``friction_factor`` x the simulated friction of its link (``hand.friction``).
        threshold_m: contact distance threshold (m); None: the contacts module's default
            (0.25 mm).
        friction_factor: the conservative factor in (0, 1] of the per-link friction.
        gap_window_m: None (default): contacts within the threshold, touching; a window (m):
            every potential point closer than it, with its gap (``grasps.contacts``, the
            continuous contact model).
        joint_stiffness_nm_per_rad: None (default): tau = J^T f (Eq. 2); K_p (N m/rad, scalar
            or (12,)): the commanded torques of the impedance controller, tau_c = J^T f + K_p dq
            (Eq. 2a of ``optimizer.model``).
        displacement_bounds: None (default): free displacements; a
            ``optimizer.model.DisplacementBounds``: the box (3b) on the solution's (dq, dx).
    """
    kwargs = {} if threshold_m is None else {"threshold_m": threshold_m}
    if gap_window_m is not None:
        kwargs["gap_window_m"] = gap_window_m
    c = grasp_contacts(grasp, obj, kin, **kwargs)
    problem = problem_from_contacts(c, None if kin is None else kin.hand, k_n_per_m, mu,
                                    friction_factor, joint_stiffness_nm_per_rad,
                                    displacement_bounds)
    return problem, np.asarray(c.gravity_dir_hand, dtype=float)


def fg_max_score_fn(seed: int = 0):
    """A grasp-sampler score (``tmd_torque.grasps.sampler``, ``score_fn(obj, contacts, grasp)``):
    the verified F_g^max (N) of the grasp, the largest weight it can hold within the torque
    limits, with gravity along the object's -z. Higher is better; 0 for grasps that hold nothing.
    """
    from tmd_torque.optimizer.fg_max import fg_max

    def score(obj, contacts, grasp) -> float:
        problem, g_dir = problem_from_grasp(grasp, obj)
        return fg_max(problem, g_dir, np.random.default_rng(seed)).f_g_max_n

    return score
