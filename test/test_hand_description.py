"""Tests of tmd_torque.hand.description: names, ranges, limits, coupling, geometry sense."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.hand import description as hd


def test_names_follow_architecture():
    assert hd.ACTUATED_JOINT_NAMES == tuple(
        "f1_j0 f1_j1 f1_j2 f2_j0 f2_j1 f2_j2 f3_j0 f3_j1 f3_j2 f4_j0 f4_j1 f4_j2".split()
    )
    assert hd.JOINT_NAMES == tuple(f"f{i}_j{k}" for i in range(1, 5) for k in range(4))
    hand = hd.default_hand()
    assert tuple(j.name for j in hand.joints) == hd.JOINT_NAMES
    assert [f.name for f in hand.fingers] == ["f1", "f2", "f3", "f4"]


def test_ranges_and_limits():
    deg = np.radians
    np.testing.assert_allclose(hd.Q_MIN_RAD, np.tile(deg([-30, -20, -10]), 4))
    np.testing.assert_allclose(hd.Q_MAX_RAD, np.tile(deg([30, 86, 105]), 4))
    np.testing.assert_allclose(hd.Q_MIN_FULL_RAD, np.tile(deg([-30, -20, -10, -10]), 4))
    np.testing.assert_allclose(hd.Q_MAX_FULL_RAD, np.tile(deg([30, 86, 105, 105]), 4))
    np.testing.assert_allclose(hd.TAU_MAX_NM, np.tile([1.0, 2.0, 1.2], 4))
    np.testing.assert_allclose(hd.TAU_MIN_NM, -hd.TAU_MAX_NM)
    hand = hd.default_hand()
    np.testing.assert_allclose(hand.q_min_rad, hd.Q_MIN_RAD)
    np.testing.assert_allclose(hand.q_max_rad, hd.Q_MAX_RAD)
    np.testing.assert_allclose(hand.tau_max_nm, hd.TAU_MAX_NM)
    # the paper's constant baseline (0, 1.6, 0.8) N m per finger lies inside the limits
    tau_bc = np.tile([0.0, 1.6, 0.8], 4)
    assert np.all(tau_bc <= hd.TAU_MAX_NM) and np.all(tau_bc >= hd.TAU_MIN_NM)
    with pytest.raises(ValueError):
        hd.TAU_MAX_NM[0] = 5.0  # read-only


def test_masses_and_geometry_numbers():
    hand = hd.default_hand()
    assert hand.palm.mass_kg == 1.0
    for f in hand.fingers:
        np.testing.assert_allclose([lk.mass_kg for lk in f.links], [0.1, 0.1, 0.075, 0.025])
        np.testing.assert_allclose([lk.length_m for lk in f.links], [0.0, 0.075, 0.040, 0.040])
        assert f.fingertip_radius_m == pytest.approx(0.014)
        assert f.links[3].is_fingertip and not any(lk.is_fingertip for lk in f.links[:3])
        for lk in f.links[1:3]:
            assert 0.010 <= lk.collision_radius_m <= 0.012
        # the two base axes intersect at the finger base origin
        assert f.joints[0].origin_xyz_m == (0.0, 0.0, 0.0)
        assert f.joints[1].origin_xyz_m == (0.0, 0.0, 0.0)
    assert hand.total_mass_kg == pytest.approx(1.0 + 4 * 0.3)
    np.testing.assert_allclose(hand.palm.box_min_m, [-0.073, -0.090, -0.003])
    np.testing.assert_allclose(hand.palm.box_max_m, [0.077, 0.074, 0.153])


def test_coupling_matrix_and_maps():
    C = hd.coupling_matrix()
    assert C.shape == (16, 12)
    rng = np.random.default_rng(0)
    q12 = rng.uniform(hd.Q_MIN_RAD, hd.Q_MAX_RAD)
    q16 = hd.actuated_to_full(q12)
    for i, name in enumerate(hd.JOINT_NAMES):
        src = name if not name.endswith("j3") else name[:-1] + "2"
        assert q16[i] == q12[hd.ACTUATED_JOINT_NAMES.index(src)]
    np.testing.assert_array_equal(hd.full_to_actuated(q16), q12)
    batch = rng.normal(size=(5, 12))
    np.testing.assert_allclose(hd.actuated_to_full(batch), batch @ C.T)
    # tau_act = C^T tau_16: the coupled actuator carries tau_j2 + tau_j3 (virtual work)
    tau16 = rng.normal(size=16)
    tau12 = hd.full_forces_to_actuated(tau16)
    qd12 = rng.normal(size=12)
    assert tau12 @ qd12 == pytest.approx(tau16 @ (C @ qd12))
    for f in range(4):
        assert tau12[3 * f + 2] == pytest.approx(tau16[4 * f + 2] + tau16[4 * f + 3])


@pytest.mark.parametrize("bad", [np.zeros(11), np.full(12, np.nan), np.zeros((12, 2)), 3.0])
def test_bad_input_raises(bad):
    with pytest.raises(ValueError):
        hd.actuated_to_full(bad)
    with pytest.raises(ValueError):
        hd.check_q12(bad)


def test_check_q12_limits():
    hd.check_q12(np.zeros(12), within_limits=True)
    q = np.zeros(12)
    q[1] = math.radians(90.0)
    with pytest.raises(ValueError):
        hd.check_q12(q, within_limits=True)


def test_rpy_matches_scipy():
    for rpy in hd.FINGER_BASE_RPY_RAD.values():
        np.testing.assert_allclose(
            hd.rpy_to_matrix(rpy), Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12
        )


def _tip_positions_palm(hand, q16):
    """Independent FK with scipy rotations: tip sphere centre of each finger in the palm frame."""
    tips = []
    for fi, f in enumerate(hand.fingers):
        R = Rotation.from_euler("xyz", f.base_rpy_rad).as_matrix()
        p = np.asarray(f.base_xyz_m, float)
        for k, j in enumerate(f.joints):
            p = p + R @ np.asarray(j.origin_xyz_m)
            R = R @ Rotation.from_rotvec(np.asarray(j.axis) * q16[4 * fi + k]).as_matrix()
        tips.append(p + R @ np.array([f.tip_offset_m, 0.0, 0.0]))
    return np.array(tips)


def test_fingers_point_out_of_palm_and_flexion_closes_the_hand():
    hand = hd.default_hand()
    tips0 = _tip_positions_palm(hand, np.zeros(16))
    box_max = np.asarray(hand.palm.box_max_m)
    # at q = 0 every fingertip (sphere included) is beyond the palm's top face
    assert np.all(tips0[:, 2] - 0.014 > box_max[2])

    def spread(q_flex):
        q12 = np.tile([0.0, q_flex, q_flex], 4)
        tips = _tip_positions_palm(hand, hd.actuated_to_full(q12))
        fingers, thumb = tips[:3], tips[3]
        return np.linalg.norm(fingers - thumb, axis=1)

    d0, d1 = spread(0.0), spread(0.35)
    assert np.all(d1 < d0 - 0.03), (d0, d1)  # each finger tip approaches the thumb tip
    # flexion moves fingers 1-3 toward the thumb side (+x) and the thumb toward them (-x)
    tips_small = _tip_positions_palm(hand, hd.actuated_to_full(np.tile([0.0, 0.1, 0.1], 4)))
    thumb_base = np.asarray(hand.fingers[3].base_xyz_m)
    for i in range(3):
        to_thumb = thumb_base - np.asarray(hand.fingers[i].base_xyz_m)
        assert (tips_small[i] - tips0[i]) @ to_thumb > 0.0
    assert (tips_small[3] - tips0[3])[0] < 0.0
    # negative flexion opens the hand: the distances grow
    assert np.all(spread(-0.15) > d0)


def test_abduction_spreads_sideways():
    hand = hd.default_hand()
    q12 = np.zeros(12)
    q12[3] = 0.3  # f2 abduction
    tips = _tip_positions_palm(hand, hd.actuated_to_full(q12))
    tips0 = _tip_positions_palm(hand, np.zeros(16))
    move = tips[1] - tips0[1]
    # the tip moves sideways (palm y) and stays at the same height above the palm normal axis
    assert abs(move[1]) > 0.02
    z_base = hd.rpy_to_matrix(hand.fingers[1].base_rpy_rad)[:, 2]
    assert abs(move @ z_base) < 1e-9
