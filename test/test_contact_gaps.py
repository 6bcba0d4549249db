"""Contact gaps (``optimizer.model`` Eq. 3a) and the gap window (``grasps.contacts``).

- g = 0 is the paper's model exactly (bit for bit: forces, solutions);
- bad gaps are rejected with a clear error;
- homogeneity with gaps (Eq. 5a): the problem at w with gaps g is the one at w / W with g / W;
- the solver's optimum on a hand-built problem with a gap on a loaded contact is that of an
  independent computation (all stick / open contact modes enumerated, each a smooth convex
  program solved by scipy's SLSQP on the model written out here), its solutions satisfy the
  model written out here, and the torques move continuously with the gaps;
- the gap window on a real grasp: a superset of the threshold's contacts, gaps max(d, 0).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.optimize

from tmd_torque.optimizer import solver
from tmd_torque.optimizer.convex import solve_convex
from tmd_torque.optimizer.model import GraspProblem, contact_forces, gravity_wrench
from tmd_torque.optimizer.synthetic import object_set, synthetic_grasp

K = 1000.0
MU = 1.0

# a tray: the object (com in the contact plane) rests on five points, outward normals -z, all
# on one joint whose points move along z at different rates (J rows: z only). With the com in the
# plane, tangential forces enter neither the torques nor the balance of the normal load, so the
# optimum is that of the stick / open modes alone (``independent_optimum``).
_P = np.array([[0.03, 0.02, -0.02], [0.03, -0.02, -0.02], [-0.03, 0.02, -0.02],
               [-0.03, -0.02, -0.02], [0.0, 0.0, -0.02]])
_N = np.tile([0.0, 0.0, -1.0], (5, 1))
_J = np.zeros((15, 1))
_J[2::3, 0] = [0.01, 0.02, 0.03, 0.015, 0.05]


def tray(gap_a: float, gap_all=None) -> GraspProblem:
    gap = np.array([gap_a, 0.0, 0.0, 0.0, 0.0]) if gap_all is None else gap_all
    return GraspProblem(_P, _N, _J, np.array([0.0, 0.0, -0.02]), -10.0 * np.ones(1),
                        10.0 * np.ones(1), K, MU, gap)


# a pinch by two one-joint fingers (contacts 0, 1 on joint 0; contact 2 on joint 1) holding the
# weight by friction (mu = 10 here; its optimum is not certified by the rigid bound)
_PINCH_P = np.array([[-0.03, 0.0, 0.01], [-0.028028, 0.000645, -0.013729],
                     [0.041486, 0.003521, -0.004557]])
_PINCH_N = np.array([[-0.935218, 0.019778, -0.353519], [-0.924032, -0.13404, 0.358047],
                     [0.845607, -0.533742, 0.00821]])
_PINCH_J = np.array([[-0.044861, 0.0], [-0.061962, 0.0], [-0.02264, 0.0], [-0.058291, 0.0],
                     [-0.081289, 0.0], [-0.024281, 0.0], [0.0, -0.023449], [0.0, -0.03986],
                     [0.0, 0.013217]])
_PINCH_COM = np.array([0.009336, -0.004846, -0.00148])


def pinch(gap0: float) -> GraspProblem:
    n = _PINCH_N / np.linalg.norm(_PINCH_N, axis=1, keepdims=True)
    return GraspProblem(_PINCH_P, n, _PINCH_J, _PINCH_COM, -10.0 * np.ones(2),
                        10.0 * np.ones(2), K, 10.0, np.array([gap0, 0.0, 0.0]))


def model_check(pb: GraspProblem, sol, w: np.ndarray) -> np.ndarray:
    """The solution against the model written out here: d_i = dv + dw x r_i - J_i dq,
    e_i = d_i - g_i n_i, |f_i| from Eqs. (4)-(5), equilibrium w + sum [f_i; r_i x f_i] = 0,
    tau = sum J_i^T f_i. Returns the penetrations delta_i = n_i . e_i."""
    r = pb.p_contact_hand_m - pb.com_hand_m
    jb = pb.J_hand.reshape(pb.n_contacts, 3, pb.n_joints)
    d = sol.dx[None, :3] + np.cross(sol.dx[None, 3:], r) - np.einsum("iaj,j->ia", jb, sol.dq)
    e = d - pb.gap_m[:, None] * pb.n_contact_hand
    pen = np.sum(e * pb.n_contact_hand, axis=1)
    f = sol.f_contacts
    f_n = -np.sum(f * pb.n_contact_hand, axis=1)
    np.testing.assert_allclose(f_n, K * np.maximum(pen, 0.0), rtol=1e-6, atol=1e-9)
    f_t = f + f_n[:, None] * pb.n_contact_hand
    assert np.all(np.linalg.norm(f_t, axis=1) <= pb.mu_contacts * f_n * (1 + 1e-9) + 1e-12)
    res = w + np.concatenate([f.sum(axis=0), np.cross(r, f).sum(axis=0)])
    assert np.abs(res).max() < 1e-7
    np.testing.assert_allclose(np.einsum("iaj,ia->j", jb, f), sol.tau_nm, rtol=1e-9, atol=1e-12)
    return pen


def independent_optimum(pb: GraspProblem, w: np.ndarray, starts: int = 2) -> float:
    """min sum tau^2 of the elastic model with gaps, written out here (not the project's code):
    d_i = dv + dw x r_i - J_i dq, e_i = d_i - g_i n_i; an engaged contact sticks, f_i = -k e_i
    with n.e_i >= 0 and |e_t| <= mu n.e_i; an open one has n.e_i <= 0 and f_i = 0. Each
    assignment of engaged / open is a smooth convex program in (dq, dx), solved by SLSQP in mm
    units; the best feasible optimum. Exact for ``tray`` (see there)."""
    n_c, n_j = pb.n_contacts, pb.n_joints
    r = pb.p_contact_hand_m - pb.com_hand_m
    nrm, gap, jb = pb.n_contact_hand, pb.gap_m, pb.J_hand.reshape(n_c, 3, n_j)

    def springs(x):
        v = x * 1e-3
        dq, dv, dw = v[:n_j], v[n_j:n_j + 3], v[n_j + 3:]
        d = dv[None] + np.cross(dw[None], r) - np.einsum("iaj,j->ia", jb, dq)
        e = d - gap[:, None] * nrm
        pen = np.sum(e * nrm, axis=1)
        tang = e - pen[:, None] * nrm
        return e, pen, tang

    best = np.inf
    for engaged in itertools.product([False, True], repeat=n_c):
        on = np.array(engaged)
        if on.sum() < 2:   # one point on a plane does not hold a load off it
            continue

        def forces(x, on=on):
            e, _, _ = springs(x)
            return np.where(on[:, None], -K * e, 0.0)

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
        # starts away from v = 0, where the cone constraints' gradients vanish
        for x0 in np.random.default_rng(0).normal(size=(starts, n_j + 6)):
            res = scipy.optimize.minimize(lambda x: float(np.sum(tau(x) ** 2)), x0,
                                          constraints=cons, method="SLSQP",
                                          options={"maxiter": 500, "ftol": 1e-14})
            x = res.x
            if (np.abs(equilibrium(x)).max() < 1e-7 and inequalities(x).min() > -1e-6):
                best = min(best, float(np.sum(tau(x) ** 2)))
    return best


def _solve(pb, f_g=1.0, **kw):
    return solver.solve(pb, gravity_wrench(f_g, [0.0, 0.0, -1.0]), np.random.default_rng(0),
                        **kw)


def test_zero_gaps_are_the_paper_model_bit_for_bit():
    rng = np.random.default_rng(5)
    objs = object_set()
    g_dir = np.array([0.1, -0.3, -1.0]) / np.linalg.norm([0.1, -0.3, -1.0])
    for i in range(4):
        pb = synthetic_grasp(rng, objs[i % len(objs)], kind="power" if i % 2 else "precision")
        pz = pb.with_gaps(np.zeros(pb.n_contacts))
        assert not pz.has_gaps
        d = rng.normal(scale=1e-3, size=(5, pb.n_contacts, 3))
        for ref in (False, True):
            a = contact_forces(pb, d, jacobian=True, reference=ref)
            b = contact_forces(pz, d, jacobian=True, reference=ref)
            np.testing.assert_array_equal(a.f_n, b.f_n)
            np.testing.assert_array_equal(a.dfdd, b.dfdd)
        w = gravity_wrench(1.0 + i, g_dir)
        sa = solver.solve(pb, w, np.random.default_rng(i), max_iter=5)
        sb = solver.solve(pz, w, np.random.default_rng(i), max_iter=5)
        assert sa.status == sb.status
        np.testing.assert_array_equal(sa.tau_nm, sb.tau_nm)


@pytest.mark.parametrize("bad, match", [
    (np.array([0.0, np.nan, 0.0, 0.0, 0.0]), "finite"),
    (np.array([0.0, -1e-4, 0.0, 0.0, 0.0]), ">= 0"),
    (np.zeros(4), "shape"),
    ("abc", "gap_m"),
])
def test_bad_gaps_are_rejected(bad, match):
    with pytest.raises(ValueError, match=match):
        tray(0.0, gap_all=bad)


def test_homogeneity_with_gaps():
    """Eq. (5a): (W dq, W dx) of the problem at w / W with gaps g / W holds w against g."""
    pb = pinch(3e-4)
    w = 2.5
    unit = _solve(pb.with_gaps(pb.gap_m / w), 1.0, normalize=False)
    assert unit.status == "optimal"
    ver = solver.verify_point(pb, w * unit.dq, w * unit.dx, gravity_wrench(w, [0, 0, -1.0]),
                              tol_n=1e-8)
    assert ver is not None
    np.testing.assert_allclose(ver.tau_nm, w * unit.tau_nm, rtol=1e-9, atol=1e-12)
    # and the real-load search (normalised by default) finds the same optimum
    direct = _solve(pb, w)
    assert direct.objective == pytest.approx(ver.objective, rel=1e-5)


def test_a_loaded_gapped_contact_is_closed_as_the_independent_computation_says():
    w = gravity_wrench(1.0, [0, 0, -1.0])
    for g in (3e-4,):
        pb = tray(g)
        sol = _solve(pb, 1.0)
        assert sol.status == "optimal"
        assert sol.objective == pytest.approx(independent_optimum(pb, w), rel=1e-4)
        pen = model_check(pb, sol, w)
        # every loaded contact has closed its gap: n . d = g + f_n / k
        loaded = pen > 1e-9
        assert loaded.sum() >= 2


def test_torques_are_continuous_in_the_gap():
    """Gaps swept on a loaded (A) and an unloaded (E) point of the tray: the torques move by
    at most O(k dg / F) per step (here the optimum does not depend on them at all)."""
    base = _solve(tray(0.0), 1.0).tau_nm
    for which in (0, 4):
        prev = base
        for g in np.arange(5e-5, 3.01e-4, 5e-5):
            gap = np.zeros(5)
            gap[which] = g
            tau = _solve(tray(0.0, gap_all=gap), 1.0).tau_nm
            assert np.linalg.norm(tau - prev) / np.linalg.norm(prev) < 1e-6
            prev = tau


def test_gapped_pinch_solutions_satisfy_the_model_and_the_rigid_bound():
    w = gravity_wrench(1.0, [0, 0, -1.0])
    rigid = solve_convex(pinch(0.0), w).objective
    for g in (0.0, 2e-4, 5e-4):
        pb = pinch(g)
        sol = _solve(pb, 1.0)
        assert sol.status == "optimal"
        model_check(pb, sol, w)
        assert sol.objective >= rigid * (1 - 1e-6)   # the rigid optimum is a lower bound


# --- the gap window on a real grasp, and the option's plumbing ---------------------------------

def test_gap_window_contacts_on_a_real_grasp():
    from pathlib import Path

    from tmd_torque.grasps.contacts import DEFAULT_GAP_WINDOW_M, grasp_contacts
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object

    grasps = load_grasps(Path(__file__).parent / "data" / "grasps_box.json")
    kin = HandKinematics()
    obj = load_object(grasps[0].object_spec)
    n_more = 0
    for g in grasps[:3]:
        thr = grasp_contacts(g, obj, kin)
        win = grasp_contacts(g, obj, kin, gap_window_m=DEFAULT_GAP_WINDOW_M)
        # the window holds every threshold contact, and the points out to 3 mm
        assert set(thr.point_indices) <= set(win.point_indices)
        assert np.all(win.distance_m < DEFAULT_GAP_WINDOW_M)
        np.testing.assert_array_equal(win.gap_m, np.maximum(win.distance_m, 0.0))
        np.testing.assert_array_equal(thr.gap_m, np.zeros(len(thr)))
        n_more += len(win) - len(thr)
        pb, _ = problem_from_grasp(g, obj, kin, gap_window_m=DEFAULT_GAP_WINDOW_M)
        np.testing.assert_array_equal(pb.gap_m, win.gap_m)
        p0, _ = problem_from_grasp(g, obj, kin)
        assert not p0.has_gaps and p0.n_contacts == len(thr)
    assert n_more > 0
    with pytest.raises(ValueError, match="gap_window_m"):
        grasp_contacts(grasps[0], obj, kin, gap_window_m=-1e-3)


def test_label_config_records_the_gap_window_only_when_set():
    from tmd_torque.data.labels import LabelConfig

    assert "gap_window_m" not in LabelConfig().to_dict()
    cfg = LabelConfig(gap_window_m=3e-3)
    assert cfg.to_dict()["gap_window_m"] == 3e-3
    assert LabelConfig.from_dict(cfg.to_dict()) == cfg
    for bad in (0.0, -1e-3, 0.5, True):
        with pytest.raises(ValueError, match="gap_window_m"):
            LabelConfig(gap_window_m=bad)


def test_optimizer_gap_source_uses_the_window():
    from tmd_torque.grasps.contacts import DEFAULT_GAP_WINDOW_M
    from tmd_torque.torques import get_torque_source
    from tmd_torque.torques.optimizer import OptimizerTorques

    src = get_torque_source("optimizer_gap")
    assert src.gap_window_m == DEFAULT_GAP_WINDOW_M and src.contacts == "model"
    assert get_torque_source("optimizer").gap_window_m is None
    with pytest.raises(ValueError, match="gap_window_m"):
        OptimizerTorques(contacts="mujoco", gap_window_m=3e-3)
