"""Build the optimizer's ``GraspProblem`` from a grasp (Sec. IV-B: contacts within the threshold).

The contacts, their outward normals, the 3N x 12 contact Jacobian, the object's centre of mass and
the gravity direction, all in the hand frame, come from ``tmd_torque.grasps.contacts``; the torque
limits from ``tmd_torque.hand.description``.

Friction (paper Sec. III-A: "a conservative friction coefficient that covers all our scenarios").
Each contact gets the friction of the link that carries it, as simulated
(``tmd_torque.grasps.sampler.contact_friction``: silicone fingertips ``tip_friction`` = 0.9,
every other link and the palm ``link_friction`` = 0.09, the values of ``hand/mjcf.py``), times
the conservative factor ``FRICTION_SAFETY_FACTOR`` = 0.8:

    mu_i = 0.8 mu_sim(link_i)     (0.72 on fingertips, 0.072 elsewhere).

Why 0.8: the optimizer's contacts are the hand's potential contact points with the normal of the
closest object point, not MuJoCo's contacts; a force planned on the boundary of the planned cone
stays inside the simulated cone for a normal error of up to atan(0.9) - atan(0.72) = 6.2 deg on a
fingertip (1.0 deg on a hard link, where the planned tangential forces are small anyway), and the
soft contacts of the simulation creep slightly below the nominal friction limit. A scalar ``mu``
overrides the per-link values (one value for all contacts, as the paper's footnote).
"""

from __future__ import annotations

import numpy as np

from tmd_torque.optimizer.model import DEFAULT_K_N_PER_M, GraspProblem

#: Conservative factor on the simulated per-link friction (module docstring).
FRICTION_SAFETY_FACTOR = 0.8


def contact_mu(link_names, hand=None, factor: float = FRICTION_SAFETY_FACTOR) -> np.ndarray:
    """(N,) planned friction per contact: ``factor`` x the hand's friction of its link."""
    from tmd_torque.grasps.sampler import contact_friction
    from tmd_torque.hand.description import default_hand

    f = float(factor)
    if not (np.isfinite(f) and 0.0 < f <= 1.0):
        raise ValueError(f"friction factor must lie in (0, 1], got {factor!r}")
    hand = default_hand() if hand is None else hand
    return f * contact_friction(hand, tuple(link_names)).astype(float).reshape(-1)


def problem_from_grasp(grasp, obj=None, kin=None, k_n_per_m: float = DEFAULT_K_N_PER_M,
                       mu: float | None = None, threshold_m: float | None = None,
                       friction_factor: float = FRICTION_SAFETY_FACTOR
                       ) -> tuple[GraspProblem, np.ndarray]:
    """(problem, gravity_dir_hand) of a ``tmd_torque.grasps.format.Grasp``.

    Args:
        grasp: the grasp.
        obj: its ``ObjectModel`` (loaded from the grasp's object spec when None).
        kin: a ``HandKinematics`` (built when None; pass one in loops).
        k_n_per_m: contact stiffness (N/m).
        mu: one friction coefficient for all contacts; None (default): per contact,
            ``friction_factor`` x the simulated friction of its link (module docstring).
        threshold_m: contact distance threshold (m); None: the contacts module's default
            (0.25 mm).
        friction_factor: the conservative factor in (0, 1] of the per-link friction.
    """
    from tmd_torque.grasps.contacts import grasp_contacts
    from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM

    kwargs = {} if threshold_m is None else {"threshold_m": threshold_m}
    c = grasp_contacts(grasp, obj, kin, **kwargs)
    if mu is None:
        mu_c = contact_mu(c.link_names, None if kin is None else kin.hand, friction_factor)
    else:
        mu_c = float(mu)
    problem = GraspProblem(c.p_contact_hand_m, c.n_contact_hand, c.J_hand, c.com_hand_m,
                           TAU_MIN_NM, TAU_MAX_NM, k_n_per_m, mu_c)
    return problem, np.asarray(c.gravity_dir_hand, dtype=float)
