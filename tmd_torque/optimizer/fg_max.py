"""F_g^max: the largest gravity magnitude a grasp holds within the torque limits (Sec. IV-B).

    F_g^max = sup { F_g : exists (dq, dx) with Eqs. (1)-(5) for w = F_g [g; 0] and
                          tau_min <= tau <= tau_max }.

Structure used. The force law is positively homogeneous (``model``): if (dq, dx) holds the unit
wrench w_1 = [g; 0] with torques tau_1, then (s dq, s dx) holds s w_1 with torques s tau_1.
With the limit utilisation rho(tau) = max_j max(tau_j / tau_max_j, tau_j / tau_min_j) (>= 0;
tau_min < 0 < tau_max), every elastic solution y found at any F_g proves F_g / rho(tau(y)) feasible.

Procedure (documented choice):
1. Upper bound: the rigid problem ``convex.convex_fg_max`` (an SOCP; any elastic solution is a
   rigid one, so F_g^max <= F_rigid).
2. Lower bound: the elastic optimum at F_g = 1 N without limits binding gives lo = 1 / rho.
3. Bisection on [lo, hi] with the elastic solver (``solver.solve`` with the limits) as the
   feasibility oracle: a feasible solve at F raises lo to F / rho(tau(F)) >= F, an infeasible one
   ('torque_limits') lowers hi to F. Stop when hi - lo <= rtol hi or after max_solves.
   An unbounded rigid bound is capped at ``convex.FG_CAP_N``.
The result is ``lo``: a value the elastic model verifiably holds (its solution is returned).
The solver is a stochastic search, so a missed feasible point makes the result conservative
(never optimistic).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from tmd_torque.optimizer import convex
from tmd_torque.optimizer.model import GraspProblem, gravity_wrench
from tmd_torque.optimizer.solver import Solution, SolverOptions, solve


@dataclass(frozen=True)
class FgMaxResult:
    """f_g_max_n: verified holdable F_g^max (N); upper_n: rigid bound (N); solution: the elastic
    solution at f_g_max_n (None if 0 or inf); n_solves: elastic solves used."""

    f_g_max_n: float
    upper_n: float
    solution: Solution | None
    n_solves: int
    wall_time_s: float
    message: str


def limit_utilisation(tau_nm: np.ndarray, tau_min_nm: np.ndarray, tau_max_nm: np.ndarray
                      ) -> float:
    """rho = max_j max(tau_j / tau_max_j, tau_j / tau_min_j); rho <= 1 iff within the limits."""
    tau = np.asarray(tau_nm, dtype=float)
    return float(np.max(np.maximum(tau / tau_max_nm, tau / tau_min_nm)))


def fg_max(problem: GraspProblem, g_dir_hand, rng: np.random.Generator,
           options: SolverOptions | None = None, rtol: float = 0.01,
           max_solves: int = 12) -> FgMaxResult:
    """F_g^max (N) of the grasp for gravity along ``g_dir_hand`` (hand frame); see module doc."""
    t0 = time.perf_counter()
    if not 0 < rtol < 1 or max_solves < 1:
        raise ValueError("need 0 < rtol < 1 and max_solves >= 1")
    g = np.asarray(g_dir_hand, dtype=float)
    gravity_wrench(1.0, g)  # validates the direction
    if problem.n_contacts == 0:
        return FgMaxResult(0.0, 0.0, None, 0, time.perf_counter() - t0, "no_contacts")
    hi = min(convex.convex_fg_max(problem, g), convex.FG_CAP_N)
    if hi == 0.0:
        return FgMaxResult(0.0, 0.0, None, 0, time.perf_counter() - t0, "wrench_not_resistible")
    big = np.full(problem.n_joints, 1e9)
    unlimited = GraspProblem(problem.p_contact_hand_m, problem.n_contact_hand, problem.J_hand,
                             problem.com_hand_m, -big, big, problem.k_n_per_m, problem.mu)
    unit = solve(unlimited, gravity_wrench(1.0, g), rng, options)
    n_solves = 1
    if unit.status != "optimal":
        return FgMaxResult(0.0, hi, None, n_solves, time.perf_counter() - t0, unit.message)
    rho = limit_utilisation(unit.tau_nm, problem.tau_min_nm, problem.tau_max_nm)
    if rho <= 0.0:
        return FgMaxResult(float("inf"), hi, None, n_solves, time.perf_counter() - t0,
                           "zero torque holds any load")
    lo = min(1.0 / rho, hi)
    best = None
    while hi - lo > rtol * hi and n_solves < max_solves:
        f_try = 0.5 * (lo + hi)
        sol = solve(problem, gravity_wrench(f_try, g), rng, options)
        n_solves += 1
        if sol.status == "optimal":
            rho_f = limit_utilisation(sol.tau_nm, problem.tau_min_nm, problem.tau_max_nm)
            lo = min(max(f_try, f_try / max(rho_f, 1e-300)), hi)
            best = (f_try, sol)
        else:
            hi = f_try
    # the verified solution at lo: scale the best feasible one (homogeneity) or re-solve
    sol = solve(problem, gravity_wrench(lo, g), rng, options)
    n_solves += 1
    if sol.status != "optimal" and best is not None:
        lo, sol = best
    elif sol.status != "optimal":
        lo, sol = lo * (1 - rtol), solve(problem, gravity_wrench(lo * (1 - rtol), g), rng,
                                         options)
        n_solves += 1
        if sol.status != "optimal":
            return FgMaxResult(0.0, hi, None, n_solves, time.perf_counter() - t0,
                               "no verified feasible F_g found")
    return FgMaxResult(float(lo), float(hi), sol, n_solves, time.perf_counter() - t0, "")


def fg_max_score_fn(seed: int = 0):
    """A grasp-sampler score (``tmd_torque.grasps.sampler``, ``score_fn(obj, contacts, grasp)``):
    the verified F_g^max (N) of the grasp, the largest weight it can hold within the torque
    limits, with gravity along the object's -z. Higher is better; 0 for grasps that hold nothing.
    """
    from tmd_torque.optimizer.from_grasp import problem_from_grasp

    def score(obj, contacts, grasp) -> float:
        problem, g_dir = problem_from_grasp(grasp, obj)
        return fg_max(problem, g_dir, np.random.default_rng(seed)).f_g_max_n

    return score
