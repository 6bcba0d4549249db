"""The ``optimizer`` torque source of the simulated protocol (paper Sec. V-A, "ground truth").

    tau = argmin sum_j tau_j^2  s.t. Eqs. (1)-(5) for w = [F_g g_hand; 0]           (Eq. 6)

for the grasp as the fingers closed in the simulation: ``closed.grasp_closed()`` (the measured
q_closed and the actual hand pose relative to the object at closing) gives the contacts within
1 mm, their normals, the contact Jacobian and the per-contact friction
(``from_grasp.problem_from_grasp``), gravity acts along -z of the object frame at its centre of
mass, g_hand = R_object_hand^T [0, 0, -1], and ``solver.solve`` gives the minimal torques.

Contacts (``contacts=``): ``"model"`` (default, paper Sec. IV-B: the hand's potential contact
points within 1 mm, closest-point normals) or ``"mujoco"`` (diagnostic variant: MuJoCo's own
hand-object contacts of the closed grasp, ``closed.contacts``: their positions p_i and outward
normals n_i in the hand frame, the Jacobian of the point p_i rigidly attached to the link that
carries it,

    J_i = (J_v,l - [p_i - p_l]x J_w,l) C          (Pinocchio frame Jacobian of link l, 16 -> 12),

and the per-link friction x ``friction_factor``).

An infeasible grasp (no contacts, wrench not resistible, torque limits) raises
``OptimizerInfeasibleError`` (a ``ValueError``) naming the reason: the protocol and the CLI
report it, no made-up torques are returned.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.optimizer.from_grasp import (
    FRICTION_SAFETY_FACTOR,
    contact_mu,
    problem_from_grasp,
)
from tmd_torque.optimizer.model import DEFAULT_K_N_PER_M, GraspProblem, gravity_wrench
from tmd_torque.optimizer.solver import Solution, SolverOptions, solve

CONTACT_MODES = ("model", "mujoco")


def mujoco_contact_problem(closed, kin, *, mu: float | None = None,
                           friction_factor: float = FRICTION_SAFETY_FACTOR,
                           k_n_per_m: float = DEFAULT_K_N_PER_M
                           ) -> tuple[GraspProblem, np.ndarray, list[str]]:
    """The elastic problem on MuJoCo's contacts of ``closed`` (module docstring).

    Returns (problem, g_dir_hand = R_object_hand^T [0, 0, -1], link name of each contact)."""
    from scipy.spatial.transform import Rotation

    from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM

    cs = [c for c in closed.contacts if kin.has_link(c.body)]
    p = np.array([c.p_hand_m for c in cs], dtype=float).reshape(-1, 3)
    n = np.array([c.n_hand for c in cs], dtype=float).reshape(-1, 3)
    if len(cs):
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
    J = kin.point_jacobian(closed.q_closed_rad, [c.body for c in cs], p)
    R_oh = Rotation.from_quat(closed.quat_xyzw_object_hand).as_matrix()
    com_hand = R_oh.T @ (np.asarray(closed.obj.com_object_m, dtype=float)
                         - np.asarray(closed.p_hand_object_m, dtype=float))
    links = [c.body for c in cs]
    mu_c = contact_mu(links, kin.hand, friction_factor) if mu is None else float(mu)
    problem = GraspProblem(p, n, J, com_hand, TAU_MIN_NM, TAU_MAX_NM, k_n_per_m, mu_c)
    return problem, R_oh.T @ np.array([0.0, 0.0, -1.0]), links


class OptimizerInfeasibleError(ValueError):
    """The optimizer found no torques for the grasp and F_g; ``reason`` is the solver's."""

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.reason = reason


class OptimizerTorques:
    """Torque source ``optimizer``: the Sec. III optimum for the closed grasp and F_g.

    Args:
        options: solver settings (default ``SolverOptions()``).
        seed: seed of the solver's generator (a fresh ``default_rng(seed)`` per call, so the
            source is deterministic).
        mu: one friction coefficient for all contacts; None: per-link friction x
            ``friction_factor`` (``from_grasp``).
        friction_factor: the conservative factor on the simulated friction.
        contacts: ``"model"`` (paper, default) or ``"mujoco"`` (module docstring).
    """

    name = "optimizer"

    def __init__(self, options: SolverOptions | None = None, seed: int = 0,
                 mu: float | None = None, friction_factor: float = FRICTION_SAFETY_FACTOR,
                 contacts: str = "model"):
        from tmd_torque.hand.kinematics import HandKinematics

        if contacts not in CONTACT_MODES:
            raise ValueError(f"contacts must be one of {CONTACT_MODES}, got {contacts!r}")
        self.contacts = contacts

        self.options = options or SolverOptions()
        self.seed = int(seed)
        self.mu = mu
        self.friction_factor = float(friction_factor)
        self.kin = HandKinematics()
        #: the solution of the latest call (for reports) and the link of each of its contacts
        self.last_solution: Solution | None = None
        self.last_link_names: list[str] | None = None

    def problem_closed(self, closed) -> tuple[GraspProblem, np.ndarray, list[str]]:
        """(problem, gravity direction (hand frame), link of each contact) of the closed grasp."""
        if self.contacts == "model":
            from tmd_torque.grasps.contacts import grasp_contacts

            g = closed.grasp_closed()
            problem, g_dir = problem_from_grasp(g, closed.obj, self.kin, mu=self.mu,
                                                friction_factor=self.friction_factor)
            links = list(grasp_contacts(g, closed.obj, self.kin).link_names)
            return problem, g_dir, links
        return mujoco_contact_problem(closed, self.kin, mu=self.mu,
                                      friction_factor=self.friction_factor)

    def solve_closed(self, closed, f_g_n: float) -> Solution:
        """The solver's ``Solution`` for the closed grasp and F_g (N), feasible or not."""
        problem, g_dir, links = self.problem_closed(closed)
        sol = solve(problem, gravity_wrench(f_g_n, g_dir), np.random.default_rng(self.seed),
                    self.options)
        self.last_solution, self.last_link_names = sol, links
        return sol

    def __call__(self, closed, f_g_n: float) -> np.ndarray:
        sol = self.solve_closed(closed, f_g_n)
        if sol.status != "optimal":
            raise OptimizerInfeasibleError(
                f"optimizer: no torques hold F_g = {float(f_g_n):g} N for this grasp of "
                f"{closed.obj.name} ({sol.reason}; {len(sol.f_contacts)} contacts within 1 mm)",
                sol.reason)
        return np.array(sol.tau_nm, dtype=float)
