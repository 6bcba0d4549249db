"""The ``optimizer`` torque source of the simulated protocol (paper Sec. V-A, "ground truth").

    tau = argmin sum_j tau_j^2  s.t. Eqs. (1)-(5) for w = [F_g g_hand; 0]           (Eq. 6)

for the grasp as the fingers closed in the simulation: ``closed.grasp_closed()`` (the measured
q_closed and the actual hand pose relative to the object at closing) gives the contacts within
1 mm, their normals, the contact Jacobian and the per-contact friction
(``from_grasp.problem_from_grasp``), gravity acts along -z of the object frame at its centre of
mass, g_hand = R_object_hand^T [0, 0, -1], and ``solver.solve`` gives the minimal torques.

An infeasible grasp (no contacts, wrench not resistible, torque limits) raises
``OptimizerInfeasibleError`` (a ``ValueError``) naming the reason: the protocol and the CLI
report it, no made-up torques are returned.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.optimizer.from_grasp import FRICTION_SAFETY_FACTOR, problem_from_grasp
from tmd_torque.optimizer.model import gravity_wrench
from tmd_torque.optimizer.solver import Solution, SolverOptions, solve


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
    """

    name = "optimizer"

    def __init__(self, options: SolverOptions | None = None, seed: int = 0,
                 mu: float | None = None, friction_factor: float = FRICTION_SAFETY_FACTOR):
        from tmd_torque.hand.kinematics import HandKinematics

        self.options = options or SolverOptions()
        self.seed = int(seed)
        self.mu = mu
        self.friction_factor = float(friction_factor)
        self.kin = HandKinematics()
        #: the solution of the latest call (for reports)
        self.last_solution: Solution | None = None

    def solve_closed(self, closed, f_g_n: float) -> Solution:
        """The solver's ``Solution`` for the closed grasp and F_g (N), feasible or not."""
        problem, g_dir = problem_from_grasp(closed.grasp_closed(), closed.obj, self.kin,
                                            mu=self.mu, friction_factor=self.friction_factor)
        sol = solve(problem, gravity_wrench(f_g_n, g_dir), np.random.default_rng(self.seed),
                    self.options)
        self.last_solution = sol
        return sol

    def __call__(self, closed, f_g_n: float) -> np.ndarray:
        sol = self.solve_closed(closed, f_g_n)
        if sol.status != "optimal":
            raise OptimizerInfeasibleError(
                f"optimizer: no torques hold F_g = {float(f_g_n):g} N for this grasp of "
                f"{closed.obj.name} ({sol.reason}; {len(sol.f_contacts)} contacts within 1 mm)",
                sol.reason)
        return np.array(sol.tau_nm, dtype=float)
