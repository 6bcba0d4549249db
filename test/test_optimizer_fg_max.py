"""F_g^max (Sec. IV-B): verified answer, robust to missed solves, honest bounds; issue 8 items 2, 4.

The regression grasps (test/data/grasps_fg_max_regression.json) were sampled by the project's
sampler (``sample_candidates``, seed 3, 40 candidates) on YCB objects:
[0] ycb:025_mug: the unlimited unit-load solve fails at 1 N (seed 0) but succeeds at 0.5 N and
    2 N; the old fg_max returned 0 for it although the rigid bound is 0.766 N.
[1] ycb:017_orange: the unit solve fails at 0.5 N, succeeds at 1 N and 2 N.
"""

import time
from pathlib import Path

import numpy as np
import pytest
from optimizer_reference import reference_forces

import tmd_torque.optimizer.fg_max as fgm
from tmd_torque.optimizer import convex, solver
from tmd_torque.optimizer.model import GraspProblem, gravity_wrench
from tmd_torque.optimizer.synthetic import object_set, random_gravity_dir, synthetic_grasp

REAL_SOLVE = fgm.solve
DATA = Path(__file__).parent / "data" / "grasps_fg_max_regression.json"


def assert_verified(pb, g, res):
    """res.solution holds exactly res.f_g_max_n within the limits (independent re-evaluation)."""
    sol = res.solution
    f = reference_forces(pb, sol.dq, sol.dx)
    w = gravity_wrench(res.f_g_max_n, g)
    r = pb.p_contact_hand_m - pb.com_hand_m
    res_w = w + np.concatenate([f.sum(0), np.cross(r, f).sum(0)])
    assert np.linalg.norm(res_w[:3]) < 1e-6 and np.linalg.norm(res_w[3:]) < 1e-7
    tau = pb.J_hand.T @ f.ravel()
    np.testing.assert_allclose(sol.tau_nm, tau, atol=1e-9)
    assert np.all(tau <= pb.tau_max_nm) and np.all(tau >= pb.tau_min_nm)
    fn = -np.einsum("nk,nk->n", f, pb.n_contact_hand)
    ft = np.linalg.norm(f + fn[:, None] * pb.n_contact_hand, axis=1)
    assert np.all(fn >= 0) and np.all(ft <= pb.mu_contacts * fn + 1e-9)


def independent_rigid_fg_max(pb, g, rtol=1e-4):
    """Bisection with the rigid torque problem (``solve_convex``) as the only oracle."""
    def ok(f):
        return convex.solve_convex(pb, gravity_wrench(f, g), classify=False).status == "optimal"

    lo, hi = 0.0, 1.0
    while ok(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo, hi


@pytest.fixture(scope="module")
def regression():
    from tmd_torque.grasps.contacts import PAPER_THRESHOLD_M
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object

    kin = HandKinematics()
    out = []
    for gr in load_grasps(DATA):
        # the regression was found with the paper's 1 mm contacts (before 0.25 mm was default)
        out.append(problem_from_grasp(gr, load_object(gr.object_spec), kin,
                                      threshold_m=PAPER_THRESHOLD_M))
    return out


@pytest.fixture(scope="module")
def precision():
    rng = np.random.default_rng(7)
    pb = synthetic_grasp(rng, object_set()[0], "precision")
    return pb, random_gravity_dir(rng)


def test_unit_load_failure_regression(regression):
    """The grasp whose 1 N unit solve fails still gets its verified F_g^max near the rigid bound."""
    pb, g = regression[0]
    unit = fgm.solve(pb.with_limits(), gravity_wrench(1.0, g), np.random.default_rng(0),
                     rescue_fraction=None)   # as fg_max runs it (and the solver did before)
    assert unit.status == "infeasible"   # the failure the old single-solve procedure gave up on
    res = fgm.fg_max(pb, g, np.random.default_rng(0), max_time_s=None)
    assert res.f_g_max_n >= 0.95 * res.rigid_bound_n > 0
    assert res.f_g_max_n <= res.upper_bound_n <= res.rigid_bound_n * (1 + 1e-9)
    assert res.upper_n == res.upper_bound_n   # the old name stays readable
    assert_verified(pb, g, res)
    for pb2, g2 in regression[1:]:
        r2 = fgm.fg_max(pb2, g2, np.random.default_rng(0), max_time_s=None)
        assert r2.f_g_max_n >= 0.95 * r2.rigid_bound_n > 0
        assert_verified(pb2, g2, r2)


def test_rigid_bound_is_the_rigid_bound(regression, precision):
    for pb, g in [*regression, precision]:
        lo, hi = independent_rigid_fg_max(pb, g)
        r = fgm.rigid_fg_max(pb, g)
        assert lo * (1 - 2e-3) <= r <= hi * (1 + 1e-6)


class FlakySolve:
    """The real solver, with chosen solves reported as failed (the stochastic search's misses)."""

    def __init__(self, fail):
        self.fail, self.calls = fail, []

    def __call__(self, problem, w, rng, opts=None, **kw):
        f = float(np.linalg.norm(w[:3]))
        unlimited = bool(problem.tau_max_nm[0] > 1e8)
        self.calls.append((f, unlimited))
        if self.fail(f, unlimited, len(self.calls)):
            return solver._infeasible(problem, "torque_limits", time.perf_counter())
        return REAL_SOLVE(problem, w, rng, opts, **kw)


def test_missed_solves_never_lose_a_verified_point(monkeypatch, precision):
    pb, g = precision
    ref = fgm.fg_max(pb, g, np.random.default_rng(0), max_time_s=None)
    assert ref.f_g_max_n > 0
    # the 1 N unit solve and every second limited solve fail: the verified lower end must not
    # drop, and a success above a failed load removes that load from the bracket
    flaky = FlakySolve(lambda f, unl, k: (unl and f == 1.0) or (not unl and k % 2 == 0))
    monkeypatch.setattr(fgm, "solve", flaky)
    res = fgm.fg_max(pb, g, np.random.default_rng(0), max_solves=20, max_time_s=None)
    assert flaky.calls[0] == (1.0, True) and flaky.calls[1] == (0.5, True)
    assert res.f_g_max_n >= 0.97 * res.rigid_bound_n
    assert res.upper_bound_n >= res.f_g_max_n
    assert_verified(pb, g, res)


def test_solution_inside_the_limits_is_used(monkeypatch, precision):
    """Every limited solve fails: the answer is the rescaled unit solution, 1 / rho."""
    pb, g = precision
    flaky = FlakySolve(lambda f, unl, k: not unl)
    monkeypatch.setattr(fgm, "solve", flaky)
    res = fgm.fg_max(pb, g, np.random.default_rng(0), max_time_s=None)
    unit = REAL_SOLVE(pb.with_limits(), gravity_wrench(1.0, g), np.random.default_rng(0),
                      rescue_fraction=None)
    rho = fgm.limit_utilisation(unit.tau_nm, pb.tau_min_nm, pb.tau_max_nm)
    assert res.f_g_max_n == pytest.approx(1.0 / rho, rel=1e-8)
    assert res.lower_from == "unit 1 N" and res.solution is not None
    assert_verified(pb, g, res)


def test_budget_caps(precision):
    pb, g = precision
    res = fgm.fg_max(pb, g, np.random.default_rng(0), max_solves=2, rtol=1e-6,
                     max_time_s=None)
    assert res.n_solves == 2 and res.stopped_by == "max_solves" and res.f_g_max_n > 0
    assert_verified(pb, g, res)
    quick = fgm.fg_max(pb, g, np.random.default_rng(0), max_time_s=1e-4, rtol=1e-6)
    assert quick.n_solves <= 1 and quick.stopped_by == "time"
    if quick.solution is None:  # nothing verified within the budget
        assert quick.f_g_max_n == 0.0
    else:  # a fast machine finished the first solve: what it returns is still verified
        assert_verified(pb, g, quick)
    with pytest.raises(ValueError):
        fgm.fg_max(pb, g, np.random.default_rng(0), unit_loads_n=(0.0,))


def test_nothing_resistible():
    """A single frictionless contact holds no gravity at all: 0, said so, no elastic solve.
    (Tests pass max_time_s=None: a time budget makes results depend on the machine.)"""
    pb = GraspProblem(np.array([[0.0, 0.0, 0.05]]), np.array([[0.0, 0.0, 1.0]]),
                      np.zeros((3, 12)), np.zeros(3), -np.ones(12), np.ones(12), 1000.0, 0.0)
    res = fgm.fg_max(pb, np.array([1.0, 0.0, 0.0]), np.random.default_rng(0))
    assert res.f_g_max_n == 0.0 and res.message == "wrench_not_resistible"
    assert res.n_solves == 0 and res.solution is None


def test_stop_at_a_threshold(precision):
    """``stop_at_n`` (the sampler's check): it stops at the first verified load above it."""
    pb, g = precision
    full = fgm.fg_max(pb, g, np.random.default_rng(0), max_time_s=None)
    res = fgm.fg_max(pb, g, np.random.default_rng(0), max_time_s=None, stop_at_n=0.5)
    assert res.stopped_by == "reached" and 0.5 <= res.f_g_max_n <= full.f_g_max_n * (1 + 1e-9)
    assert res.n_solves <= full.n_solves
    assert_verified(pb, g, res)
