"""torque_predictor over real DDS: the PredictTorques service checks what it is given against
``tmd_torque.bounds`` (issue 12), also where the predictor does not use the grid."""

import array

import numpy as np
import pytest

pytest.importorskip("rclpy")
from test_ros_torque_predictor import Harness, _request  # noqa: E402

from tmd_torque.perception.sdf_grid import GridSpec  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros.torque_predictor_node import LATCHED  # noqa: E402
from tmd_torque_msgs.msg import SdfGrid  # noqa: E402

SPEC = GridSpec(shape=(8, 8, 8))


@pytest.fixture
def fixed_f_g(ros):
    h = Harness(ros, predictor="baseline_scaled", f_g_source="parameter", f_g_n=5.0)
    yield h
    h.close()


def _grid(**change):
    msg = conv.make_sdf_grid(np.zeros(SPEC.shape, dtype=np.float32), SPEC,
                             stamp=conv.s_to_stamp(1.0), frame_id="palm")
    for k, v in change.items():
        setattr(msg, k, v)
    return msg


def _with_grid(grid):
    req = _request()
    req.use_grid = True
    req.grid = grid
    return req


BAD_GRIDS = {
    "wrong size": lambda: _grid(size_x=9),
    "nan": lambda: _grid(data=array.array("f", [float("nan")] * 512)),
    "zero size": lambda: _grid(size_x=0, size_y=0, size_z=0, data=array.array("f")),
    "negative resolution": lambda: _grid(resolution_m=-0.005),
    "huge header": lambda: _grid(size_x=100_000, size_y=100_000, size_z=100_000),
    "resolution 1 km": lambda: _grid(resolution_m=1000.0),
}


@pytest.mark.parametrize("name", sorted(BAD_GRIDS))
def test_bad_grid_is_rejected_even_if_the_predictor_ignores_grids(fixed_f_g, name):
    assert not fixed_f_g.node.predictor.needs_grid
    res = fixed_f_g.call(_with_grid(BAD_GRIDS[name]()))
    assert not res.success and res.message.startswith("rejected"), (name, res.message)
    assert fixed_f_g.call(_with_grid(_grid())).success  # a sound grid passes; still serving


@pytest.mark.parametrize("kw", [dict(q=[100.0] * 12), dict(q=[1e11] * 12), dict(f_g=1e9)])
def test_absurd_grasp_state_is_rejected(fixed_f_g, kw):
    res = fixed_f_g.call(_request(**kw))
    assert not res.success and "outside" in res.message, res.message


def test_bad_grid_on_the_topic_is_not_kept(fixed_f_g):
    pub = fixed_f_g.tester.create_publisher(SdfGrid, "sdf_grid", LATCHED)
    pub.publish(_grid(resolution_m=-1.0))
    assert fixed_f_g.spin_until(lambda: fixed_f_g.node.rejections["sdf_grid"] == 1)
    assert fixed_f_g.node.grid_msg is None
    pub.publish(_grid())
    assert fixed_f_g.spin_until(lambda: fixed_f_g.node.grid_msg is not None)


@pytest.mark.parametrize("x", [1e6, 1e3, -2.5])
def test_a_hand_position_beyond_the_workspace_is_rejected(fixed_f_g, x):
    req = _request()
    req.grasp_state.hand_pose.position.x = x
    res = fixed_f_g.call(req)
    assert not res.success and "beyond the workspace" in res.message, res.message
    assert fixed_f_g.call(_request()).success  # still serving


@pytest.mark.parametrize("value", [1e30, -1e30, 0.5])
def test_grid_values_beyond_the_truncation_are_rejected(fixed_f_g, value):
    data = np.zeros(SPEC.shape, dtype=np.float32)
    data[3, 4, 5] = value  # SPEC's truncation: 0.03 m
    res = fixed_f_g.call(_with_grid(conv.make_sdf_grid(data, SPEC, stamp=conv.s_to_stamp(1.0),
                                                       frame_id="palm")))
    assert not res.success and "beyond the truncation" in res.message, res.message


def test_a_hand_pose_of_1e3_m_on_the_topic_is_not_used(fixed_f_g):
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data
    pub = fixed_f_g.tester.create_publisher(PoseStamped, "hand_pose", qos_profile_sensor_data)
    msg = PoseStamped()
    msg.header.frame_id = "object"
    msg.pose.position.z = 1e3
    msg.pose.orientation.w = 1.0
    node = fixed_f_g.node

    def sent():
        msg.header.stamp = fixed_f_g.tester.get_clock().now().to_msg()
        pub.publish(msg)
        return node.rejections["hand_pose"] >= 1

    assert fixed_f_g.spin_until(sent, 10.0)
    assert node.hand_pose is None
