"""The Sec. III optimizer as a torque predictor (``tmd_torque.control.predictors``, Eq. 7 inputs).

For a known object (spec string) the predictor maps {h, q, F_g} to the optimal torques:

    grasp  = (T_object_hand from inp.p_object_hand_m, inp.quat_xyzw_object_hand; q = inp.q_rad),
    tau*   = argmin sum_j tau_j^2  s.t. Eqs. (1)-(5),  w = [F_g R_object_hand^T (0, 0, -1); 0],

contacts within 1 mm, per-link friction (``from_grasp.problem_from_grasp``), ``solver.solve``.
It is the "ground truth" the learned network imitates (paper Sec. IV); it needs the hand pose in
the object frame (``needs_hand_pose=True``) and no SDF grid. An infeasible grasp raises
``ValueError`` (``predict_safe`` passes it on; no torques are invented).
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from tmd_torque.optimizer.from_grasp import FRICTION_SAFETY_FACTOR, problem_from_grasp
from tmd_torque.optimizer.model import gravity_wrench
from tmd_torque.optimizer.solver import SolverOptions, solve


def optimizer_predictor(object_spec: str, *, seed: int = 0, mu: float | None = None,
                        friction_factor: float = FRICTION_SAFETY_FACTOR, **solver_options):
    """A ``Predictor`` named ``optimizer`` for the object ``object_spec``.

    Args:
        object_spec: the object (``tmd_torque.objects.load_object`` spec), loaded once here.
        seed: seed of the solver's generator (a fresh ``default_rng(seed)`` per prediction).
        mu, friction_factor: friction (``from_grasp.problem_from_grasp``).
        **solver_options: fields of ``solver.SolverOptions`` (e.g. ``max_iter=0``).

    Raises:
        ValueError: unknown solver option or malformed spec; FileNotFoundError: missing mesh.
    """
    from scipy.spatial.transform import Rotation

    from tmd_torque.control.predictors import Predictor
    from tmd_torque.grasps.format import Grasp
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object

    if not isinstance(object_spec, str) or not object_spec.strip():
        raise ValueError(f"object_spec must be a non-empty string, got {object_spec!r}")
    known = {f.name for f in fields(SolverOptions)}
    unknown = sorted(set(solver_options) - known)
    if unknown:
        raise ValueError(f"unknown solver option(s) {unknown}; known: {sorted(known)}")
    options = SolverOptions(**solver_options)
    obj = load_object(object_spec)
    kin = HandKinematics()
    seed = int(seed)

    def fn(inp) -> np.ndarray:
        if inp.p_object_hand_m is None or inp.quat_xyzw_object_hand is None:
            raise ValueError("the optimizer predictor needs the hand pose in the object frame")
        R = Rotation.from_quat(inp.quat_xyzw_object_hand).as_matrix()  # noqa: N806
        grasp = Grasp(object_spec=obj.spec, p_hand_object_m=inp.p_object_hand_m,
                      quat_xyzw_object_hand=inp.quat_xyzw_object_hand, q_rad=inp.q_rad,
                      approach_dir_object=R[:, 2])
        problem, g_dir = problem_from_grasp(grasp, obj, kin, mu=mu,
                                            friction_factor=friction_factor)
        sol = solve(problem, gravity_wrench(inp.f_g_n, g_dir), np.random.default_rng(seed),
                    options)
        if sol.status != "optimal":
            raise ValueError(f"optimizer: no torques hold F_g = {inp.f_g_n:g} N for this grasp "
                             f"of {obj.name} ({sol.reason}, {problem.n_contacts} contacts)")
        return np.array(sol.tau_nm, dtype=float)

    return Predictor("optimizer", fn, needs_hand_pose=True, needs_grid=False,
                     description=f"paper Sec. III optimizer (Eqs. 1-6) on known object {obj.spec}: "
                                 "contacts within 1 mm, per-link friction, minimal torques")
