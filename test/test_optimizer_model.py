"""Elastic contact model (Eqs. 1-5) against independent per-contact computations."""

import numpy as np
import pytest
from optimizer_reference import reference_forces

from tmd_torque.optimizer import model as M
from tmd_torque.optimizer.synthetic import object_set, synthetic_grasp


def one_contact(mu=0.5, k=1000.0):
    """A single contact at (0, 0, 0.05) with outward normal +z; the hand point moves as dq."""
    p = np.array([[0.0, 0.0, 0.05]])
    n = np.array([[0.0, 0.0, 1.0]])
    J = np.hstack([np.eye(3), np.zeros((3, 1))])     # dq[0:3] moves the finger point
    return M.GraspProblem(p, n, J, np.zeros(3), -np.ones(4), np.ones(4), k, mu)


def test_push_pull_slide_signs():
    pb = one_contact()
    dx = np.zeros(6)
    # finger moves 1 mm INTO the object (along -n): force on the object along -n, k * 1 mm
    st = M.contact_forces(pb, M.displacements(pb, np.array([0, 0, -1e-3, 0]), dx))
    assert st.in_contact[0, 0] and not st.sliding[0, 0]
    np.testing.assert_allclose(st.f_n[0, 0], [0, 0, -1.0], atol=1e-12)
    # pulling away: no force
    st = M.contact_forces(pb, M.displacements(pb, np.array([0, 0, 1e-3, 0]), dx))
    assert not st.in_contact[0, 0]
    np.testing.assert_array_equal(st.f_n[0, 0], 0.0)
    # small tangential motion sticks: f = -k d (finger moves +x, object point lags: d_x < 0)
    st = M.contact_forces(pb, M.displacements(pb, np.array([1e-4, 0, -1e-3, 0]), dx))
    assert not st.sliding[0, 0]
    np.testing.assert_allclose(st.f_n[0, 0], [0.1, 0, -1.0], atol=1e-12)
    # large tangential motion slides: |f_t| = mu f_n, along the finger's motion
    st = M.contact_forces(pb, M.displacements(pb, np.array([5e-3, 0, -1e-3, 0]), dx))
    assert st.sliding[0, 0]
    np.testing.assert_allclose(st.f_n[0, 0], [0.5, 0, -1.0], atol=1e-12)


def rand_problem(seed, n_c=7, mu=0.6):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(n_c, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return M.GraspProblem(rng.normal(scale=0.05, size=(n_c, 3)), n,
                          rng.normal(scale=0.05, size=(3 * n_c, 5)), rng.normal(scale=0.01, size=3),
                          -np.ones(5), np.ones(5), 800.0, mu), rng


def test_forces_wrench_torques_match_reference():
    pb, rng = rand_problem(0)
    dq = rng.normal(scale=0.02, size=(6, 5))
    dx = rng.normal(scale=0.002, size=(6, 6))
    st = M.contact_forces(pb, M.displacements(pb, dq, dx))
    for b in range(6):
        f_ref = reference_forces(pb, dq[b], dx[b])
        np.testing.assert_allclose(st.f_n[b], f_ref, atol=1e-12)
        r = pb.p_contact_hand_m - pb.com_hand_m
        wrench_ref = np.concatenate([f_ref.sum(0), np.cross(r, f_ref).sum(0)])
        np.testing.assert_allclose(M.object_wrench(pb, st.f_n[b:b + 1])[0], wrench_ref,
                                   atol=1e-12)
        tau = M.joint_torques(pb, st.f_n[b:b + 1])[0]
        # virtual work: tau . dq' = f . (J dq') for any dq'
        dqp = rng.normal(size=5)
        assert tau @ dqp == pytest.approx(f_ref.ravel() @ (pb.J_hand @ dqp), abs=1e-12)
    assert st.in_contact.any() and (~st.in_contact).any() and st.sliding.any()


def test_homogeneity():
    pb, rng = rand_problem(1)
    d = rng.normal(scale=1e-3, size=(4, pb.n_contacts, 3))
    f1 = M.contact_forces(pb, d).f_n
    f3 = M.contact_forces(pb, 3.0 * d).f_n
    np.testing.assert_allclose(f3, 3.0 * f1, atol=1e-12)


def test_force_and_residual_jacobians_by_finite_differences():
    pb, rng = rand_problem(2)
    d = rng.normal(scale=1e-3, size=(1, pb.n_contacts, 3))
    st = M.contact_forces(pb, d, jacobian=True)
    h = 1e-9
    for i in range(pb.n_contacts):
        num = np.zeros((3, 3))
        for c in range(3):
            dp, dm = d.copy(), d.copy()
            dp[0, i, c] += h
            dm[0, i, c] -= h
            num[:, c] = (M.contact_forces(pb, dp).f_n[0, i] - M.contact_forces(pb, dm).f_n[0, i])
        np.testing.assert_allclose(st.dfdd[0, i], num / (2 * h), atol=1e-3)
    dq = rng.normal(scale=0.02, size=(1, 5))
    dx = rng.normal(scale=0.002, size=(1, 6))
    w = np.zeros(6)
    st = M.contact_forces(pb, M.displacements(pb, dq, dx), jacobian=True)
    jac = M.residual_jacobian_dx(pb, st.dfdd)[0]
    jq = M.residual_jacobian_dq(pb, st.dfdd)[0]

    def resid(dq_, dx_):
        return M.equilibrium_residual(pb, M.contact_forces(pb, M.displacements(pb, dq_, dx_)).f_n,
                                      w)[0]

    for c in range(6):
        e = np.zeros(6)
        e[c] = 1e-9
        num = (resid(dq, dx + e) - resid(dq, dx - e)) / 2e-9
        np.testing.assert_allclose(jac[:, c], num, rtol=1e-4, atol=1e-3)
    for c in range(5):
        e = np.zeros(5)
        e[c] = 1e-9
        num = (resid(dq + e, dx) - resid(dq - e, dx)) / 2e-9
        np.testing.assert_allclose(jq[:, c], num, rtol=1e-4, atol=1e-3)


def test_problem_validation():
    good = one_contact()
    args = dict(p_contact_hand_m=good.p_contact_hand_m, n_contact_hand=good.n_contact_hand,
                J_hand=good.J_hand, com_hand_m=good.com_hand_m, tau_min_nm=good.tau_min_nm,
                tau_max_nm=good.tau_max_nm)
    bad = [dict(p_contact_hand_m=np.array([[np.nan, 0, 0]])),
           dict(n_contact_hand=np.array([[0.0, 0.0, 2.0]])),
           dict(J_hand=np.zeros((4, 4))),
           dict(com_hand_m=np.zeros(2)),
           dict(tau_min_nm=np.zeros(4)),
           dict(tau_max_nm=-np.ones(4)),
           dict(k_n_per_m=0.0), dict(mu=-0.1)]
    for change in bad:
        with pytest.raises(ValueError):
            M.GraspProblem(**{**args, **change})
    assert good.p_contact_hand_m.flags.writeable is False
    with pytest.raises(ValueError):
        M.gravity_wrench(-1.0, [0, 0, -1])
    with pytest.raises(ValueError):
        M.gravity_wrench(1.0, [0, 0, 0])
    np.testing.assert_allclose(M.gravity_wrench(2.0, [0, 0, -3]), [0, 0, -2, 0, 0, 0])


def test_synthetic_fingers_push_into_the_object():
    rng = np.random.default_rng(3)
    pb = synthetic_grasp(rng, object_set()[1], "power", n_contacts=20)
    flex = [1, 2, 4, 5, 7, 8, 10, 11]
    for i in range(pb.n_contacts):
        block = pb.J_blocks[i]
        if np.abs(block).max() == 0:
            continue   # palm contact
        # positive flexion moves the hand point into the object: n . (J e_j) <= 0
        assert np.all(pb.n_contact_hand[i] @ block[:, flex] <= 1e-12)


def with_mu(pb, mu):
    return M.GraspProblem(pb.p_contact_hand_m, pb.n_contact_hand, pb.J_hand, pb.com_hand_m,
                          pb.tau_min_nm, pb.tau_max_nm, pb.k_n_per_m, mu)


def test_per_contact_friction_forces_and_jacobian():
    pb, rng = rand_problem(4)
    mu = rng.uniform(0.05, 1.0, pb.n_contacts)
    pv = with_mu(pb, mu)
    np.testing.assert_array_equal(pv.mu_contacts, mu)
    dq = rng.normal(scale=0.02, size=(8, 5))
    dx = rng.normal(scale=0.002, size=(8, 6))
    st = M.contact_forces(pv, M.displacements(pv, dq, dx))
    for b in range(8):
        np.testing.assert_allclose(st.f_n[b], reference_forces(pv, dq[b], dx[b]), atol=1e-12)
    # displacements d = a n + t, |t| = r mu_i a: contact i sticks iff r < 1 with ITS mu_i
    n = pv.n_contact_hand
    ratio = rng.uniform(0.0, 2.0, (6, pv.n_contacts))
    t = rng.normal(size=(6, pv.n_contacts, 3))
    t -= np.einsum("bnk,nk->bn", t, n)[..., None] * n
    t /= np.linalg.norm(t, axis=2, keepdims=True)
    a = 1e-3
    d = a * n[None] + (ratio * mu * a)[..., None] * t
    st = M.contact_forces(pv, d)
    assert np.all(st.in_contact)
    np.testing.assert_array_equal(st.sliding, ratio > 1.0)
    fn = -np.einsum("bnk,nk->bn", st.f_n, n)
    ft = np.linalg.norm(st.f_n + fn[..., None] * n, axis=2)
    np.testing.assert_allclose(fn, pv.k_n_per_m * a, rtol=1e-12)
    np.testing.assert_allclose(ft, pv.k_n_per_m * a * mu * np.minimum(ratio, 1.0), rtol=1e-9)
    # a uniform vector is the scalar
    ps, pu = with_mu(pb, 0.4), with_mu(pb, np.full(pb.n_contacts, 0.4))
    d = M.displacements(ps, dq, dx)
    np.testing.assert_array_equal(M.contact_forces(ps, d).f_n, M.contact_forces(pu, d).f_n)
    # Jacobian by central differences with per-contact mu
    d1 = rng.normal(scale=1e-3, size=(1, pv.n_contacts, 3))
    jac = M.contact_forces(pv, d1, jacobian=True).dfdd[0]
    h = 1e-9
    for i in range(pv.n_contacts):
        for c in range(3):
            dp, dm = d1.copy(), d1.copy()
            dp[0, i, c] += h
            dm[0, i, c] -= h
            num = (M.contact_forces(pv, dp).f_n[0, i] - M.contact_forces(pv, dm).f_n[0, i])
            np.testing.assert_allclose(jac[i][:, c], num / (2 * h), atol=1e-3)


def test_per_contact_friction_validation():
    pb, _ = rand_problem(5)
    for bad in (np.full(pb.n_contacts + 1, 0.5), np.full((pb.n_contacts, 1), 0.5),
                np.r_[np.full(pb.n_contacts - 1, 0.5), -0.1],
                np.r_[np.full(pb.n_contacts - 1, 0.5), np.nan], "abc"):
        with pytest.raises(ValueError):
            with_mu(pb, bad)
    mu = np.full(pb.n_contacts, 0.3)
    pv = with_mu(pb, mu)
    mu[0] = 0.9                      # the problem keeps its own read-only copy
    assert pv.mu_contacts[0] == 0.3 and not pv.mu.flags.writeable
