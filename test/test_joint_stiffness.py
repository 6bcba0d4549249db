"""Joint stiffness in the model (``optimizer.model`` Eq. 2a): tau_c = J^T f + K_p dq.

- None (the default) is the paper's model bit for bit (problems, forces, solutions);
- bad values are rejected with a one-line error, a scalar equals the same value per joint;
- the solver's solutions satisfy the model written out here (forces from the springs, the
  equilibrium, tau_c = sum J_i^T f_i + K_p dq), and its optimum on a hand-built pinch is that
  of an independent computation (stick / open modes enumerated, each a smooth program solved by
  scipy's SLSQP on the model written out here, objective |J^T f + K_p dq|^2); on a hand-built
  tray the controller's springs hold the load with zero command (the global optimum, 0);
- Eq. (5a) homogeneity holds with K_p; the rigid optimum is no lower bound any more (the solver
  goes below it and certifies nothing);
- as k_p -> 0 the solution tends to the paper's (on problems whose optimum is certified);
- the options: ``problem_from_grasp``, ``LabelConfig`` (recorded only when set), the torque
  sources ``optimizer_kp`` / ``optimizer_gap_kp`` with the evaluation's k_p.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.optimize

from tmd_torque.optimizer import solver
from tmd_torque.optimizer.model import (
    GraspProblem,
    commanded_torques,
    gravity_wrench,
    joint_torques,
)
from tmd_torque.optimizer.synthetic import object_set, synthetic_grasp

K = 1000.0
MU = 1.0

# a tray: the object (com in the contact plane) rests on five points, outward normals -z, all on
# one joint whose points move along z at rates that are not a rigid motion of the plane (the
# joint's displacement shifts load between the points). With the com in the plane, tangential
# forces enter neither the torques nor the balance of the normal load (``independent_optimum``).
_P = np.array([[0.03, 0.02, -0.02], [0.03, -0.02, -0.02], [-0.03, 0.02, -0.02],
               [-0.03, -0.02, -0.02], [0.0, 0.0, -0.02]])
_N = np.tile([0.0, 0.0, -1.0], (5, 1))
_J = np.zeros((15, 1))
_J[2::3, 0] = [0.01, 0.02, 0.03, 0.015, 0.05]


def tray(kp=None, tau_max=10.0) -> GraspProblem:
    return GraspProblem(_P, _N, _J, np.array([0.0, 0.0, -0.02]), -tau_max * np.ones(1),
                        tau_max * np.ones(1), K, MU, joint_stiffness_nm_per_rad=kp)


# a pinch: two one-joint fingers squeeze the object at (+-2 cm, 0, 0) (outward normals +-x) and
# hold its weight (-z) by friction; each finger's point moves into the object and a little up.
# Without a command the springs cannot squeeze, so tau_c > 0, and K_p dq adds to J^T f.
_PINCH_P = np.array([[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0]])
_PINCH_N = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
_PINCH_J = np.zeros((6, 2))
_PINCH_J[0:3, 0] = [-0.05, 0.0, 0.01]
_PINCH_J[3:6, 1] = [0.05, 0.0, 0.01]


def pinch(kp=None) -> GraspProblem:
    return GraspProblem(_PINCH_P, _PINCH_N, _PINCH_J, np.zeros(3), -10.0 * np.ones(2),
                        10.0 * np.ones(2), K, MU, joint_stiffness_nm_per_rad=kp)


def _synthetic(n=8, seed=3):
    rng = np.random.default_rng(seed)
    objs = object_set()
    return [synthetic_grasp(rng, objs[i % len(objs)], kind="power" if i % 2 else "precision")
            for i in range(n)]


G_DIR = np.array([0.0, 0.3, -1.0]) / np.linalg.norm([0.0, 0.3, -1.0])


def model_check(pb: GraspProblem, sol, w: np.ndarray, kp: np.ndarray) -> None:
    """The solution against the model written out here: d_i = dv + dw x r_i - J_i dq, f_n,i =
    k max(n.d_i, 0) along -n_i, |f_t,i| <= mu f_n,i, w + sum [f_i; r_i x f_i] = 0 and the
    commanded torques tau_c = sum_i J_i^T f_i + K_p dq (Eq. 2a)."""
    r = pb.p_contact_hand_m - pb.com_hand_m
    jb = pb.J_hand.reshape(pb.n_contacts, 3, pb.n_joints)
    d = sol.dx[None, :3] + np.cross(sol.dx[None, 3:], r) - np.einsum("iaj,j->ia", jb, sol.dq)
    pen = np.sum(d * pb.n_contact_hand, axis=1)
    f = sol.f_contacts
    f_n = -np.sum(f * pb.n_contact_hand, axis=1)
    np.testing.assert_allclose(f_n, pb.k_n_per_m * np.maximum(pen, 0.0), rtol=1e-6,
                               atol=1e-9 * max(1.0, np.abs(f_n).max()))
    f_t = f + f_n[:, None] * pb.n_contact_hand
    assert np.all(np.linalg.norm(f_t, axis=1) <= pb.mu_contacts * f_n * (1 + 1e-9) + 1e-12)
    res = w + np.concatenate([f.sum(axis=0), np.cross(r, f).sum(axis=0)])
    assert np.abs(res).max() < 1e-7
    tau_c = np.einsum("iaj,ia->j", jb, f) + kp * sol.dq
    np.testing.assert_allclose(sol.tau_nm, tau_c, rtol=1e-9, atol=1e-12)
    assert np.all(sol.tau_nm <= pb.tau_max_nm) and np.all(sol.tau_nm >= pb.tau_min_nm)


def independent_optimum(pb: GraspProblem, w: np.ndarray, kp: float, starts: int = 3,
                        min_engaged: int = 2) -> float:
    """min |J^T f + k_p dq|^2 of the elastic model, written out here (not the project's code):
    d_i = dv + dw x r_i - J_i dq; an engaged contact sticks, f_i = -k d_i with n.d_i >= 0 and
    |d_t| <= mu n.d_i; an open one has n.d_i <= 0 and f_i = 0. Each assignment of engaged /
    open is a smooth program in (dq, dx), solved by SLSQP in mm units; the best feasible
    optimum (exact where sticking contacts suffice: the pinch, mu = 1 against half the
    weight per finger)."""
    n_c, n_j = pb.n_contacts, pb.n_joints
    r = pb.p_contact_hand_m - pb.com_hand_m
    nrm, jb = pb.n_contact_hand, pb.J_hand.reshape(n_c, 3, n_j)
    lim = pb.tau_max_nm

    def springs(x):
        v = x * 1e-3
        dq, dv, dw = v[:n_j], v[n_j:n_j + 3], v[n_j + 3:]
        d = dv[None] + np.cross(dw[None], r) - np.einsum("iaj,j->ia", jb, dq)
        pen = np.sum(d * nrm, axis=1)
        return d, pen, d - pen[:, None] * nrm

    best = np.inf
    for engaged in itertools.product([False, True], repeat=n_c):
        on = np.array(engaged)
        if on.sum() < min_engaged:
            continue

        def forces(x, on=on):
            d, _, _ = springs(x)
            return np.where(on[:, None], -K * d, 0.0)

        def tau_c(x):
            return np.einsum("iaj,ia->j", jb, forces(x)) + kp * x[:n_j] * 1e-3

        def equilibrium_all(x):
            f = forces(x)
            return w + np.concatenate([f.sum(axis=0), np.cross(r, f).sum(axis=0)])

        # rows that no displacement moves (the pinch's torque about the line through its two
        # points) are dropped from SLSQP's equality block (they would make it singular) and
        # checked below; the rows are affine in x, so the gradient test is exact
        x_a, x_b = np.zeros(n_j + 6), np.arange(1.0, n_j + 7.0)
        rows = np.array([equilibrium_all(x_a + 1e-3 * np.eye(n_j + 6)[m]) - equilibrium_all(x_a)
                         for m in range(n_j + 6)])
        live = np.abs(rows).max(axis=0) > 0.0
        assert np.all(np.abs(equilibrium_all(x_b) - equilibrium_all(x_a))[~live] == 0.0)

        def equilibrium(x, live=live):
            return equilibrium_all(x)[live]

        def inequalities(x, on=on):
            _, pen, tang = springs(x)
            cone = MU**2 * pen**2 - np.sum(tang**2, axis=1)
            t = tau_c(x)
            return np.concatenate([pen[on] * 1e3, cone[on] * 1e6, -pen[~on] * 1e3,
                                   lim - t, t + lim])

        cons = [{"type": "eq", "fun": equilibrium}, {"type": "ineq", "fun": inequalities}]
        for x0 in np.random.default_rng(0).normal(size=(starts, n_j + 6)):
            res = scipy.optimize.minimize(lambda x: float(np.sum(tau_c(x) ** 2)), x0,
                                          constraints=cons, method="SLSQP",
                                          options={"maxiter": 500, "ftol": 1e-16})
            x = res.x
            if np.abs(equilibrium_all(x)).max() < 1e-7 and inequalities(x).min() > -1e-6:
                best = min(best, float(np.sum(tau_c(x) ** 2)))
    return best


def _solve(pb, w, seed=0, **kw):
    return solver.solve(pb, w, np.random.default_rng(seed), **kw)


# --- None is the paper's model ------------------------------------------------------------


def test_none_is_the_papers_model_bit_for_bit():
    for i, pb in enumerate(_synthetic(4)):
        assert pb.joint_stiffness_nm_per_rad is None and not pb.has_joint_stiffness
        same = pb.with_joint_stiffness(None)
        w = gravity_wrench(1.0 + i, G_DIR)
        a, b = _solve(pb, w, i), _solve(same, w, i)
        assert a.status == b.status
        np.testing.assert_array_equal(a.tau_nm, b.tau_nm)
        np.testing.assert_array_equal(a.dq, b.dq)
        assert a.certified_optimal == b.certified_optimal
        f = np.random.default_rng(i).normal(size=(3, pb.n_contacts, 3))
        dq = np.random.default_rng(i + 1).normal(size=(3, pb.n_joints))
        np.testing.assert_array_equal(commanded_torques(pb, f, dq), joint_torques(pb, f))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), np.ones(11),
                                 np.ones((12, 1)), "stiff", [1.0] * 11 + [0.0]])
def test_bad_joint_stiffness_is_rejected(bad):
    pb = _synthetic(1)[0]
    with pytest.raises(ValueError, match="joint_stiffness_nm_per_rad"):
        pb.with_joint_stiffness(bad)


def test_scalar_is_the_same_value_per_joint_and_read_only():
    pb = _synthetic(1)[0]
    a = pb.with_joint_stiffness(5.0)
    b = pb.with_joint_stiffness(np.full(pb.n_joints, 5.0))
    np.testing.assert_array_equal(a.joint_stiffness_nm_per_rad, b.joint_stiffness_nm_per_rad)
    with pytest.raises(ValueError):
        a.joint_stiffness_nm_per_rad[0] = 1.0
    w = gravity_wrench(1.0, G_DIR)
    sa, sb = _solve(a, w), _solve(b, w)
    np.testing.assert_array_equal(sa.tau_nm, sb.tau_nm)


# --- the model and its optimum ---------------------------------------------------------------


@pytest.mark.parametrize("kp", [0.5, 5.0, 20.0])
def test_pinch_optimum_matches_an_independent_computation(kp):
    w = gravity_wrench(1.0, [0.0, 0.0, -1.0])
    pb = pinch(kp)
    sol = _solve(pb, w)
    assert sol.status == "optimal" and not sol.certified_optimal
    model_check(pb, sol, w, np.full(2, kp))
    ref = independent_optimum(pb, w, kp, min_engaged=2)
    assert np.isfinite(ref)
    assert sol.objective == pytest.approx(ref, rel=1e-4)
    # K_p dq costs torque here: more than the paper's optimum, by about k_p f_n / (k r^2)
    plain = _solve(pinch(), w)
    assert plain.certified_optimal
    assert independent_optimum(pinch(), w, 0.0, min_engaged=2) == pytest.approx(
        plain.objective, rel=1e-4)
    assert sol.objective > plain.objective * (1.0 + 0.1 * kp / 5.0)


@pytest.mark.parametrize("kp", [0.05, 5.0])
def test_controller_springs_hold_the_tray_with_zero_command(kp):
    """The tray's points move with the joint but not rigidly: a joint displaced against the load
    unloads the centre point, and its spring K_p dq then balances J^T f, so the commanded
    torque can be 0 (the model written out checks that point; 0 is the global optimum)."""
    w = gravity_wrench(1.0, [0.0, 0.0, -1.0])
    pb = tray(kp)
    sol = _solve(pb, w)
    assert sol.status == "optimal"
    model_check(pb, sol, w, np.array([kp]))
    assert np.abs(sol.tau_nm).max() < 1e-9
    assert sol.dq[0] < 0.0   # the joint pushed back by the load
    jtf = np.einsum("iaj,ia->j", pb.J_hand.reshape(5, 3, 1), sol.f_contacts)
    np.testing.assert_allclose(jtf, -kp * sol.dq, rtol=1e-6, atol=1e-12)
    assert jtf[0] > 0.01   # the contacts load the joint: the controller's spring holds it


def test_solutions_satisfy_the_model_written_out_on_synthetic_grasps():
    n_checked = 0
    for i, pb in enumerate(_synthetic(8)):
        kp = np.random.default_rng(i).uniform(1.0, 8.0, pb.n_joints)
        pk = pb.with_joint_stiffness(kp)
        w = gravity_wrench(1.0 + 0.5 * i, G_DIR)
        sol = _solve(pk, w, i)
        if sol.status != "optimal":
            continue
        n_checked += 1
        assert not sol.certified_optimal
        model_check(pk, sol, w, kp)
        # its (dq, dx) as a point of the same problem: the same torques (verify_point)
        ver = solver.verify_point(pk, sol.dq, sol.dx, w, tol_n=1e-8)
        assert ver is not None
        np.testing.assert_allclose(ver.tau_nm, sol.tau_nm, rtol=1e-9, atol=1e-12)
    assert n_checked >= 5


def test_homogeneity_holds_with_joint_stiffness():
    """Eq. (5a): (s dq, s dx) holds s w with commanded torques s tau_c (K_p dq is linear)."""
    pb = _synthetic(2)[1].with_joint_stiffness(5.0)
    w = gravity_wrench(1.0, G_DIR)
    sol = _solve(pb, w)
    assert sol.status == "optimal"
    for s in (0.1, 3.0):
        ver = solver.verify_point(pb.with_limits(), s * sol.dq, s * sol.dx, s * w,
                                  tol_n=1e-8 * max(1.0, s))
        assert ver is not None
        np.testing.assert_allclose(ver.tau_nm, s * sol.tau_nm, rtol=1e-9, atol=1e-12)


def test_rigid_optimum_is_no_bound_with_joint_stiffness():
    """K_p dq can cancel part of J^T f: on this synthetic grasp the solver's commanded torques
    go below the rigid optimum of ||J^T f||, so nothing is certified with K_p."""
    pb = _synthetic(6)[5]
    w = gravity_wrench(2.0, G_DIR)
    sol = _solve(pb.with_joint_stiffness(1e-3), w, normalize=True)
    assert sol.status == "optimal" and not sol.certified_optimal
    assert sol.objective < sol.convex_objective
    assert not np.isnan(sol.optimality_ratio) and sol.optimality_ratio < 1.0


def test_small_joint_stiffness_tends_to_the_papers_solution():
    """As k_p -> 0 the commanded torques tend to the paper's (certified, so unique) optimum."""
    n_checked = 0
    for i, pb in enumerate(_synthetic(8)):
        w = gravity_wrench(1.0 + 0.5 * i, G_DIR)
        plain = _solve(pb, w, i)
        if not plain.certified_optimal:   # a unique optimum to tend to
            continue
        errs = []
        for kp in (1e-4, 1e-6, 1e-8):
            sol = _solve(pb.with_joint_stiffness(kp), w, i)
            assert sol.status == "optimal"
            errs.append(np.linalg.norm(sol.tau_nm - plain.tau_nm)
                        / np.linalg.norm(plain.tau_nm))
        # slowly: the paper's displacements are free and large, K_p dq exploits them first
        assert errs[-1] < 1e-3
        assert errs[-1] < errs[0]
        n_checked += 1
    assert n_checked >= 3


def test_mode_socp_with_joint_stiffness_is_exact_in_its_mode():
    """convex.mode_socp_duals' torques are the commanded ones of its (dq, dx)."""
    from tmd_torque.optimizer import convex

    pb = tray(0.5)
    w = gravity_wrench(1.0, [0.0, 0.0, -1.0])
    modes = np.full(pb.n_contacts, convex.MODE_STICK)
    ms = convex.mode_socp_duals(pb, w, modes)
    assert ms is not None
    ver = solver.verify_point(pb, ms.dq, ms.dx, w, tol_n=1e-7)
    assert ver is not None
    assert ver.objective == pytest.approx(ms.objective, rel=1e-6)


# --- the options ---------------------------------------------------------------------------


def test_problem_from_grasp_passes_the_joint_stiffness():
    from pathlib import Path

    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object

    grasps = load_grasps(Path(__file__).parent / "data" / "grasps_box.json")
    kin = HandKinematics()
    obj = load_object(grasps[0].object_spec)
    plain, g_dir = problem_from_grasp(grasps[0], obj, kin)
    assert plain.joint_stiffness_nm_per_rad is None
    stiff, g_dir2 = problem_from_grasp(grasps[0], obj, kin, joint_stiffness_nm_per_rad=5.0)
    np.testing.assert_array_equal(stiff.joint_stiffness_nm_per_rad, np.full(12, 5.0))
    np.testing.assert_array_equal(stiff.J_hand, plain.J_hand)
    np.testing.assert_array_equal(g_dir, g_dir2)
    with pytest.raises(ValueError, match="joint_stiffness_nm_per_rad"):
        problem_from_grasp(grasps[0], obj, kin, joint_stiffness_nm_per_rad=-5.0)


def test_label_config_records_the_joint_stiffness_only_when_set():
    from tmd_torque.data.labels import LabelConfig

    assert "joint_stiffness_nm_per_rad" not in LabelConfig().to_dict()
    cfg = LabelConfig(joint_stiffness_nm_per_rad=5.0)
    assert cfg.to_dict()["joint_stiffness_nm_per_rad"] == 5.0
    assert LabelConfig.from_dict(cfg.to_dict()) == cfg
    for bad in (0.0, -1.0, float("nan"), float("inf"), True, "5"):
        with pytest.raises(ValueError, match="joint_stiffness_nm_per_rad"):
            LabelConfig(joint_stiffness_nm_per_rad=bad)


def test_kp_sources_take_k_p_from_the_evaluations_settings():
    from dataclasses import replace

    from tmd_torque.grasps.contacts import DEFAULT_GAP_WINDOW_M
    from tmd_torque.sim.settings import SimSettings
    from tmd_torque.torques import get_torque_source
    from tmd_torque.torques.optimizer import OptimizerTorques

    src = get_torque_source("optimizer_kp")
    assert src.gap_window_m is None and src.contacts == "model"
    # no k_p before the evaluation names its own: planning then refuses, never guesses
    assert src.joint_stiffness_nm_per_rad is None
    with pytest.raises(ValueError, match="set_sim_settings"):
        src.problem_grasp(_box_grasp(), None)
    src.set_sim_settings(SimSettings())
    assert src.joint_stiffness_nm_per_rad == SimSettings().k_p_nm_per_rad
    src.set_sim_settings(replace(SimSettings(), k_p_nm_per_rad=3.5))
    assert src.joint_stiffness_nm_per_rad == 3.5
    gap = get_torque_source("optimizer_gap_kp")
    gap.set_sim_settings(SimSettings())
    assert gap.gap_window_m == DEFAULT_GAP_WINDOW_M and gap.joint_stiffness_nm_per_rad == 5.0
    assert get_torque_source("optimizer_gap_w1_kp").gap_window_m == pytest.approx(1e-3)
    assert get_torque_source("optimizer_gap_w1").joint_stiffness_nm_per_rad is None
    assert get_torque_source("optimizer").joint_stiffness_nm_per_rad is None
    with pytest.raises(ValueError, match="joint_stiffness_nm_per_rad"):
        OptimizerTorques(joint_stiffness_nm_per_rad=0.0)


def test_the_evaluation_hands_its_settings_to_the_kp_source(monkeypatch):
    """``sim.evaluate.evaluate_grasp`` calls ``set_sim_settings`` with its own settings before
    the source plans (stand-ins for the closing, the simulation and the source)."""
    from dataclasses import replace
    from types import SimpleNamespace

    from tmd_torque.sim import evaluate, protocol
    from tmd_torque.sim.settings import SimSettings

    seen = []

    class Source:
        def set_sim_settings(self, settings):
            seen.append(("settings", settings.k_p_nm_per_rad))

        def __call__(self, closed, f_g):
            seen.append(("call", f_g))
            return np.zeros(12)

    hold = SimpleNamespace(broke=False, translation_mm=0.0, rotation_deg=0.0, max_drop_mm=0.0)
    sim = SimpleNamespace(apply_torques=lambda tau: (tau, tau), hold=lambda f: hold,
                          warnings=[])
    closed = SimpleNamespace(contacts=[], summary=lambda: {})
    fm = SimpleNamespace(f_g_max_n=2.0, message="")
    bounded = SimpleNamespace(sim=sim, closed=closed, problem=SimpleNamespace(n_contacts=3),
                              fg_max=fm, f_g_n=1.0)
    monkeypatch.setattr(protocol, "close_and_bound", lambda *a, **k: bounded)
    grasp = _box_grasp()
    cfg = evaluate.EvalConfig(methods=("optimizer_kp",),
                              settings=replace(SimSettings(), k_p_nm_per_rad=4.0))
    rec = evaluate.evaluate_grasp(grasp, None, 0, cfg, {"optimizer_kp": Source()})
    assert seen[:2] == [("settings", 4.0), ("call", 1.0)]
    assert rec["methods"]["optimizer_kp"]["broke_at_f_g"] is False


def _box_grasp():
    from pathlib import Path

    from tmd_torque.grasps.format import load_grasps

    return load_grasps(Path(__file__).parent / "data" / "grasps_box.json")[0]


def test_data_generate_flag_sets_the_label_config(monkeypatch):
    import argparse

    from tmd_torque.data import cli, generate

    seen = {}

    def fake_generate(out, objects, seed, *, config, **kw):
        seen["config"] = config
        return {}

    monkeypatch.setattr(generate, "generate", fake_generate)
    monkeypatch.setattr(generate, "card", lambda doc: {})
    ap = argparse.ArgumentParser()
    cli.add_parser(ap.add_subparsers(dest="command"))
    base = ["data", "generate", "--out", "/nonexistent/ds", "--objects", "80"]
    assert cli._cmd_generate(ap.parse_args(base + ["--joint-stiffness", "5"])) == 0
    assert seen["config"].joint_stiffness_nm_per_rad == 5.0
    assert cli._cmd_generate(ap.parse_args(base)) == 0
    assert seen["config"].joint_stiffness_nm_per_rad is None
    with pytest.raises(ValueError, match="joint_stiffness_nm_per_rad"):
        cli._cmd_generate(ap.parse_args(base + ["--joint-stiffness", "-5"]))
