"""The declared table of physical bounds (tmd_torque.bounds), checked value by value."""

import numpy as np
import pytest

from tmd_torque import bounds
from tmd_torque.hand import description as hand

K_P = 5.0


def test_joint_positions_in_range_plus_margin():
    names = list(hand.ACTUATED_JOINT_NAMES)
    q = hand.Q_MAX_RAD + bounds.JOINT_RANGE_MARGIN_RAD - 1e-9
    bounds.check_joint_positions(q, names)
    for i in range(12):
        for q_bad in (hand.Q_MAX_RAD[i] + bounds.JOINT_RANGE_MARGIN_RAD + 1e-6,
                      hand.Q_MIN_RAD[i] - bounds.JOINT_RANGE_MARGIN_RAD - 1e-6, 1e11, np.nan):
            q = 0.5 * (hand.Q_MIN_RAD + hand.Q_MAX_RAD)
            q[i] = q_bad
            with pytest.raises(bounds.BoundsError, match=names[i]):
                bounds.check_joint_positions(q, names)


def test_unknown_joints_are_not_judged():
    bounds.check_joint_positions([1e3], ["some_other_joint"])


def test_setpoints_clamped_then_rejected():
    mid = 0.5 * (hand.Q_MIN_RAD + hand.Q_MAX_RAD)
    q, clamped = bounds.limit_setpoints(mid, K_P)
    assert not clamped and np.array_equal(q, mid)
    over = hand.Q_MAX_RAD + 0.6  # beyond range + tau_max / k_p (<= 0.4 rad), within 1 rad
    q, clamped = bounds.limit_setpoints(over, K_P)
    assert clamped
    np.testing.assert_allclose(q, hand.Q_MAX_RAD + hand.TAU_MAX_NM / K_P)
    # at the clamped set-point a joint at its limit sees at most tau_max
    assert np.all(K_P * (q - hand.Q_MAX_RAD) <= hand.TAU_MAX_NM + 1e-12)
    for bad in (1e11, hand.Q_MAX_RAD[3] + bounds.SETPOINT_REJECT_MARGIN_RAD + 1e-6):
        q = mid.copy()
        q[3] = bad
        with pytest.raises(bounds.BoundsError, match=hand.ACTUATED_JOINT_NAMES[3]):
            bounds.limit_setpoints(q, K_P)


def test_torque_magnitude_factor():
    lo, hi = hand.TAU_MIN_NM, hand.TAU_MAX_NM
    bounds.check_torque_magnitude(9.99 * hi, lo, hi)
    bounds.check_torque_magnitude(-9.99 * hi, lo, hi)
    for bad in (1e30, -1e30, np.inf, np.nan):
        tau = np.zeros(12)
        tau[7] = bad
        with pytest.raises(bounds.BoundsError):
            bounds.check_torque_magnitude(tau, lo, hi)
    with pytest.raises(bounds.BoundsError):
        bounds.check_torque_magnitude(2.5 * hi, lo, hi, factor=2.0)


@pytest.mark.parametrize("kw", [dict(shape=(48, 48, 0)), dict(shape=(129, 1, 1)),
                                dict(shape=(128, 128, 129)), dict(resolution_m=-0.005),
                                dict(resolution_m=0.0), dict(resolution_m=1.0),
                                dict(truncation_m=0.0), dict(origin_m=(0, 0, 1e6)),
                                dict(origin_m=(0, np.nan, 0)), dict(n_values=10)])
def test_grid_header(kw):
    args = dict(shape=(48, 48, 48), resolution_m=0.005, truncation_m=0.03,
                origin_m=(0.0, 0.0, 0.1), n_values=48**3)
    bounds.check_grid_header(**args)
    args.update(kw)
    with pytest.raises(bounds.BoundsError):
        bounds.check_grid_header(**args)


@pytest.mark.parametrize("mass, extent, faces", [(1e300, 0.1, 100), (0.0, 0.1, 100),
                                                 (0.3, 5.0, 100), (0.3, 0.001, 100),
                                                 (0.3, 0.1, 327_680), (0.3, 0.1, 0)])
def test_object_bounds(mass, extent, faces):
    bounds.check_object(0.3, [0.1, 0.05, 0.2], 16_000)
    with pytest.raises(bounds.BoundsError):
        bounds.check_object(mass, [extent, extent, extent], faces)


def test_file_size(tmp_path):
    f = tmp_path / "big"
    f.write_bytes(b"x" * 2000)
    assert bounds.check_file_size(f, 2000, "file") == 2000
    with pytest.raises(bounds.BoundsError, match="2000 bytes"):
        bounds.check_file_size(f, 1999, "file")


def test_json_depth_without_recursion():
    deep: list = []
    node = deep
    for _ in range(50_000):  # deeper than the interpreter's recursion limit
        node.append([])
        node = node[0]
    assert bounds.json_depth(deep) == 50_001
    assert bounds.json_depth({"a": [1, {"b": 2}]}) == 3
    assert bounds.json_depth(3.0) == 0


def test_table_describes_every_bound():
    text = bounds.describe()
    assert len(text.splitlines()) == len(bounds.TABLE)
    assert "object mass" in text and "kg" in text
