"""Build the optimizer's ``GraspProblem`` from a grasp (Sec. IV-B: contacts within 1 mm).

The contacts, their outward normals, the 3N x 12 contact Jacobian, the object's centre of mass and
the gravity direction, all in the hand frame, come from ``tmd_torque.grasps.contacts``; the torque
limits from ``tmd_torque.hand.description``. The friction coefficient is one conservative value
for all contacts (paper, footnote 1), ``model.DEFAULT_MU`` unless given.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.optimizer.model import DEFAULT_K_N_PER_M, DEFAULT_MU, GraspProblem


def problem_from_grasp(grasp, obj=None, kin=None, k_n_per_m: float = DEFAULT_K_N_PER_M,
                       mu: float = DEFAULT_MU, threshold_m: float | None = None
                       ) -> tuple[GraspProblem, np.ndarray]:
    """(problem, gravity_dir_hand) of a ``tmd_torque.grasps.format.Grasp``.

    Args:
        grasp: the grasp.
        obj: its ``ObjectModel`` (loaded from the grasp's object spec when None).
        kin: a ``HandKinematics`` (built when None; pass one in loops).
        k_n_per_m, mu: contact stiffness (N/m) and friction coefficient.
        threshold_m: contact distance threshold (m), the contacts module's default (1 mm) if None.
    """
    from tmd_torque.grasps.contacts import grasp_contacts
    from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM

    kwargs = {} if threshold_m is None else {"threshold_m": threshold_m}
    c = grasp_contacts(grasp, obj, kin, **kwargs)
    problem = GraspProblem(c.p_contact_hand_m, c.n_contact_hand, c.J_hand, c.com_hand_m,
                           TAU_MIN_NM, TAU_MAX_NM, k_n_per_m, mu)
    return problem, np.asarray(c.gravity_dir_hand, dtype=float)
