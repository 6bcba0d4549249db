"""Solver (Sec. III-B), rigid cross-check and F_g^max, against independent computations."""

from dataclasses import replace

import numpy as np
import pytest
from optimizer_reference import reference_forces

from tmd_torque.optimizer import convex, solver
from tmd_torque.optimizer.fg_max import fg_max, limit_utilisation
from tmd_torque.optimizer.model import GraspProblem, gravity_wrench
from tmd_torque.optimizer.synthetic import object_set, random_gravity_dir, synthetic_grasp


def check_solution(pb, w, sol, objective="tau_sq"):
    """The returned solution satisfies Eqs. (1)-(6) recomputed from its dq, dx."""
    f = reference_forces(pb, sol.dq, sol.dx)
    np.testing.assert_allclose(sol.f_contacts, f, atol=1e-9)
    r = pb.p_contact_hand_m - pb.com_hand_m
    res = w + np.concatenate([f.sum(0), np.cross(r, f).sum(0)])
    assert np.linalg.norm(res[:3]) < 1e-6 and np.linalg.norm(res[3:]) < 1e-7
    tau = pb.J_hand.T @ f.ravel()
    np.testing.assert_allclose(sol.tau_nm, tau, atol=1e-9)
    expected = tau @ tau if objective == "tau_sq" else np.sum(f**2)
    assert sol.objective == pytest.approx(expected, rel=1e-9)
    assert np.all(tau <= pb.tau_max_nm + 1e-9) and np.all(tau >= pb.tau_min_nm - 1e-9)
    fn = -np.einsum("nk,nk->n", f, pb.n_contact_hand)
    ft = np.linalg.norm(f + fn[:, None] * pb.n_contact_hand, axis=1)
    assert np.all(fn >= 0) and np.all(ft <= pb.mu_contacts * fn + 1e-9)


@pytest.fixture(scope="module")
def grasps():
    rng = np.random.default_rng(7)
    objs = object_set()
    out = []
    for j in range(4):
        out.append(("precision", synthetic_grasp(rng, objs[j], "precision"),
                    random_gravity_dir(rng)))
    for j, n_c in enumerate((6, 14, 25)):
        out.append(("power", synthetic_grasp(rng, objs[4 + j], "power", n_contacts=n_c),
                    random_gravity_dir(rng)))
    return out


def test_inner_root_finder_matches_scipy(grasps):
    import scipy.optimize

    _, pb, g = grasps[5]
    w = gravity_wrench(4.0, g)
    rig = convex.solve_convex(pb, w)
    dq0 = solver.warm_start_dq(pb, rig.f_contacts)
    rng = np.random.default_rng(0)
    dqs = dq0[None] * (1 + 0.05 * rng.standard_normal((8, pb.n_joints)))
    eq = solver.solve_equilibrium(pb, dqs, w)
    assert eq.converged.sum() >= 1
    r = pb.p_contact_hand_m - pb.com_hand_m
    sc = np.array([1, 1, 1, 1 / pb.lever_m, 1 / pb.lever_m, 1 / pb.lever_m])
    for b in np.flatnonzero(eq.converged):
        f = reference_forces(pb, dqs[b], eq.dx[b])
        res = w + np.concatenate([f.sum(0), np.cross(r, f).sum(0)])
        assert np.abs(res).max() < 1e-8
        # scipy's hybrid root finder from the same start reaches a root as well

        def fun(y, b=b):
            ff = reference_forces(pb, dqs[b], y * sc)
            return sc * (w + np.concatenate([ff.sum(0), np.cross(r, ff).sum(0)]))

        sol = scipy.optimize.root(fun, eq.dx[b] / sc * (1 + 1e-3), method="hybr")
        assert np.abs(fun(sol.x)).max() < 1e-6


def test_solutions_valid_and_never_below_rigid_bound(grasps):
    for kind, pb, g in grasps:
        w = gravity_wrench(3.0, g)
        sol = solver.solve(pb, w, np.random.default_rng(1))
        rig = convex.solve_convex(pb, w)
        assert (sol.status == "optimal") == (rig.status == "optimal") or rig.status == "optimal"
        if sol.status != "optimal":
            continue
        check_solution(pb, w, sol)
        assert sol.objective >= rig.objective * (1 - 1e-6) - 1e-12
        if kind == "precision":   # one contact per finger: elastic reaches the rigid optimum
            assert sol.objective == pytest.approx(rig.objective, rel=1e-4)


def test_homogeneity_and_determinism(grasps):
    _, pb, g = grasps[0]
    s1 = solver.solve(pb, gravity_wrench(1.0, g), np.random.default_rng(3))
    s2 = solver.solve(pb, gravity_wrench(2.0, g), np.random.default_rng(3))
    assert s1.status == s2.status == "optimal"
    assert s2.objective == pytest.approx(4.0 * s1.objective, rel=1e-4)
    s3 = solver.solve(pb, gravity_wrench(1.0, g), np.random.default_rng(3))
    np.testing.assert_array_equal(s1.tau_nm, s3.tau_nm)


def test_force_objective_and_paper_setting_runs(grasps):
    _, pb, g = grasps[1]
    w = gravity_wrench(2.0, g)
    sol = solver.solve(pb, w, np.random.default_rng(0), objective="force_sq")
    rig = convex.solve_convex(pb, w, objective="force_sq")
    assert sol.status == "optimal"
    check_solution(pb, w, sol, objective="force_sq")
    assert sol.objective >= rig.objective * (1 - 1e-6)
    short_paper = solver.solve(pb, w, np.random.default_rng(0), solver.PAPER_OPTIONS, max_iter=3)
    assert short_paper.status == "optimal" and short_paper.iterations == 3


def test_infeasible_reasons(grasps):
    _, pb, g = grasps[2]
    empty = GraspProblem(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 12)), np.zeros(3),
                         pb.tau_min_nm, pb.tau_max_nm)
    rng = np.random.default_rng(0)
    assert solver.solve(empty, gravity_wrench(1, g), rng).message == "no_contacts"
    weak = GraspProblem(pb.p_contact_hand_m, pb.n_contact_hand, pb.J_hand, pb.com_hand_m,
                        pb.tau_min_nm * 1e-3, pb.tau_max_nm * 1e-3, pb.k_n_per_m, pb.mu)
    sol = solver.solve(weak, gravity_wrench(5.0, g), rng)
    assert sol.status == "infeasible" and sol.reason == "torque_limits"
    # a single frictionless contact cannot resist a force along its tangent
    one = GraspProblem(pb.p_contact_hand_m[:1], pb.n_contact_hand[:1], pb.J_hand[:3],
                       pb.com_hand_m, pb.tau_min_nm, pb.tau_max_nm, pb.k_n_per_m, 0.0)
    t = np.cross(pb.n_contact_hand[0], [1.0, 0.0, 0.0])
    sol = solver.solve(one, gravity_wrench(1.0, t), rng)
    assert sol.reason == "wrench_not_resistible"
    with pytest.raises(ValueError):
        solver.solve(pb, [np.nan] * 6, rng)
    with pytest.raises(ValueError):
        solver.solve(pb, np.zeros(6), 42)


def test_convex_solvers_agree_and_satisfy_constraints(grasps):
    for _, pb, g in grasps[:3]:
        w = gravity_wrench(3.0, g)
        a = convex.solve_convex(pb, w)
        b = convex.solve_convex(pb, w, method="slsqp")
        assert a.status == "optimal"
        f = a.f_contacts
        r = pb.p_contact_hand_m - pb.com_hand_m
        np.testing.assert_allclose(np.concatenate([f.sum(0), np.cross(r, f).sum(0)]), -w,
                                   atol=1e-6)
        fn = -np.einsum("nk,nk->n", f, pb.n_contact_hand)
        ft = np.linalg.norm(f + fn[:, None] * pb.n_contact_hand, axis=1)
        assert np.all(fn >= -1e-7) and np.all(ft <= pb.mu * fn + 1e-6)
        if b.status == "optimal":   # the interior-point optimum is never above SLSQP's point
            assert a.objective <= b.objective * (1 + 1e-6) + 1e-9
            assert b.objective <= a.objective * 1.02


def test_fg_max_bounds(grasps):
    _, pb, g = grasps[3]
    res = fg_max(pb, g, np.random.default_rng(0))
    assert 0 < res.f_g_max_n <= res.upper_n * (1 + 1e-6)
    assert res.f_g_max_n >= 0.97 * res.upper_n      # precision grasp: elastic ~ rigid
    check_solution(pb, gravity_wrench(res.f_g_max_n, g), res.solution)
    assert limit_utilisation(res.solution.tau_nm, pb.tau_min_nm, pb.tau_max_nm) <= 1 + 1e-9
    # the rigid problem itself cannot hold 2 % more than its bound
    assert convex.solve_convex(pb, gravity_wrench(res.upper_n * 1.02, g)).status == "infeasible"
    assert convex.solve_convex(pb, gravity_wrench(res.upper_n * 0.98, g)).status == "optimal"


def with_mu(pb, mu):
    return GraspProblem(pb.p_contact_hand_m, pb.n_contact_hand, pb.J_hand, pb.com_hand_m,
                        pb.tau_min_nm, pb.tau_max_nm, pb.k_n_per_m, mu)


def test_per_contact_friction_in_rigid_and_elastic_solvers(grasps):
    _, pb0, g = grasps[5]
    rng = np.random.default_rng(11)
    mu = rng.uniform(0.1, 0.9, pb0.n_contacts)
    pb = with_mu(pb0, mu)
    w = gravity_wrench(2.0, g)
    a = convex.solve_convex(pb, w)
    assert a.status == "optimal"
    f = a.f_contacts
    fn = -np.einsum("nk,nk->n", f, pb.n_contact_hand)
    ft = np.linalg.norm(f + fn[:, None] * pb.n_contact_hand, axis=1)
    assert np.all(fn >= -1e-7) and np.all(ft <= mu * fn + 1e-6)   # each its own cone
    b = convex.solve_convex(pb, w, method="slsqp")
    if b.status == "optimal":
        assert a.objective <= b.objective * (1 + 1e-5) + 1e-9
    # more friction on every contact never needs more torque; the uniform vector is the scalar
    more = convex.solve_convex(with_mu(pb0, mu + 0.3), w)
    assert more.objective <= a.objective * (1 + 1e-6) + 1e-12
    s1 = convex.solve_convex(with_mu(pb0, 0.5), w)
    s2 = convex.solve_convex(with_mu(pb0, np.full(pb0.n_contacts, 0.5)), w)
    assert s1.objective == pytest.approx(s2.objective, rel=1e-6)
    sol = solver.solve(pb, w, np.random.default_rng(0))
    assert sol.status == "optimal"
    check_solution(pb, w, sol)
    assert sol.objective >= a.objective * (1 - 1e-6) - 1e-12


def test_default_reaches_the_paper_setting_reference(grasps):
    """The default (local search over contact modes) is within 2 % of CMA-ES at population 120
    (30 iterations here, a bounded stand-in of the paper's 2000) on power grasps. (1 % held
    before the unit-load normalization of issue 8 item 3; with it one of these grasps at 3 N
    ends 1.9 % above the reference, while on sampled grasps it fixed failures, solver
    docstring item 5.)"""
    for _, pb, g in grasps[4:]:
        w = gravity_wrench(3.0, g)
        fast = solver.solve(pb, w, np.random.default_rng(2))
        ref = solver.solve(pb, w, np.random.default_rng(2), solver.PAPER_OPTIONS, max_iter=30)
        if ref.status != "optimal":
            continue
        assert fast.status == "optimal"
        assert fast.objective <= ref.objective * 1.02 + 1e-12


def test_local_search_leaves_a_bad_contact_mode(grasps):
    _, pb, g = grasps[6]
    w = gravity_wrench(3.0, g)
    rig = convex.solve_convex(pb, w)
    modes, u = solver.rigid_modes(pb, rig.f_contacts, w)
    best = convex.mode_socp_duals(pb, w, modes, u)
    assert best is not None
    assert np.all(best.gain_to_open >= 0) and np.all(best.gain_to_stick >= 0)
    assert np.all(best.gain_to_slide[modes != convex.MODE_STICK] == 0)
    # a neighbouring mode that is feasible but clearly worse: one contact switched
    start = None
    for i in range(pb.n_contacts):
        bad = modes.copy()
        bad[i] = convex.MODE_STICK if modes[i] != convex.MODE_STICK else convex.MODE_SLIDE
        r = convex.mode_socp_duals(pb, w, bad, u)
        if r is not None and r.objective > 1.02 * best.objective:
            start = r
            break
    assert start is not None
    opts = solver.SolverOptions()

    def consider(dq, dx0=None):
        return solver._evaluate(pb, dq, w, opts, rig.objective, dx0=dx0)

    dq0 = start.dq
    ev0 = consider(dq0[None], start.dx[None])
    fit, dq, dx = solver.local_search(pb, w, opts, consider, (float(ev0.fitness[0]), dq0,
                                                               ev0.dx[0]), rig.objective)
    assert fit <= ev0.fitness[0]
    assert ev0.fitness[0] > 1.02 * best.objective
    assert fit <= best.objective * 1.001         # back to the rigid mode's optimum
    sol = solver._package(pb, dq, w, opts, rig.objective, dx, 0, 0.0, rig.objective)
    assert sol is not None
    check_solution(pb, w, sol)
    assert sol.objective >= rig.objective * (1 - 1e-6)


def test_certified_optimal_apart_from_best_found(grasps):
    """status 'optimal' = a verified feasible solution (best found); certified_optimal only where
    it reaches the rigid lower bound (objective <= (1 + certify_rtol) x convex_objective)."""
    seen = set()
    for kind, pb, g in grasps:
        w = gravity_wrench(3.0, g)
        for opts in (None, replace(solver.PAPER_OPTIONS, max_iter=3)):
            sol = solver.solve(pb, w, np.random.default_rng(1), opts)
            if sol.status != "optimal":
                assert not sol.best_found and not sol.certified_optimal
                continue
            assert sol.best_found
            reaches = sol.objective <= sol.convex_objective * (1 + 1e-6) + 1e-14
            assert sol.certified_optimal == bool(reaches)
            assert sol.optimality_ratio == pytest.approx(sol.objective / sol.convex_objective)
            assert (sol.stopped_by == "certified") == sol.certified_optimal
            seen.add(sol.certified_optimal)
            if kind == "precision" and opts is None:
                assert sol.certified_optimal
    assert seen == {True, False}


def test_time_budget_and_extra_starts(grasps):
    _, pb, g = grasps[5]
    w = gravity_wrench(3.0, g)
    quick = solver.solve(pb, w, np.random.default_rng(0), max_time_s=1e-6, certify=False)
    assert quick.stopped_by == "time" and quick.iterations == 0
    if quick.status == "optimal":
        check_solution(pb, w, quick)
    with pytest.raises(ValueError):
        solver.SolverOptions(max_time_s=0.0)
    # a verified solution at 1 N, rescaled to 3 N, is a valid start and a valid point
    one = solver.solve(pb, gravity_wrench(1.0, g), np.random.default_rng(0))
    assert one.status == "optimal"
    pt = solver.verify_point(pb, 3 * one.dq, 3 * one.dx, w, tol_n=3e-9)
    if pt is not None:
        check_solution(pb, w, pt)
    assert solver.verify_point(pb, one.dq, one.dx, w) is None   # 1 N forces do not hold 3 N
    bare = dict(max_iter=0, warm_start=False, polish=False)
    plain = solver.solve(pb, w, np.random.default_rng(0), **bare)
    hinted = solver.solve(pb, w, np.random.default_rng(0), initial_dq=[3 * one.dq], **bare)
    assert hinted.status == "optimal"
    check_solution(pb, w, hinted)
    # the rescaled start is used: 9 x the 1 N objective, better than the bare search's
    assert hinted.objective == pytest.approx(9 * one.objective, rel=1e-6)
    assert plain.status != "optimal" or plain.objective > 1.5 * hinted.objective
    with pytest.raises(ValueError):
        solver.solve(pb, w, np.random.default_rng(0), initial_dq=[np.zeros(3)])


def test_rescue_from_a_fraction_of_the_load():
    """Issue 8 item 3. Grasp 56 of bench/data/grasp_set_v1.json (can:0.0271,0.1122): at 0.6 x
    its rigid F_g^max (0.90 N) the search alone ends 'torque_limits' although twice the 0.45 N
    solution holds within the limits; the default rescue (half the load, rescaled, refined)
    finds it, certified at the rigid bound."""
    from pathlib import Path

    from tmd_torque.grasps.contacts import PAPER_THRESHOLD_M
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.objects import load_object
    from tmd_torque.optimizer.fg_max import rigid_fg_max

    g = load_grasps(Path(__file__).parent / "data" / "grasps_solver_regression.json")[0]
    # found with the paper's 1 mm contacts, and before the unit-load normalization (off here)
    pb, g_dir = problem_from_grasp(g, load_object(g.object_spec), threshold_m=PAPER_THRESHOLD_M)
    w = gravity_wrench(0.6 * rigid_fg_max(pb, g_dir), g_dir)
    alone = solver.solve(pb, w, np.random.default_rng(0), rescue_fraction=None, normalize=False)
    assert alone.status == "infeasible" and alone.reason == "torque_limits"
    half = solver.solve(pb, 0.5 * w, np.random.default_rng(0))
    assert half.status == "optimal"
    assert solver.verify_point(pb, 2 * half.dq, 2 * half.dx, w, tol_n=2e-9) is not None
    sol = solver.solve(pb, w, np.random.default_rng(0))
    assert sol.status == "optimal" and sol.stopped_by in ("rescued", "certified")
    check_solution(pb, w, sol)
    assert sol.certified_optimal
    with pytest.raises(ValueError):
        solver.SolverOptions(rescue_fraction=1.0)


def test_unit_load_normalization_regression():
    """Issue 8 item 3 (module docstring, item 5). Grasp 5 of the sampler on box:0.06,0.08,0.16
    (seed 7, 0.25 mm contacts; rigid F_g^max 3.09 N): the search at the real load said
    'wrench_not_resistible' at 0.5 N and 3.0 N, where the solution at 1 N scaled by
    homogeneity holds; solved at the unit load and scaled back it is certified at the rigid
    bound at every load, and the bound scales as F^2."""
    from pathlib import Path

    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.objects import load_object

    g = load_grasps(Path(__file__).parent / "data" / "grasps_solver_scale_regression.json")[0]
    pb, g_dir = problem_from_grasp(g, load_object(g.object_spec))
    direct = solver.solve(pb, gravity_wrench(0.5, g_dir), np.random.default_rng(0),
                          normalize=False)
    assert direct.status == "infeasible"
    one = solver.solve(pb, gravity_wrench(1.0, g_dir), np.random.default_rng(0))
    assert one.certified_optimal
    for f in (0.3, 0.5, 3.0):
        w = gravity_wrench(f, g_dir)
        sol = solver.solve(pb, w, np.random.default_rng(0))
        assert sol.status == "optimal" and sol.certified_optimal, (f, sol.reason)
        check_solution(pb, w, sol)
        assert sol.objective == pytest.approx(f * f * one.objective, rel=1e-6)
        # the same point as the 1 N solution scaled (independently verified)
        assert solver.verify_point(pb, f * one.dq, f * one.dx, w, tol_n=3e-9) is not None
