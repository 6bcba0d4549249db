"""The compiled solver kernels (``tmd_torque.optimizer.kernels``) against the numpy formulation.

Each kernel is compared with the numpy expressions it replaces (``model.contact_forces_reference``,
``solver.polish_eval_numpy``, ``scipy.optimize.minimize``, ``np.einsum(optimize=True)``), on
random and on degenerate inputs (contact exactly at the boundary, pure normal pushes, mu = 0),
without and with contact gaps (Eq. 3a), and the whole solver on both implementations must give
the same solutions.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tmd_torque.optimizer import kernels, model, solver
from tmd_torque.optimizer.convex import solve_convex
from tmd_torque.optimizer.model import gravity_wrench
from tmd_torque.optimizer.synthetic import object_set, synthetic_grasp


def _problems(n=8, seed=3, gaps=False, kp=False):
    """Synthetic grasps; ``gaps``: every other contact gets a gap U(0, 1 mm) (Eq. 3a);
    ``kp``: joint stiffness K_p ~ U(1, 8) N m/rad per joint (Eq. 2a)."""
    rng = np.random.default_rng(seed)
    objs = object_set()
    out = []
    for i in range(n):
        kind = "power" if i % 2 else "precision"
        pb = synthetic_grasp(rng, objs[i % len(objs)], kind=kind)
        if gaps:
            g = rng.uniform(0.0, 1e-3, pb.n_contacts)
            g[::2] = 0.0
            pb = pb.with_gaps(g)
        if kp:
            pb = pb.with_joint_stiffness(rng.uniform(1.0, 8.0, pb.n_joints))
        out.append(pb)
    return out


def _check_state(a, b):
    np.testing.assert_array_equal(a.in_contact, b.in_contact)
    np.testing.assert_array_equal(a.sliding, b.sliding)
    np.testing.assert_allclose(a.penetration_m, b.penetration_m, rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(a.f_n, b.f_n, rtol=1e-13, atol=1e-13)
    if a.dfdd is not None:
        np.testing.assert_allclose(a.dfdd, b.dfdd, rtol=1e-13, atol=1e-9)


@pytest.mark.parametrize("gaps", [False, True])
def test_contact_forces_match_numpy_on_random_displacements(gaps):
    rng = np.random.default_rng(0)
    for pb in _problems(gaps=gaps):
        d = rng.normal(scale=1e-3, size=(9, pb.n_contacts, 3))
        for jac in (False, True):
            new = model.contact_forces(pb, d, jacobian=jac)
            ref = model.contact_forces_reference(pb, d, jacobian=jac)
            _check_state(new, ref)
            assert (new.dfdd is None) == (not jac)
        # a mix of all three modes is exercised
        st = model.contact_forces(pb, d)
        assert st.in_contact.any() and (~st.in_contact).any() and st.sliding.any()


def test_contact_forces_degenerate_cases_match_the_equations():
    pb = _problems(1)[0]
    n = pb.n_contact_hand
    mu = pb.mu_contacts
    t1 = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    delta = 1e-3
    cases = {
        # delta = n . d > 0 is penetration (n the outward normal, Eq. 4)
        "pure_push": delta * n,                              # into the object: stick, t = 0
        "pure_pull": -delta * n,                             # open
        "tangent_only": 1e-3 * t1,                           # delta = 0: open
        "cone_boundary": delta * n + mu[:, None] * delta * t1,  # t = mu delta: stick
        "outside_cone": delta * n + 3.0 * (mu[:, None] + 0.1) * delta * t1,  # slide
    }
    for name, d in cases.items():
        d = d[None]
        new = model.contact_forces(pb, d, jacobian=True)
        ref = model.contact_forces_reference(pb, d, jacobian=True)
        _check_state(new, ref)
        if name in ("pure_pull", "tangent_only"):
            assert not new.in_contact.any() and np.all(new.f_n == 0.0)
        if name == "pure_push":
            np.testing.assert_allclose(new.f_n[0], -pb.k_n_per_m * delta * n, rtol=1e-12)
        if name == "outside_cone":
            assert new.sliding.all()
            # |f_t| = mu f_n on the cone
            f = new.f_n[0]
            fn = -np.sum(f * n, axis=1)
            ft = np.linalg.norm(f + fn[:, None] * n, axis=1)
            np.testing.assert_allclose(ft, mu * fn, rtol=1e-12)
    # mu = 0: every contact slides, forces purely normal
    frictionless = model.GraspProblem(pb.p_contact_hand_m, n, pb.J_hand, pb.com_hand_m,
                                      pb.tau_min_nm, pb.tau_max_nm, pb.k_n_per_m, 0.0)
    d = cases["outside_cone"][None]
    new = model.contact_forces(frictionless, d, jacobian=True)
    _check_state(new, model.contact_forces_reference(frictionless, d, jacobian=True))
    np.testing.assert_allclose(np.cross(new.f_n[0], n), 0.0, atol=1e-12)


def test_contact_forces_rejects_wrong_shapes():
    pb = _problems(1)[0]
    with pytest.raises(ValueError, match="shape"):
        model.contact_forces(pb, np.zeros((2, pb.n_contacts + 1, 3)))


def test_contact_forces_with_gaps_are_the_law_of_the_deformation():
    """f(d; g) = f(d - g n; 0) (Eq. 3a), both implementations; a push shorter than the gap
    carries nothing, one longer by delta carries k delta."""
    pb = _problems(1)[0]
    n = pb.n_contact_hand
    g = np.linspace(0.0, 2e-3, pb.n_contacts)
    pg = pb.with_gaps(g)
    rng = np.random.default_rng(4)
    d = rng.normal(scale=1e-3, size=(7, pb.n_contacts, 3)) + 1.5e-3 * n[None]
    for jac in (False, True):
        with_gap = model.contact_forces(pg, d, jacobian=jac)
        _check_state(with_gap, model.contact_forces_reference(pg, d, jacobian=jac))
        _check_state(with_gap, model.contact_forces(pb, d - g[None, :, None] * n[None],
                                                    jacobian=jac))
    short = (0.5 * g)[None, :, None] * n[None]
    assert not model.contact_forces(pg, short).in_contact.any()
    long = (g + 1e-4)[None, :, None] * n[None]
    np.testing.assert_allclose(model.contact_forces(pg, long).f_n[0],
                               -pb.k_n_per_m * 1e-4 * n, rtol=1e-9, atol=1e-15)


def _polish_args(pb, w):
    s = solver._scales(pb)
    ws = max(solver._wrench_scale(pb, w), 1e-12)
    a_mat = np.hstack([-pb.J_hand, pb.G.T * s[None, :]])
    conv = ws / pb.k_n_per_m
    return conv, (np.ascontiguousarray(a_mat), np.ascontiguousarray(pb.n_contact_hand),
                  np.ascontiguousarray(pb.gap_m), np.ascontiguousarray(pb.mu_contacts),
                  float(pb.k_n_per_m),
                  np.ascontiguousarray(pb.J_hand), solver._kp_arg(pb),
                  np.ascontiguousarray(pb.G), s,
                  np.asarray(w, dtype=float), float(ws), float(conv))


@pytest.mark.parametrize("gaps,kp", [(False, False), (True, False), (False, True),
                                     (True, True)])
@pytest.mark.parametrize("tau_objective", [True, False])
def test_polish_eval_matches_numpy(tau_objective, gaps, kp):
    rng = np.random.default_rng(1)
    for pb in _problems(gaps=gaps, kp=kp):
        w = gravity_wrench(2.0, [0.1, -0.2, -1.0] / np.linalg.norm([0.1, -0.2, -1.0]))
        conv, args = _polish_args(pb, w)
        for _ in range(10):
            v = rng.normal(scale=1e-3, size=pb.n_joints + 6)
            new = kernels.polish_eval(v, *args, tau_objective)
            ref = solver.polish_eval_numpy(v, *args, tau_objective)
            for a, b in zip(new, ref, strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))
        # the derivatives are those of the values (central differences)
        v = rng.normal(scale=1e-3, size=pb.n_joints + 6)
        _, dobj, _, dres, _, dtau = kernels.polish_eval(v, *args, tau_objective)
        h = 1e-9
        for e in range(0, v.size, 5):
            vp, vm = v.copy(), v.copy()
            vp[e] += h
            vm[e] -= h
            p_, m_ = kernels.polish_eval(vp, *args, tau_objective), kernels.polish_eval(
                vm, *args, tau_objective)
            dz = 2 * h / conv
            np.testing.assert_allclose((p_[0] - m_[0]) / dz, dobj[e], rtol=1e-4,
                                       atol=1e-6 * np.max(np.abs(dobj)))
            np.testing.assert_allclose((p_[4] - m_[4]) / dz, dtau[:, e], rtol=1e-4,
                                       atol=1e-6 * np.max(np.abs(dtau)))
            np.testing.assert_allclose((p_[2] - m_[2]) / dz, dres[:, e], rtol=1e-4,
                                       atol=1e-6 * np.max(np.abs(dres)))


def test_direct_slsqp_gives_the_iterates_of_scipy_minimize():
    g = np.array([0.2, 0.1, -1.0]) / np.linalg.norm([0.2, 0.1, -1.0])
    n_checked = 0
    for pb in _problems(10):
        w = gravity_wrench(1.5, g)
        rigid = solve_convex(pb, w)
        if rigid.status != "optimal":
            continue
        dq0 = solver.warm_start_dq(pb, rigid.f_contacts)
        dx0 = solver.all_stick_dx(pb, dq0[None], w)[0]
        a = solver.polish_slsqp(pb, w, dq0, dx0, direct=True)
        b = solver.polish_slsqp(pb, w, dq0, dx0, direct=False)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        n_checked += 1
    assert n_checked >= 5


def test_einsum_path_cache_gives_einsums_numbers():
    rng = np.random.default_rng(2)
    for pb in _problems(4):
        for b in (1, 5, 12):
            dfdd = rng.normal(size=(b, pb.n_contacts, 3, 3))
            np.testing.assert_array_equal(
                model.residual_jacobian_dx(pb, dfdd),
                np.einsum("iac,bicd,ied->bae", pb.G_blocks, dfdd, pb.G_blocks, optimize=True))
            np.testing.assert_array_equal(
                model.residual_jacobian_dq(pb, dfdd),
                -np.einsum("iac,bicd,idl->bal", pb.G_blocks, dfdd, pb.J_blocks, optimize=True))


@pytest.mark.parametrize("gaps,kp", [(False, False), (True, False), (False, True)])
def test_solver_gives_the_same_solutions_on_both_implementations(gaps, kp):
    g = np.array([0.0, 0.3, -1.0]) / np.linalg.norm([0.0, 0.3, -1.0])
    opts = solver.SolverOptions(max_iter=10)
    n_opt = 0
    for i, pb in enumerate(_problems(6, seed=11, gaps=gaps, kp=kp)):
        w = gravity_wrench(1.0 + i, g)
        new = solver.solve(pb, w, np.random.default_rng(i), opts)
        ref = solver.solve(pb, w, np.random.default_rng(i), replace(opts, reference=True))
        assert new.status == ref.status
        if new.status == "optimal":
            n_opt += 1
            np.testing.assert_allclose(new.tau_nm, ref.tau_nm, rtol=1e-7, atol=1e-9)
            assert new.objective == pytest.approx(ref.objective, rel=1e-7)
            assert new.certified_optimal == ref.certified_optimal
    assert n_opt >= 3



def test_reference_option_runs_no_compiled_kernel(monkeypatch):
    """``SolverOptions(reference=True)`` reaches every kernel call of a solve and of F_g^max:
    with the kernels made to fail, the reference solve still succeeds, the default one fails."""
    from tmd_torque.optimizer.fg_max import fg_max

    pb = _problems(1, seed=5)[0]
    g = np.array([0.0, 0.0, -1.0])
    want = solver.solve(pb, gravity_wrench(1.0, g), np.random.default_rng(0),
                        solver.SolverOptions(max_iter=5))
    want_fm = fg_max(pb, g, np.random.default_rng(0), solver.SolverOptions(max_iter=5),
                     max_solves=3)

    def boom(*args, **kwargs):
        raise AssertionError("compiled kernel called")

    monkeypatch.setattr(kernels, "contact_forces", boom)
    monkeypatch.setattr(kernels, "polish_eval", boom)
    ref_opts = solver.SolverOptions(max_iter=5, reference=True)
    got = solver.solve(pb, gravity_wrench(1.0, g), np.random.default_rng(0), ref_opts)
    assert got.status == want.status
    np.testing.assert_allclose(got.tau_nm, want.tau_nm, rtol=1e-7, atol=1e-9)
    got_fm = fg_max(pb, g, np.random.default_rng(0), ref_opts, max_solves=3)
    assert got_fm.f_g_max_n == pytest.approx(want_fm.f_g_max_n, rel=1e-7)
    with pytest.raises(AssertionError, match="compiled kernel called"):
        solver.solve(pb, gravity_wrench(1.0, g), np.random.default_rng(0),
                     solver.SolverOptions(max_iter=5))
