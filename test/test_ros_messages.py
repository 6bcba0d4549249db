"""Every tmd_torque_msgs interface round-trips through rclpy.serialization (real typesupport)."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from tmd_torque_msgs.msg import GraspState, GravityRamp, JointTorques, SdfGrid  # noqa: E402
from tmd_torque_msgs.srv import LoadScenario, PredictTorques  # noqa: E402


def _grid():
    g = SdfGrid()
    g.header.frame_id = "palm"
    g.header.stamp.sec = 12
    g.size_x = g.size_y = g.size_z = 48
    g.resolution_m = 0.005
    g.origin_m.x, g.origin_m.y, g.origin_m.z = -0.1175, -0.1175, 0.0
    g.truncation_m = 0.02
    g.object_id = "ycb:006_mustard_bottle"
    g.source = "mesh"
    g.data = np.random.default_rng(0).normal(size=48 ** 3).astype(np.float32)
    return g


def _torques():
    t = JointTorques()
    t.header.stamp.sec, t.header.stamp.nanosec = 3, 500
    t.joint_names = ["f1_j0", "f1_j1"]
    t.effort_nm = [0.1, -1.6]
    t.f_g_n, t.predictor, t.compute_time_s, t.clamped = 4.5, "baseline_scaled", 1e-4, True
    return t


def _grasp_state():
    s = GraspState()
    s.header.frame_id = "object"
    s.hand_pose.position.x = 0.1
    s.hand_pose.orientation.w = 1.0
    s.joint_names = ["f1_j0"]
    s.position_rad = [0.3]
    s.f_g_n = 2.0
    return s


def _ramp():
    r = GravityRamp()
    r.state = GravityRamp.STATE_LIFTED
    r.f_g_estimate_n, r.f_g_start_n, r.f_g_max_n, r.rate_n_per_s = 3.5, 0.5, 20.0, 2.0
    r.lift_height_m, r.reason = float("nan"), "lift signal"
    return r


def _request():
    req = PredictTorques.Request()
    req.grasp_state = _grasp_state()
    req.use_grid = True
    req.grid = _grid()
    return req


def _response():
    res = PredictTorques.Response()
    res.torques, res.success, res.message = _torques(), True, "ok"
    return res


def _same(a, b) -> bool:
    """Field-by-field equality that treats NaN == NaN and compares arrays element-wise."""
    if hasattr(a, "get_fields_and_field_types"):
        return all(_same(getattr(a, f), getattr(b, f)) for f in a.get_fields_and_field_types())
    if isinstance(a, (list, tuple, np.ndarray)) or hasattr(a, "tolist"):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype.kind in "fc":
            return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))
        return a.shape == b.shape and bool(np.all(a == b))
    if isinstance(a, float):  # float32 fields come back rounded to float32
        return bool(np.isclose(a, b, rtol=1e-6, atol=0.0)) or (a != a and b != b)
    return a == b


def _load_request():
    return LoadScenario.Request(object_spec="ycb:006_mustard_bottle", grasp_file="/tmp/g.json",
                                grasp_index=3, object_mass_kg=0.6, seed=7)


def _load_response():
    return LoadScenario.Response(success=True, message="loaded", q_closed_rad=[0.1] * 12)


@pytest.mark.parametrize("make", [_grid, _torques, _grasp_state, _ramp, _request, _response,
                                  _load_request, _load_response])
def test_round_trip(make):
    msg = make()
    data = serialize_message(msg)
    back = deserialize_message(data, type(msg))
    assert _same(msg, back)
    # and a changed field is noticed (the comparison is not vacuous)
    fields = list(msg.get_fields_and_field_types())
    assert fields


def test_comparison_detects_a_difference():
    a, b = _torques(), _torques()
    b.effort_nm = [0.1, -1.5]
    assert not _same(a, b)


def test_grid_memory_order_documented_and_float32():
    g = deserialize_message(serialize_message(_grid()), SdfGrid)
    data = np.frombuffer(g.data, dtype=np.float32)
    assert data.shape == (48 ** 3,)
    np.testing.assert_array_equal(data, np.asarray(_grid().data, dtype=np.float32))
    spec = Path(__file__).resolve().parents[1] / "msg_defs" / "msg" / "SdfGrid.msg"
    assert "C order" in spec.read_text()
