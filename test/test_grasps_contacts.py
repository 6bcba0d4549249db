"""Grasp contacts (Sec. IV-B): points within the threshold, normals, Jacobian, gravity, com."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.grasps.contacts import (
    DEFAULT_THRESHOLD_M,
    PAPER_THRESHOLD_M,
    contacts_at_pose,
    grasp_contacts,
)
from tmd_torque.grasps.format import Grasp, load_grasps
from tmd_torque.grasps.sampler import ClosingScene, SamplerConfig
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object

DATA = Path(__file__).parent / "data"
HALF = np.array([0.03, 0.05, 0.09])
CENTRE = np.array([0.0, 0.0, 0.09])


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


def _box_sd(p):
    """Closed-form signed distance of the box (0.06, 0.10, 0.18) resting at the origin."""
    r = p - CENTRE
    q = np.abs(r) - HALF
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def _pose_touching(kin, q, point, face_axis, face_sign, offset_m, R):
    """Hand pose putting potential point ``point`` at ``offset_m`` outside a box face centre."""
    p_hand, _ = kin.contact_points_hand(q)
    target = CENTRE.copy()
    target[face_axis] += face_sign * (HALF[face_axis] + offset_m)
    return target - R @ p_hand[point]


@pytest.mark.parametrize("threshold_m, offset_m", [
    (PAPER_THRESHOLD_M, 0.0005), (PAPER_THRESHOLD_M, -0.0004),
    (DEFAULT_THRESHOLD_M, 0.0002), (DEFAULT_THRESHOLD_M, -0.0004)])
def test_box_contacts_within_threshold_and_complete(kin, threshold_m, offset_m):
    obj = load_object("box:0.06,0.10,0.18")
    q = np.zeros(12)
    tip = kin.contact_points.indices_of_link("f4_l3")[-1]  # a point on the thumb's hemisphere
    R = Rotation.random(random_state=1).as_matrix()
    p = _pose_touching(kin, q, tip, 0, 1.0, offset_m, R)
    c = contacts_at_pose(obj, kin, p, R, q, threshold_m=threshold_m)
    assert tip in c.point_indices
    # independent check of every potential point with the closed-form box distance
    p_hand, _ = kin.contact_points_hand(q)
    d_all = _box_sd(p_hand @ R.T + p)
    expected = np.flatnonzero((d_all < threshold_m) & (d_all >= -5e-3))
    np.testing.assert_array_equal(np.sort(c.point_indices), expected)
    np.testing.assert_allclose(c.distance_m, d_all[c.point_indices], atol=1e-12)
    k = list(c.point_indices).index(tip)
    # normal of the +x face, expressed in the hand frame: R^T e_x
    np.testing.assert_allclose(c.n_contact_hand[k], R.T @ [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(c.p_contact_hand_m[k], p_hand[tip], atol=1e-15)
    np.testing.assert_allclose(c.com_hand_m, R.T @ (CENTRE - p), atol=1e-12)
    np.testing.assert_allclose(c.gravity_dir_hand, R.T @ [0, 0, -1], atol=1e-12)
    assert c.link_names[k] == "f4_l3" and "f4" in c.fingers_in_contact
    assert c.J_hand.shape == (3 * len(c), 12)


def test_sphere_normals_radial_and_jacobian_finite_differences(kin):
    obj = load_object("sphere:0.04")
    centre = np.array([0, 0, 0.04])
    q = np.array([0.1, 0.4, 0.3] * 3 + [0.0, 0.5, 0.4])
    R = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    p_hand, _ = kin.contact_points_hand(q)
    i = kin.contact_points.indices_of_link("f2_l3")[0]
    u = np.array([0.0, 0.6, 0.8])
    p = centre + (0.04 + 0.0002) * u - R @ p_hand[i]
    c = contacts_at_pose(obj, kin, p, R, q)
    assert len(c) >= 1 and i in c.point_indices
    p_obj = c.p_contact_hand_m @ R.T + p
    radial = (p_obj - centre) / np.linalg.norm(p_obj - centre, axis=1, keepdims=True)
    np.testing.assert_allclose(c.n_contact_hand @ R.T, radial, atol=1e-12)
    d_closed = np.linalg.norm(p_obj - centre, axis=1) - 0.04
    assert np.all((d_closed < DEFAULT_THRESHOLD_M) & (d_closed >= -5e-3))
    np.testing.assert_allclose(c.distance_m, d_closed, atol=1e-12)
    # J_hand = d p_hand / d q by central differences
    h = 1e-6
    J_fd = np.zeros_like(c.J_hand)
    for j in range(12):
        dq = np.zeros(12)
        dq[j] = h
        plus, _ = kin.contact_points_hand(q + dq)
        minus, _ = kin.contact_points_hand(q - dq)
        J_fd[:, j] = ((plus - minus)[c.point_indices] / (2 * h)).ravel()
    np.testing.assert_allclose(c.J_hand, J_fd, atol=1e-7)


def test_no_contacts_far_away_and_bad_inputs(kin):
    obj = load_object("sphere:0.04")
    far = contacts_at_pose(obj, kin, np.array([1.0, 0, 0]), np.eye(3), np.zeros(12))
    assert len(far) == 0 and far.J_hand.shape == (0, 12)
    with pytest.raises(ValueError):
        contacts_at_pose(obj, kin, np.zeros(3), np.diag([1.0, 1.0, -1.0]), np.zeros(12))
    with pytest.raises(ValueError):
        contacts_at_pose(obj, kin, np.array([0, 0, np.nan]), np.eye(3), np.zeros(12))
    with pytest.raises(ValueError):
        contacts_at_pose(obj, kin, np.zeros(3), np.eye(3), np.zeros(12), threshold_m=-1.0)
    with pytest.raises(ValueError):
        grasp_contacts("not a grasp")


@pytest.mark.parametrize("name", ["grasps_box.json", "grasps_ycb_can.json"])
def test_fixture_grasps_touch_their_object_in_mujoco(kin, name):
    """Every fixture grasp has thumb + finger contacts; MuJoCo's own collision detection agrees
    that each finger with a contact point touches the object. At the paper's 1 mm, with which
    these fixtures were sampled: at 0.25 mm a finger MuJoCo sees 0.4 mm deep can have no
    potential point within the threshold (the points are a discrete set on the link surface),
    so there the planned contacts are a subset of the touching fingers."""
    grasps = load_grasps(DATA / name)
    obj = load_object(grasps[0].object_spec)
    scene = ClosingScene(obj, SamplerConfig(), kin.hand)
    for g in grasps[:8]:
        c = grasp_contacts(g, obj, kin, threshold_m=PAPER_THRESHOLD_M)
        assert "f4" in c.fingers_in_contact and len(c.fingers_in_contact) >= 2
        assert np.all(c.distance_m < 1e-3) and np.all(c.distance_m >= -5e-3)
        tight = grasp_contacts(g, obj, kin)  # the default threshold: a subset
        assert set(tight.point_indices) <= set(c.point_indices)
        assert np.all(tight.distance_m < DEFAULT_THRESHOLD_M)
        q16 = np.repeat(g.q_rad.reshape(4, 3), [1, 1, 2], axis=1).ravel()
        scene.set_state(g.p_object_hand_m, g.R_object_hand, q16)
        mj_dist = {}
        for fi, f in enumerate(kin.hand.fingers):
            geoms = [gg for gg in scene.finger_geoms if scene.geom_finger[gg] == fi]
            mj_dist[f.name] = scene.min_distance(geoms, scene.obj_geoms)
        for f in c.fingers_in_contact:
            # MuJoCo's distance between that finger's capsules and the object (GJK on its
            # own geometry and kinematics) is within the contact threshold as well
            assert mj_dist[f] < 1e-3, (f, mj_dist)
        for f, dist in mj_dist.items():
            if dist < -1e-4:  # MuJoCo sees this finger pressing into the object
                assert f in c.fingers_in_contact, (f, mj_dist)


def test_grasp_contacts_loads_object_from_spec(kin):
    g = load_grasps(DATA / "grasps_box.json")[0]
    assert isinstance(g, Grasp)
    a = grasp_contacts(g, kin=kin)
    b = grasp_contacts(g, load_object(g.object_spec), kin)
    np.testing.assert_array_equal(a.point_indices, b.point_indices)
