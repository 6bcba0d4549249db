"""Torque optimizer of the paper, Sec. III-B: outer evolutionary search over dq, inner root finder.

Problem (Eqs. 1-6, ``model``):  min_dq  sum_j tau_j(dq)^2
    with tau = J^T f(d),  d = G^T dx*(dq) - J dq  and dx*(dq) a root of  R(dx) = w + G f(d) = 0,
    subject to tau_min <= tau <= tau_max.

Strategy.
1. Inner root finder (per candidate dq, batched over the population): the residual R is piecewise
   smooth in dx (contacts open/close, stick/slide), so a semi-smooth Newton method is used with the
   analytic Jacobian dR/ddx = sum_i G_i (df_i/dd_i) G_i^T (``model.residual_jacobian_dx``),
   Levenberg-Marquardt regularised (the Jacobian is singular while too few contacts are closed),
   plus a small "ghost" normal stiffness eps k n n^T for open contacts in the Jacobian only (it
   gives the direction in which the object falls onto the fingers), and a backtracking line search
   on the merit ||S R||^2 (S scales torque rows by 1 / lever so both rows are in N). It starts from
   the all-sticking linear equilibrium k G G^T dx = w + k G J dq. The root counts as found when
   the residual force is below tol (N) and the torque residual below tol * lever (N m).
   A candidate without a root, or with torques outside the limits, is infeasible: it gets the
   penalty BIG (1 + violation), which ranks it behind every feasible one.
2. Starts, in this order: (c) the exact elastic optimum in the contact mode of the rigid convex
   optimum f* (``convex.mode_socp``), (b) the best match of f* with the open contacts kept open
   (``convex.rigid_match_start``), (a) f* mapped to the least-squares (dq, dx) with
   G^T dx - J dq = -f*/k, (d) dq = 0.
   Local search from each (``local_search``, an active-set method over contact modes): SLSQP on
   the joint (dq, dx) problem with the analytic piecewise derivatives (``polish_slsqp``), the
   exact optimum within the contact mode reached (``convex.mode_socp_duals``), then single-
   contact mode switches (open/stick/slide) ranked by the SOCP's dual values
   (``mode_switch_candidates``); repeated while it improves.
   Certificate: the rigid optimum is a lower bound, so a point within ``certify_rtol`` of it is
   globally optimal and the search stops there (no further starts, no CMA-ES).
3. Outer search (only when not certified): CMA-ES (PyPI ``cma``) around the best point, in the
   scale-free coordinates u = k dq / W (W the wrench magnitude), the whole population evaluated
   in one batched Newton solve; its best point is refined again. ``PAPER_OPTIONS`` (population
   120, 2000 iterations, no local search, no certificate) is the paper's setting and the
   reference of the benchmark.
4. Every returned solution is re-solved at a tight tolerance and verified against the full
   non-linear model (residuals, limits) before it is reported 'optimal'.
5. Scale: Eqs. (1)-(5) are positively homogeneous, (s dq, s dx) holds s w against the gaps s g
   with forces s f and torques s tau, so  solve(w, tau_lim, g) = W solve(w / W, tau_lim / W,
   g / W) exactly (Eq. 5a of ``model``, W the wrench magnitude). ``normalize`` (default)
   searches at |w| = 1 N with the limits and the gaps scaled by 1 / W and scales the result
   back, verified again at the real load.
6. Gaps (``GraspProblem.gap_m``, Eq. 3a): within a contact mode the force law is then affine in
   (dq, dx), not linear, so the starts and the mode SOCPs carry the offsets k g_i n_i; the rigid
   optimum (every contact available, gaps ignored) stays a lower bound of the elastic one, so
   the certificate is unchanged (it is reached less often: a gap may keep a contact the rigid
   optimum loads from closing).
   Measured on 72 problems (sampler grasps of a box, a cylinder and an ellipsoid plus the
   example grasp, at 0.1-0.9 x their rigid F_g^max): the same 71 feasible and 60 certified as
   the search at the real load, at the same CPU time (6.1 vs 6.7 s), better on 2 and worse on
   4 of the 11 uncertified; unlimited-first and a second reference load (4 N) were
   tried: better on 9 / 4 but 4 x / 2 x the time. Measured (box:0.06,0.08,0.16, sampler
   seed 7, grasp 5, rigid bound 3.09 N): directly the search said 'wrench_not_resistible' at
   0.5 N and 3.0 N and stopped at 4.4 x the rigid bound at 0.3 N (it certified 0.7-2 N);
   normalized it certified all of them.
7. Joint stiffness (``GraspProblem.joint_stiffness_nm_per_rad``, Eq. 2a of ``model``): every
   torque computed from (dq, dx) is the commanded tau_c = J^T f + K_p dq (``_evaluate``,
   ``verify_point``, the polish kernels, ``convex.mode_socp_duals``); the objective and the
   limits apply to it. The rigid optimum is then no lower bound of ||tau_c||, so nothing is
   certified (``certified_optimal`` False, the search never stops at the bound, and
   ``convex_objective`` is the rigid optimum for reference only). The starts (a)-(c) match the
   rigid forces f* as without K_p; the local search and CMA-ES see the full cost.
8. Bounded displacements (``GraspProblem.displacement_bounds``, the box (3b) of ``model``): the
   mode SOCPs and the rigid-match start carry the box as linear rows, SLSQP as variable bounds
   (tightened by ``BOX_MARGIN``), every candidate outside it is infeasible (penalty, like a
   torque limit; CMA-ES samples dq freely: its own bounds, tried, lost 4 of 6 plans on v1
   grasps) and no solution outside it is verified. Extra starts: the mode SOCPs that stick
   the contacts the box can close for sure (``box_modes``). The normalised search scales the box
   by 1 / W with the load (Eq. 5a); the rescue solves the fraction of the load in the box times
   that fraction. The rigid optimum is still a lower bound: the certificate is unchanged.

Infeasible reasons: 'no_contacts' (N = 0), 'wrench_not_resistible' (no candidate had an
equilibrium, or the rigid problem without limits is infeasible), 'torque_limits' (equilibria exist
but none within the limits).

Paper setting (the reference): population 120, 2000 iterations (``PAPER_OPTIONS``).
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass, replace

import cma
import numpy as np

from tmd_torque.optimizer import convex, kernels
from tmd_torque.optimizer.model import (
    OBJECTIVES,
    GraspProblem,
    _displacements,
    commanded_torques,
    contact_forces,
    contact_forces_reference,
    displacement_violation,
    equilibrium_residual,
    residual_jacobian_dx,
    validate_wrench,
)

LOG = logging.getLogger(__name__)

#: Penalty level of infeasible candidates (in units of the warm-start objective scale).
BIG = 1.0e6
#: Relative tightening of the box (3b) in the subproblems (SLSQP, mode SOCP), so that their
#: points pass the checks (``model.BOUND_RTOL``) after the root finder's re-solve.
BOX_MARGIN = 1e-7


@dataclass(frozen=True)
class SolverOptions:
    """Settings of ``solve``.

    popsize, max_iter: CMA-ES population and iteration cap.
    sigma0: initial CMA-ES step relative to the RMS of the start point in the scaled
        coordinates u = k dq / W (W the wrench magnitude).
    patience, rtol: stop when the best feasible objective improved by less than rtol (relative)
        over the last ``patience`` iterations.
    newton_tol_n: inner root tolerance (N; torque rows N m / lever) during the search.
    final_tol_n: tolerance of the verified final solution (N).
    newton_max_iter: inner Newton iteration cap.
    warm_start: start at the mapped convex solution (else at dq = 0).
    polish: refine the start and the CMA-ES result by SLSQP on the joint (dq, dx) problem
        (``polish_slsqp``), then by the exact optimum within the contact mode found
        (``convex.mode_socp``, up to ``mode_polish_rounds`` times); every polished candidate is
        re-verified by the root finder.
    objective: name in ``model.OBJECTIVES``.
    certify, certify_rtol: stop as soon as the best point is within ``certify_rtol`` (relative)
        of the rigid lower bound; such a solution is reported ``certified_optimal``.
    max_time_s: CPU-time budget (s, ``time.process_time`` of this process, so that the load
        of other processes does not cut it) of the search, None for none. It is checked between
        starts, local-search rounds and CMA-ES iterations, so a solve may overrun it by one
        such step (plus the final verification); the best verified point found so far is
        returned (``Solution.stopped_by == 'time'``).
    rescue_fraction: when the search ends with equilibria but none within the limits
        ('torque_limits'), solve the load times this fraction (no rescue there) and refine
        its solution rescaled to the full load (homogeneity: s dq holds s w with torques
        s tau) under the limits; None switches it off. Why: a search at 0.90 N failed where
        twice the 0.45 N solution holds within the limits.
    normalize: solve at the unit load and scale back (module docstring, item 5): the problem
        with wrench w and limits tau_lim is the one with w / W and tau_lim / W scaled by W
        (W = ``_wrench_scale``).
    reference: run the numpy formulation everywhere instead of the compiled kernels
        (``model.contact_forces_reference``, ``polish_eval_numpy``, ``scipy.optimize.minimize``,
        the einsum path searched on every call): the same numbers, 2-3 x slower; the baseline
        of benchmarks and tests of the kernels.
    """

    popsize: int = 12
    max_iter: int = 40
    sigma0: float = 0.1
    patience: int = 15
    rtol: float = 1e-6
    newton_tol_n: float = 1e-9
    final_tol_n: float = 1e-9
    newton_max_iter: int = 40
    warm_start: bool = True
    polish: bool = True
    polish_max_iter: int = 200
    mode_polish_rounds: int = 3
    local_rounds: int = 8
    mode_switch_candidates: int = 4
    certify: bool = True
    certify_rtol: float = 1e-6
    objective: str = "tau_sq"
    max_time_s: float | None = None
    rescue_fraction: float | None = 0.5
    normalize: bool = True
    reference: bool = False

    def __post_init__(self):
        if self.popsize < 2 or self.max_iter < 0 or self.patience < 1:
            raise ValueError("popsize >= 2, max_iter >= 0 and patience >= 1 are required")
        if not (self.sigma0 > 0 and self.rtol >= 0 and self.newton_tol_n > 0
                and self.final_tol_n > 0 and self.newton_max_iter >= 1):
            raise ValueError("sigma0, newton_tol_n, final_tol_n must be > 0, rtol >= 0")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}")
        if self.local_rounds < 0 or self.mode_switch_candidates < 0 or self.certify_rtol < 0:
            raise ValueError("local_rounds, mode_switch_candidates, certify_rtol must be >= 0")
        if self.rescue_fraction is not None and not 0 < self.rescue_fraction < 1:
            raise ValueError(f"rescue_fraction must lie in (0, 1) or be None, got "
                             f"{self.rescue_fraction!r}")
        if self.max_time_s is not None and not self.max_time_s > 0:
            raise ValueError(f"max_time_s must be > 0 s or None, got {self.max_time_s!r}")


#: The paper's setting (Sec. III-B): population 120, 2000 iterations, no early stop.
PAPER_OPTIONS = SolverOptions(popsize=120, max_iter=2000, patience=2000, rtol=0.0, polish=False,
                              certify=False)


@dataclass(frozen=True)
class Solution:
    """Result of ``solve``. Forces are those of the hand on the object (hand frame)."""

    status: str                  # 'optimal' or 'infeasible'
    tau_nm: np.ndarray           # (L,)
    objective: float
    dq: np.ndarray               # (L,) rad
    dx: np.ndarray               # (6,) [m, rad]
    f_contacts: np.ndarray       # (N, 3) N
    residual_force_n: float      # ||force part of w + G f||
    residual_torque_nm: float    # ||torque part of w + G f||
    torque_margin_nm: float      # min_j min(tau_max - tau, tau - tau_min); < 0 violates
    n_in_contact: int
    n_sliding: int
    iterations: int
    wall_time_s: float
    message: str                 # '' or the infeasibility reason
    #: rigid optimum (same objective), nan if none: a lower bound only without joint stiffness
    convex_objective: float = float("nan")
    certified_optimal: bool = False  # objective within certify_rtol of the rigid lower bound
    stopped_by: str = ""  # 'certified', 'converged', 'max_iter', 'time', 'no_search', 'rescued'

    @property
    def reason(self) -> str:
        return self.message if self.status == "infeasible" else ""

    @property
    def best_found(self) -> bool:
        """A verified feasible solution was found (status 'optimal'): the best the search found,
        globally optimal only where ``certified_optimal``."""
        return self.status == "optimal"

    @property
    def optimality_ratio(self) -> float:
        """objective / rigid lower bound (>= 1 up to round-off; 1 is globally optimal); nan
        when infeasible or the bound is 0. With joint stiffness (Eq. 2a of ``model``) the rigid
        optimum is no bound and the ratio may be < 1."""
        if self.status != "optimal" or not self.convex_objective > 0:
            return float("nan")
        return float(self.objective / self.convex_objective)


@dataclass
class EquilibriumResult:
    """Batched inner solve: dx (B, 6), converged (B,), merit (B,) = ||S R||^2, iterations."""

    dx: np.ndarray
    converged: np.ndarray
    merit: np.ndarray
    iterations: int


def _scales(problem: GraspProblem) -> np.ndarray:
    lev = problem.lever_m
    return np.array([1.0, 1.0, 1.0, 1.0 / lev, 1.0 / lev, 1.0 / lev])


def _residual(problem, dq, dx, w, jacobian, reference=False):
    d = _displacements(problem, dq, dx)
    st = contact_forces(problem, d, jacobian=jacobian, reference=reference)
    return equilibrium_residual(problem, st.f_n, w), st


def all_stick_dx(problem: GraspProblem, dq: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """Linear equilibrium with every contact sticking: k G G^T dx = w + k G (J dq + g n),
    (B, 6) (g n the stacked gap offsets g_i n_i, Eq. 3a; zero without gaps)."""
    k = problem.k_n_per_m
    s = _scales(problem)
    ggt = problem.G @ problem.G.T
    rhs = wrench[None, :] + k * (dq @ problem.J_hand.T) @ problem.G.T
    if problem.has_gaps:
        rhs = rhs + k * (problem.G @ _gap_offsets(problem))[None, :]
    a = s[:, None] * (k * ggt) * s[None, :] + 1e-12 * k * np.eye(6)
    y = np.linalg.solve(a, (s * rhs).T).T
    return y * s


def solve_equilibrium(problem: GraspProblem, dq, wrench, dx0=None, tol_n: float = 1e-9,
                      max_iter: int = 40, ghost: float = 1e-3, max_halvings: int = 16,
                      max_slow: int = 4, reference: bool = False) -> EquilibriumResult:
    """Batched semi-smooth Newton for dx with w + G f(G^T dx - J dq) = 0 (Eq. 1, module doc).

    Args:
        problem: the grasp.
        dq: (B, L) joint displacements (rad).
        wrench: (6,) external wrench [N, N m].
        dx0: (B, 6) start; default the all-sticking linear equilibrium.
        tol_n: residual tolerance (N; torque rows in N m divided by the lever arm).
        max_iter: Newton iterations.
        ghost: relative normal stiffness of open contacts in the Jacobian only.
        max_halvings: line-search halvings before a candidate counts as stuck (no root).
        max_slow: iterations with less than 10 % merit decrease before it counts as stuck
            (semi-smooth Newton converges superlinearly near a root, so a stall means the
            merit ||S R||^2 sits at a positive local minimum).
        reference: the numpy formulation (``SolverOptions.reference``).
    """
    w = validate_wrench(wrench)
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    if dq.shape[1] != problem.n_joints or not np.all(np.isfinite(dq)):
        raise ValueError(f"dq must be finite with shape (B, {problem.n_joints})")
    n_b = dq.shape[0]
    s = _scales(problem)
    k = problem.k_n_per_m
    dx = all_stick_dx(problem, dq, w) if dx0 is None else np.array(dx0, dtype=float)
    if dx.shape != (n_b, 6):
        raise ValueError(f"dx0 must have shape ({n_b}, 6)")
    res, st = _residual(problem, dq, dx, w, True, reference)
    merit = np.sum((s * res) ** 2, axis=1)
    tol2 = tol_n**2
    active = merit > tol2
    failed = np.zeros(n_b, dtype=bool)
    slow = np.zeros(n_b, dtype=int)
    merit_before = merit.copy()
    dfdd = st.dfdd
    open_mask = ~st.in_contact
    nn = np.einsum("ni,nj->nij", problem.n_contact_hand, problem.n_contact_hand)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        idx = np.flatnonzero(active & ~failed)
        if idx.size == 0:
            it -= 1
            break
        kk = dfdd[idx] - ghost * k * open_mask[idx][..., None, None] * nn[None]
        jac = residual_jacobian_dx(problem, kk, reference=reference)
        js = s[None, :, None] * jac * s[None, None, :]
        r_s = s * res[idx]
        jtj = np.einsum("bki,bkj->bij", js, js)
        lam = 1e-12 * np.trace(jtj, axis1=1, axis2=2)[:, None, None] + 1e-30
        step = -np.linalg.solve(jtj + lam * np.eye(6), np.einsum("bki,bk->bi", js, r_s)[..., None])
        step = step[..., 0] * s
        # line search: full step for all first, then all halvings of the rest in one batch
        cand = dx[idx] + step
        r_t, _st = _residual(problem, dq[idx], cand, w, False, reference)
        m_t = np.sum((s * r_t) ** 2, axis=1)
        ok = m_t <= (1.0 - 1e-4) * merit[idx]
        dx[idx[ok]] = cand[ok]
        merit[idx[ok]] = m_t[ok]
        pend = np.flatnonzero(~ok)
        if pend.size:
            alphas = 0.5 ** np.arange(1, max_halvings + 1)
            n_p, n_a = pend.size, alphas.size
            cand = (dx[idx[pend]][:, None, :] + alphas[None, :, None] * step[pend][:, None, :])
            cand = cand.reshape(n_p * n_a, 6)
            r_t, _st = _residual(problem, np.repeat(dq[idx[pend]], n_a, axis=0), cand, w, False,
                                 reference)
            m_t = np.sum((s * r_t) ** 2, axis=1).reshape(n_p, n_a)
            ok_a = m_t <= (1.0 - 1e-4 * alphas[None, :]) * merit[idx[pend]][:, None]
            has = ok_a.any(axis=1)
            first = np.argmax(ok_a, axis=1)
            rows = np.flatnonzero(has)
            acc = idx[pend[rows]]
            dx[acc] = cand.reshape(n_p, n_a, 6)[rows, first[rows]]
            merit[acc] = m_t[rows, first[rows]]
            pend = pend[~has]
        failed[idx[pend]] = True
        upd = idx[np.isin(np.arange(idx.size), pend, invert=True)]
        if upd.size:
            res_u, st_u = _residual(problem, dq[upd], dx[upd], w, True, reference)
            res[upd] = res_u
            dfdd[upd] = st_u.dfdd
            open_mask[upd] = ~st_u.in_contact
            merit[upd] = np.sum((s * res_u) ** 2, axis=1)
        slow[idx] = np.where(merit[idx] > 0.9 * merit_before[idx], slow[idx] + 1, 0)
        failed |= slow >= max_slow
        merit_before = merit.copy()
        active = merit > tol2
    return EquilibriumResult(dx, merit <= tol2, merit, it)


@dataclass
class _Eval:
    dx: np.ndarray
    converged: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    obj: np.ndarray
    violation: np.ndarray
    fitness: np.ndarray


def _evaluate(problem, dq, w, opts, obj_scale, dx0=None, tol_n=None) -> _Eval:
    eq = solve_equilibrium(problem, dq, w, dx0=dx0, tol_n=tol_n or opts.newton_tol_n,
                           max_iter=opts.newton_max_iter, reference=opts.reference)
    d = _displacements(problem, dq, eq.dx)
    st = contact_forces(problem, d, reference=opts.reference)
    tau = commanded_torques(problem, st.f_n, dq)
    obj = OBJECTIVES[opts.objective](tau, st.f_n)
    viol = np.sum(np.maximum(tau - problem.tau_max_nm, 0) + np.maximum(problem.tau_min_nm - tau,
                                                                       0), axis=1)
    if problem.has_displacement_bounds:  # outside the box (3b): infeasible like a limit
        viol = viol + displacement_violation(problem, dq, eq.dx)
    fitness = obj.copy()
    lim = viol > 0
    fitness[lim] = BIG * obj_scale * (1.0 + viol[lim])
    nor = ~eq.converged
    fitness[nor] = BIG * obj_scale * (1e3 + np.sqrt(eq.merit[nor]))
    return _Eval(eq.dx, eq.converged, tau, st.f_n, obj, viol, fitness)


def _gap_offsets(problem: GraspProblem) -> np.ndarray:
    """(3N,) the stacked g_i n_i (m): d = e + g n (Eq. 3a)."""
    return (problem.gap_m[:, None] * problem.n_contact_hand).ravel()


def warm_start_dq(problem: GraspProblem, f_target: np.ndarray) -> np.ndarray:
    """Least-squares dq (with free dx) such that G^T dx - J dq = -f*/k + g n, i.e. f(d) = f*
    (g n the gap offsets of Eq. 3a, zero without gaps).

    Columns are scaled (rotations by the lever arm) and a tiny ridge keeps dq bounded where J is
    rank deficient.
    """
    k = problem.k_n_per_m
    s = _scales(problem)
    a = np.hstack([-problem.J_hand, problem.G.T * s[None, :]])
    target = -np.asarray(f_target, dtype=float).ravel() / k
    if problem.has_gaps:
        target = target + _gap_offsets(problem)
    ridge = 1e-9 * max(np.abs(a).max(), 1e-12)
    a_r = np.vstack([a, ridge * np.eye(a.shape[1])])
    t_r = np.concatenate([target, np.zeros(a.shape[1])])
    sol = np.linalg.lstsq(a_r, t_r, rcond=None)[0]
    return sol[: problem.n_joints]


def polish_slsqp(problem: GraspProblem, wrench: np.ndarray, dq0: np.ndarray, dx0: np.ndarray,
                 objective: str = "tau_sq", max_iter: int = 200,
                 margin_nm: float = 1e-7, direct: bool = True, reference: bool = False
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Local refinement of (dq, dx) by SLSQP on the joint problem, returns (dq, dx).

    min_{dq, dx} objective(tau(d))  s.t.  w + G f(d) = 0,  tau_min + m <= tau <= tau_max - m,
    d = G^T dx - J dq, with the analytic piecewise derivatives df/dd of Eqs. (4)-(5). The
    result is only a candidate: the caller re-solves dx for its dq with the Newton root finder
    and verifies it against the full model. Where the cut-offs make the gradient vanish SLSQP
    stops; the evolutionary search around it is what escapes such points (Sec. III-B).
    ``direct`` drives SciPy's SLSQP routine without ``minimize``'s wrappers (``slsqp_direct``:
    the same iterates, faster); False calls ``scipy.optimize.minimize``. ``reference``: the
    numpy evaluation (``polish_eval_numpy``) and ``minimize`` (``SolverOptions.reference``).
    """
    import scipy.optimize

    k = problem.k_n_per_m
    s = _scales(problem)
    w_scale = max(_wrench_scale(problem, wrench), 1e-12)
    n_j = problem.n_joints
    a_mat = np.hstack([-problem.J_hand, problem.G.T * s[None, :]])  # d = A [dq; dx / s]
    conv = w_scale / k   # z = v / conv is scale free
    cache: dict = {}

    args = (np.ascontiguousarray(a_mat), np.ascontiguousarray(problem.n_contact_hand),
            np.ascontiguousarray(problem.gap_m), np.ascontiguousarray(problem.mu_contacts),
            float(k),
            np.ascontiguousarray(problem.J_hand), _kp_arg(problem),
            np.ascontiguousarray(problem.G), s,
            np.ascontiguousarray(wrench, dtype=float), float(w_scale), float(conv),
            objective == "tau_sq")

    def ev(z):
        # the compiled kernel (kernels.polish_eval) does what the docstring says in one call
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            fn = polish_eval_numpy if reference else kernels.polish_eval
            cache[key] = fn(np.ascontiguousarray(z, dtype=float) * conv, *args)
        return cache[key]

    hi = problem.tau_max_nm - margin_nm
    lo = problem.tau_min_nm + margin_nm
    z0 = np.concatenate([dq0, dx0 / s]) / conv
    z_max = None
    if problem.has_displacement_bounds:  # the box (3b) on z = [dq; dx / s] / conv
        z_max = problem.v_max * (1.0 - BOX_MARGIN) / np.concatenate([np.ones(n_j), s]) / conv
        z0 = np.clip(z0, -z_max, z_max)
    direct = direct and not reference
    z = None if not direct else slsqp_direct(ev, z0, lo, hi, max_iter, 1e-12, z_max)
    if z is None:
        # the same rows as slsqp_direct: the residual, then both torque limits as one
        # inequality block [hi - tau; tau - lo]
        cons = [{"type": "eq", "fun": lambda z: ev(z)[2], "jac": lambda z: ev(z)[3]},
                {"type": "ineq", "fun": lambda z: np.concatenate([hi - ev(z)[4], ev(z)[4] - lo]),
                 "jac": lambda z: np.vstack([-ev(z)[5], ev(z)[5]])}]
        bounds = None if z_max is None else scipy.optimize.Bounds(-z_max, z_max)
        res = scipy.optimize.minimize(lambda z: ev(z)[0], z0, jac=lambda z: ev(z)[1],
                                      constraints=cons, method="SLSQP", bounds=bounds,
                                      options={"maxiter": max_iter, "ftol": 1e-12})
        z = res.x
    v = z * conv
    return v[:n_j], v[n_j:] * s


def _kp_arg(problem: GraspProblem) -> np.ndarray:
    """K_p (L,) of Eq. (2a) for the polish kernels, an empty array without joint stiffness."""
    kp = problem.joint_stiffness_nm_per_rad
    return np.zeros(0) if kp is None else np.ascontiguousarray(kp, dtype=float)


def polish_eval_numpy(v, a_mat, n, gap, mu, k, j_hand, kp, g_mat, s, wrench, w_scale, conv,
                      tau_objective):
    """``kernels.polish_eval`` in numpy (the reference formulation of the compiled kernel,
    ``SolverOptions.reference``): the same inputs and outputs."""
    n_c = n.shape[0]
    d = (a_mat @ v).reshape(1, n_c, 3)
    st = contact_forces_reference(_NumpyProblem(n, gap, mu, k), d, jacobian=True)
    f = st.f_n.reshape(-1)
    a_blocks = a_mat.reshape(n_c, 3, a_mat.shape[1])
    dfdz = np.einsum("nij,njk->nik", st.dfdd[0], a_blocks).reshape(3 * n_c, -1) * conv
    tau = j_hand.T @ f
    dtau = j_hand.T @ dfdz
    if kp.shape[0] > 0:  # K_p dq (Eq. 2a of ``model``), dq = v[:L]
        n_j = kp.shape[0]
        tau = tau + kp * v[:n_j]
        dtau = dtau.copy()
        dtau[:, :n_j] = dtau[:, :n_j] + np.diag(kp) * conv
    res = s * (wrench + g_mat @ f) / w_scale
    dres = s[:, None] * (g_mat @ dfdz) / w_scale
    if tau_objective:
        obj, dobj = tau @ tau, 2.0 * tau @ dtau
    else:
        obj, dobj = f @ f, 2.0 * f @ dfdz
    return obj / w_scale**2, dobj / w_scale**2, res, dres, tau, dtau


class _NumpyProblem:
    """The four fields ``model.contact_forces_reference`` reads."""

    def __init__(self, n, gap, mu, k):
        self.n_contact_hand, self.gap_m, self.mu_contacts, self.k_n_per_m = n, gap, mu, k


def slsqp_direct(ev, z0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iter: int,
                 ftol: float, z_max: np.ndarray | None = None) -> np.ndarray | None:
    """SciPy's SLSQP routine driven without ``scipy.optimize.minimize``'s per-call wrappers.

    ``minimize(method='SLSQP')`` runs the compiled routine ``scipy.optimize._slsqplib.slsqp``
    in a reverse-communication loop (it returns asking for function or gradient values). This is
    that loop for ``polish_slsqp``'s problem (no bounds, equality rows = the residual,
    inequality rows = [hi - tau; tau - lo]), with the same state, buffers and calls as SciPy
    1.16-1.17 (``_minimize_slsqp``), so the iterates are the same numbers; what it saves is the
    wrappers' Python overhead (profiled: 2/3 of the polish time). Returns the final z, or None
    where the private routine is absent (another SciPy), and the caller uses ``minimize``.
    ``test_optimizer_kernels`` checks it against ``minimize`` on recorded problems.
    ``z_max``: the variable bounds |z| <= z_max (inf: none), as ``minimize``'s ``bounds``
    (x0 clipped into them, infinite ends passed as NaN).
    """
    try:
        from scipy.optimize._slsqplib import slsqp
    except ImportError:  # pragma: no cover - SciPy without the 1.16+ routine
        return None
    x = np.array(z0, dtype=float)
    n = x.size
    e = ev(x)
    meq, n_lim = len(e[2]), len(lo)    # residual rows; torque limits (each bound a row)
    m_ineq = 2 * n_lim
    m = meq + m_ineq
    nan = np.full(n, np.nan)
    xl, xu = nan.copy(), nan.copy()
    if z_max is not None:
        fin = np.isfinite(z_max)
        xl[fin], xu[fin] = -z_max[fin], z_max[fin]
        x = np.clip(x, -z_max, z_max)
        e = ev(x)
    state = {"acc": ftol, "alpha": 0.0, "f0": 0.0, "gs": 0.0, "h1": 0.0, "h2": 0.0, "h3": 0.0,
             "h4": 0.0, "t": 0.0, "t0": 0.0, "tol": 10.0 * ftol, "exact": 0, "inconsistent": 0,
             "reset": 0, "iter": 0, "itermax": int(max_iter), "line": 0, "m": m, "meq": meq,
             "mode": 0, "n": n}
    indices = np.zeros([max(m + 2 * n + 2, 1)], dtype=np.int32)
    size = (n * (n + 1) // 2 + 3 * m * n - (m + 5 * n + 7) * meq + 9 * m + 8 * n * n + 35 * n
            + meq * meq + 28)
    if m_ineq == 0:
        size += 2 * n * (n + 1)
    buffer = np.zeros(max(size, 1), dtype=np.float64)
    mult = np.zeros([max(1, m + 2 * n + 2)], dtype=np.float64)
    c_mat = np.zeros([max(1, m), n], dtype=np.float64, order="F")
    d_vec = np.zeros([max(1, m)], dtype=np.float64)

    def values(e):
        d_vec[:meq] = e[2]
        d_vec[meq:meq + n_lim] = hi - e[4]
        d_vec[meq + n_lim:m] = e[4] - lo

    def normals(e):
        c_mat[:meq, :] = e[3]
        c_mat[meq:meq + n_lim, :] = -e[5]
        c_mat[meq + n_lim:m, :] = e[5]

    fx = float(e[0])
    g = np.array(e[1], dtype=float)
    normals(e)
    values(e)
    while True:
        slsqp(state, fx, g, c_mat, d_vec, x, mult, xl, xu, buffer, indices)
        if state["mode"] == 1:
            e = ev(x)
            fx = float(e[0])
            values(e)
        if state["mode"] == -1:
            e = ev(x)
            g = np.array(e[1], dtype=float)
            normals(e)
        if abs(state["mode"]) != 1:
            break
    return x


def contact_modes(problem: GraspProblem, dq: np.ndarray, dx: np.ndarray, *,
                  reference: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Modes (N,) (convex.MODE_OPEN/_STICK/_SLIDE) and unit slip directions (N, 3) at (dq, dx)."""
    d = _displacements(problem, dq[None], dx[None])
    st = contact_forces(problem, d, reference=reference)
    modes = np.where(st.in_contact[0], np.where(st.sliding[0], convex.MODE_SLIDE,
                                                convex.MODE_STICK), convex.MODE_OPEN)
    n = problem.n_contact_hand
    e = d[0] - problem.gap_m[:, None] * n if problem.has_gaps else d[0]  # Eq. (3a)
    d_t = e - st.penetration_m[0][:, None] * n
    norm = np.linalg.norm(d_t, axis=1, keepdims=True)
    u = np.where(norm > 0, d_t / np.where(norm > 0, norm, 1.0), 0.0)
    return modes, u


def box_modes(problem: GraspProblem) -> list[np.ndarray]:
    """Starting contact modes of a problem with displacement bounds (Eq. 3b of ``model``):
    stick where the gap g_i <= t, open elsewhere, for t = 0, rho / 2, rho with rho the
    reach of the box (dv_max; without it the lever times dq_max or dw_max), i.e. the contacts
    the box can close for sure first. Modes with fewer than two sticking contacts are left
    out; duplicates once."""
    vmax = problem.v_max
    b = problem.displacement_bounds
    if b.dv_max_m is not None:
        rho = float(b.dv_max_m)
    else:
        rho = problem.lever_m * float(np.min(vmax[np.isfinite(vmax)]))
    out: list[np.ndarray] = []
    seen = set()
    for t in (0.0, 0.5 * rho, rho):
        stick = problem.gap_m <= t
        key = stick.tobytes()
        if stick.sum() < 2 or key in seen:
            continue
        seen.add(key)
        out.append(np.where(stick, convex.MODE_STICK, convex.MODE_OPEN))
    return out


def rigid_modes(problem: GraspProblem, f_rigid: np.ndarray, wrench: np.ndarray,
                tol_rel: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Contact modes of a rigid solution: open (f_n ~ 0), slide (on the cone), else stick;
    slip directions u = -f_t / |f_t| (a sliding contact's force is -k delta (n + mu u))."""
    n = problem.n_contact_hand
    f_n = -np.einsum("nk,nk->n", f_rigid, n)
    f_t = f_rigid + f_n[:, None] * n
    t_norm = np.linalg.norm(f_t, axis=1)
    w_scale = max(float(np.abs(wrench).max()), 1e-300)
    modes = np.where(f_n > tol_rel * w_scale,
                     np.where(t_norm >= problem.mu_contacts * f_n * (1 - 1e-6), convex.MODE_SLIDE,
                              convex.MODE_STICK), convex.MODE_OPEN)
    u = -f_t / np.where(t_norm > 0, t_norm, 1.0)[:, None]
    return modes, u


def mode_switch_candidates(problem: GraspProblem, ms: convex.ModeSolution, modes: np.ndarray,
                           slide_dir: np.ndarray, max_candidates: int
                           ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Neighbouring contact modes of the mode optimum ``ms``, best expected gain first.

    A neighbour differs from ``modes`` in one contact i whose point sits on the boundary to the
    new mode (primal test on d_i at ms) and whose separating constraint has a positive dual
    (``convex.mode_socp_duals``: the marginal gain of relaxing it):
    open -> stick; stick -> slide (on the cone, ||d_t|| >= mu delta, slip direction
    u = d_t / ||d_t||); stick -> open (at the apex, delta ~ 0); slide -> stick (u.d ~ mu delta);
    slide -> open (delta ~ 0). Returns up to ``max_candidates`` (modes, slip directions).
    """
    d = _displacements(problem, ms.dq[None], ms.dx[None])[0]
    n = problem.n_contact_hand
    if problem.has_gaps:
        d = d - problem.gap_m[:, None] * n   # the spring deformation e (Eq. 3a)
    delta = np.einsum("nk,nk->n", d, n)
    d_t = d - delta[:, None] * n
    t_norm = np.linalg.norm(d_t, axis=1)
    mu = problem.mu_contacts
    scale = max(float(np.max(np.abs(d))), 1e-300)
    tol = 1e-6 * scale
    cands: list[tuple[float, int, int]] = []
    for i in range(problem.n_contacts):
        if modes[i] == convex.MODE_OPEN:
            if delta[i] > -tol:
                cands.append((ms.gain_to_stick[i], i, convex.MODE_STICK))
        elif modes[i] == convex.MODE_STICK:
            if delta[i] > tol and t_norm[i] >= mu[i] * delta[i] - tol and t_norm[i] > tol:
                cands.append((ms.gain_to_slide[i], i, convex.MODE_SLIDE))
            if delta[i] <= tol:
                cands.append((ms.gain_to_open[i], i, convex.MODE_OPEN))
        else:
            if t_norm[i] <= mu[i] * delta[i] + tol:
                cands.append((ms.gain_to_stick[i], i, convex.MODE_STICK))
            if delta[i] <= tol:
                cands.append((ms.gain_to_open[i], i, convex.MODE_OPEN))
    top = max((c[0] for c in cands), default=0.0)
    cands = [c for c in cands if c[0] > 1e-9 * max(top, 1e-300)]
    cands.sort(key=lambda c: -c[0])
    out = []
    for _, i, new_mode in cands[:max_candidates]:
        m = modes.copy()
        m[i] = new_mode
        u = slide_dir.copy()
        if new_mode == convex.MODE_SLIDE:
            u[i] = d_t[i] / t_norm[i]
        out.append((m, u))
    return out


def local_search(problem: GraspProblem, wrench: np.ndarray, opts: SolverOptions, consider,
                 point: tuple[float, np.ndarray, np.ndarray], obj_scale: float,
                 stop=lambda: False) -> tuple[float, np.ndarray, np.ndarray]:
    """Active-set local search over contact modes from ``point`` = (fitness, dq, dx).

    One round: (1) SLSQP on the joint (dq, dx) problem (``polish_slsqp``: moves slip
    directions and force distribution continuously); (2) the exact optimum within the contact
    mode reached (``convex.mode_socp_duals``); (3) mode switches: the up to
    ``opts.mode_switch_candidates`` single-contact switches with the largest dual gains
    (``mode_switch_candidates``), each solved exactly in its mode, all verified in one batched
    root-finder call, the best one kept. Rounds repeat while they improve the fitness (relative
    1e-9), at most ``opts.local_rounds`` times, or until ``stop()`` (the rigid bound reached).
    ``consider(dq (B, L), dx0 (B, 6)) -> _Eval`` verifies candidates and records the best.
    """
    w = wrench

    def better(ev, i, cur):
        return ev.fitness[i] < cur[0] * (1.0 - 1e-9) if cur[0] > 0 else ev.fitness[i] < cur[0]

    for _ in range(opts.local_rounds):
        start_fit = point[0]
        feasible = point[0] < BIG * obj_scale
        dx_start = point[2] if feasible else all_stick_dx(problem, point[1][None], w)[0]
        dq_p, dx_p = polish_slsqp(problem, w, point[1], dx_start, opts.objective,
                                  opts.polish_max_iter, reference=opts.reference)
        if np.all(np.isfinite(dq_p)) and np.all(np.isfinite(dx_p)):
            ev = consider(dq_p[None], dx_p[None])
            if better(ev, 0, point):
                point = (float(ev.fitness[0]), dq_p, ev.dx[0])
        if point[0] >= BIG * obj_scale or stop():
            break
        modes, u = contact_modes(problem, point[1], point[2], reference=opts.reference)
        ms = convex.mode_socp_duals(problem, w, modes, u, opts.objective)
        if ms is not None:
            ev = consider(ms.dq[None], ms.dx[None])
            if better(ev, 0, point):
                point = (float(ev.fitness[0]), ms.dq, ev.dx[0])
            if stop():
                break
            sols = []
            for m2, u2 in mode_switch_candidates(problem, ms, modes, u,
                                                 opts.mode_switch_candidates):
                r = convex.mode_socp_duals(problem, w, m2, u2, opts.objective)
                if r is not None and r.objective < point[0] * (1.0 - 1e-9):
                    sols.append(r)
            if sols:
                ev = consider(np.array([r.dq for r in sols]), np.array([r.dx for r in sols]))
                i_b = int(np.argmin(ev.fitness))
                if better(ev, i_b, point):
                    point = (float(ev.fitness[i_b]), sols[i_b].dq, ev.dx[i_b])
        if stop() or not point[0] < start_fit * (1.0 - 1e-9):
            break
    return point


def _wrench_scale(problem: GraspProblem, w: np.ndarray) -> float:
    return float(max(np.linalg.norm(w[0:3]), np.linalg.norm(w[3:6]) / problem.lever_m))


def _infeasible(problem, message, t0, iters=0, conv_obj=float("nan"), stopped_by="") -> Solution:
    n_j, n_c = problem.n_joints, problem.n_contacts
    nan = float("nan")
    return Solution("infeasible", np.full(n_j, nan), nan, np.full(n_j, nan), np.full(6, nan),
                    np.full((n_c, 3), nan), nan, nan, nan, 0, 0, iters,
                    time.perf_counter() - t0, message, conv_obj, False, stopped_by)


def _is_certified(objective: float, conv_obj: float, rtol: float, obj_scale: float,
                  problem: GraspProblem | None = None) -> bool:
    """The objective reaches the rigid lower bound. Never with joint stiffness: the rigid
    optimum bounds ||J^T f||, not ||J^T f + K_p dq|| (Eq. 2a of ``model``)."""
    if problem is not None and problem.has_joint_stiffness:
        return False
    return bool(np.isfinite(conv_obj) and objective <= conv_obj * (1.0 + rtol)
                + 1e-14 * obj_scale)


def _solve_normalized(problem: GraspProblem, w: np.ndarray, scale_w: float,
                      rng: np.random.Generator, opts: SolverOptions, hints) -> Solution | None:
    """``solve`` at the unit load w / W with limits / W, scaled back by W (module docstring,
    item 5; both objectives are squared norms: objective x W^2). An infeasible answer is
    returned as it is; a solution is re-verified at the real load (None if that fails)."""
    unit_problem = problem.with_limits(problem.tau_min_nm / scale_w, problem.tau_max_nm / scale_w)
    if problem.has_gaps:
        unit_problem = unit_problem.with_gaps(problem.gap_m / scale_w)
    if problem.has_displacement_bounds:  # Eq. (5a): the box scales with the load too
        unit_problem = unit_problem.with_displacement_bounds(
            problem.displacement_bounds.scaled(1.0 / scale_w))
    unit = solve(unit_problem, w / scale_w, rng, replace(opts, normalize=False),
                 initial_dq=[h / scale_w for h in hints])
    s, s2 = scale_w, scale_w * scale_w
    if unit.status != "optimal":
        return replace(unit, convex_objective=unit.convex_objective * s2)
    sol = verify_point(problem, s * unit.dq, s * unit.dx, w,
                       tol_n=max(s, 1.0) * opts.final_tol_n * (1.0 + 1e-6),
                       objective=opts.objective, convex_objective=unit.convex_objective * s2,
                       certify_rtol=opts.certify_rtol, reference=opts.reference)
    if sol is None:
        return None
    # the unit search's certificate and history carry over (the problems are the same)
    return replace(sol, iterations=unit.iterations, certified_optimal=unit.certified_optimal,
                   stopped_by=unit.stopped_by)


def _package(problem, dq, w, opts, obj_scale, dx0, iters, t0, conv_obj,
             stopped_by="") -> Solution | None:
    """Tight re-solve and full verification of one candidate; None if it fails."""
    ev = _evaluate(problem, dq[None], w, opts, obj_scale, dx0=dx0[None], tol_n=opts.final_tol_n)
    if not ev.converged[0]:
        ev = _evaluate(problem, dq[None], w, opts, obj_scale, tol_n=opts.final_tol_n)
    if not ev.converged[0] or ev.violation[0] > 0:
        return None
    d = _displacements(problem, dq[None], ev.dx)
    st = contact_forces(problem, d, reference=opts.reference)
    res = equilibrium_residual(problem, st.f_n, w)[0]
    tau = ev.tau[0]
    margin = float(np.min(np.minimum(problem.tau_max_nm - tau, tau - problem.tau_min_nm)))
    obj = float(ev.obj[0])
    cert = _is_certified(obj, conv_obj, opts.certify_rtol, obj_scale, problem)
    return Solution("optimal", tau, obj, dq.copy(), ev.dx[0].copy(), st.f_n[0],
                    float(np.linalg.norm(res[0:3])), float(np.linalg.norm(res[3:6])), margin,
                    int(st.in_contact[0].sum()), int(st.sliding[0].sum()), iters,
                    time.perf_counter() - t0, "", conv_obj, cert,
                    "certified" if cert else stopped_by)


def verify_point(problem: GraspProblem, dq, dx, wrench, tol_n: float = 1e-9,
                 objective: str = "tau_sq", convex_objective: float = float("nan"),
                 certify_rtol: float = 1e-6, reference: bool = False) -> Solution | None:
    """The point (dq, dx) as a ``Solution`` if it satisfies Eqs. (1)-(5) and the torque limits
    (no root finding: the residual of Eq. 1 at exactly this dx must be below ``tol_n``, N, with
    torque rows divided by the lever as in ``solve_equilibrium``); None otherwise.

    Used to carry a verified solution to another load: the force law is positively homogeneous
    (``model``), so (s dq, s dx) holds s w with torques s tau, up to round-off. ``reference``:
    the numpy contact forces (``SolverOptions.reference``)."""
    w = validate_wrench(wrench)
    dq = np.asarray(dq, dtype=float).reshape(-1)
    dx = np.asarray(dx, dtype=float).reshape(-1)
    if dq.shape != (problem.n_joints,) or dx.shape != (6,) or not (
            np.all(np.isfinite(dq)) and np.all(np.isfinite(dx))):
        return None
    if problem.has_displacement_bounds and displacement_violation(problem, dq, dx)[0] > 0.0:
        return None   # outside the box (3b)
    d = _displacements(problem, dq[None], dx[None])
    st = contact_forces(problem, d, reference=reference)
    res = equilibrium_residual(problem, st.f_n, w)[0]
    if not np.sum((_scales(problem) * res) ** 2) <= tol_n**2:
        return None
    tau = commanded_torques(problem, st.f_n, dq[None])[0]
    margin = float(np.min(np.minimum(problem.tau_max_nm - tau, tau - problem.tau_min_nm)))
    if not margin >= 0.0:
        return None
    obj = float(OBJECTIVES[objective](tau[None], st.f_n)[0])
    scale = max(_wrench_scale(problem, w), 1e-300)
    cert = _is_certified(obj, convex_objective, certify_rtol, scale**2 * 1e-12, problem)
    return Solution("optimal", tau, obj, dq.copy(), dx.copy(), st.f_n[0],
                    float(np.linalg.norm(res[0:3])), float(np.linalg.norm(res[3:6])), margin,
                    int(st.in_contact[0].sum()), int(st.sliding[0].sum()), 0, 0.0, "",
                    convex_objective, cert, "certified" if cert else "verified_point")


def solve(problem: GraspProblem, wrench, rng: np.random.Generator,
          options: SolverOptions | None = None, *, initial_dq=(), **overrides) -> Solution:
    """Minimal torques (Eq. 6) holding the external wrench w, under Eqs. (1)-(5) (module doc).

    Args:
        problem: the grasp (hand frame).
        wrench: (6,) external wrench [fx fy fz tx ty tz] (N, N m) about the com, hand frame;
            e.g. ``model.gravity_wrench(F_g, g_dir_hand)``.
        rng: seeded generator; the only source of randomness (CMA-ES samples).
        options: settings; keyword overrides replace single fields.
        initial_dq: extra start points (each (L,) rad), refined after the built-in starts
            (e.g. a solution of a neighbouring load rescaled to this one: the force law is
            positively homogeneous, so s dq holds s w).

    The result's ``status`` is 'optimal' when a verified feasible solution was found (the
    best one found); ``certified_optimal`` says whether it reaches the rigid lower bound
    (globally optimal), ``optimality_ratio`` how far it is from it.
    """
    t0 = time.perf_counter()
    w = validate_wrench(wrench)
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    opts = replace(options or SolverOptions(), **overrides)
    n_j = problem.n_joints
    hints = [np.asarray(h, dtype=float).reshape(-1) for h in initial_dq]
    if any(h.shape != (n_j,) or not np.all(np.isfinite(h)) for h in hints):
        raise ValueError(f"initial_dq must hold finite ({n_j},) vectors")
    memo = _MEMO
    if memo is None or opts.max_time_s is not None:
        return _solve(problem, w, rng, opts, hints, t0)
    # solve_memo: a search that drew nothing from rng is a function of these arguments alone
    key = (problem.digest, w.tobytes(), tuple(h.tobytes() for h in hints))
    hit = memo.get(key + (opts,))
    if hit is None and opts.rescue_fraction is not None:
        hit = memo.get(key + (replace(opts, rescue_fraction=None), "rescue_free"))
    if hit is not None:
        return hit
    state0 = rng.bit_generator.state
    sol = _solve(problem, w, rng, opts, hints, t0)
    if rng.bit_generator.state == state0:
        memo[key + (opts,)] = sol
        if opts.rescue_fraction is None and sol.status == "optimal":
            memo[key + (opts, "rescue_free")] = sol
    return sol


#: the memo of ``solve_memo`` while one is open (None: off)
_MEMO: dict | None = None


@contextlib.contextmanager
def solve_memo():
    """Within this block ``solve`` reuses its own earlier results where that is exact.

    ``solve``'s only source of randomness is its generator (CMA-ES's samples and the rescue's
    search, which share it); every other step is a deterministic function of (problem, wrench,
    options, initial_dq) (no clock while ``max_time_s`` is None). A call that returned without
    drawing from its generator (its state unchanged: certified by a start, or decided before
    CMA-ES) is therefore the call any generator would have made: its Solution is kept under
    those arguments (``GraspProblem.digest`` for the problem) and returned to a later call with
    the same ones, whatever its generator, without touching that generator, as the search
    would not have either. ``rescue_fraction`` matters only where a search ends with roots but
    none within the limits; a search without the rescue (None) that ended 'optimal' never got
    there, so its result also stands for the same call with any rescue fraction. Calls with a
    time budget are never kept (their path depends on the clock). The results are the same
    numbers as without the memo; only ``wall_time_s`` is that of the first call. Nested blocks
    share the outermost memo; it is dropped when that block ends."""
    global _MEMO
    outer = _MEMO
    if outer is None:
        _MEMO = {}
    try:
        yield
    finally:
        if outer is None:
            _MEMO = None


def _solve(problem: GraspProblem, w: np.ndarray, rng: np.random.Generator,
           opts: SolverOptions, hints: list, t0: float) -> Solution:
    """The body of ``solve`` (arguments validated)."""
    n_j = problem.n_joints
    if problem.n_contacts == 0:
        return _infeasible(problem, "no_contacts", t0)
    scale_w = _wrench_scale(problem, w)
    if opts.normalize and scale_w > 0.0:
        sol = _solve_normalized(problem, w, scale_w, rng, opts, hints)
        if sol is not None:
            return replace(sol, wall_time_s=time.perf_counter() - t0)
        opts = replace(opts, normalize=False)  # not verified at the real load: search there
    if scale_w == 0.0:
        zero = np.zeros(n_j)
        sol = _package(problem, zero, w, opts, 1.0, np.zeros(6), 0, t0, 0.0)
        if sol is not None:
            return sol
    c0 = time.process_time()
    deadline = None if opts.max_time_s is None else c0 + opts.max_time_s
    timed_out = {"flag": False}

    def out_of_time() -> bool:
        if deadline is not None and time.process_time() > deadline:
            timed_out["flag"] = True
        return timed_out["flag"]

    k = problem.k_n_per_m
    rigid = convex.solve_convex(problem, w, objective=opts.objective)
    if rigid.status != "optimal":
        return _infeasible(problem, rigid.reason, t0)
    conv_obj = rigid.objective
    obj_scale = max(conv_obj, 1e-12 * scale_w**2, 1e-30)
    to_u = k / scale_w
    dq0 = warm_start_dq(problem, rigid.f_contacts) if opts.warm_start else np.zeros(n_j)
    best = {"fit": np.inf, "dq": dq0.copy(), "dx": np.zeros(6), "any_root": False}

    def consider(dq_batch, dx0=None) -> _Eval:
        ev = _evaluate(problem, dq_batch, w, opts, obj_scale, dx0=dx0)
        best["any_root"] |= bool(ev.converged.any())
        i_b = int(np.argmin(ev.fitness))
        if ev.fitness[i_b] < best["fit"]:
            best.update(fit=float(ev.fitness[i_b]), dq=dq_batch[i_b].copy(), dx=ev.dx[i_b].copy())
        return ev

    def certified() -> bool:
        """The best point reaches the rigid lower bound: globally optimal, stop searching."""
        return opts.certify and _is_certified(best["fit"], conv_obj, opts.certify_rtol,
                                              obj_scale, problem)

    def stop() -> bool:
        return certified() or out_of_time()

    def refine(dq: np.ndarray, dx: np.ndarray | None) -> None:
        """Local search from one point (``local_search``); improvements go to ``best``."""
        ev = consider(dq[None], None if dx is None else dx[None])
        if opts.polish and not stop():
            local_search(problem, w, opts, consider, (float(ev.fitness[0]), dq, ev.dx[0]),
                         obj_scale, stop)

    # multi-start: (c) the exact optimum in the rigid optimum's contact mode, (b) best match of
    # f* under the open-contact constraints, (a) least-squares map of f*, (d) dq = 0 (the palm
    # alone may hold the object with zero torque), (e) the caller's starts; stop as soon as one
    # reaches the rigid bound (or the time is up)
    starts = []
    if opts.warm_start:
        modes, u = rigid_modes(problem, rigid.f_contacts, w)
        r = convex.mode_socp(problem, w, modes, u, opts.objective)
        if r is not None:
            starts.append(r)
        if problem.has_displacement_bounds:
            starts += [lambda m=m: convex.mode_socp(problem, w, m, None, opts.objective)
                       for m in box_modes(problem)]
        starts.append(lambda: convex.rigid_match_start(problem, w, rigid.f_contacts))
    starts += [(dq0, None), (np.zeros(n_j), None)]
    starts += [(h, None) for h in hints]
    for start in starts:
        if callable(start):
            start = start()
            if start is None:
                continue
        refine(start[0], start[1])
        if stop():
            break
    u_start = best["dq"] * to_u
    sigma = opts.sigma0 * max(float(np.sqrt(np.mean(u_start**2))), 1.0)
    iters = 0
    stopped_by = "no_search" if opts.max_iter == 0 else "max_iter"
    if opts.max_iter > 0 and not stop():
        es = cma.CMAEvolutionStrategy(
            u_start, sigma,
            {"popsize": opts.popsize, "seed": np.nan, "verbose": -9, "verb_log": 0,
             "verb_disp": 0, "tolfun": 0, "tolx": 1e-14, "tolflatfitness": 10**9,
             "tolstagnation": 10**9, "tolfunhist": 0, "maxiter": 10**9,
             "randn": lambda *shape: rng.standard_normal(shape)})
        history = [best["fit"]]
        fit_before_cma = best["fit"]
        while iters < opts.max_iter and not es.stop() and not out_of_time():
            iters += 1
            u_pop = np.asarray(es.ask())
            ev = consider(u_pop / to_u)
            es.tell(list(u_pop), ev.fitness.tolist())
            history.append(best["fit"])
            if iters >= opts.patience and best["fit"] < BIG * obj_scale:
                old = history[-1 - opts.patience]
                if old - best["fit"] <= opts.rtol * abs(best["fit"]):
                    stopped_by = "converged"
                    break
            if iters % 200 == 0:
                LOG.info("cma iteration %d best objective %.6g", iters, best["fit"])
        if es.stop():
            stopped_by = "converged"
        if best["fit"] < fit_before_cma and not out_of_time():
            refine(best["dq"].copy(), best["dx"].copy())
    if (opts.rescue_fraction is not None and best["any_root"]
            and best["fit"] >= BIG * obj_scale and not out_of_time()):
        frac = opts.rescue_fraction
        left = None if deadline is None else max(deadline - time.process_time(), 1e-3)
        part_problem = problem
        if problem.has_displacement_bounds:  # its solution / frac must lie in the box
            part_problem = problem.with_displacement_bounds(
                problem.displacement_bounds.scaled(frac))
        part = solve(part_problem, frac * w, rng,
                     replace(opts, rescue_fraction=None, max_time_s=left))
        if part.status == "optimal" and not out_of_time():
            refine(part.dq / frac, part.dx / frac)
            if best["fit"] < BIG * obj_scale:
                stopped_by = "rescued"
    if timed_out["flag"]:
        stopped_by = "time"
    if best["fit"] < BIG * obj_scale:
        sol = _package(problem, best["dq"], w, opts, obj_scale, best["dx"], iters, t0, conv_obj,
                       stopped_by)
        if sol is not None:
            return sol
    reason = "torque_limits" if best["any_root"] else "wrench_not_resistible"
    return _infeasible(problem, reason, t0, iters, conv_obj, stopped_by)
