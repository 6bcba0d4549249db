"""Contact features phi(o, q) (tmd_torque.network.contact_features) against independent
computations, and a network that uses them in training, in every runtime and in the predictor."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tmd_torque.hand.contact_points import potential_contact_points
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.network.contact_features import (
    PROXIMITY_M,
    ContactFeaturizer,
    features_for_grids,
    sample_points,
)
from tmd_torque.network.model import CONFIGS, N_CONTACT, N_LINKS, NetConfig, TorqueNet, make_x
from tmd_torque.perception.sdf_grid import DEFAULT_GRID

T = DEFAULT_GRID.truncation_m
CENTRE = np.array([0.01, 0.0, 0.26])
RADIUS = 0.05


def _sphere_grid() -> np.ndarray:
    """Normalised grid d / T of a sphere (analytic distance at the voxel centres)."""
    d = np.linalg.norm(DEFAULT_GRID.voxel_centres_m() - CENTRE, axis=-1) - RADIUS
    return (np.clip(d, -T, T) / T).astype(np.float32)


def test_width_matches_the_hands_point_set():
    cp = potential_contact_points()
    assert N_CONTACT == 5 * len(cp) + (19 + 36) * len(cp.link_names)
    assert N_LINKS == len(cp.link_names)
    assert ContactFeaturizer().dim == N_CONTACT


def test_per_link_block_against_a_loop_over_points():
    """psi_l (module docstring) recomputed point by point with each point's own Jacobian
    (HandKinematics.contact_jacobian of that point alone), float64 loops."""
    from tmd_torque.network.contact_features import LEVER_SCALE_M, N_PER_LINK, POSITION_SCALE_M

    f, kin = ContactFeaturizer(), HandKinematics()
    grid = _sphere_grid()
    q = np.full(12, 0.45)
    phi = f(grid, q)
    P, L = f.n_points, f.n_links
    per = phi[:5 * P].reshape(P, 5).astype(np.float64)
    psi = phi[5 * P:5 * P + N_PER_LINK * L].reshape(L, N_PER_LINK)
    p = kin.contact_points_hand(q)[0]
    li = kin.contact_points.link_index
    assert (per[:, 1] > 0).sum() > 5          # the sphere is near some links at this q
    c = np.asarray(DEFAULT_GRID.centre_hand_m)
    for link in range(L):
        W, t, pos, nrm = 0.0, np.zeros(12), np.zeros(3), np.zeros(3)
        for i in np.flatnonzero(li == link):
            w = per[i, 1]
            if w <= 0:
                continue
            n = per[i, 2:] / w
            J = kin.contact_jacobian(q, np.array([i]))
            W += w
            t += w * (J.T @ (-n))
            pos += w * (p[i] - c)
            nrm += w * n
        den = max(W, 1.0)
        np.testing.assert_allclose(psi[link, 0], np.log1p(W), atol=1e-5)
        np.testing.assert_allclose(psi[link, 1:13], t / (den * LEVER_SCALE_M), atol=1e-4)
        np.testing.assert_allclose(psi[link, 13:16], pos / (den * POSITION_SCALE_M), atol=1e-5)
        np.testing.assert_allclose(psi[link, 16:19], nrm / den, atol=1e-5)
    assert np.abs(psi[:, 1:13]).max() > 0.05


def test_sphere_distance_normal_and_proximity_against_the_analytic_field():
    """Points on rays from the sphere's centre at 1..20 mm from its surface: d equals the
    analytic distance within a fraction of a voxel's curvature error, n the radial direction,
    w = 1 - dist / delta."""
    rng = np.random.default_rng(0)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    dist = rng.uniform(-0.004, 0.02, 200)
    p = CENTRE + (RADIUS + dist)[:, None] * u
    phi = sample_points(_sphere_grid(), p)
    assert phi.shape == (200, 5) and phi.dtype == np.float32
    np.testing.assert_allclose(phi[:, 0] * T, dist, atol=4e-4)   # trilinear on a 5 mm grid
    w_want = np.clip(1 - np.maximum(dist, 0) / PROXIMITY_M, 0, 1)
    np.testing.assert_allclose(phi[:, 1], w_want, atol=0.05)
    near = w_want > 0.2
    n = phi[near, 2:] / phi[near, 1:2]
    cos = np.sum(n * u[near], axis=1)
    assert cos.min() > 0.99
    # far outside (saturated field): no proximity, no normal
    far = sample_points(_sphere_grid(), CENTRE + np.array([[0.0, 0.0, RADIUS + 0.05]]))
    np.testing.assert_allclose(far[0], [1, 0, 0, 0, 0], atol=1e-6)


def test_points_outside_the_grid_are_far_and_bad_input_is_refused():
    lo, hi = DEFAULT_GRID.bounds_m()
    p = np.array([lo - 0.01, hi + 0.01, CENTRE])
    phi = sample_points(_sphere_grid(), p)
    np.testing.assert_array_equal(phi[:2], [[1, 0, 0, 0, 0]] * 2)
    assert phi[2, 0] == pytest.approx(-1.0)                       # the centre: deep inside
    with pytest.raises(ValueError, match="shape"):
        sample_points(np.zeros((40, 48, 48), np.float32), p)
    with pytest.raises(ValueError, match="points"):
        sample_points(_sphere_grid(), p[:, :2])
    f = ContactFeaturizer()
    for bad in (np.zeros(11), np.full(12, np.nan)):
        with pytest.raises(ValueError, match="12 finite"):
            f(_sphere_grid(), bad)


def test_featurizer_places_the_points_by_forward_kinematics():
    """phi at q equals the samples at HandKinematics' contact points; another q another phi;
    features_for_grids (stored uint8 codes) equals the featurizer on the decoded grids."""
    kin, f = HandKinematics(), ContactFeaturizer()
    grid = _sphere_grid()
    rng = np.random.default_rng(1)
    q = rng.uniform(0.0, 0.6, (3, 12))
    for qk in q:
        want = sample_points(grid, kin.contact_points_hand(qk)[0]).reshape(-1)
        np.testing.assert_allclose(f(grid, qk)[:5 * f.n_points], want, atol=2e-6)
    assert not np.allclose(f(grid, q[0]), f(grid, q[1]))
    codes = np.round((grid + 1.0) * 127.5).astype(np.uint8)
    decoded = codes.astype(np.float32) / 127.5 - 1.0
    got = features_for_grids(np.stack([codes, codes]), q[:2])
    assert got.dtype == np.float16 and got.shape == (2, N_CONTACT)
    for k in range(2):
        np.testing.assert_allclose(got[k].astype(np.float32), f(decoded, q[k]), atol=2e-3)
    with pytest.raises(ValueError):
        features_for_grids(codes[None], q)


def _contact_net(seed=0, force_head=False) -> TorqueNet:
    torch.manual_seed(seed)
    cfg = NetConfig(name="tiny-contact", channels=(2, 4, 4, 4), feature_dim=16, head_width=32,
                    head_layers=2, contact_dim=8, force_head=force_head)
    m = TorqueNet(cfg)
    m.set_normalisation(np.zeros(19), np.ones(19))
    return m.eval()


def test_the_head_uses_phi_and_needs_it():
    m = _contact_net()
    sdf = torch.from_numpy(_sphere_grid()[None, None])
    x = torch.from_numpy(make_x(np.zeros((1, 6)), np.full((1, 12), 0.3), [2.0]))
    phi = torch.from_numpy(ContactFeaturizer()(_sphere_grid(), np.full(12, 0.3))[None])
    with torch.no_grad():
        y = m(sdf, x, phi)
        z = m.encoder(sdf)
        xn = (x - m.head.x_mean) / m.head.x_std
        ref = x[:, -1:] * m.head.mlp(torch.cat([z, xn, m.head.contact(phi)], 1))
        assert torch.allclose(y, ref)
        assert not torch.allclose(m(sdf, x, torch.zeros_like(phi)), y)
        with pytest.raises(ValueError, match="contact features"):
            m(sdf, x)
    assert CONFIGS["cpu-contact"].contact_dim > 0 and CONFIGS["cpu"].contact_dim == 0
    with pytest.raises(ValueError):
        NetConfig(contact_dim=-1)


@pytest.mark.slow  # make test-fast leaves it to make test
@pytest.mark.parametrize("force_head", [False, True])
def test_runtimes_split_head_and_predictor_agree_with_torch(tmp_path, force_head):
    """Every runtime's head graph and SplitHead with phi against eager torch; the predictor
    computes phi from the cached grid and the call's q (independently recomputed here)."""
    from tmd_torque.network.runtime import RUNTIMES, NetworkPredictor, SplitHead, make_runtime
    from tmd_torque.network.weights import save_weights

    m = _contact_net(3, force_head)
    grid = _sphere_grid()
    rng = np.random.default_rng(2)
    q = rng.uniform(0.0, 0.6, 12)
    x = make_x(rng.normal(size=(1, 6)), q[None], [5.0])
    phi = ContactFeaturizer()(grid, q)[None]
    sdf = grid[None, None]
    with torch.no_grad():
        ref = m(torch.from_numpy(sdf), torch.from_numpy(x), torch.from_numpy(phi)).numpy()
    assert np.abs(ref).max() > 1e-4
    for name in RUNTIMES:
        rt = make_runtime(m, name)
        np.testing.assert_allclose(rt.run_head(rt.encode(sdf), x, phi), ref, atol=1e-4,
                                   err_msg=name)
    sh = SplitHead(m)
    with torch.no_grad():
        sh.bind(m.encoder(torch.from_numpy(sdf)).numpy())
    np.testing.assert_allclose(sh.run(x[0], phi[0]), ref[0], atol=1e-5)
    with pytest.raises(ValueError, match="contact features"):
        sh.run(x[0])
    save_weights(m, tmp_path / "net", {"note": "test weights (random)"})
    for split in (True, False):
        net = NetworkPredictor(tmp_path / "net", split_head=split)
        out = net.predict(grid * T, x[0, :6], q, 5.0)
        np.testing.assert_allclose(out.tau_nm, ref[0], atol=1e-4)
        q2 = q + 0.1   # same grid (encoder cached), new q: phi follows q
        out2 = net.predict(grid * T, x[0, :6], q2, 5.0)
        assert not out2.encoder_ran
        x2 = make_x(x[:, :6], q2[None], [5.0])
        phi2 = ContactFeaturizer()(grid, q2)[None]
        with torch.no_grad():
            ref2 = m(torch.from_numpy(sdf), torch.from_numpy(x2), torch.from_numpy(phi2))
        np.testing.assert_allclose(out2.tau_nm, ref2.numpy()[0], atol=1e-4)


def test_force_head_is_the_residual_plus_the_statics_of_link_forces():
    """force_head: tau = F_g (r + sum_l J_l^T f_l) with (r, f) the MLP's 12 + 39 outputs and J_l
    the gated link Jacobians of phi, recomputed here with loops; a link Jacobian of zero (no
    contact near the link) makes that link's force irrelevant."""
    from tmd_torque.network.contact_features import jacobian_block

    m = _contact_net(5, force_head=True)
    grid = _sphere_grid()
    q = np.full(12, 0.45)
    phi = ContactFeaturizer()(grid, q)[None]
    sdf = torch.from_numpy(grid[None, None])
    x = torch.from_numpy(make_x(np.zeros((1, 6)), q[None], [3.0]))
    with torch.no_grad():
        tau = m(sdf, x, torch.from_numpy(phi)).numpy()[0]
        z = m.encoder(sdf)
        xn = (x - m.head.x_mean) / m.head.x_std
        out = m.head.mlp(torch.cat([z, xn, m.head.contact(torch.from_numpy(phi))], 1))
    out = out.numpy()[0].astype(np.float64)
    assert out.shape == (12 + 39,)
    J = jacobian_block(phi[0]).astype(np.float64)
    want = out[:12].copy()
    for link in range(13):
        for k in range(3):
            want += out[12 + 3 * link + k] * J[link, k]
    np.testing.assert_allclose(tau, 3.0 * want, rtol=1e-5, atol=1e-6)
    assert np.abs(J).sum() > 0 and (np.abs(J).reshape(13, -1).sum(1) == 0).any()
    with pytest.raises(ValueError):
        NetConfig(force_head=True)


def test_jacobian_block_against_the_centroid_jacobian():
    from tmd_torque.network.contact_features import LEVER_SCALE_M, jacobian_block

    f, kin = ContactFeaturizer(), HandKinematics()
    q = np.full(12, 0.45)
    phi = f(_sphere_grid(), q)
    w = phi[:5 * f.n_points].reshape(-1, 5)[:, 1].astype(np.float64)
    p = kin.contact_points_hand(q)[0]
    li = kin.contact_points.link_index
    J = jacobian_block(phi)
    for link, name in enumerate(kin.contact_points.link_names):
        m = li == link
        W = w[m].sum()
        if W == 0:
            assert not J[link].any()
            continue
        c = (w[m, None] * p[m]).sum(0) / W
        want = min(W, 1.0) * kin.point_jacobian(q, [name], c[None]) / LEVER_SCALE_M
        np.testing.assert_allclose(J[link], want, atol=1e-4)


def test_training_data_gets_phi_of_the_grid_kind_it_draws():
    """attach_contact_features: phi of each grasp's exact and observed grid at its q; a grasp
    without an observation uses the exact one (as batch_grids does)."""
    from tmd_torque.network.train import TrainData, attach_contact_features, batch_phi

    grid = _sphere_grid()
    codes = np.round((grid + 1.0) * 127.5).astype(np.uint8)
    shifted = np.roll(codes, 3, axis=0)
    ex = np.stack([codes, codes])
    ob = np.stack([shifted, shifted])
    rng = np.random.default_rng(4)
    q = rng.uniform(0.0, 0.6, (2, 12))
    gi = np.array([0, 0, 1])
    x = make_x(np.zeros((3, 6)), q[gi], [1.0, 2.0, 3.0])
    d = TrainData(ex, ob, np.array([True, False]), gi, x, np.zeros((3, 12), np.float32),
                  np.array(["a", "a", "b"]), np.full(3, "box"), np.ones(3, bool), "h")
    attach_contact_features(d, progress=False)
    f = ContactFeaturizer()
    dec = lambda c: c.astype(np.float32) / 127.5 - 1.0  # noqa: E731
    np.testing.assert_allclose(d.phi_exact[1].astype(np.float32), f(dec(codes), q[1]),
                               atol=2e-3)
    np.testing.assert_allclose(d.phi_observed[0].astype(np.float32), f(dec(shifted), q[0]),
                               atol=2e-3)
    np.testing.assert_array_equal(d.phi_observed[1], d.phi_exact[1])
    b = batch_phi(d, np.array([0, 2]), np.array([True, True])).numpy()
    np.testing.assert_array_equal(b[0], d.phi_observed[0].astype(np.float32))
    np.testing.assert_array_equal(b[1], d.phi_exact[1].astype(np.float32))


def test_trilinear_equals_scipy_map_coordinates():
    """The hand-written interpolation against scipy.ndimage.map_coordinates (order 1, mode
    'nearest'), inside, on the faces and beyond the grid (clamped)."""
    from scipy.ndimage import map_coordinates

    from tmd_torque.network.contact_features import trilinear

    rng = np.random.default_rng(7)
    g = rng.uniform(-1, 1, (48, 48, 48)).astype(np.float32)
    u = np.concatenate([rng.uniform(-3, 50, (500, 3)), [[0, 0, 0], [47, 47, 47], [47, 0, 23.5]]])
    want = map_coordinates(g, u.T, order=1, mode="nearest")
    np.testing.assert_allclose(trilinear(g, u), want, atol=1e-6)


def test_field_gradient_equals_the_six_sample_central_difference():
    """field_of's interpolated central differences against (o~(u + e_k) - o~(u - e_k)) / 2 of
    the interpolated field (scipy map_coordinates, clamped), inside and at the grid's faces."""
    from scipy.ndimage import map_coordinates

    from tmd_torque.network.contact_features import field_of, trilinear

    rng = np.random.default_rng(8)
    g = rng.uniform(-1, 1, (48, 48, 48)).astype(np.float32)
    u = np.concatenate([rng.uniform(0, 47, (400, 3)), [[0, 0, 0], [47, 47, 47], [0.3, 46.6, 47]]])
    got = trilinear(field_of(g), u)
    np.testing.assert_allclose(got[:, 0], map_coordinates(g, u.T, order=1, mode="nearest"),
                               atol=1e-6)
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        want = 0.5 * (map_coordinates(g, (u + e).T, order=1, mode="nearest")
                      - map_coordinates(g, (u - e).T, order=1, mode="nearest"))
        np.testing.assert_allclose(got[:, 1 + k], want, atol=1e-5)
    f = ContactFeaturizer()
    with pytest.raises(RuntimeError, match="before bind"):
        f.features(np.zeros(12))


def test_compiled_sampling_equals_the_numpy_version():
    """contact_kernels (the per-step path) against the numpy versions on real-looking and
    random grids: the points pass of points_and_sums_kernel, which reads the grid itself
    (identity link frames, so the points are given in the hand frame), vs sample_field of the
    precomputed field_of, points inside, on the faces and outside the grid."""
    from tmd_torque.network.contact_features import field_of, sample_field
    from tmd_torque.network.contact_kernels import points_and_sums_kernel

    rng = np.random.default_rng(9)
    lo, hi = DEFAULT_GRID.bounds_m()
    p = np.concatenate([rng.uniform(lo - 0.01, hi + 0.01, (600, 3)),
                        CENTRE + (RADIUS + rng.uniform(-0.004, 0.012, (300, 1)))
                        * rng.normal(size=(300, 3)) / 1.7])
    R, t, li = np.eye(3)[None], np.zeros((1, 3)), np.zeros(len(p), np.int64)
    for g in (_sphere_grid(), rng.uniform(-1, 1, (48, 48, 48)).astype(np.float32)):
        got, _ = points_and_sums_kernel(g, R, t, li, p, np.asarray(DEFAULT_GRID.origin_m),
                                        1.0 / DEFAULT_GRID.resolution_m, T / PROXIMITY_M)
        want = sample_field(field_of(g), p)
        np.testing.assert_allclose(got, want, atol=2e-6)
        assert (want[:, 1] > 0).sum() > 50 and (want[:, 1] == 0).sum() > 50  # near and far


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_a_small_contact_net_trains_through_phi():
    """A few Adam steps on labels that depend on where a blob touches the fingers: the loss
    falls and the contact layer's weights move (the gradient reaches phi's layer)."""
    from tmd_torque.network.train import TrainData, attach_contact_features, batch_grids, batch_phi

    rng = np.random.default_rng(11)
    G = 12
    centres = CENTRE + rng.uniform(-0.03, 0.03, (G, 3))
    grids = []
    for c in centres:
        d = np.linalg.norm(DEFAULT_GRID.voxel_centres_m() - c, axis=-1) - RADIUS
        grids.append(np.round((np.clip(d, -T, T) / T + 1.0) * 127.5).astype(np.uint8))
    ex = np.stack(grids)
    q = rng.uniform(0.0, 0.6, (G, 12))
    gi = np.repeat(np.arange(G), 2)
    f = rng.uniform(1.0, 5.0, len(gi))
    x = make_x(np.zeros((len(gi), 6)), q[gi], f)
    tau = (f[:, None] * 0.2 * np.tile((centres[gi] - CENTRE) / 0.03, 4)).astype(np.float32)
    d = TrainData(ex, ex.copy(), np.zeros(G, bool), gi, x, tau, np.array(["o"] * len(gi)),
                  np.full(len(gi), "sphere"), np.ones(len(gi), bool), "h")
    attach_contact_features(d, progress=False)
    m = _contact_net(12).train()
    m.set_normalisation(x.mean(0), x.std(0) + 1e-3)
    w0 = m.head.contact[0].weight.detach().clone()
    opt = torch.optim.Adam(m.parameters(), 3e-3)
    idx, obs = np.arange(len(gi)), np.zeros(len(gi), bool)

    def loss():
        return torch.mean((m(batch_grids(d, idx, obs), torch.from_numpy(x), batch_phi(d, idx, obs))
                           - torch.from_numpy(tau)) ** 2)

    first = float(loss())
    for _ in range(60):
        opt.zero_grad()
        v = loss()
        v.backward()
        opt.step()
    assert float(loss()) < 0.5 * first
    assert (m.head.contact[0].weight.detach() - w0).abs().max() > 1e-3
