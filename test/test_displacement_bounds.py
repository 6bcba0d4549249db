"""The box (3b) on the displacements (``optimizer.model.DisplacementBounds``).

- bad bounds are rejected with a one-line ``ValueError`` (NaN, inf, <= 0, shapes, none set);
- the solver's optimum on the gapped tray of ``test_contact_gaps`` with a binding joint bound
  is that of an independent computation (all stick / open modes enumerated, each a smooth
  convex program with the box as variable bounds, solved by scipy's SLSQP on the model
  written out here), and its solution lies in the box and satisfies the model;
- the rigid optimum stays a lower bound, a loose box changes nothing, Eq. (5a) with the box
  scaled, the verification rejects points outside the box, the mode SOCP and the polish
  respect it;
- the options: ``LabelConfig.displacement_bounds``, the sources' names.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.optimize
from test_contact_gaps import MU, K, model_check, pinch, tray

from tmd_torque.optimizer import convex, solver
from tmd_torque.optimizer.convex import solve_convex
from tmd_torque.optimizer.model import DisplacementBounds, displacement_violation, gravity_wrench

W_DOWN = gravity_wrench(1.0, [0.0, 0.0, -1.0])


def _solve(pb, f_g=1.0, **kw):
    return solver.solve(pb, gravity_wrench(f_g, [0.0, 0.0, -1.0]), np.random.default_rng(0),
                        **kw)


def in_box(pb, sol, rtol=1e-9) -> bool:
    """|[dq; dv; dw]| <= the bounds, written out here."""
    b = pb.displacement_bounds
    ok = True
    if b.dq_max_rad is not None:
        ok &= bool(np.all(np.abs(sol.dq) <= np.asarray(b.dq_max_rad) * (1 + rtol)))
    if b.dv_max_m is not None:
        ok &= bool(np.all(np.abs(sol.dx[:3]) <= b.dv_max_m * (1 + rtol)))
    if b.dw_max_rad is not None:
        ok &= bool(np.all(np.abs(sol.dx[3:]) <= b.dw_max_rad * (1 + rtol)))
    return ok


def independent_bounded_optimum(pb, w, starts: int = 3) -> float:
    """min sum tau^2 of the elastic model with gaps and the box, written out here: d_i = dv +
    dw x r_i - J_i dq, e_i = d_i - g_i n_i; an engaged contact sticks, f_i = -k e_i with
    n.e_i >= 0 and |e_t| <= mu n.e_i; an open one has n.e_i <= 0 and f_i = 0; |dq_j| <=
    dq_max, |dv_a| <= dv_max, |dw_a| <= dw_max as SLSQP's variable bounds (mm units). Exact
    for the tray (``test_contact_gaps.tray``: tangential forces enter neither the torques nor
    the normal balance)."""
    n_c, n_j = pb.n_contacts, pb.n_joints
    r = pb.p_contact_hand_m - pb.com_hand_m
    nrm, gap, jb = pb.n_contact_hand, pb.gap_m, pb.J_hand.reshape(n_c, 3, n_j)
    b = pb.displacement_bounds
    hi = np.full(n_j + 6, np.inf)
    if b.dq_max_rad is not None:
        hi[:n_j] = b.dq_max_rad
    if b.dv_max_m is not None:
        hi[n_j:n_j + 3] = b.dv_max_m
    if b.dw_max_rad is not None:
        hi[n_j + 3:] = b.dw_max_rad
    hi_mm = hi * 1e3
    bounds = [(-h if np.isfinite(h) else None, h if np.isfinite(h) else None) for h in hi_mm]

    def springs(x):
        v = x * 1e-3
        dq, dv, dw = v[:n_j], v[n_j:n_j + 3], v[n_j + 3:]
        d = dv[None] + np.cross(dw[None], r) - np.einsum("iaj,j->ia", jb, dq)
        e = d - gap[:, None] * nrm
        pen = np.sum(e * nrm, axis=1)
        return e, pen, e - pen[:, None] * nrm

    best = np.inf
    for engaged in itertools.product([False, True], repeat=n_c):
        on = np.array(engaged)
        if on.sum() < 2:
            continue

        def forces(x, on=on):
            return np.where(on[:, None], -K * springs(x)[0], 0.0)

        def tau(x):
            return np.einsum("iaj,ia->j", jb, forces(x))

        def equilibrium(x):
            f = forces(x)
            return w + np.concatenate([f.sum(axis=0), np.cross(r, f).sum(axis=0)])

        def inequalities(x, on=on):
            _, pen, tang = springs(x)
            cone = MU**2 * pen**2 - np.sum(tang**2, axis=1)
            return np.concatenate([pen[on], cone[on], -pen[~on]]) * 1e3

        cons = [{"type": "eq", "fun": equilibrium}, {"type": "ineq", "fun": inequalities}]
        rng = np.random.default_rng(0)
        for _ in range(starts):
            x0 = np.clip(rng.normal(size=n_j + 6), -0.9 * hi_mm, 0.9 * hi_mm)
            res = scipy.optimize.minimize(lambda x: float(np.sum(tau(x) ** 2)), x0,
                                          constraints=cons, bounds=bounds, method="SLSQP",
                                          options={"maxiter": 500, "ftol": 1e-14})
            x = res.x
            if (np.abs(equilibrium(x)).max() < 1e-7 and inequalities(x).min() > -1e-6
                    and np.all(np.abs(x) <= hi_mm * (1 + 1e-9))):
                best = min(best, float(np.sum(tau(x) ** 2)))
    return best


@pytest.mark.parametrize("kwargs, match", [
    ({"dq_max_rad": float("nan")}, "dq_max_rad must be finite and > 0"),
    ({"dq_max_rad": -0.01}, "dq_max_rad must be finite and > 0"),
    ({"dv_max_m": 0.0}, "dv_max_m must be finite and > 0"),
    ({"dw_max_rad": float("inf")}, "dw_max_rad must be finite and > 0"),
    ({"dv_max_m": [1e-3, 1e-3]}, "dv_max_m must be a scalar"),
    ({"dq_max_rad": "abc"}, "dq_max_rad must be a number"),
    ({"dq_max_rad": np.ones((2, 2))}, "scalar or"),
])
def test_bad_bounds_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DisplacementBounds(**kwargs)


def test_bad_bounds_on_a_problem_are_rejected():
    pb = tray(3e-4)
    with pytest.raises(ValueError, match="bound dq, dv or dw"):
        pb.with_displacement_bounds(DisplacementBounds())
    with pytest.raises(ValueError, match="shape"):
        pb.with_displacement_bounds(DisplacementBounds(dq_max_rad=np.ones(3)))
    with pytest.raises(ValueError, match="DisplacementBounds or None"):
        pb.with_displacement_bounds((0.01, None, None))


def test_a_binding_joint_bound_gives_the_independent_optimum():
    """The gapped tray: the free optimum moves its joint by 0.16 rad; bounded at 0.03 rad the
    plan must load other points (independent enumeration with the box) and stays in it."""
    free = _solve(tray(3e-4))
    assert free.status == "optimal"
    dq_free = float(np.abs(free.dq).max())
    for frac in (0.2,):
        pb = tray(3e-4).with_displacement_bounds(DisplacementBounds(dq_max_rad=frac * dq_free))
        sol = _solve(pb)
        assert sol.status == "optimal"
        assert in_box(pb, sol)
        model_check(pb, sol, W_DOWN)
        ref = independent_bounded_optimum(pb, W_DOWN, starts=2)
        assert sol.objective == pytest.approx(ref, rel=1e-4)
        # the box only shrinks the set; at 0.2 x it binds: the optimum is worse than the free
        assert sol.objective > 1.2 * free.objective


def test_loose_bounds_change_nothing_and_the_rigid_bound_holds():
    w = W_DOWN
    rigid = solve_convex(pinch(0.0), w).objective
    # the tray's certified optimum: a box that does not bind finds the same optimum
    free = _solve(tray(3e-4))
    loose = _solve(tray(3e-4).with_displacement_bounds(DisplacementBounds(1.0, 1.0, 1.0)))
    assert free.certified_optimal and loose.certified_optimal
    assert loose.objective == pytest.approx(free.objective, rel=1e-9)
    # the pinch (not certified: the search is local there, test_contact_gaps) in a tight box
    for g in (0.0, 2e-4):
        tight = pinch(g).with_displacement_bounds(DisplacementBounds(0.02, 5e-4, 0.0175))
        sol = _solve(tight)
        if sol.status == "optimal":
            assert in_box(tight, sol)
            model_check(tight, sol, w)
            assert sol.objective >= rigid * (1 - 1e-6)   # the rigid optimum is a lower bound
            if sol.certified_optimal:
                assert sol.objective <= rigid * (1 + 1e-5)


def test_homogeneity_with_the_box_scaled():
    """Eq. (5a): the problem at w / W with gaps g / W and the box b / W, scaled by W, holds w
    against g in the box b."""
    b = DisplacementBounds(dq_max_rad=0.05, dv_max_m=2e-3, dw_max_rad=0.1)
    pb = tray(3e-4).with_displacement_bounds(b)
    w = 2.5
    unit_pb = pb.with_gaps(pb.gap_m / w).with_displacement_bounds(b.scaled(1.0 / w))
    unit = _solve(unit_pb, 1.0, normalize=False)
    assert unit.status == "optimal"
    ver = solver.verify_point(pb, w * unit.dq, w * unit.dx, gravity_wrench(w, [0, 0, -1.0]),
                              tol_n=1e-8)
    assert ver is not None
    np.testing.assert_allclose(ver.tau_nm, w * unit.tau_nm, rtol=1e-9, atol=1e-12)
    direct = _solve(pb, w)
    assert direct.status == "optimal" and in_box(pb, direct)
    assert direct.objective == pytest.approx(ver.objective, rel=1e-5)


def test_verification_rejects_points_outside_the_box():
    free = _solve(tray(3e-4))
    dq_free = float(np.abs(free.dq).max())
    inside = tray(3e-4).with_displacement_bounds(DisplacementBounds(dq_max_rad=1.01 * dq_free))
    outside = tray(3e-4).with_displacement_bounds(DisplacementBounds(dq_max_rad=0.99 * dq_free))
    assert solver.verify_point(inside, free.dq, free.dx, W_DOWN, tol_n=1e-8) is not None
    assert solver.verify_point(outside, free.dq, free.dx, W_DOWN, tol_n=1e-8) is None
    viol = displacement_violation(outside, free.dq, free.dx)
    assert viol[0] == pytest.approx(1.0 / 0.99 - 1.0 - 1e-9, rel=1e-6)
    assert displacement_violation(tray(3e-4), free.dq, free.dx)[0] == 0.0


def test_mode_socp_and_polish_stay_in_the_box():
    free = _solve(tray(3e-4))
    b = DisplacementBounds(dq_max_rad=0.2 * float(np.abs(free.dq).max()), dv_max_m=1e-3,
                           dw_max_rad=0.02)
    pb = tray(3e-4).with_displacement_bounds(b)
    modes = np.full(pb.n_contacts, convex.MODE_STICK)
    ms = convex.mode_socp_duals(pb, W_DOWN, modes)
    assert ms is not None
    assert np.all(np.abs(ms.dq) <= b.dq_max_rad * (1 + 1e-9))
    assert np.all(np.abs(ms.dx[:3]) <= b.dv_max_m * (1 + 1e-9))
    assert np.all(np.abs(ms.dx[3:]) <= b.dw_max_rad * (1 + 1e-9))
    free_ms = convex.mode_socp_duals(tray(3e-4), W_DOWN, modes)
    assert ms.objective >= free_ms.objective * (1 - 1e-9)
    # the polish from the free optimum: direct SLSQP and scipy's minimize, both in the box
    for direct in (True, False):
        dq, dx = solver.polish_slsqp(pb, W_DOWN, free.dq, free.dx, direct=direct)
        assert np.all(np.abs(dq) <= b.dq_max_rad * (1 + 1e-9))
        assert np.all(np.abs(dx[:3]) <= b.dv_max_m * (1 + 1e-9))
        assert np.all(np.abs(dx[3:]) <= b.dw_max_rad * (1 + 1e-9))
    a = solver.polish_slsqp(pb, W_DOWN, free.dq, free.dx, direct=True)
    c = solver.polish_slsqp(pb, W_DOWN, free.dq, free.dx, direct=False)
    np.testing.assert_allclose(np.concatenate(a), np.concatenate(c), rtol=1e-9, atol=1e-15)


def test_label_config_records_the_bounds_only_when_set():
    from tmd_torque.data.labels import LabelConfig

    assert "displacement_bounds" not in LabelConfig().to_dict()
    cfg = LabelConfig(gap_window_m=3e-3, displacement_bounds=(0.02, 5e-4, None))
    d = cfg.to_dict()
    assert d["displacement_bounds"] == [0.02, 5e-4, None]
    assert LabelConfig.from_dict(d) == cfg
    assert cfg.bounds() == DisplacementBounds(0.02, 5e-4, None)
    for bad in ((0.02, -1.0, None), (None, None, None), (0.02,), "x", (float("nan"), None, None)):
        with pytest.raises(ValueError, match="displacement_bounds|must be finite"):
            LabelConfig(displacement_bounds=bad)


def test_data_generate_parses_the_bounds():
    from tmd_torque.data.cli import _displacement_bounds

    dq, dv, dw = _displacement_bounds(["1", "0.5", "0"])
    assert dq == pytest.approx(np.radians(1.0)) and dv == pytest.approx(5e-4) and dw is None
    with pytest.raises(ValueError, match="finite and >= 0"):
        _displacement_bounds(["-1", "0.5", "1"])


def test_bounded_sources_by_name():
    from tmd_torque.torques.optimizer import OptimizerGapBoundedTorques, OptimizerGapTorques
    from tmd_torque.torques.registry import get_torque_source

    src = get_torque_source("optimizer_gap_bounded")
    assert isinstance(src, OptimizerGapBoundedTorques)
    assert src.gap_window_m == pytest.approx(3e-3)
    assert src.displacement_bounds == DisplacementBounds(0.02, 5e-4, np.radians(1.0))
    src = get_torque_source("optimizer_gap_w1_dq0.5_dw2")
    assert isinstance(src, OptimizerGapTorques)
    assert src.gap_window_m == pytest.approx(1e-3)
    b = src.displacement_bounds
    assert b.dq_max_rad == pytest.approx(np.radians(0.5)) and b.dv_max_m is None
    assert b.dw_max_rad == pytest.approx(np.radians(2.0))
    assert get_torque_source("optimizer_gap_w0.5").displacement_bounds is None
