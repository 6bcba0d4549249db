"""Rigid-contact torque problem: the convex cross-check and lower bound of the elastic model.

Problem (same sign convention as ``model``: f_i is the force of the hand on the object; a pushing
contact has f_n,i = -n_i . f_i >= 0):

    min_f   sum_j tau_j^2,  tau = J^T f                          (Eqs. 2, 6)
    s.t.    G f = -w                                             (Eq. 1)
            ||P_i f_i|| <= mu_i f_n,i,  f_n,i >= 0  (Coulomb cones, P_i = I - n_i n_i^T,
                                                     mu_i the contact's own coefficient)
            tau_min <= J^T f <= tau_max.

It is a convex QP with second-order cone constraints, solved by Clarabel (interior point; the PyPI
package ``clarabel``). Every force of an elastic solution (Eqs. 3-5) satisfies these constraints,
so the optimum here is a LOWER bound of the elastic optimum; with one contact per finger and
invertible finger Jacobians every cone force is reachable by the springs and the two coincide.
Contacts with gaps (``GraspProblem.gap_m``, Eq. 3a of ``model``) enter as if touching: the
bound stays a lower bound (a gap only restricts which forces the springs reach). With joint
stiffness (Eq. 2a of ``model``: commanded torques tau_c = J^T f + K_p dq) the problem here
ignores K_p dq: its optimum bounds ||J^T f||, NOT ||tau_c||, and its F_g^max is no upper bound
of the grasp's (K_p dq may cancel part of J^T f), so the solver certifies nothing then.
A second implementation by scipy's SLSQP (smooth cones mu^2 f_n^2 >= ||f_t||^2) exists for
cross-checks and for installations without Clarabel.

``convex_fg_max``: the largest gravity magnitude s the rigid grasp holds within the torque
limits, max s s.t. G f = -s w_1, cones, limits (an SOCP): an UPPER bound of the elastic F_g^max.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.sparse as sp

from tmd_torque.optimizer.model import GraspProblem, validate_wrench

try:  # pragma: no cover - availability is an installation matter
    import clarabel
except ImportError:  # pragma: no cover
    clarabel = None

#: Largest gravity magnitude (N) the F_g^max problem searches; reaching it means "unbounded"
#: (e.g. the palm carries the object with zero joint torque).
FG_CAP_N = 1.0e4


@dataclass(frozen=True)
class ConvexSolution:
    """Result of the rigid problem. status 'optimal' or 'infeasible' (then reason is set)."""

    status: str
    reason: str
    objective: float
    f_contacts: np.ndarray   # (N, 3) N, force of the hand on the object
    tau_nm: np.ndarray       # (L,)
    solver: str


def tangent_basis(n: np.ndarray) -> np.ndarray:
    """(N, 2, 3) orthonormal tangent vectors t1, t2 perpendicular to each unit n (N, 3)."""
    n = np.atleast_2d(n)
    helper = np.where(np.abs(n[:, 0:1]) < 0.9, np.array([[1.0, 0.0, 0.0]]),
                      np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return np.stack([t1, t2], axis=1)


def _objective_matrix(problem: GraspProblem, objective: str) -> np.ndarray:
    if objective == "tau_sq":
        return problem.J_hand @ problem.J_hand.T
    if objective == "force_sq":
        return np.eye(3 * problem.n_contacts)
    raise ValueError(f"unknown objective {objective!r}; use 'tau_sq' or 'force_sq'")


def _cone_rows(problem: GraspProblem) -> tuple[np.ndarray, np.ndarray]:
    """Rows of A (A f + s = 0) for f_n >= 0 (N rows) and the N SOCs (3 rows each)."""
    n_c = problem.n_contacts
    n = problem.n_contact_hand
    tb = tangent_basis(n) if n_c else np.zeros((0, 2, 3))
    mu = problem.mu_contacts
    a_nonneg = np.zeros((n_c, 3 * n_c))
    a_soc = np.zeros((3 * n_c, 3 * n_c))
    for i in range(n_c):
        cols = slice(3 * i, 3 * i + 3)
        a_nonneg[i, cols] = n[i]                   # s = -n.f = f_n >= 0
        a_soc[3 * i, cols] = mu[i] * n[i]          # s0 = mu_i f_n
        a_soc[3 * i + 1, cols] = -tb[i, 0]         # s1 = t1 . f
        a_soc[3 * i + 2, cols] = -tb[i, 1]         # s2 = t2 . f
    return a_nonneg, a_soc


def _clarabel_solve(p_mat, q_vec, a_blocks, b_blocks, cones, duals: bool = False):
    a_all = sp.csc_matrix(np.vstack(a_blocks))
    b_all = np.concatenate(b_blocks)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(sp.csc_matrix(sp.triu(p_mat)), q_vec, a_all, b_all, cones,
                                    settings)
    sol = solver.solve()
    if duals:
        return str(sol.status), np.array(sol.x), np.array(sol.z)
    return str(sol.status), np.array(sol.x)


def _solved(status: str) -> bool:
    return status in ("Solved", "AlmostSolved")


def _infeasible_reason(problem: GraspProblem, wrench: np.ndarray, method: str) -> str:
    """'wrench_not_resistible' if even unlimited torques cannot hold w, else 'torque_limits'."""
    sol = solve_convex(problem.with_limits(), wrench, method=method, classify=False)
    return "torque_limits" if sol.status == "optimal" else "wrench_not_resistible"


def solve_convex(problem: GraspProblem, wrench, objective: str = "tau_sq",
                 method: str = "clarabel", classify: bool = True) -> ConvexSolution:
    """Solve the rigid problem (module docstring) for the external wrench w (6,) [N, N m].

    Args:
        problem: the grasp.
        wrench: external wrench about the com, hand frame.
        objective: 'tau_sq' (Eq. 6) or 'force_sq'.
        method: 'clarabel' (SOCP interior point) or 'slsqp' (scipy, smooth cones).
        classify: on infeasibility solve once more without torque limits to give the reason.
    """
    w = validate_wrench(wrench)
    n_c, n_j = problem.n_contacts, problem.n_joints
    if n_c == 0:
        return ConvexSolution("infeasible", "no_contacts", float("nan"), np.zeros((0, 3)),
                              np.zeros(n_j), method)
    q_mat = _objective_matrix(problem, objective)
    if method == "clarabel":
        if clarabel is None:
            raise ValueError("method='clarabel' needs the PyPI package clarabel; use 'slsqp'")
        a_nn, a_soc = _cone_rows(problem)
        jt = problem.J_hand.T
        cones = [clarabel.ZeroConeT(6), clarabel.NonnegativeConeT(n_c + 2 * n_j)]
        cones += [clarabel.SecondOrderConeT(3) for _ in range(n_c)]
        status, x = _clarabel_solve(
            2.0 * q_mat, np.zeros(3 * n_c), [problem.G, a_nn, jt, -jt, a_soc],
            [-w, np.zeros(n_c), problem.tau_max_nm, -problem.tau_min_nm, np.zeros(3 * n_c)],
            cones)
        ok = _solved(status)
    elif method == "slsqp":
        x, ok = _slsqp(problem, w, q_mat)
    else:
        raise ValueError(f"unknown method {method!r}; use 'clarabel' or 'slsqp'")
    if not ok:
        reason = _infeasible_reason(problem, w, method) if classify else "solver_failed"
        return ConvexSolution("infeasible", reason, float("nan"), np.zeros((n_c, 3)),
                              np.zeros(n_j), method)
    f = x.reshape(n_c, 3)
    tau = problem.J_hand.T @ x
    obj = float(x @ q_mat @ x)
    return ConvexSolution("optimal", "", obj, f, tau, method)


def _slsqp(problem: GraspProblem, w: np.ndarray, q_mat: np.ndarray) -> tuple[np.ndarray, bool]:
    n_c = problem.n_contacts
    n = problem.n_contact_hand
    mu2 = problem.mu_contacts**2
    jt = problem.J_hand.T
    g_mat = problem.G
    # start: least-norm equilibrium forces pushed into the cones' interior
    x0 = np.linalg.lstsq(g_mat, -w, rcond=None)[0]
    x0 = (x0.reshape(n_c, 3) - 1.0 * n).ravel()

    def fn_normal(x):
        return -np.einsum("nk,nk->n", x.reshape(n_c, 3), n)

    def cons_cone(x):
        f = x.reshape(n_c, 3)
        fn = -np.einsum("nk,nk->n", f, n)
        ft = f + fn[:, None] * n
        return mu2 * fn**2 - np.sum(ft**2, axis=1)

    def cons_cone_jac(x):
        f = x.reshape(n_c, 3)
        fn = -np.einsum("nk,nk->n", f, n)
        ft = f + fn[:, None] * n
        # d/df (mu^2 fn^2 - |ft|^2) = -2 mu^2 fn n - 2 P ft  (P ft = ft)
        jac = np.zeros((n_c, 3 * n_c))
        for i in range(n_c):
            jac[i, 3 * i:3 * i + 3] = -2.0 * mu2[i] * fn[i] * n[i] - 2.0 * ft[i]
        return jac

    a_nn = np.zeros((n_c, 3 * n_c))
    for i in range(n_c):
        a_nn[i, 3 * i:3 * i + 3] = -n[i]
    constraints = [
        {"type": "eq", "fun": lambda x: g_mat @ x + w, "jac": lambda x: g_mat},
        {"type": "ineq", "fun": fn_normal, "jac": lambda x: a_nn},
        {"type": "ineq", "fun": cons_cone, "jac": cons_cone_jac},
        {"type": "ineq", "fun": lambda x: problem.tau_max_nm - jt @ x, "jac": lambda x: -jt},
        {"type": "ineq", "fun": lambda x: jt @ x - problem.tau_min_nm, "jac": lambda x: jt},
    ]
    res = scipy.optimize.minimize(lambda x: x @ q_mat @ x, x0, jac=lambda x: 2.0 * q_mat @ x,
                                  constraints=constraints, method="SLSQP",
                                  options={"maxiter": 500, "ftol": 1e-12})
    x = res.x
    ok = bool(res.success)
    if ok:  # verify the constraints independently of the solver's own flag
        tol = 1e-6 * (1.0 + np.abs(w).max())
        ok = (np.abs(g_mat @ x + w).max() < tol and fn_normal(x).min() > -tol
              and cons_cone(x).min() > -tol * (1.0 + np.abs(x).max())
              and np.all(jt @ x <= problem.tau_max_nm + 1e-6)
              and np.all(jt @ x >= problem.tau_min_nm - 1e-6))
    return x, ok


def convex_fg_max(problem: GraspProblem, g_dir_hand) -> float:
    """Largest F_g (N) the rigid grasp holds within the torque limits (upper bound, see module).

    Returns 0.0 if no contacts or no positive F_g is holdable, ``inf`` if unbounded (>= FG_CAP_N).
    """
    g = np.asarray(g_dir_hand, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-12:
        raise ValueError(f"g_dir_hand must be a finite non-zero 3-vector, got {g_dir_hand}")
    if clarabel is None:  # pragma: no cover
        raise ValueError("convex_fg_max needs the PyPI package clarabel")
    n_c, n_j = problem.n_contacts, problem.n_joints
    if n_c == 0:
        return 0.0
    w1 = np.zeros(6)
    w1[0:3] = g / np.linalg.norm(g)
    a_nn, a_soc = _cone_rows(problem)
    pad = np.zeros((1, 1))

    def with_s(a, col=None):
        c = np.zeros((a.shape[0], 1)) if col is None else col
        return np.hstack([a, c])

    jt = problem.J_hand.T
    a_blocks = [with_s(problem.G, w1[:, None]),           # G f + s w1 = 0
                with_s(a_nn), np.hstack([np.zeros((1, 3 * n_c)), -1.0 + pad]),  # s >= 0
                np.hstack([np.zeros((1, 3 * n_c)), 1.0 + pad]),                  # s <= cap
                with_s(jt), with_s(-jt), with_s(a_soc)]
    b_blocks = [np.zeros(6), np.zeros(n_c), np.zeros(1), np.array([FG_CAP_N]),
                problem.tau_max_nm, -problem.tau_min_nm, np.zeros(3 * n_c)]
    cones = [clarabel.ZeroConeT(6), clarabel.NonnegativeConeT(n_c + 2 + 2 * n_j)]
    cones += [clarabel.SecondOrderConeT(3) for _ in range(n_c)]
    q_vec = np.zeros(3 * n_c + 1)
    q_vec[-1] = -1.0
    status, x = _clarabel_solve(sp.csc_matrix((3 * n_c + 1, 3 * n_c + 1)), q_vec, a_blocks,
                                b_blocks, cones)
    if not _solved(status):
        return 0.0
    s = float(x[-1])
    return float("inf") if s >= FG_CAP_N * (1 - 1e-6) else max(s, 0.0)


#: Contact modes of ``mode_socp``.
MODE_OPEN, MODE_STICK, MODE_SLIDE = 0, 1, 2


@dataclass(frozen=True)
class ModeSolution:
    """Result of ``mode_socp_duals``: the best elastic point within one contact mode.

    dq (L,) rad, dx (6,) [m, rad]; objective (N^2 m^2 for 'tau_sq'); status: Clarabel's;
    gain_to_open, gain_to_stick, gain_to_slide (N,): the dual value (marginal decrease of the
    scaled objective per unit relaxation) of the constraint that separates contact i from the
    neighbouring mode (0 where that switch is not a neighbour of i's mode); see
    ``mode_socp_duals``."""

    dq: np.ndarray
    dx: np.ndarray
    objective: float
    status: str
    gain_to_open: np.ndarray
    gain_to_stick: np.ndarray
    gain_to_slide: np.ndarray


def mode_socp(problem: GraspProblem, wrench, modes: np.ndarray, slide_dir: np.ndarray | None = None,
              objective: str = "tau_sq", margin_nm: float = 1e-7
              ) -> tuple[np.ndarray, np.ndarray] | None:
    """(dq, dx) of ``mode_socp_duals`` or None if the mode admits no solution."""
    r = mode_socp_duals(problem, wrench, modes, slide_dir, objective, margin_nm)
    return None if r is None else (r.dq, r.dx)


def mode_socp_duals(problem: GraspProblem, wrench, modes: np.ndarray,
                    slide_dir: np.ndarray | None = None, objective: str = "tau_sq",
                    margin_nm: float = 1e-7, accept_inexact: bool = True
                    ) -> ModeSolution | None:
    """Best ELASTIC solution within one contact mode, with the duals that guide mode switches.

    modes (N,): MODE_OPEN, MODE_STICK or MODE_SLIDE; slide_dir (N, 3): the unit tangential slip
    direction u_i of the sliding contacts. With v = [dq; dx] the displacements d = G^T dx - J dq
    (Eq. 3) are linear in v and, in a fixed mode, so are the forces (Eqs. 4-5):

        open:  f_i = 0,                          n_i . e_i <= 0                     (a)
        stick: f_i = -k e_i,                     ||P_i e_i|| <= mu_i n_i . e_i      (b)
        slide: f_i = -k (n_i . e_i)(n_i + mu_i u_i), n_i . e_i >= 0,               (c)
                                                 (n_i x u_i) . e_i = 0,
                                                 u_i . e_i >= mu_i n_i . e_i        (d)

    with the spring deformation e_i = d_i - g_i n_i (Eq. 3a of ``model``; e_i = d_i without a
    gap): in a fixed mode the forces are affine in v, f_i = F_i v + k g_i c_i with the constant
    c_i = n_i (stick) or n_i + mu_i u_i (slide), and the constraints are affine too (their
    right-hand sides carry g_i); with g = 0 everything is linear as in the paper's model.

    With joint stiffness (``GraspProblem.joint_stiffness_nm_per_rad``) the commanded torques
    tau_c = J^T f + K_p dq (Eq. 2a of ``model``) stay affine in v (K_p dq is linear).

    With displacement bounds (``GraspProblem.displacement_bounds``) the box (3b) of ``model``,
    |v_c| <= v_max_c, adds linear rows (a last non-negative block, after the cones, so the
    duals' indices above are unchanged).

    Equilibrium (1), the torque limits (2) and the objective (6) are then linear/quadratic in v:
    a convex SOCP (Clarabel). Every solution satisfies the full non-linear model exactly, so it
    is an upper bound of the elastic optimum within reach of that mode. The limits are tightened
    by ``margin_nm``.

    Mode switches (the local search of ``solver``). Clarabel's duals z (A v + s = b, s in K,
    P v + q + A^T z = 0) are the marginal decrease of the optimum when a constraint is relaxed.
    The constraint that separates contact i from a neighbouring mode is (a) for open -> stick,
    the cone (b) (dual z_0) for stick -> slide and, at the apex, stick -> open, n.d >= 0 of (c)
    for slide -> open and (d) for slide -> stick; its dual is returned as the gain of that
    switch. ``accept_inexact`` also accepts Clarabel's 'InsufficientProgress' point (degenerate
    modes with no interior); callers verify every point against the full model anyway.
    """
    if clarabel is None:  # pragma: no cover
        raise ValueError("mode_socp needs the PyPI package clarabel")
    w = validate_wrench(wrench)
    n_c, n_j = problem.n_contacts, problem.n_joints
    modes = np.asarray(modes, dtype=int)
    if modes.shape != (n_c,) or np.any((modes < 0) | (modes > 2)):
        raise ValueError(f"modes must have shape ({n_c},) with values 0, 1, 2")
    if np.any(modes == MODE_SLIDE):
        u_all = np.asarray(slide_dir, dtype=float) if slide_dir is not None else None
        if u_all is None or u_all.shape != (n_c, 3) or not np.all(np.isfinite(u_all)):
            raise ValueError("slide_dir (N, 3) is required for sliding contacts")
    if objective not in ("tau_sq", "force_sq"):
        raise ValueError(f"unknown objective {objective!r}")
    w_scale = max(float(np.abs(w).max()), 1e-12)
    lev = problem.lever_m
    s = np.array([1.0, 1.0, 1.0, 1.0 / lev, 1.0 / lev, 1.0 / lev])
    # z dimensionless: v = (w_scale / k) [dq; dx / s], d = (w_scale / k) A z, f_i = w_scale F_i z
    # (+ w_scale gam_i c_i with the scaled gaps gam_i = k g_i / w_scale: e = (w_scale / k)
    # (A z - gam n), Eq. 3a)
    a_mat = np.hstack([-problem.J_hand, problem.G.T * s[None, :]])
    n_v = n_j + 6
    a_blk = a_mat.reshape(n_c, 3, n_v)
    f_blk = np.zeros((n_c, 3, n_v))
    gaps = problem.has_gaps
    gam = problem.gap_m * problem.k_n_per_m / w_scale
    f_off = np.zeros((n_c, 3))                       # the constant force part / w_scale
    nonneg_b: list[float] = []                       # right-hand sides of the rows below
    soc_b: list[float] = []
    tb = tangent_basis(problem.n_contact_hand)
    soc_rows, nonneg_rows, zero_rows = [], [], []
    # dual bookkeeping: (contact, switch) -> ("nonneg" | "soc", index within its block)
    duals: list[tuple[int, str, str, int]] = []
    mu_c = problem.mu_contacts
    for i in range(n_c):
        mu = mu_c[i]
        n_i = problem.n_contact_hand[i]
        dn = n_i @ a_blk[i]                        # n . d (scaled), a row over z
        if modes[i] == MODE_OPEN:
            duals.append((i, "stick", "nonneg", len(nonneg_rows)))
            nonneg_rows.append(dn)                  # s = gam - n.d >= 0, i.e. n.e <= 0
            nonneg_b.append(gam[i])
        elif modes[i] == MODE_STICK:
            f_blk[i] = -a_blk[i]
            f_off[i] = gam[i] * n_i
            duals.append((i, "slide", "soc", len(soc_rows)))
            duals.append((i, "open", "soc", len(soc_rows)))
            soc_rows += [-mu * dn, tb[i, 0] @ a_blk[i], tb[i, 1] @ a_blk[i]]
            soc_b += [-mu * gam[i], 0.0, 0.0]       # s_0 = mu (n.d - gam) = mu n.e
        else:
            u = u_all[i] - (u_all[i] @ n_i) * n_i
            u /= np.linalg.norm(u)
            f_blk[i] = -np.outer(n_i + mu * u, dn)
            f_off[i] = gam[i] * (n_i + mu * u)
            duals.append((i, "open", "nonneg", len(nonneg_rows)))
            nonneg_rows.append(-dn)                              # n.e >= 0
            nonneg_b.append(-gam[i])
            duals.append((i, "stick", "nonneg", len(nonneg_rows)))
            nonneg_rows.append(-(u @ a_blk[i] - mu * dn))       # u.e >= mu n.e
            nonneg_b.append(mu * gam[i])
            zero_rows.append(np.cross(n_i, u) @ a_blk[i])        # (n x u).e = 0
    f_of_z = f_blk.reshape(3 * n_c, n_v)
    tau_of_z = problem.J_hand.T @ f_of_z
    if problem.has_joint_stiffness:  # tau_c = J^T f + K_p dq (Eq. 2a), dq = (W / k) z[:L]
        tau_of_z = tau_of_z.copy()
        tau_of_z[:, :n_j] += np.diag(problem.joint_stiffness_nm_per_rad / problem.k_n_per_m)
    q_mat = tau_of_z.T @ tau_of_z if objective == "tau_sq" else f_of_z.T @ f_of_z
    q_mat = q_mat + 1e-10 * max(np.trace(q_mat), 1e-12) / n_v * np.eye(n_v)
    f0 = f_off.reshape(3 * n_c)
    tau0 = problem.J_hand.T @ f0                     # torques of the constant part (/ w_scale)
    b_eq = -w / w_scale
    b_hi = (problem.tau_max_nm - margin_nm) / w_scale
    b_lo = -(problem.tau_min_nm + margin_nm) / w_scale
    b_nonneg = np.zeros(len(nonneg_rows))
    q_vec = np.zeros(n_v)
    if gaps:  # the affine parts: G F z = -w / W - G f0, limits shifted by tau0, linear cost
        b_eq = b_eq - problem.G @ f0
        b_hi = b_hi - tau0
        b_lo = b_lo + tau0
        b_nonneg = np.array(nonneg_b, dtype=float)
        lin = tau_of_z.T @ tau0 if objective == "tau_sq" else f_of_z.T @ f0
        const = float(tau0 @ tau0) if objective == "tau_sq" else float(f0 @ f0)
        q_vec = 2.0 * lin
    zero = [problem.G @ f_of_z] + ([np.array(zero_rows)] if zero_rows else [])
    a_blocks = zero + [tau_of_z, -tau_of_z] + ([np.array(nonneg_rows)] if nonneg_rows else [])
    b_blocks = [b_eq] + ([np.zeros(len(zero_rows))] if zero_rows else [])
    b_blocks += [b_hi, b_lo]
    b_blocks += [b_nonneg] if nonneg_rows else []
    cones = [clarabel.ZeroConeT(6 + len(zero_rows)),
             clarabel.NonnegativeConeT(2 * n_j + len(nonneg_rows))]
    if soc_rows:
        a_blocks.append(np.array(soc_rows))
        b_blocks.append(np.array(soc_b) if gaps else np.zeros(len(soc_rows)))
        cones += [clarabel.SecondOrderConeT(3) for _ in range(len(soc_rows) // 3)]
    _append_box(problem, w_scale, s, a_blocks, b_blocks, cones)   # Eq. (3b), last block
    status, x, z_dual = _clarabel_solve(2.0 * q_mat, q_vec, a_blocks, b_blocks, cones,
                                        duals=True)
    if not (_solved(status) or (accept_inexact and status == "InsufficientProgress")):
        return None
    if not np.all(np.isfinite(x)):
        return None
    off_nonneg = 6 + len(zero_rows) + 2 * n_j
    off_soc = off_nonneg + len(nonneg_rows)
    gains = {"open": np.zeros(n_c), "stick": np.zeros(n_c), "slide": np.zeros(n_c)}
    for i, to, block, k in duals:
        idx = (off_nonneg if block == "nonneg" else off_soc) + k
        gains[to][i] = max(float(z_dual[idx]), 0.0)
    obj = float(x @ (q_mat @ x)) * w_scale**2
    if gaps:
        obj = (float(x @ (q_mat @ x)) + float(q_vec @ x) + const) * w_scale**2
    v = x * w_scale / problem.k_n_per_m
    return ModeSolution(v[:n_j], v[n_j:] * s, obj, status, gains["open"], gains["stick"],
                        gains["slide"])


#: relative tightening of the box (3b) in the convex subproblems (``solver.BOX_MARGIN``)
_BOX_MARGIN = 1e-7


def box_rows(problem: GraspProblem, w_scale: float, s: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray] | None:
    """Rows (A, b) of the box (3b) over the scaled variables z of ``mode_socp_duals``, A z <= b
    (v = (W / k) [dq; dx / s] = (W / k) z, so |z_c| <= k v_max_c / (W s_c)), tightened by
    ``_BOX_MARGIN``; None without bounds."""
    if not problem.has_displacement_bounds:
        return None
    n_v = problem.n_joints + 6
    z_max = (problem.v_max * (1.0 - _BOX_MARGIN) * problem.k_n_per_m / w_scale
             / np.concatenate([np.ones(problem.n_joints), s]))
    fin = np.flatnonzero(np.isfinite(z_max))
    eye = np.eye(n_v)[fin]
    return np.vstack([eye, -eye]), np.concatenate([z_max[fin], z_max[fin]])


def _append_box(problem, w_scale, s, a_blocks, b_blocks, cones) -> None:
    rows = box_rows(problem, w_scale, s)
    if rows is not None:
        a_blocks.append(rows[0])
        b_blocks.append(rows[1])
        cones.append(clarabel.NonnegativeConeT(rows[0].shape[0]))


def rigid_match_start(problem: GraspProblem, wrench, f_rigid: np.ndarray,
                      tol_rel: float = 1e-6) -> tuple[np.ndarray, np.ndarray] | None:
    """(dq, dx) whose spring forces best match the rigid optimum f* (warm start of the solver).

    min_v sum_{i in A} ||e_i + f*_i / k||^2  s.t.  n_i . e_i <= 0 for i not in A, d = G^T dx - J dq,
    e_i = d_i - g_i n_i (Eq. 3a of ``model``; e = d without gaps), A = contacts with
    f*_n,i > tol_rel |w|, and with displacement bounds the box (3b) of ``model``. A convex QP
    (Clarabel); a zero residual means the elastic model reproduces the rigid optimum exactly
    (then f(d) = f*).
    """
    if clarabel is None:  # pragma: no cover
        raise ValueError("rigid_match_start needs the PyPI package clarabel")
    w = validate_wrench(wrench)
    n_c, n_j = problem.n_contacts, problem.n_joints
    w_scale = max(float(np.abs(w).max()), 1e-12)
    lev = problem.lever_m
    s = np.array([1.0, 1.0, 1.0, 1.0 / lev, 1.0 / lev, 1.0 / lev])
    a_mat = np.hstack([-problem.J_hand, problem.G.T * s[None, :]])
    n_v = n_j + 6
    a_blk = a_mat.reshape(n_c, 3, n_v)
    f = np.asarray(f_rigid, dtype=float).reshape(n_c, 3) / w_scale
    f_n = -np.einsum("nk,nk->n", f, problem.n_contact_hand)
    act = f_n > tol_rel
    rows = a_blk[act].reshape(-1, n_v)
    target = -f[act].reshape(-1)      # d / (w_scale / k) = -f / w_scale
    # scaled gaps: e = (w_scale / k) (A z - gam n)
    gam = problem.gap_m * problem.k_n_per_m / w_scale
    if problem.has_gaps:
        target = target + (gam[act, None] * problem.n_contact_hand[act]).reshape(-1)
    q_mat = rows.T @ rows
    q_mat = q_mat + 1e-9 * max(np.trace(q_mat), 1e-12) / n_v * np.eye(n_v)
    q_vec = -rows.T @ target
    open_rows = np.einsum("nk,nkv->nv", problem.n_contact_hand[~act], a_blk[~act])
    if open_rows.shape[0] or problem.has_displacement_bounds:
        a_blocks, b_blocks, cones = [], [], []
        if open_rows.shape[0]:
            a_blocks.append(open_rows)
            b_blocks.append(gam[~act] if problem.has_gaps else np.zeros(open_rows.shape[0]))
            cones.append(clarabel.NonnegativeConeT(open_rows.shape[0]))
        _append_box(problem, w_scale, s, a_blocks, b_blocks, cones)   # Eq. (3b)
        status, z = _clarabel_solve(2.0 * q_mat, 2.0 * q_vec, a_blocks, b_blocks, cones)
    else:
        status, z = "Solved", np.linalg.solve(q_mat, -q_vec)
    if not _solved(status):
        return None
    v = z * w_scale / problem.k_n_per_m
    return v[:n_j], v[n_j:] * s
