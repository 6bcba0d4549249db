"""Tests of tmd_torque.hand.kinematics and contact_points against MuJoCo and closed forms."""

import mujoco
import numpy as np
import pytest

from tmd_torque.hand import description as hd
from tmd_torque.hand.contact_points import potential_contact_points
from tmd_torque.hand.kinematics import HandKinematics, grasp_matrix
from tmd_torque.hand.mjcf import hand_mjcf


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


@pytest.fixture(scope="module")
def mj():
    model = mujoco.MjModel.from_xml_string(hand_mjcf(mocap_base=False))
    return model, mujoco.MjData(model)


def _random_q12(rng):
    return rng.uniform(hd.Q_MIN_RAD, hd.Q_MAX_RAD)


def _mj_set(model, data, q12):
    q16 = hd.actuated_to_full(q12)
    for i, name in enumerate(hd.JOINT_NAMES):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = q16[i]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)


def _mj_points(model, data, cps):
    """Contact points through MuJoCo's body poses (palm at the world origin)."""
    ids = np.array([model.body(n).id for n in cps.link_names])[cps.link_index]
    R = data.xmat[ids].reshape(-1, 3, 3)
    p = np.einsum("pij,pj->pi", R, cps.p_link_m) + data.xpos[ids]
    n = np.einsum("pij,pj->pi", R, cps.n_link)
    return p, n


def test_fk_matches_mujoco(kin, mj):
    model, data = mj
    rng = np.random.default_rng(10)
    for _ in range(5):
        q12 = _random_q12(rng)
        _mj_set(model, data, q12)
        poses = kin.link_poses(q12)
        for name, (R, p) in poses.items():
            if name.endswith("_tip"):
                np.testing.assert_allclose(p, data.site(name).xpos, atol=1e-10)
                np.testing.assert_allclose(R, data.site(name).xmat.reshape(3, 3), atol=1e-10)
            else:
                np.testing.assert_allclose(p, data.body(name).xpos, atol=1e-10)
                np.testing.assert_allclose(R, data.body(name).xmat.reshape(3, 3), atol=1e-10)
        p_hand, n_hand = kin.contact_points_hand(q12)
        p_mj, n_mj = _mj_points(model, data, kin.contact_points)
        np.testing.assert_allclose(p_hand, p_mj, atol=1e-10)
        np.testing.assert_allclose(n_hand, n_mj, atol=1e-10)


def test_contact_jacobian_vs_finite_differences(kin):
    rng = np.random.default_rng(11)
    P = len(kin.contact_points)
    idx = rng.choice(P, size=40, replace=False)
    for _ in range(3):
        q12 = rng.uniform(hd.Q_MIN_RAD + 0.01, hd.Q_MAX_RAD - 0.01)
        J = kin.contact_jacobian(q12, idx)
        assert J.shape == (3 * len(idx), 12)
        eps = 1e-6
        J_fd = np.zeros_like(J)
        for a in range(12):
            dq = np.zeros(12)
            dq[a] = eps
            dp = kin.contact_points_hand(q12 + dq)[0] - kin.contact_points_hand(q12 - dq)[0]
            J_fd[:, a] = (dp[idx] / (2 * eps)).ravel()
        np.testing.assert_allclose(J, J_fd, atol=1e-8)


def test_contact_jacobian_vs_mujoco_mj_jac(kin, mj):
    model, data = mj
    rng = np.random.default_rng(12)
    C = hd.coupling_matrix()
    dofs = np.array([model.jnt_dofadr[model.joint(n).id] for n in hd.JOINT_NAMES])
    cps = kin.contact_points
    idx = np.concatenate([cps.indices_of_link(n)[:3] for n in cps.link_names])
    for _ in range(3):
        q12 = _random_q12(rng)
        _mj_set(model, data, q12)
        J = kin.contact_jacobian(q12, idx).reshape(len(idx), 3, 12)
        p_mj, _ = _mj_points(model, data, cps)
        for k, i in enumerate(idx):
            jacp = np.zeros((3, model.nv))
            body = model.body(cps.link_names[cps.link_index[i]]).id
            mujoco.mj_jac(model, data, jacp, None, p_mj[i], body)
            np.testing.assert_allclose(J[k], jacp[:, dofs] @ C, atol=1e-10)


def test_contact_jacobian_bad_input(kin):
    with pytest.raises(ValueError):
        kin.contact_jacobian(np.zeros(12), [len(kin.contact_points)])
    with pytest.raises(ValueError):
        kin.contact_jacobian(np.zeros(12), [0.5])
    with pytest.raises(ValueError):
        kin.contact_jacobian(np.full(12, np.nan), [0])
    with pytest.raises(ValueError):
        kin.contact_points_hand(np.zeros(16))
    assert kin.contact_jacobian(np.zeros(12), np.array([], dtype=int)).shape == (0, 12)


def test_grasp_matrix_vs_loop():
    rng = np.random.default_rng(13)
    p = rng.normal(scale=0.05, size=(7, 3))
    com = rng.normal(scale=0.05, size=3)
    f = rng.normal(size=(7, 3))
    G = grasp_matrix(p, com)
    assert G.shape == (6, 21)
    force, torque = np.zeros(3), np.zeros(3)
    for pi, fi in zip(p, f, strict=True):
        force += fi
        torque += np.cross(pi - com, fi)
    np.testing.assert_allclose(G @ f.ravel(), np.r_[force, torque], atol=1e-14)
    with pytest.raises(ValueError):
        grasp_matrix(np.zeros((3, 2)), com)
    with pytest.raises(ValueError):
        grasp_matrix(p, np.zeros(2))
    with pytest.raises(ValueError):
        grasp_matrix(np.full((2, 3), np.nan), com)


def test_joint_torques_from_contact_forces_match_mujoco(kin, mj):
    """tau_12 = J^T f equals C^T of MuJoCo's generalized force of the same point forces."""
    model, data = mj
    rng = np.random.default_rng(14)
    q12 = _random_q12(rng)
    _mj_set(model, data, q12)
    cps = kin.contact_points
    idx = rng.choice(len(cps), size=10, replace=False)
    f = rng.normal(size=(10, 3))
    tau12 = kin.contact_jacobian(q12, idx).T @ f.ravel()
    p_mj, _ = _mj_points(model, data, cps)
    qfrc = np.zeros(model.nv)
    for k, i in enumerate(idx):
        body = model.body(cps.link_names[cps.link_index[i]]).id
        mujoco.mj_applyFT(model, data, f[k], np.zeros(3), p_mj[i], body, qfrc)
    dofs = np.array([model.jnt_dofadr[model.joint(n).id] for n in hd.JOINT_NAMES])
    np.testing.assert_allclose(tau12, hd.full_forces_to_actuated(qfrc[dofs]), atol=1e-12)


# --- contact points ----------------------------------------------------------------------------
def _capsule_distance(p_geom, radius, half_length):
    """Signed distance of points (geom frame) to a capsule along geom z; and its gradient."""
    z = np.clip(p_geom[:, 2], -half_length, half_length)
    closest = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)
    d = p_geom - closest
    r = np.linalg.norm(d, axis=1)
    return r - radius, d / r[:, None]


def test_contact_points_lie_on_mujoco_collision_geometry(mj):
    model, _ = mj
    cps = potential_contact_points()
    for li, name in enumerate(cps.link_names):
        sel = cps.link_index == li
        body = model.body(name).id
        geoms = [
            g for g in range(model.ngeom)
            if model.geom_bodyid[g] == body and model.geom_contype[g] != 0
        ]
        assert len(geoms) == 1, name
        g = geoms[0]
        Rg = np.zeros(9)
        mujoco.mju_quat2Mat(Rg, model.geom_quat[g])
        Rg = Rg.reshape(3, 3)
        p_geom = (cps.p_link_m[sel] - model.geom_pos[g]) @ Rg  # body -> geom frame
        n_geom = cps.n_link[sel] @ Rg
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            dist, grad = _capsule_distance(p_geom, *model.geom_size[g][:2])
            np.testing.assert_allclose(dist, 0.0, atol=1e-12)
            np.testing.assert_allclose(n_geom, grad, atol=1e-12)
        else:
            assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and name == "palm"
            half = model.geom_size[g]
            # on the +z face, inside its rectangle, normal +z
            np.testing.assert_allclose(p_geom[:, 2], half[2], atol=1e-12)
            assert np.all(np.abs(p_geom[:, :2]) <= half[:2])
            np.testing.assert_allclose(n_geom, np.tile([0.0, 0.0, 1.0], (sel.sum(), 1)))
    np.testing.assert_allclose(np.linalg.norm(cps.n_link, axis=1), 1.0)


def test_contact_points_cover_inner_side_and_tip():
    hand = hd.default_hand()
    s = 0.008
    cps = potential_contact_points(hand, spacing_m=s)
    assert 300 <= len(cps) <= 1200
    assert cps.link_names[0] == "palm"
    for li, name in enumerate(cps.link_names):
        p = cps.p_link_m[cps.link_index == li]
        n = cps.n_link[cps.link_index == li]
        dist = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p))
        nn = dist.min(axis=1)
        assert nn.max() <= s + 1e-9, name  # no point farther than s from its neighbour
        assert nn.min() > 0.003, name  # no duplicates
        if name == "palm":
            continue
        link = hand.link(name)
        # never on the outer (back) side of a link's cylinder part
        cyl = p[:, 0] <= link.capsule_to_m + 1e-12
        assert np.all(n[cyl, 2] >= -1e-12)
        assert np.any(np.abs(n[cyl, 1]) > 0.999)  # the sides are covered
        assert np.any(n[cyl, 2] > 0.999)  # the inner line is covered
        if link.is_fingertip:
            tip = p[:, 0] > link.capsule_to_m + 1e-12
            assert tip.sum() >= 10  # the hemisphere
            assert np.any(n[:, 0] > 0.999)  # its pole
            assert np.any(n[tip, 2] < -0.5)  # the whole hemisphere, back side included


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), 1.0])
def test_contact_points_bad_spacing(bad):
    with pytest.raises(ValueError):
        potential_contact_points(spacing_m=bad)


def test_power_grasp_on_a_sphere_finds_contacts_on_every_finger(kin):
    """Close each finger (j1 = j2 = theta) onto a 40 mm sphere resting on the palm until it
    touches; then the paper's rule (points closer than 1 mm) finds contacts on all fingers."""
    r_obj = 0.040
    centre = np.array([0.0, 0.0, kin.hand.palm.box_max_m[2] + r_obj])
    cps = kin.contact_points
    finger_of_point = np.array([n[:2] for n in cps.link_names])[cps.link_index]
    q12 = np.zeros(12)
    thetas = np.arange(0.0, np.radians(86.0), 0.005)
    for fi, f in enumerate(hd.FINGER_NAMES):
        mine = finger_of_point == f
        touched = False
        for th in thetas:
            trial = q12.copy()
            trial[3 * fi + 1] = trial[3 * fi + 2] = th
            sd = np.linalg.norm(kin.contact_points_hand(trial)[0] - centre, axis=1) - r_obj
            if sd[mine].min() < 0.0:
                touched = True
                break
            q12 = trial
        assert touched, f"finger {f} never reaches the sphere"
    sd = np.linalg.norm(kin.contact_points_hand(q12)[0] - centre, axis=1) - r_obj
    assert sd.min() > -1e-9  # no point inside the object
    near = sd < 0.001
    for f in hd.FINGER_NAMES + ("pa",):
        assert np.any(near & (finger_of_point == f)), f
    assert near.sum() >= 8


def test_point_jacobian_of_potential_points_equals_the_contact_jacobian():
    """point_jacobian (points given in the hand frame + their link) agrees with
    contact_jacobian (points given by index) for the same physical points."""
    kin = HandKinematics()
    rng = np.random.default_rng(7)
    q = rng.uniform(0.0, 0.6, 12)
    idx = rng.choice(len(kin.contact_points), 25, replace=False)
    p_hand, _ = kin.contact_points_hand(q)
    names = [kin.contact_points.link_names[i] for i in kin.contact_points.link_index[idx]]
    np.testing.assert_allclose(kin.point_jacobian(q, names, p_hand[idx]),
                               kin.contact_jacobian(q, idx), atol=1e-12)
    with pytest.raises(ValueError):
        kin.point_jacobian(q, ["nope"], np.zeros((1, 3)))
