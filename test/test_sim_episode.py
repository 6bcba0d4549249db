"""The episode outcome against hand-made pose series with known answers."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.sim.episode import episode_outcome


def _T(p, rotvec=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = p
    return T


def test_object_carried_with_the_hand_is_lifted_without_deviation():
    t = np.linspace(0.0, 2.0, 21)
    hand = np.array([_T((0.0, 0.0, 0.3 + 0.05 * ti)) for ti in t])
    obj = np.array([_T((0.0, 0.0, 0.1 + 0.05 * ti)) for ti in t])
    out = episode_outcome(t, obj, t, hand, 0.0)
    assert out.lifted
    assert out.hand_rise_mm == pytest.approx(100.0) and out.object_rise_mm == pytest.approx(100.0)
    assert out.translation_in_hand_mm == pytest.approx(0.0, abs=1e-9)
    assert out.rotation_in_hand_deg == pytest.approx(0.0, abs=1e-6)


def test_slip_and_rotation_in_the_hand():
    t = np.array([0.0, 1.0])
    hand = np.array([_T((0, 0, 0.3)), _T((0, 0, 0.35))])
    # the object rose 30 mm of the hand's 50 mm and turned 10 deg about x
    obj = np.array([_T((0, 0, 0.1)), _T((0, 0, 0.13), (np.radians(10.0), 0, 0))])
    out = episode_outcome(t, obj, t, hand, 0.0)
    assert not out.lifted  # 30 < 0.8 * 50
    assert out.translation_in_hand_mm == pytest.approx(20.0)
    assert out.rotation_in_hand_deg == pytest.approx(10.0)


def test_reference_time_and_bad_series():
    t = np.array([0.0, 1.0, 2.0])
    hand = np.array([_T((0, 0, 0.3))] * 3)
    obj = np.array([_T((0, 0, 0.1)), _T((0.01, 0, 0.1)), _T((0.01, 0, 0.1))])
    assert episode_outcome(t, obj, t, hand, 1.0).translation_in_hand_mm == pytest.approx(0.0)
    assert episode_outcome(t, obj, t, hand, 0.0).translation_in_hand_mm == pytest.approx(10.0)
    with pytest.raises(ValueError):
        episode_outcome(t[::-1], obj, t, hand, 0.0)
    with pytest.raises(ValueError):
        episode_outcome([], np.zeros((0, 4, 4)), t, hand, 0.0)
