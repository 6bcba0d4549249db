"""F_g^max: the largest gravity magnitude a grasp holds within the torque limits (Sec. IV-B).

    F_g^max = sup { F_g : exists (dq, dx) with Eqs. (1)-(5) for w = F_g [g; 0] and
                          tau_min <= tau <= tau_max }.

Structure used. The force law is positively homogeneous (``model``): if (dq, dx) holds the
wrench w with torques tau, then (s dq, s dx) holds s w with torques s tau (s > 0). With the limit
utilisation rho(tau) = max_j max(tau_j / tau_max_j, tau_j / tau_min_j) (>= 0; tau_min < 0 <
tau_max), every elastic solution found at any load F (with or without the limits) therefore
gives a feasible point at F / rho: its rescaled copy, which is checked against the full model
(``solver.verify_point``) before it counts. Without torque limits feasibility does not depend
on the load at all, so a failed unlimited solve at one load is a miss of the search, never a
property of the grasp. With contact gaps (``GraspProblem.gap_m``, Eq. 3a of ``model``) the law
is homogeneous only with the gaps scaled too (Eq. 5a): a rescaled copy then holds the rescaled
load against other gaps, fails its verification and is not offered, so the bracket's lower end
comes from the solves at their own loads (a verified point is never optimistic either way).
With joint stiffness (Eq. 2a of ``model``, tau_c = J^T f + K_p dq) the law stays homogeneous
(K_p dq is linear), so rescaled copies work as without it, but the rigid bound R of step 1 is
no upper bound of the grasp's F_g^max any more (K_p dq may cancel part of J^T f): the search
still stops at R, so the result stays a verified, conservative F_g^max, and ``upper_bound_n``
is then only the end of the searched bracket.

Procedure (documented choice):
1. Rigid bound R: ``convex.convex_fg_max`` (an SOCP), cross-checked by the rigid torque problem
   ``convex.solve_convex`` just below and just above it; where the check disagrees R is
   recomputed by bisection with ``solve_convex`` as the oracle (``rigid_fg_max``). Any elastic
   solution is a rigid one, so F_g^max <= R. R = 0 (no positive load is held even rigidly)
   ends the search: 'wrench_not_resistible'.
2. Lower end lo: unlimited elastic solves at the unit loads (default 1, 0.5, 2 N, in this order,
   until one succeeds); a success at F gives the verified point F / rho.
3. Bracket [lo, hi]: lo is the largest verified point so far (it never decreases and its solution
   is kept); hi = min(R, the loads above lo at which a limited elastic solve failed). A failed
   solve is not a proof (the search is stochastic), so a later success above a failed load
   removes that load from the bracket. Bisection f = (lo + hi) / 2 with the limited solver,
   started also from the best verified solution rescaled to f (so the solver's own
   ``rescue_fraction`` is switched off here); a success at f raises lo to
   max(f, f / rho(f)). Stop when hi - lo <= rtol hi, after ``max_solves`` elastic solves, or
   after ``max_time_s`` of CPU time (each solve gets the remaining time as its budget).
The result is lo with its verified solution (the rescaled copy of the best solve, i.e. a valid
equilibrium within the limits at exactly f_g_max_n, not necessarily the torque-minimal one):
conservative, never optimistic. ``upper_bound_n`` is the final hi: an upper bound only as far
as the failed solves are (R itself is one).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from tmd_torque.optimizer import convex
from tmd_torque.optimizer.model import GraspProblem, gravity_wrench
from tmd_torque.optimizer.solver import Solution, SolverOptions, solve, verify_point

#: Unit loads (N) of step 2, tried in this order until one unlimited solve succeeds.
UNIT_LOADS_N = (1.0, 0.5, 2.0)
#: Default CPU-time budget (s, ``time.process_time``) of one ``fg_max`` call: None, so that the
#: result depends on the seed alone (ground truth must be reproducible); the work is bounded by
#: ``max_solves``. A number (e.g. 1.5 s: worst label cost on the bench set 6.4 -> 3.5 CPU s,
#: docs/GROUND_TRUTH.md) cuts the solves to what is left; where it is reached the result depends
#: on the machine's speed (``stopped_by == 'time'``) and stays verified, only lower.
DEFAULT_MAX_TIME_S: float | None = None
#: Relative safety margin of a rescaled solution below the torque limits.
_SCALE_MARGIN = 1e-9


@dataclass(frozen=True)
class FgMaxResult:
    """Result of ``fg_max`` (module docstring).

    f_g_max_n: verified holdable F_g^max (N): ``solution`` holds it within the limits; 0 if no
        load was verified, inf if zero torque holds any load.
    upper_bound_n: the upper end of the final bracket (N): min(rigid_bound_n, the loads above
        f_g_max_n where the elastic search failed); an upper bound only as far as those failed
        solves are proofs (``rigid_bound_n`` is one).
    solution: the verified elastic solution at f_g_max_n (None if 0 or inf).
    n_solves: elastic solves used; wall_time_s: time (s); message: '' or why it stopped short.
    rigid_bound_n: the rigid F_g^max (N), an upper bound of the elastic one (``rigid_fg_max``).
    lower_from: which solve gave f_g_max_n ('unit 1 N', 'bisection 3.2 N', ...).
    stopped_by: 'converged' (bracket within rtol), 'max_solves', 'time', 'reached'
        (``stop_at_n``), or '' (no search).
    unit_solution: the solver's result (any status) of step 2's first solve, the unlimited
        one at ``unit_solution_load_n`` (``unit_loads_n[0]``, 1 N by default); None where
        step 2 did not run.
    """

    f_g_max_n: float
    upper_bound_n: float
    solution: Solution | None
    n_solves: int
    wall_time_s: float
    message: str
    rigid_bound_n: float = float("nan")
    lower_from: str = ""
    stopped_by: str = ""
    unit_solution: Solution | None = None
    unit_solution_load_n: float = float("nan")

    @property
    def upper_n(self) -> float:
        """Old name of ``upper_bound_n`` (the final bracket's upper end)."""
        return self.upper_bound_n


def limit_utilisation(tau_nm: np.ndarray, tau_min_nm: np.ndarray, tau_max_nm: np.ndarray
                      ) -> float:
    """rho = max_j max(tau_j / tau_max_j, tau_j / tau_min_j); rho <= 1 iff within the limits."""
    tau = np.asarray(tau_nm, dtype=float)
    return float(np.max(np.maximum(tau / tau_max_nm, tau / tau_min_nm)))


def _rigid_feasible(problem: GraspProblem, g: np.ndarray, f_n: float) -> bool:
    return convex.solve_convex(problem, gravity_wrench(f_n, g), classify=False).status == "optimal"


def rigid_fg_max(problem: GraspProblem, g_dir_hand, rtol: float = 1e-3,
                 max_checks: int = 40) -> float:
    """Rigid F_g^max (N): ``convex.convex_fg_max``, checked with ``convex.solve_convex`` at
    (1 -+ rtol) of it; if the check fails, bisection with ``solve_convex`` as the oracle to
    relative precision rtol (the largest load found feasible is returned). 0.0 if no positive
    load is held, inf if unbounded (>= ``convex.FG_CAP_N``)."""
    from tmd_torque.optimizer import solver

    memo = solver._MEMO
    if memo is None:
        return _rigid_fg_max(problem, g_dir_hand, rtol, max_checks)
    # deterministic (no generator, no clock): one result per argument set in a solve_memo block
    key = ("rigid_fg_max", problem.digest, np.asarray(g_dir_hand, dtype=float).tobytes(),
           float(rtol), int(max_checks))
    if key not in memo:
        memo[key] = _rigid_fg_max(problem, g_dir_hand, rtol, max_checks)
    return memo[key]


def _rigid_fg_max(problem: GraspProblem, g_dir_hand, rtol: float, max_checks: int) -> float:
    g = np.asarray(g_dir_hand, dtype=float)
    est = convex.convex_fg_max(problem, g)
    if np.isinf(est):
        return est
    tiny = 1e-6
    if est > tiny and _rigid_feasible(problem, g, est * (1 - rtol)) and not _rigid_feasible(
            problem, g, est * (1 + rtol)):
        return float(est)
    # the estimate failed its check: bracket the bound with the torque problem itself
    lo, hi = 0.0, None
    f = max(est, tiny)
    for _ in range(max_checks):
        if _rigid_feasible(problem, g, f):
            lo = f
            if f >= convex.FG_CAP_N:
                return float("inf")
            f *= 2.0
        else:
            hi = f
            break
    if hi is None:
        return float(lo)
    if lo == 0.0:  # find a feasible load below hi
        f = hi
        while f > tiny and lo == 0.0:
            f *= 0.25
            if _rigid_feasible(problem, g, f):
                lo = f
            else:
                hi = f
        if lo == 0.0:
            return 0.0
    for _ in range(max_checks):
        if hi - lo <= rtol * hi:
            break
        mid = 0.5 * (lo + hi)
        if _rigid_feasible(problem, g, mid):
            lo = mid
        else:
            hi = mid
    return float(lo)


def fg_max(problem: GraspProblem, g_dir_hand, rng: np.random.Generator,
           options: SolverOptions | None = None, rtol: float = 0.01,
           max_solves: int = 12, *, unit_loads_n=UNIT_LOADS_N,
           max_time_s: float | None = DEFAULT_MAX_TIME_S,
           stop_at_n: float | None = None) -> FgMaxResult:
    """F_g^max (N) of the grasp for gravity along ``g_dir_hand`` (hand frame); see module doc.

    Args:
        problem: the grasp; g_dir_hand: gravity direction (hand frame).
        rng: seeded generator of the elastic solves.
        options: solver settings of the elastic solves.
        rtol: relative width of the final bracket.
        max_solves: cap on elastic solves (unit loads included).
        unit_loads_n: loads (N) of the unlimited solves of step 2.
        max_time_s: CPU-time budget (s, this process), None for none; a solve in progress gets
            what is left, so the call overruns it by at most one search step and verification.
        stop_at_n: stop as soon as a load >= this (N) is verified (``stopped_by == 'reached'``;
            f_g_max_n is then that verified load, a lower bound of F_g^max): for threshold
            checks such as the sampler's.
    """
    t0 = time.perf_counter()
    if not 0 < rtol < 1 or max_solves < 1:
        raise ValueError("need 0 < rtol < 1 and max_solves >= 1")
    loads = tuple(float(f) for f in unit_loads_n)
    if not loads or not all(np.isfinite(f) and f > 0 for f in loads):
        raise ValueError(f"unit_loads_n must be positive loads, got {unit_loads_n!r}")
    if max_time_s is not None and not max_time_s > 0:
        raise ValueError(f"max_time_s must be > 0 or None, got {max_time_s!r}")
    g = np.asarray(g_dir_hand, dtype=float)
    gravity_wrench(1.0, g)  # validates the direction
    # the solver's own rescue (a fraction of the load, rescaled) is what the bracket's hints do
    base = replace(options or SolverOptions(), rescue_fraction=None)
    if problem.n_contacts == 0:
        return FgMaxResult(0.0, 0.0, None, 0, time.perf_counter() - t0, "no_contacts", 0.0)
    rigid = rigid_fg_max(problem, g)
    if rigid == 0.0:
        return FgMaxResult(0.0, 0.0, None, 0, time.perf_counter() - t0,
                           "wrench_not_resistible", 0.0)
    cap = min(rigid, convex.FG_CAP_N)
    c0 = time.process_time()
    deadline = None if max_time_s is None else c0 + max_time_s
    state = {"lo": 0.0, "sol": None, "from": "", "n": 0, "unit": None}
    failed: list[float] = []

    def time_left() -> float | None:
        return None if deadline is None else deadline - time.process_time()

    def opts_now() -> SolverOptions:
        left = time_left()
        return base if left is None else replace(base, max_time_s=max(left, 1e-3))

    def offer(sol: Solution, f_n: float, label: str) -> bool:
        """Verified points from a solve at f_n: its rescaled copy at f_n / rho (and f_n itself
        when inside the limits). Returns False for zero torques (any load holds)."""
        rho = limit_utilisation(sol.tau_nm, problem.tau_min_nm, problem.tau_max_nm)
        if rho <= 0.0:
            return False
        for f_ver in sorted((f_n * (1.0 - _SCALE_MARGIN) / rho, f_n), reverse=True):
            if f_ver <= state["lo"]:
                continue
            s = f_ver / f_n
            ver = verify_point(problem, s * sol.dq, s * sol.dx, gravity_wrench(f_ver, g),
                               tol_n=base.final_tol_n * max(1.0, s), objective=base.objective,
                               convex_objective=sol.convex_objective * s * s,
                               certify_rtol=base.certify_rtol, reference=base.reference)
            if ver is not None:
                state.update(lo=f_ver, sol=ver, **{"from": label})
                break
        return True

    def result(message: str, stopped_by: str) -> FgMaxResult:
        lo = state["lo"]
        hi = min([cap] + [f for f in failed if f > lo])
        if lo > cap:   # a verified point above the rigid bound: report it, never drop it
            hi = lo
            message = message or "verified load above the rigid bound (rigid solver inexact)"
        if state["sol"] is None:
            message = message or "no verified feasible F_g found"
        return FgMaxResult(float(lo), float(hi), state["sol"], state["n"],
                           time.perf_counter() - t0, message, float(rigid), state["from"],
                           stopped_by, *unit())

    def unit() -> tuple:
        return (None, float("nan")) if state["unit"] is None else (state["unit"], loads[0])

    # step 2: unit loads, without limits (feasibility there does not depend on the load)
    unlimited = problem.with_limits()
    for f_u in loads:
        if state["n"] >= max_solves or (time_left() is not None and time_left() <= 0):
            break
        sol = solve(unlimited, gravity_wrench(f_u, g), rng, opts_now())
        if state["n"] == 0:
            state["unit"] = sol
        state["n"] += 1
        if sol.status == "optimal":
            if not offer(sol, f_u, f"unit {f_u:g} N"):
                return FgMaxResult(float("inf"), float("inf"), None, state["n"],
                                   time.perf_counter() - t0, "zero torque holds any load",
                                   float(rigid), f"unit {f_u:g} N", "", *unit())
            if state["sol"] is not None:
                break
    # step 3: bisection on [lo, hi] with the limited solver
    while True:
        lo = state["lo"]
        hi = min([cap] + [f for f in failed if f > lo])
        if stop_at_n is not None and state["sol"] is not None and lo >= stop_at_n:
            return result("", "reached")
        if hi - lo <= rtol * hi:
            return result("", "converged")
        if state["n"] >= max_solves:
            return result("", "max_solves")
        if time_left() is not None and time_left() <= 0:
            return result("", "time")
        f_try = 0.5 * (lo + hi)
        hints = () if state["sol"] is None else (state["sol"].dq * (f_try / lo),)
        sol = solve(problem, gravity_wrench(f_try, g), rng, opts_now(), initial_dq=hints)
        state["n"] += 1
        if sol.status == "optimal":
            if not offer(sol, f_try, f"bisection {f_try:.4g} N"):
                return FgMaxResult(float("inf"), float("inf"), None, state["n"],
                                   time.perf_counter() - t0, "zero torque holds any load",
                                   float(rigid), f"bisection {f_try:.4g} N", "", *unit())
            if state["lo"] < f_try * (1.0 - 1e-6):  # its verification failed: a miss
                failed.append(f_try)
        else:
            failed.append(f_try)

